"""Every symmetry-breaking pitchfork of the strip in a Delta window: the 1D prediction and the 2D crossing.

Mode ``m`` goes unstable at ``Delta_m = m Delta_c`` (P1) by the 1D spectrum; each is confirmed on the 2D
problem as the zero of the psi-metric eigenvalue of lateral mode ``m`` (identified by its lateral
wavenumber, :func:`lateral_index`), the singular strip solve bordered by (A4) inside the bracket
(docs/states.md, section 1)::

    problem = SteadyProblem(12500, 0.030, 0.5, nx=24, ny=24)
    pfs = locate_pitchforks(problem, delta_max=2.7)
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np
from mpi4py import MPI
from scipy.optimize import brentq

from fegran.base.errors import ConvergenceError, ParameterError
from fegran.steady.solver import SteadySolver
from fegran.steady.stability import LinearStability, Spectrum
from fegran.strip.stability import solve_stability
from fegran.continuation.records import State
from fegran.continuation.equations import SymmetryEquation

log = logging.getLogger("fegran.continuation")


# --------------------------------------------------------------------------- the lateral wavenumber of a mode
def lateral_projections(problem, w: np.ndarray, j_max: int, weights: Optional[np.ndarray] = None) -> np.ndarray:
    r"""``|<w, cos(j pi eta)>| / (||w|| ||cos(j pi eta)||)`` for j = 0..j_max (lumped L2 on the reference square).

    ``w``: owned dofs of a field of ``problem.V``; ``weights``: the lumped mass
    (owned; default all ones, i.e. the nodal l2 product).  Collective.
    """
    n = problem.V.dofmap.index_map.size_local
    eta = problem.V.tabulate_dof_coordinates()[:n, 1]
    W = np.ones(n) if weights is None else weights
    comm = problem.comm
    ww = comm.allreduce(float(np.dot(W * w, w)), op=MPI.SUM)
    out = np.zeros(j_max + 1)
    for j in range(j_max + 1):
        c = np.cos(j * math.pi * eta)
        cw = comm.allreduce(float(np.dot(W * c, w)), op=MPI.SUM)
        cc = comm.allreduce(float(np.dot(W * c, c)), op=MPI.SUM)
        out[j] = abs(cw) / math.sqrt(max(ww * cc, 1e-300))
    return out


def lateral_index(problem, w: np.ndarray, j_max: int, weights: Optional[np.ndarray] = None) -> int:
    """The lateral wavenumber ``j`` of the mode ``w``: the cosine ``cos(j pi eta)`` it projects on most."""
    return int(np.argmax(lateral_projections(problem, w, j_max, weights)))


def mode_sigma(problem, sp: Spectrum, m: int, weights: Optional[np.ndarray] = None,
               j_max: Optional[int] = None) -> Tuple[float, Optional[np.ndarray]]:
    """The lowest real eigenvalue of ``sp`` (computed with vectors) whose eigenvector has lateral index ``m``."""
    j_max = j_max if j_max is not None else m + 3
    for sig, w in zip(sp.sigma, sp.vectors or []):
        if abs(sig.imag) > 1e-9 * max(1.0, abs(sig)) or w is None:
            continue
        if lateral_index(problem, w, j_max, weights) == m:
            return float(sig.real), w
    return float("nan"), None


# --------------------------------------------------------------------------- records
@dataclass
class LateralPitchfork:
    """The m-th pitchfork of the strip: 1D prediction (P1) and 2D crossing."""

    m: int
    delta_1d: float                 #: m pi / k_c from the 1D spectrum (P1)
    delta: float                    #: 2D: zero of the eigenvalue of lateral mode m on the strip
    lam: float
    parity: int                     #: of the critical mode under y -> Delta - y: (-1)^m
    sigma_bracket: Tuple[float, float]
    bracket: Tuple[float, float]
    evaluations: int
    seconds: float
    newton_iterations: List[int] = field(default_factory=list)
    state: Optional[State] = field(default=None, repr=False)
    mode: Optional[np.ndarray] = field(default=None, repr=False)   #: owned z-part, ``max |.| = 1``

    @property
    def rel_error(self) -> float:
        return self.delta / self.delta_1d - 1.0

    def as_dict(self) -> dict:
        return {"m": self.m, "delta_1d": self.delta_1d, "delta_2d": self.delta, "rel_error": self.rel_error,
                "lam": self.lam, "parity": self.parity, "sigma_bracket": list(self.sigma_bracket),
                "bracket": list(self.bracket), "evaluations": self.evaluations, "seconds": self.seconds,
                "newton_iterations_max": max(self.newton_iterations) if self.newton_iterations else 0}


# --------------------------------------------------------------------------- the finder
class PitchforkFinder:
    """Locate the m-th pitchfork of the strip on the 2D problem (module docstring).

    ``cont`` is a :class:`~fegran.continuation.driver.DeltaContinuation` on the
    problem (its Newton solver and state handling are reused; no second solver).
    """

    def __init__(self, cont, nev: int = 6, xtol: float = 1e-9, window: float = 0.06):
        self.cont = cont
        self.problem = cont.problem
        self.psi = LinearStability(self.problem, metric="psi", nev=nev, target=0.0)
        self.xtol, self.window = float(xtol), float(window)
        self.weights = cont._lumped
        self.its: List[int] = []

    def sigma(self, delta: float, m: int, guess: State, solver=None) -> Tuple[float, Optional[np.ndarray]]:
        """Eigenvalue of lateral mode ``m`` on the strip at ``delta`` (Newton from ``guess``; ``solver``: bordered)."""
        if solver is None:
            self.its.append(self.cont.solve_natural(delta, guess))
        else:
            self.cont.set_state(guess)
            self.problem.parameters["delta"].value = float(delta)
            self.its.append(solver.solve("failed_strip_m").iterations)
        sp = self.psi.solve(vectors=True)
        sig, w = mode_sigma(self.problem, sp, m, self.weights)
        if not math.isfinite(sig):
            raise ConvergenceError(f"no eigenvalue of lateral mode m = {m} found on the strip at Delta = {delta:g}")
        return sig, w

    def locate(self, m: int, delta_1d: float, strip: State) -> LateralPitchfork:
        """Brent in Delta on ``sigma_m`` in a bracket around the 1D prediction ``delta_1d`` (widened if needed)."""
        t0 = time.perf_counter()
        self.its = []
        evals = 0
        w = self.window
        for _ in range(6):
            a, b = delta_1d * (1.0 - w), delta_1d * (1.0 + w)
            sa, _ = self.sigma(a, m, strip)
            guess_a = self.cont.get_state()
            sb, wb = self.sigma(b, m, strip)
            evals += 2
            if sa > 0.0 > sb:
                break
            w *= 2.0
        else:
            raise ConvergenceError(f"mode m = {m}: no sign change of sigma_m around Delta = {delta_1d:g} "
                                   f"(last bracket [{a:g}, {b:g}]: {sa:.3g}, {sb:.3g})")

        n = self.weights.size
        eta = self.problem.V.tabulate_dof_coordinates()[:n, 1]
        border = SymmetryEquation(self.problem, wb, row=self.weights * np.cos(m * math.pi * eta))
        sym = SteadySolver(self.problem, self.cont.preset, self.cont.options, extra_scalars=[border.scalar()])

        def g(d: float) -> float:
            nonlocal evals
            evals += 1
            return self.sigma(d, m, guess_a, sym)[0]

        d = brentq(g, a, b, xtol=self.xtol, rtol=1e-12)
        sig, mode = self.sigma(d, m, guess_a, sym)
        sym.destroy()
        x = self.cont.get_state()
        scale = self.problem.comm.allreduce(float(np.max(np.abs(mode))) if mode.size else 0.0, op=MPI.MAX)
        par = self.psi.reflection.parity(mode)
        log.info("pitchfork m = %d at Delta = %.9f (1D m pi/k_c = %.9f, rel. %+.2e; sigma = %.1e, %d evaluations)",
                 m, d, delta_1d, d / delta_1d - 1.0, sig, evals)
        return LateralPitchfork(m=m, delta_1d=delta_1d, delta=float(d), lam=x.lam, parity=int(np.sign(par)),
                                sigma_bracket=(sa, sb), bracket=(a, b), evaluations=evals,
                                seconds=time.perf_counter() - t0, newton_iterations=list(self.its), state=x,
                                mode=mode / scale)


def predicted_pitchforks(L: float, f: float, crs, delta_max: float, m_max: Optional[int] = None) -> Tuple[float, List[float]]:
    """``(Delta_c, [m Delta_c for m = 1.. while m Delta_c <= delta_max])`` from the 1D spectrum (P1)."""
    dc = solve_stability(L, f, crs).delta_c
    if dc is None:
        return float("nan"), []
    M = int(math.floor(delta_max / dc + 1e-12))
    if m_max is not None:
        M = min(M, int(m_max))
    return dc, [m * dc for m in range(1, M + 1)]


def locate_pitchforks(problem, delta_max: float, m_max: Optional[int] = None, cont=None,
                      **kwargs) -> List[LateralPitchfork]:
    """Every pitchfork ``m = 1, 2, ...`` of the strip with ``Delta_m <= delta_max``: 1D (P1), confirmed in 2D.

    ``cont``: a :class:`~fegran.continuation.driver.DeltaContinuation` on
    ``problem`` (built without stability if not given); ``kwargs`` go to
    :class:`PitchforkFinder`.
    """
    from fegran.continuation.driver import DeltaContinuation

    if not (math.isfinite(delta_max) and delta_max > 0):
        raise ParameterError("delta_max", delta_max, "> 0")
    cont = cont or DeltaContinuation(problem, stability=None)
    dc, preds = predicted_pitchforks(problem.L, problem.f, problem.crs, delta_max, m_max)
    if not preds:
        return []
    # the strip (Newton from the 1D profile) at half the first pitchfork, far from every singular point
    problem.parameters["delta"].value = 0.5 * dc
    problem.initial_guess()
    cont.natural.solve("failed_strip")
    strip = cont.get_state()
    finder = PitchforkFinder(cont, **kwargs)
    return [finder.locate(m, d1, strip) for m, d1 in enumerate(preds, start=1)]


# --------------------------------------------------------------------------- the amplitude of lateral mode m
def lateral_amplitude(problem, weights: np.ndarray, m: int) -> float:
    r"""``A_m = sum_j W_j cos(m pi eta_j) n_j / sum_j W_j n_j``, ``n = 1/z``: the cos(m pi y/Delta) content of the density.

    Zero on the discrete strip for ``0 < m < 2 ny`` (see the module
    docstring); for m = 1 it plays the role of ``Yc`` (A_1 > 0: mass towards
    y = 0).  Collective.
    """
    n = weights.size
    eta = problem.V.tabulate_dof_coordinates()[:n, 1]
    dens = 1.0 / problem.z.x.array[:n]
    num = problem.comm.allreduce(float(np.dot(weights * np.cos(m * math.pi * eta), dens)), op=MPI.SUM)
    den = problem.comm.allreduce(float(np.dot(weights, dens)), op=MPI.SUM)
    return num / den


def lateral_amplitude_scalar(problem, weights: np.ndarray, m: int, target: float):
    r"""Delta as an extra unknown, fixed by ``A_m(z) = target`` (the amplitude equation (A3) of the m-th pitchfork).

    As :func:`fegran.steady.scalars.amplitude_scalar` (which fixes ``Yc``), for the
    branch of lateral mode m: for even m the mode is mirror-symmetric and
    ``Yc`` does not see it.  ``A_m`` does not depend on Delta or lam (zero corner).
    """
    from fegran.steady.systems import BorderScalar

    n = weights.size
    eta = problem.V.tabulate_dof_coordinates()[:n, 1]
    c = weights * np.cos(m * math.pi * eta)
    comm = problem.comm
    t = float(target)

    def row(system) -> np.ndarray:
        z = problem.z.x.array[:n]
        dens = 1.0 / z
        num = comm.allreduce(float(np.dot(c, dens)), op=MPI.SUM)
        den = comm.allreduce(float(np.dot(weights, dens)), op=MPI.SUM)
        return -(c - (num / den) * weights) / (den * z**2)        # d(num/den)/dz, dn/dz = -1/z^2

    def set_delta(v: float) -> None:
        problem.parameters["delta"].value = v

    return BorderScalar(name="delta", get=lambda: problem.delta, set=set_delta,
                        column=lambda system: system.owned_vector(problem.lazy_form("dR_ddelta")),
                        row=row, corner=lambda system: np.zeros(system.m),
                        residual=lambda: lateral_amplitude(problem, weights, m) - t, var=problem.var["delta"])
