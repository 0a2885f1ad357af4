"""Continuation in the aspect ratio Delta and branch switching at the symmetry-breaking pitchfork.

The drivers take any problem with the interface of :class:`fegran.steady.problem.SteadyProblem` and
solve its bordered system with :class:`fegran.steady.solver.SteadySolver`, Delta appended as an extra
:class:`~fegran.steady.systems.BorderScalar`: pseudo-arclength (A1) with the weighted product (A2),
the amplitude equation (A3) near the pitchfork (:func:`fegran.steady.scalars.amplitude_scalar`), and
the pitchfork located where the lowest odd psi-metric eigenvalue changes sign (docs/steady.md,
section 5)::

    problem = SteadyProblem(12500, 0.030, 0.7, nx=48, ny=16)
    res = DeltaContinuation(problem).run(0.7, 1.0)        # strip, pitchfork, +/- branches
"""
from __future__ import annotations

import logging
import math
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc
from scipy.optimize import brentq
import dolfinx.fem
import dolfinx.fem.petsc
import ufl

from fegran.constitutive.relations import CLOSE_PACKED_TOL
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.steady.bordered_amg import attach_border_pc
from fegran.steady.scalars import amplitude_scalar
from fegran.steady.solver import SteadySolver
from fegran.steady.systems import BorderScalar
from fegran.steady.stability import LinearStability, Spectrum
from fegran.continuation.records import State, BranchPoint, Branch, Pitchfork, ContinuationResult, wall_clusters
from fegran.continuation.equations import ArclengthEquation, SymmetryEquation

log = logging.getLogger("fegran")


# --------------------------------------------------------------------------- the driver
def check_delta_range(delta_start: float, delta_stop: float) -> None:
    """``0 < delta_start < delta_stop``, both finite (ParameterError otherwise)."""
    for name, v in (("delta_start", delta_start), ("delta_stop", delta_stop)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(name, v, "> 0")
    if not delta_stop > delta_start:
        raise ParameterError("delta_stop", delta_stop, f"> delta_start = {delta_start}")


class DeltaContinuation:
    """Pseudo-arclength continuation in Delta, pitchfork location and branch switching (module docstring).

    Parameters
    ----------
    problem
        The steady problem; its state is overwritten.
    preset, options
        Linear solver preset and PETSc options of :class:`~fegran.steady.solver.SteadySolver`.
    ds, ds_min, ds_max
        Initial, smallest and largest arclength step in the norm (A2).
    max_delta_step
        Largest change of Delta per step (resolution of the branch table).
    target_iterations
        Newton iterations per step that the step control aims at.
    stability
        Metric of :class:`~fegran.steady.stability.LinearStability` recorded at
        every point (``"quasistatic"``), or ``None`` to skip.
    nev
        Eigenvalues per stability solve.
    amplitude_steps, yc_first
        Number of amplitude steps (A3) after the pitchfork and the first
        ``|Yc|``; the targets are ``yc_first * 2^j``.
    """

    # arclength step control (factors of the step ds; cos: W-cosine between successive tangents)
    #: grow by this after an easy step (few Newton iterations, tangent turned less than COS_STRAIGHT)
    DS_FACTOR_GROW = 1.6
    #: shrink by this after a hard step (many iterations, or tangent turned more than COS_TURNING)
    DS_FACTOR_SHRINK = 0.6
    #: retry with this factor after a failed Newton solve
    DS_FACTOR_FAILED = 0.5
    COS_STRAIGHT = 0.99
    COS_TURNING = 0.9

    def __init__(self, problem, preset: str = "lu", options: Optional[Dict[str, object]] = None,
                 ds: float = 0.05, ds_min: float = 1e-5, ds_max: float = 0.5, max_delta_step: float = 0.1,
                 target_iterations: int = 4, max_steps: int = 500, stability: Optional[str] = "quasistatic",
                 nev: int = 6, amplitude_steps: int = 3, yc_first: float = 0.004,
                 bif_xtol: float = 1e-9):
        for name, v in (("ds", ds), ("ds_min", ds_min), ("ds_max", ds_max), ("max_delta_step", max_delta_step),
                        ("yc_first", yc_first)):
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "> 0")
        if not ds_min <= ds <= ds_max:
            raise ParameterError("ds", ds, f"in [ds_min, ds_max] = [{ds_min}, {ds_max}]")
        self.problem = problem
        self.comm: MPI.Comm = problem.comm
        self.preset, self.options = preset, dict(options or {})
        self.ds0, self.ds_min, self.ds_max = float(ds), float(ds_min), float(ds_max)
        self.max_delta_step = float(max_delta_step)
        self.target_iterations, self.max_steps = int(target_iterations), int(max_steps)
        self.amplitude_steps, self.yc_first = int(amplitude_steps), float(yc_first)
        self.bif_xtol = float(bif_xtol)
        self.n = problem.V.dofmap.index_map.size_local
        self.natural = SteadySolver(problem, preset, self.options)
        self.arc: Optional[ArclengthEquation] = None
        self.arclength: Optional[SteadySolver] = None
        self._ksp: Optional[PETSc.KSP] = None
        self._lumped = self._lumped_mass()
        self.stability = LinearStability(problem, metric=stability, nev=nev) if stability else None
        self.psi = LinearStability(problem, metric="psi", nev=4)
        #: called with every recorded point (its state is the problem's): extra functionals, kept states
        self.point_hooks: List[Callable[[BranchPoint], None]] = []

    # -- state ----------------------------------------------------------------------
    def get_state(self) -> State:
        p = self.problem
        return State(p.z.x.array[: self.n].copy(), p.lam, p.delta)

    def set_state(self, x: State) -> None:
        p = self.problem
        p.z.x.array[: self.n] = x.z
        p.z.x.scatter_forward()
        p.lam = x.lam
        p.parameters["delta"].value = x.delta

    def _lumped_mass(self) -> np.ndarray:
        v = ufl.TestFunction(self.problem.V)
        b = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(v * ufl.dx(domain=self.problem.mesh)))
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b.array_r[: self.n].copy()

    def _setup_arclength(self, x_ref: State) -> None:
        """(Re)build (A1) with the weights (A2) of the reference state ``x_ref``."""
        W = self._lumped / np.maximum(x_ref.z, 1.0) ** 2
        self.arc = ArclengthEquation(self.problem, W, w_lam=1.0 / x_ref.lam**2)
        self.arclength = SteadySolver(self.problem, self.preset, self.options,
                                      extra_scalars=[self.arc.scalar()])
        ksp = PETSc.KSP().create(self.comm)
        self.arclength.petsc.configure(ksp)         # the arclength solver's linear solver, same options
        attach_border_pc(ksp, self.arclength)
        self._ksp = ksp

    # -- solves ---------------------------------------------------------------------
    def solve_natural(self, delta: float, guess: Optional[State] = None) -> int:
        """Newton for (R, G) at fixed Delta from ``guess`` (default: current state); SNES iterations."""
        if guess is not None:
            self.set_state(guess)
        self.problem.parameters["delta"].value = float(delta)
        return self.natural.solve("failed_natural").iterations

    def tangent(self, t_prev: State) -> State:
        """Tangent at the current (converged) state: ``K_ext t = e_Delta`` with row ``t_prev`` (A1), W-normalised.

        Dofs at the bound z = 1 get a zero tangent (they stay close-packed
        to first order: the reduced space of the bound-constrained SNES).
        """
        arc, sysm = self.arc, self.arclength.system
        arc.t = t_prev
        sysm.state_to_vec(sysm.x)
        sysm.jacobian(None, sysm.x, sysm.A, sysm.A)
        K = sysm.A.copy()
        active = np.flatnonzero(self.problem.z.x.array[: self.n] <= 1.0 + CLOSE_PACKED_TOL)
        rhs = sysm.x.duplicate()
        rhs.set(0.0)
        k_delta = [s.name for s in sysm.scalars].index("delta")         # the (A1) row
        if sysm.is_owner:
            rhs.setValue(int(sysm.scalar_rows[k_delta]), 1.0)
        rhs.assemble()
        K.zeroRowsColumns((sysm.z_global[active]).astype(PETSc.IntType), diag=1.0)
        y = rhs.duplicate()
        self._ksp.setOperators(K)
        with self.arclength.petsc.active():
            self._ksp.solve(rhs, y)
        if self._ksp.getConvergedReason() < 0:
            raise ConvergenceError(f"tangent solve failed ({self._ksp.getConvergedReason()})")
        a = y.array_r
        vals = self.comm.bcast(a[self.n:].copy() if sysm.is_owner else None, root=sysm.owner)
        k_lam = [s.name for s in sysm.scalars].index("lam")
        t = State(a[: self.n].copy(), float(vals[k_lam]), float(vals[k_delta]))
        K.destroy()
        return t * (1.0 / arc.norm(t))

    # -- records --------------------------------------------------------------------
    def record(self, branch: Branch, s: float, dDelta_ds: float, its: int, mode: str) -> BranchPoint:
        p = self.problem
        zmin, zmax = p.z_range()
        pt = BranchPoint(branch=branch.name, sign=branch.sign, delta=p.delta, Yc=p.Yc(), lam=p.lam,
                         z_min=zmin, z_max=zmax, close_packed_area=p.close_packed_area(),
                         close_packed_dofs=p.close_packed_dofs(), mass_error=p.mass_error(), s=s,
                         dDelta_ds=dDelta_ds, snes_iterations=its, mode=mode)
        pt.clusters, pt.y_peak = wall_clusters(p)
        if self.stability is not None:
            sp = self.stability.solve()
            pt.stable, pt.n_unstable = sp.stable, sp.n_unstable
            pt.sigma = [float(v.real) for v in sp.sigma[:4]]
            pt.sigma_imag = [float(v.imag) for v in sp.sigma[:4]]
        for hook in self.point_hooks:
            hook(pt)
        branch.points.append(pt)
        log.info("%-5s %-9s Delta = %.6f  Yc = %+.6f  z_min = %.4g  its = %d%s", branch.name, mode, pt.delta,
                 pt.Yc, zmin, its, "" if pt.stable is None else ("  stable" if pt.stable else
                                                                  f"  unstable ({pt.n_unstable})"))
        return pt

    # -- pseudo-arclength -------------------------------------------------------------
    def trace(self, branch: Branch, x: State, t: State, delta_stop: float, delta_min: float,
              s0: float = 0.0, ds: Optional[float] = None,
              history: Optional[List[Tuple[float, State]]] = None) -> Branch:
        """Pseudo-arclength (A1) from the converged state ``x`` with tangent ``t`` until Delta passes ``delta_stop``.

        Stops (``branch.status``): ``"reached delta_stop"`` (the last point is
        solved at exactly ``delta_stop``), ``"left window"`` (Delta below
        ``delta_min``), ``"max steps"``, ``"step-size underflow"`` (Newton
        failed down to ``ds_min``: the only failure).  Folds are recorded in
        ``branch.folds`` and passed.
        """
        arc = self.arc
        ds = self.ds0 if ds is None else ds
        s = s0
        t0 = time.perf_counter()
        direction = 1.0 if delta_stop >= x.delta else -1.0
        history = list(history or []) + [(s, x.copy())]     # (s, x) of the points before, for the fold parabola
        for _ in range(self.max_steps):
            step = min(ds, self.max_delta_step / max(abs(t.delta), 1e-12))
            pred = x + step * t
            pred.z = np.maximum(pred.z, 1.0)            # a feasible start for the bound-constrained SNES
            arc.x0, arc.t, arc.ds = x, t, step
            self.set_state(pred)
            try:
                its = self.arclength.solve("failed_arclength").iterations
            except ConvergenceError as e:
                log.info("%s: arclength step %.3g failed (%s); halving", branch.name, step, str(e)[:60])
                self.set_state(x)
                ds = self.DS_FACTOR_FAILED * step
                if ds < self.ds_min:
                    branch.status = "step-size underflow"
                    break
                continue
            x_new = self.get_state()
            t_new = self.tangent(t)
            s += step
            fold = np.sign(t_new.delta) != np.sign(t.delta) and t.delta != 0.0
            history.append((s, x_new.copy()))
            if fold:
                branch.folds.append(self._fold(history, branch))
            crossed = (x_new.delta - delta_stop) * direction >= 0.0
            if crossed:
                # land on delta_stop exactly: linear interpolation, then Newton at fixed Delta
                a = (delta_stop - x.delta) / (x_new.delta - x.delta)
                guess = x + a * (x_new - x)
                guess.z = np.maximum(guess.z, 1.0)
                try:
                    its = self.solve_natural(delta_stop, guess)
                    mode = "natural"
                except ConvergenceError:
                    self.set_state(x_new)
                    mode = "arclength"
                pt = self.record(branch, s, float(t_new.delta), its, mode)
                pt.fold = bool(fold)
                branch.status = "reached delta_stop"
                x = self.get_state()
                break
            pt = self.record(branch, s, float(t_new.delta), its, "arclength")
            pt.fold = bool(fold)
            if x_new.delta < delta_min:
                branch.status = "left window"
                x = x_new
                break
            # step control: Newton iterations and the turning of the tangent
            cos = arc.dot(t, t_new)
            if its <= max(1, self.target_iterations - 2) and cos > self.COS_STRAIGHT:
                ds = min(self.DS_FACTOR_GROW * step, self.ds_max)
            elif its > self.target_iterations + 1 or cos < self.COS_TURNING:
                ds = max(self.DS_FACTOR_SHRINK * step, self.ds_min)
            else:
                ds = step
            x, t = x_new, t_new
        else:
            branch.status = "max steps"
        branch.end_state = self.get_state()
        branch.seconds += time.perf_counter() - t0
        return branch

    def _fold(self, history: List[Tuple[float, State]], branch: Branch) -> dict:
        """Vertex of the parabola Delta(s) through the last three points (the fold point)."""
        pts = history[-3:]
        ss = np.array([h[0] for h in pts])
        dd = np.array([h[1].delta for h in pts])
        if len(pts) < 3:         # only two points: the fold is between them
            return {"delta": float(0.5 * dd.sum()), "s": float(0.5 * ss.sum()), "kind": "unresolved",
                    "detected": "tangent"}
        c = np.polyfit(ss, dd, 2)
        s_f = -c[1] / (2 * c[0]) if c[0] != 0 else ss[1]
        d_f = float(np.polyval(c, s_f))
        yc = [branch.points[-1].Yc if branch.points else 0.0, self.problem.Yc()]
        log.info("%s: fold at Delta = %.6f (passed)", branch.name, d_f)
        return {"delta": d_f, "s": float(s_f), "Yc_bracket": yc,
                "kind": "minimum" if c[0] > 0 else "maximum", "detected": "tangent"}

    # -- the strip branch and the pitchfork ------------------------------------------------
    def strip_branch(self, delta_start: float, delta_stop: float) -> Tuple[Branch, State]:
        """Strip state at ``delta_start`` (Newton from the 1D shooting profile), then (A1) to ``delta_stop``."""
        p = self.problem
        t0 = time.perf_counter()
        p.parameters["delta"].value = float(delta_start)
        p.initial_guess()
        its = self.natural.solve("failed_strip").iterations
        x = self.get_state()
        self._setup_arclength(x)
        br = Branch("strip", 0)
        self.record(br, 0.0, 1.0, its, "natural")
        direction = 1.0 if delta_stop >= delta_start else -1.0
        t = self.tangent(State(np.zeros(self.n), 0.0, direction))
        br.seconds = time.perf_counter() - t0
        self.trace(br, x, t, delta_stop, delta_min=min(delta_start, delta_stop) * 0.5)
        return br, x

    def _odd_sigma(self, delta: float, guess: State, vectors: bool = False,
                   solver: Optional[SteadySolver] = None) -> Tuple[float, Spectrum]:
        """Lowest odd (psi-metric) eigenvalue on the strip at ``delta`` (Newton from ``guess``)."""
        if solver is None:
            self.solve_natural(delta, guess)
        else:
            self.set_state(guess)
            self.problem.parameters["delta"].value = float(delta)
            solver.solve("failed_symmetric")
        sp = self.psi.solve(vectors=vectors)
        sig, _ = sp.lowest(-1)
        if not math.isfinite(sig):
            raise ConvergenceError(f"no odd eigenvalue found on the strip at Delta = {delta:g}")
        return sig, sp

    def locate_pitchfork(self, strip: Branch, strip_start: State) -> Optional[Pitchfork]:
        """The first sign change (+ to -) of the lowest odd eigenvalue along the strip branch; Brent in Delta."""
        deltas = strip.column("delta")
        order = np.argsort(deltas)
        guess = strip_start
        prev_d, prev_s = None, None
        evals = 0
        for i in order:
            d = float(deltas[i])
            s, sp = self._odd_sigma(d, guess, vectors=True)
            evals += 1
            guess = self.get_state()
            if prev_s is not None and prev_s > 0.0 >= s:
                bracket = (prev_d, d)
                break
            prev_d, prev_s = d, s
        else:
            return None
        anchor = guess
        # strip solves near the crossing: bordered by the odd mode at the bracket end (A4)
        sym = SteadySolver(self.problem, self.preset, self.options,
                           extra_scalars=[SymmetryEquation(self.problem, sp.lowest(-1)[1]).scalar()])

        def f(delta: float) -> float:
            nonlocal evals
            evals += 1
            return self._odd_sigma(delta, anchor, solver=sym)[0]

        d_bif = brentq(f, bracket[0], bracket[1], xtol=self.bif_xtol, rtol=1e-12)
        sig, sp = self._odd_sigma(d_bif, anchor, vectors=True, solver=sym)
        evals += 1
        _, mode = sp.lowest(-1)
        x = self.get_state()
        # normalise the mode so that its first-order change of Yc is +1 (sign fixes the + branch)
        dyc = self._dYc(mode)
        if dyc == 0.0:
            raise ConvergenceError("critical mode does not move the centre of mass (not the pitchfork mode)")
        log.info("pitchfork at Delta = %.9f (odd sigma = %.2e, %d evaluations)", d_bif, sig, evals)
        return Pitchfork(delta=float(d_bif), lam=x.lam, state=x, mode=mode / dyc, sigma_bracket=(prev_s, s),
                         evaluations=evals)

    def _dYc(self, w: np.ndarray) -> float:
        """``dYc/dz . w`` at the current state: the row of the amplitude equation (A3)."""
        row = amplitude_scalar(self.problem, 0.0).row(self.natural.system)
        return self.comm.allreduce(float(np.dot(row, w)), op=MPI.SUM)

    # -- branch switching --------------------------------------------------------------------
    def switch_branch(self, pf: Pitchfork, sign: int, delta_stop: float, delta_min: float,
                      amplitude: Optional[Callable[[float], BorderScalar]] = None,
                      name: Optional[str] = None) -> Branch:
        """Leave the pitchfork along ``sign * phi_c`` by amplitude steps (A3), then pseudo-arclength (A1).

        ``amplitude(target)``: the amplitude equation as a border scalar with
        Delta as its unknown (default (A3), ``Yc = target``); ``pf.mode`` must
        be normalised so that it changes that amplitude by 1 to first order.
        The m-th pitchfork uses the lateral amplitude of
        :func:`fegran.continuation.pitchforks.lateral_amplitude_scalar`.
        """
        amplitude = amplitude or (lambda target: amplitude_scalar(self.problem, target))
        br = Branch(name or ("+" if sign > 0 else "-"), int(sign))
        t0 = time.perf_counter()
        x_bif = pf.state
        xs: List[State] = [x_bif]
        ycs: List[float] = [0.0]
        ss: List[float] = [0.0]
        s = 0.0
        for j in range(self.amplitude_steps):
            yc = sign * self.yc_first * 2.0**j
            if j == 0:
                guess = x_bif + State(yc * pf.mode, 0.0, 0.0)
            else:
                # secant in Yc for (z, lam); Delta - Delta_bif = c Yc^2 (even in Yc at the pitchfork)
                a = (yc - ycs[-1]) / (ycs[-1] - ycs[-2])
                guess = xs[-1] + a * (xs[-1] - xs[-2])
                c = (xs[-1].delta - x_bif.delta) / ycs[-1] ** 2
                guess.delta = x_bif.delta + c * yc**2
            guess.z = np.maximum(guess.z, 1.0)
            self.set_state(guess)
            solver = SteadySolver(self.problem, self.preset, self.options, extra_scalars=[amplitude(yc)])
            try:
                its = solver.solve(f"failed_amplitude_{br.name}{j}").iterations
            except ConvergenceError:
                if j < 2:
                    raise
                self.set_state(xs[-1])
                break
            x = self.get_state()
            step = self.arc.norm(x - xs[-1])
            s += step
            xs.append(x)
            ycs.append(yc)
            ss.append(s)
            # dDelta/ds along the amplitude steps by differences; a sign change is a fold (Delta
            # is even in Yc at the pitchfork: vertex of Delta = c0 + c1 Yc^2 + c2 Yc^4 through 3 points)
            slope = (x.delta - xs[-2].delta) / step
            if (x.delta - delta_stop) * np.sign(delta_stop - x_bif.delta) > 0:
                # the amplitude step went past delta_stop (target close to the pitchfork): land on it
                # by a natural-parameter solve from the interpolated state, and end the branch there;
                # tracing on would run away from delta_stop
                a = (delta_stop - xs[-2].delta) / (x.delta - xs[-2].delta)
                guess = xs[-2] + a * (x - xs[-2])
                guess.z = np.maximum(guess.z, 1.0)
                its = self.solve_natural(delta_stop, guess)
                self.record(br, s, slope, its, "natural")
                br.status = "reached delta_stop"
                br.end_state = self.get_state()
                br.seconds = time.perf_counter() - t0
                return br
            pt = self.record(br, s, slope, its, "amplitude")
            if len(br.points) >= 2 and np.sign(slope) != np.sign(br.points[-2].dDelta_ds):
                u = np.array(ycs[-3:]) ** 2
                dd = np.array([xx.delta for xx in xs[-3:]])
                c2, c1, c0 = np.polyfit(u, dd, 2)
                u_f = -c1 / (2 * c2) if c2 != 0 else u[1]
                d_f = float(np.polyval([c2, c1, c0], u_f))
                pt.fold = True
                br.folds.append({"delta": d_f, "Yc": float(sign * math.sqrt(max(u_f, 0.0))), "s": s,
                                 "kind": "minimum" if c2 > 0 else "maximum", "detected": "amplitude"})
                log.info("%s: fold at Delta = %.6f (passed)", br.name, d_f)
        # hand over to pseudo-arclength: secant orientation away from the pitchfork
        sec = xs[-1] - xs[-2]
        t = self.tangent(sec * (1.0 / self.arc.norm(sec)))
        if np.sign(t.delta) != np.sign(br.points[-1].dDelta_ds):
            log.debug("%s: tangent and last secant disagree in sign of dDelta/ds (fold at the hand-over)", br.name)
        br.points[-1].dDelta_ds = float(t.delta)
        br.seconds = time.perf_counter() - t0
        ds = min(max(self.arc.norm(sec), self.ds_min), self.ds_max)
        return self.trace(br, xs[-1], t, delta_stop, delta_min, s0=s, ds=ds,
                          history=list(zip(ss[:-1], xs[:-1])))

    # -- everything ----------------------------------------------------------------------------
    def run(self, delta_start: float, delta_stop: float, branches: Sequence[int] = (+1, -1)) -> ContinuationResult:
        """Strip branch from ``delta_start`` to ``delta_stop``, its pitchfork, and the broken branches ``branches``."""
        check_delta_range(delta_start, delta_stop)
        t0 = time.perf_counter()
        strip, x0 = self.strip_branch(delta_start, delta_stop)
        pf = self.locate_pitchfork(strip, x0)
        out: List[Branch] = []
        if pf is not None:
            for sgn in branches:
                out.append(self.switch_branch(pf, int(sgn), delta_stop, delta_min=0.5 * delta_start))
        return ContinuationResult(strip=strip, pitchfork=pf, branches=out, seconds=time.perf_counter() - t0)


def continue_in_delta(problem, delta_start: float, delta_stop: float, branches: Sequence[int] = (+1, -1),
                      **kwargs) -> ContinuationResult:
    """One call: :meth:`DeltaContinuation.run` with the driver options ``kwargs``."""
    return DeltaContinuation(problem, **kwargs).run(delta_start, delta_stop, branches)
