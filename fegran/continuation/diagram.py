r"""The bifurcation diagram in Delta: the strip, every pitchfork on it, and the branch of each.

:func:`bifurcation_diagram` runs the engines that exist, in order:

1. the strip branch by pseudo-arclength (:meth:`~fegran.continuation.driver.DeltaContinuation.strip_branch`,
   quasi-static stability at every point);
2. every pitchfork ``m = 1, 2, ...`` in the window (:mod:`fegran.continuation.pitchforks`:
   the 1D prediction ``m pi/k_c`` confirmed by the 2D crossing of lateral mode m);
3. branch switching at each (:meth:`~fegran.continuation.driver.DeltaContinuation.switch_branch`): amplitude
   steps in the lateral amplitude ``A_m`` of (A3m)
   (:func:`~fegran.continuation.pitchforks.lateral_amplitude_scalar`) from
   ``strip + a phi_m``, then pseudo-arclength (A1) to ``delta_stop``, folds
   recorded.  For odd m the two signs of ``phi_m`` are mirror images
   (``phi_m`` is odd under ``y -> Delta - y``), so one sign is traced and the
   other is its mirror (``Yc -> -Yc``, same stability); for even m the two
   signs differ (clusters at the walls or in the middle) and both are traced;
4. stability changes without a fold: between two points of a branch whose
   number of unstable eigenvalues differs while ``dDelta/ds`` keeps its sign,
   the eigenvalue that crosses (the ``k``-th smallest real part, ``k`` the
   smaller count) is followed by natural-parameter Newton solves at fixed
   Delta and its zero located by regula falsi (Illinois): a secondary
   bifurcation (real crossing) or a Hopf point (complex pair) of the
   quasi-static pencil.

Every point carries ``extra = {"A1": ..., "A2": ..., ...}``, the lateral
amplitudes of the state (the diagram's y-axis), through
``DeltaContinuation.point_hooks``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from fegran.base.errors import ConvergenceError, ParameterError
from fegran.continuation.driver import DeltaContinuation, check_delta_range
from fegran.continuation.pitchforks import (LateralPitchfork, PitchforkFinder, lateral_amplitude,
                                           lateral_amplitude_scalar, predicted_pitchforks)
from fegran.continuation.records import Branch, BranchPoint, Pitchfork, State

log = logging.getLogger("fegran.continuation")


@dataclass
class Diagram:
    """Everything of :func:`bifurcation_diagram`."""

    strip: Branch
    pitchforks: List[LateralPitchfork]
    branches: List[Branch]                  #: traced branches, named ``m1+``, ``m2+``, ``m2-``, ...
    mirrored: Dict[str, str]                #: traced branch -> name of its (untraced) mirror image
    stability_changes: List[dict]
    delta_c_1d: float
    seconds: float
    timings: Dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"delta_c_1d": self.delta_c_1d, "pitchforks": [p.as_dict() for p in self.pitchforks],
                "strip": self.strip.as_dict(), "branches": [b.as_dict() for b in self.branches],
                "mirrored": self.mirrored, "stability_changes": self.stability_changes,
                "seconds": self.seconds, "timings": self.timings}


class _Keeper:
    """Point hook: the lateral amplitudes of every point, and its state (for locating stability changes)."""

    def __init__(self, cont: DeltaContinuation, m_max: int):
        self.cont, self.m_max = cont, m_max
        self.states: Dict[int, State] = {}

    def __call__(self, pt: BranchPoint) -> None:
        p, W = self.cont.problem, self.cont._lumped
        pt.extra.update({f"A{m}": lateral_amplitude(p, W, m) for m in range(1, self.m_max + 1)})
        self.states[id(pt)] = self.cont.get_state()


def _crossing_sigma(cont: DeltaContinuation, k: int) -> complex:
    sp = cont.stability.solve()
    return complex(sp.sigma[k]) if len(sp.sigma) > k else complex("nan")


def locate_stability_change(cont: DeltaContinuation, xa: State, xb: State, k: int, sa: float, sb: float,
                            xtol: float = 1e-5, max_evals: int = 12) -> dict:
    """Zero of ``Re sigma_k`` between the states ``xa, xb`` (no fold between): regula falsi in Delta."""
    a, b = xa.delta, xb.delta
    fa, fb = sa, sb
    side = 0
    evals = 0
    imag = 0.0
    stopped = None
    fd = fb
    while abs(b - a) > xtol and evals < max_evals:
        d = b - fb * (b - a) / (fb - fa)
        w = (d - xa.delta) / (xb.delta - xa.delta)
        guess = xa + w * (xb - xa)
        guess.z = np.maximum(guess.z, 1.0)
        try:
            cont.solve_natural(d, guess)
        except ConvergenceError as e:
            # a real crossing is a singular point of the steady Jacobian: near it Newton from the
            # interpolated (nearly converged) guess stagnates at the residual's round-off floor,
            # which on PETSc 3.22 lies just above snes_atol (1.05e-10 against 1e-10).  A state
            # whose residual stagnated within a decade of atol is as converged as the arithmetic
            # allows (the solver left its last iterate in place); anything else ends the search
            atol = cont.natural.snes.getTolerances()[1]
            if not (e.history and min(e.history) < 10.0 * atol):
                stopped = f"Newton at Delta = {d:.10g}: {e}"
                log.info("stability change: %s; keeping the bracket [%g, %g]", stopped, min(a, b), max(a, b))
                break
            log.debug("stability change: Newton stagnated at |F| = %.3e (round-off) at Delta = %.10g",
                      min(e.history), d)
        s = _crossing_sigma(cont, k)
        evals += 1
        fd, imag = s.real, s.imag
        if not math.isfinite(fd):
            break
        if fd * fb > 0:
            b, fb = d, fd
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = d, fd
            if side == +1:
                fb *= 0.5
            side = +1
    d = 0.5 * (a + b)
    return {"delta": float(d), "bracket": [float(min(a, b)), float(max(a, b))], "evaluations": evals,
            "kind": "hopf" if abs(imag) > 1e-8 * max(1.0, abs(fd)) else "real", "eigenvalue_index": k,
            "stopped": stopped}


def bifurcation_diagram(problem, delta_start: float, delta_stop: float, m_max: Optional[int] = None,
                        locate_changes: bool = True, **cont_kwargs) -> Diagram:
    """Strip, all pitchforks up to ``delta_stop``, their branches, and the stability changes on them (docstring)."""
    check_delta_range(delta_start, delta_stop)
    t0 = time.perf_counter()
    timings: Dict[str, float] = {}
    cont_kwargs.setdefault("stability", "quasistatic")
    cont = DeltaContinuation(problem, **cont_kwargs)
    dc, preds = predicted_pitchforks(problem.L, problem.f, problem.crs, delta_stop, m_max)
    if preds and delta_start >= preds[0]:
        raise ParameterError("delta_start", delta_start, f"< the first pitchfork m pi/k_c = {preds[0]:.4g}")
    keeper = _Keeper(cont, max(1, len(preds)))
    cont.point_hooks.append(keeper)
    strip, x0 = cont.strip_branch(delta_start, delta_stop)
    timings["strip"] = time.perf_counter() - t0
    finder = PitchforkFinder(cont)
    pfs: List[LateralPitchfork] = []
    for m, d1 in enumerate(preds, start=1):
        pfs.append(finder.locate(m, d1, x0))
    timings["pitchforks"] = time.perf_counter() - t0 - timings["strip"]
    W = cont._lumped
    branches: List[Branch] = []
    mirrored: Dict[str, str] = {}
    for lpf in pfs:
        m = lpf.m
        cont.set_state(lpf.state)
        row = lateral_amplitude_scalar(problem, W, m, 0.0).row(cont.natural.system)
        dA = problem.comm.allreduce(float(np.dot(row, lpf.mode)), op=__import__("mpi4py").MPI.SUM)
        if dA == 0.0:
            raise ConvergenceError(f"mode m = {m} does not change A_{m} (not the lateral mode)")
        pf = Pitchfork(delta=lpf.delta, lam=lpf.lam, state=lpf.state, mode=lpf.mode / dA)
        signs = (+1,) if m % 2 else (+1, -1)
        for sgn in signs:
            name = f"m{m}{'+' if sgn > 0 else '-'}"
            t1 = time.perf_counter()
            try:
                br = cont.switch_branch(pf, sgn, delta_stop, delta_min=0.5 * delta_start,
                                        amplitude=lambda target, m=m: lateral_amplitude_scalar(problem, W, m, target),
                                        name=name)
            except ConvergenceError as e:
                log.warning("branch %s: branch switching failed (%s)", name, str(e)[:80])
                br = Branch(name, sgn, status=f"switching failed: {str(e)[:80]}")
            timings[name] = time.perf_counter() - t1
            branches.append(br)
            if m % 2:
                mirrored[name] = f"m{m}-"
    changes: List[dict] = []
    if locate_changes and cont.stability is not None:
        t1 = time.perf_counter()
        for br in branches:
            pts = br.points
            for pa, pb in zip(pts[:-1], pts[1:]):
                if pa.n_unstable is None or pb.n_unstable is None or pa.n_unstable == pb.n_unstable:
                    continue
                if np.sign(pa.dDelta_ds) != np.sign(pb.dDelta_ds) or pb.fold or pa.fold:
                    continue                 # a fold between: the change is the fold's
                k = min(pa.n_unstable, pb.n_unstable)
                if len(pa.sigma) <= k or len(pb.sigma) <= k:
                    continue
                try:
                    ch = locate_stability_change(cont, keeper.states[id(pa)], keeper.states[id(pb)], k,
                                                 pa.sigma[k], pb.sigma[k])
                except ConvergenceError as e:
                    ch = {"delta": 0.5 * (pa.delta + pb.delta), "bracket": [pa.delta, pb.delta],
                          "kind": f"not located ({str(e)[:60]})"}
                ch.update(branch=br.name, n_unstable=[pa.n_unstable, pb.n_unstable])
                log.info("%s: stability change %d -> %d at Delta = %.5f (%s)", br.name, pa.n_unstable,
                         pb.n_unstable, ch["delta"], ch["kind"])
                changes.append(ch)
        timings["stability_changes"] = time.perf_counter() - t1
    cont.point_hooks.remove(keeper)
    return Diagram(strip=strip, pitchforks=pfs, branches=branches, mirrored=mirrored, stability_changes=changes,
                   delta_c_1d=dc, seconds=time.perf_counter() - t0, timings=timings)
