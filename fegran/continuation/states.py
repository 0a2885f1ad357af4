r"""All steady states at one point (L, f, Delta): deflated Newton from the strip and from lateral perturbations.

:class:`StateSearch` is defcon's inner loop at a fixed parameter: a list of
starting guesses, and from each guess repeated *deflated* Newton solves
(:mod:`fegran.continuation.deflation`) until it fails; every state found is
deflated at once, so no solve can return it again.

Starting guesses:

1. the strip, Newton from the 1D shooting profile (``j = 0``);
2. the strip plus a lateral mode, ``z = Z + A cos(j pi eta) Y(x)/F(Z)``
   (:meth:`fegran.steady.problem.SteadyProblem.initial_guess`, ``Y`` the
   critical 1D eigenmode, F140) for ``j = 1 .. j_max`` (default: every mode
   that is unstable on the strip, ``j pi/Delta < k_c``, plus one), both
   signs, the amplitudes ``amplitudes``: ``j`` islands' worth of lateral
   structure, at the walls (``A < 0`` puts density at eta = 0 for odd j) or
   between them;

and, right after the strip, any states passed in (``extra``: points of
continuation branches, or the states found at a nearby Delta, :meth:`StateSearch.seeds`).

Mirror pairs.  The problem is symmetric under ``y -> Delta - y``
(:class:`fegran.steady.stability.Reflection`).  When a state is found its
mirror image is formed; if it differs from the state (distance D3 above
``same_tol``) it is deflated too and reported as the partner
(``mirror_of``), never searched for again.  So the list has each state
once, and asymmetric states in pairs.

Every state is characterised by ``Yc`` (cmass), its clusters
(:mod:`fegran.base.clusters`: number and positions ``y`` of the maxima of the
column density), ``z_min``, the close-packed area (``z = 1``, the dead
core of the bound-constrained solve) and the number of unstable
eigenvalues of the quasi-static pencil
(:class:`fegran.steady.stability.LinearStability`).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np
from mpi4py import MPI

from fegran.base.clusters import PROMINENCE, column_density, count_clusters
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.steady.stability import LinearStability, Reflection
from fegran.strip.stability import solve_stability
from fegran.continuation.deflation import DeflatedSolver
from fegran.continuation.pitchforks import lateral_amplitude
from fegran.continuation.records import State

log = logging.getLogger("fegran.continuation")


def cluster_positions(problem, prominence: float = PROMINENCE) -> Tuple[int, List[float]]:
    """Clusters of the current state (:mod:`fegran.base.clusters`) and the ``y`` of each (from the bottom wall).

    The strip is one cluster with no position (an empty list).  Collective.
    """
    V = problem.V
    n_own = V.dofmap.index_map.size_local
    xy = V.tabulate_dof_coordinates()[:n_own, :2]
    gather = lambda a: np.concatenate(problem.comm.allgather(a))  # noqa: E731
    y, rho = column_density(gather(xy[:, 0]), gather(xy[:, 1]) * problem.delta,
                            gather(1.0 / problem.z.x.array[:n_own]))
    count, peaks = count_clusters(rho, prominence)
    return count, [float(y[i]) for i in peaks]


# --------------------------------------------------------------------------- records
@dataclass
class FoundState:
    """One steady state of the search."""

    index: int
    Yc: float
    lam: float
    z_min: float
    z_max: float
    close_packed_area: float
    islands: int                             #: clusters (:mod:`fegran.base.clusters`; the strip is 1)
    positions: List[float]                   #: y of each cluster (empty: the strip)
    n_unstable: Optional[int]                #: quasi-static eigenvalues with Re sigma < 0 (found)
    sigma: List[float]                       #: smallest Re sigma
    mirror_of: Optional[int]                 #: index of the mirror partner (None: symmetric state)
    found_from: str                          #: the guess (or "mirror of k")
    newton_iterations: int
    mass_error: float
    amplitudes: List[float] = field(default_factory=list)    #: lateral amplitudes A_1..A_jmax (A3m)
    z: np.ndarray = field(repr=False, default=None)          #: owned z dofs

    @property
    def stable(self) -> Optional[bool]:
        return None if self.n_unstable is None else self.n_unstable == 0

    def corner_island(self, delta: float, tol: float) -> bool:
        """One cluster, sitting at a wall (``y`` within ``tol`` of 0 or Delta)."""
        return self.islands == 1 and len(self.positions) == 1 and min(self.positions[0],
                                                                       delta - self.positions[0]) <= tol

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("index", "Yc", "lam", "z_min", "z_max", "close_packed_area", "islands",
                                           "positions", "n_unstable", "sigma", "mirror_of", "found_from",
                                           "newton_iterations", "mass_error", "amplitudes")}
        d["stable"] = self.stable
        return d


@dataclass
class StatesResult:
    L: float
    f: float
    delta: float
    states: List[FoundState]
    attempts: List[dict]
    seconds: float
    j_max: int
    delta_c_1d: float
    coords: Optional[np.ndarray] = field(default=None, repr=False)   #: owned dof coordinates (x, eta)

    def as_dict(self) -> dict:
        return {"L": self.L, "f": self.f, "delta": self.delta, "n_states": len(self.states),
                "states": [s.as_dict() for s in self.states], "attempts": self.attempts,
                "seconds": self.seconds, "j_max": self.j_max, "delta_c_1d": self.delta_c_1d}


# --------------------------------------------------------------------------- the search
class StateSearch:
    """Deflated Newton from many starts at the problem's (L, f, Delta) (module docstring).

    Parameters
    ----------
    problem
        A :class:`~fegran.steady.problem.SteadyProblem` (mirror-symmetric mesh); its state is overwritten.
    preset, options
        Linear solver preset and PETSc options of the deflated SNES.
    j_max
        Highest lateral mode of the guesses (default: modes unstable on the strip plus one).
    amplitudes
        ``|A|`` of the guesses (psi units, F120; both signs are tried).
    max_per_guess
        Deflated solves from one guess (each success is followed by another solve from the same guess).
    stability
        Metric of the stability of each state (``"quasistatic"``) or None.
    same_tol, power, shift
        Deflation: distance (D3) below which two states are the same; (D1)'s ``p`` and ``s``.
    """

    def __init__(self, problem, preset: str = "lu", options=None, j_max: Optional[int] = None,
                 amplitudes: Sequence[float] = (0.1, 0.3), max_per_guess: int = 4,
                 stability: Optional[str] = "quasistatic", nev: int = 6, same_tol: float = 1e-6,
                 power: float = 2.0, shift: float = 1.0):
        for a in amplitudes:
            if not (math.isfinite(a) and a > 0):
                raise ParameterError("amplitudes", a, "> 0")
        if max_per_guess < 1:
            raise ParameterError("max_per_guess", max_per_guess, ">= 1")
        self.problem = problem
        self.comm: MPI.Comm = problem.comm
        self.n = problem.V.dofmap.index_map.size_local
        from fegran.continuation.driver import DeltaContinuation      # its lumped mass and state maps

        self._cont = DeltaContinuation(problem, preset=preset, options=options, stability=None)
        self.weights = self._cont._lumped
        self.deflated = DeflatedSolver(problem, self.weights, preset, options, power=power, shift=shift,
                                       same_tol=same_tol)
        self.same_tol = float(same_tol)
        self.stability = LinearStability(problem, metric=stability, nev=nev) if stability else None
        self.reflection = Reflection(problem.V, self.comm)
        self.amplitudes = [float(a) for a in amplitudes]
        self.max_per_guess = int(max_per_guess)
        one_d = solve_stability(problem.L, problem.f, problem.crs)
        self.delta_c_1d = float("nan") if one_d.delta_c is None else float(one_d.delta_c)
        if j_max is None:
            j_max = 1 + (int(problem.delta / self.delta_c_1d) if math.isfinite(self.delta_c_1d) else 0)
        self.j_max = int(j_max)
        self.states: List[FoundState] = []
        self.attempts: List[dict] = []

    # -- guesses ----------------------------------------------------------------
    def guesses(self, extra: Sequence[Tuple[str, State]] = ()) -> List[Tuple[str, Callable[[], None]]]:
        p = self.problem
        out: List[Tuple[str, Callable[[], None]]] = [("strip", lambda: p.initial_guess())]
        for label, x in extra:
            out.append((label, (lambda x=x: self._set(x))))
        for j in range(1, self.j_max + 1):
            for a in self.amplitudes:
                for sgn in (+1, -1):
                    out.append((f"j={j} A={sgn * a:+g}",
                                (lambda j=j, A=sgn * a: p.initial_guess(A, lateral=j))))
        return out

    def _set(self, x: State) -> None:
        self._cont.set_state(State(x.z, x.lam, self.problem.delta))

    # -- records ----------------------------------------------------------------
    def _record(self, found_from: str, its: int, mirror_of: Optional[int] = None,
                copy_stability: Optional[FoundState] = None) -> FoundState:
        p = self.problem
        zmin, zmax = p.z_range()
        islands, pos = cluster_positions(p)
        if copy_stability is not None:           # the mirror image has the mirror spectrum
            n_unst, sig = copy_stability.n_unstable, list(copy_stability.sigma)
        elif self.stability is not None:
            sp = self.stability.solve()
            n_unst, sig = sp.n_unstable, [float(v.real) for v in sp.sigma[:4]]
        else:
            n_unst, sig = None, []
        st = FoundState(index=len(self.states), Yc=p.Yc(), lam=p.lam, z_min=zmin, z_max=zmax,
                        close_packed_area=p.close_packed_area(), islands=islands, positions=pos,
                        n_unstable=n_unst, sigma=sig, mirror_of=mirror_of, found_from=found_from,
                        newton_iterations=its, mass_error=p.mass_error(),
                        amplitudes=[lateral_amplitude(p, self.weights, j) for j in range(1, max(self.j_max, 1) + 1)],
                        z=p.z.x.array[: self.n].copy())
        self.states.append(st)
        self.deflated.add(st.z)
        log.info("state %d (%s): Yc = %+.4f, %d cluster(s) at %s, z_min = %.4g, %s", st.index, found_from, st.Yc,
                 islands, [round(y, 3) for y in pos], zmin,
                 "stability not computed" if n_unst is None else f"{n_unst} unstable")
        return st

    def _add_with_mirror(self, found_from: str, its: int) -> None:
        st = self._record(found_from, its)
        zr = self.reflection.apply(st.z)
        if self.deflated.op.distance(zr, st.index) > self.same_tol:
            x = self._cont.get_state()
            self._cont.set_state(State(zr, x.lam, x.delta))
            mirror = self._record(f"mirror of {st.index}", 0, mirror_of=st.index, copy_stability=st)
            st.mirror_of = mirror.index
            self._cont.set_state(x)

    # -- the search ---------------------------------------------------------------
    def run(self, extra: Sequence[Tuple[str, State]] = ()) -> StatesResult:
        """Every guess, deflated solves until failure; ConvergenceError (with the attempts) if nothing converged."""
        t0 = time.perf_counter()
        for label, setter in self.guesses(extra):
            for rep in range(self.max_per_guess):
                try:
                    setter()
                except ParameterError as e:                 # amplitude too large for z >= 1 at this mode
                    self.attempts.append({"guess": label, "outcome": f"skipped: {e}"})
                    break
                try:
                    res = self.deflated.solve()
                except ConvergenceError as e:
                    self.attempts.append({"guess": label, "repeat": rep, "outcome": "failed",
                                          "message": str(e).split(" residual history")[0],
                                          "last_residual": e.history[-1] if e.history else None})
                    break
                self.attempts.append({"guess": label, "repeat": rep, "outcome": f"state {len(self.states)}",
                                      "iterations": res.iterations, "line_search": self.deflated.strategy})
                self._add_with_mirror(label, res.iterations)
        if not self.states:
            raise ConvergenceError(f"no steady state converged from any of {len(self.attempts)} guesses "
                                   "(history: the last residual of each)",
                                   history=[a["last_residual"] for a in self.attempts
                                            if a.get("last_residual") is not None])
        p = self.problem
        return StatesResult(L=p.L, f=p.f, delta=p.delta, states=self.states, attempts=self.attempts,
                            seconds=time.perf_counter() - t0, j_max=self.j_max, delta_c_1d=self.delta_c_1d,
                            coords=p.V.tabulate_dof_coordinates()[: self.n, :2].copy())

    def seeds(self, result: "StatesResult") -> List[Tuple[str, State]]:
        """The states of another search (e.g. at a nearby Delta) as extra guesses: defcon's "continue every
        known state to the next parameter value, then deflate".

        The states are moved to this problem's mesh by linear interpolation
        on the reference square ``(x, eta)`` (both meshes cover it; ``y =
        Delta eta``, so a corner island stays a corner island), from the
        gathered dofs of ``result``.  Mirror partners are left out (the
        search forms mirror images itself).  Collective.
        """
        from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

        gather = lambda a: np.concatenate(self.comm.allgather(np.asarray(a)))  # noqa: E731
        src = gather(result.coords)
        dst = self.problem.V.tabulate_dof_coordinates()[: self.n, :2]
        out = []
        for s in result.states:
            if s.mirror_of is not None and s.mirror_of < s.index:
                continue
            zs = gather(s.z)
            z = LinearNDInterpolator(src, zs)(dst)
            bad = ~np.isfinite(z)
            if bad.any():                                  # round-off outside the hull: nearest dof
                z[bad] = NearestNDInterpolator(src, zs)(dst[bad])
            out.append((f"state {s.index} at Delta = {result.delta:g}",
                        State(np.maximum(z, 1.0), s.lam, self.problem.delta)))
        return out

    def set_state(self, st: FoundState) -> None:
        """Put a found state into the problem (for writing its fields)."""
        self._cont.set_state(State(st.z, st.lam, self.problem.delta))


def find_states(problem, extra: Sequence[Tuple[str, State]] = (), **kwargs) -> StatesResult:
    """One call: :meth:`StateSearch.run` with the search options ``kwargs``."""
    return StateSearch(problem, **kwargs).run(extra)
