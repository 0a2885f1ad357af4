"""Step control of a run: the local-error estimate, the step-size controller, rejection, and the steady test.

Mixins of :class:`fegran.evolve.runner.Runner`; they read and write the run's state on ``self``
(``evo, cfg, comm, t, dt, rejected, hist_t, hist_u, steady_count``), which the checkpoint saves.
"""
from __future__ import annotations

import math
from typing import List, Optional

import numpy as np
from mpi4py import MPI

from fegran.base.errors import ConvergenceError




def _divided_difference(ts: List[float], us: List[np.ndarray]) -> np.ndarray:
    """Highest divided difference ``u[t_0, ..., t_m]`` (Newton's table)."""
    table = [np.asarray(u, dtype=float) for u in us]
    ts = list(ts)
    m = len(ts) - 1
    for level in range(1, m + 1):
        table = [(table[i + 1] - table[i]) / (ts[i + level] - ts[i]) for i in range(m - level + 1)]
    return table[0]



class StepControl:
    """Adaptive theta steps: local-error estimate from divided differences, the controller, rejection."""

    # step control (factors of the step size dt; ``err`` is the local-error estimate in units of the tolerance)
    #: factor while the history is too short for an error estimate
    DT_FACTOR_STARTUP = 1.25
    #: largest and smallest factor of the local-error controller
    DT_FACTOR_MAX = 2.0
    DT_FACTOR_MIN = 0.2
    #: safety factor of the controller ``dt_new = DT_SAFETY err^(-1/(p+1)) dt``
    DT_SAFETY = 0.9
    #: a step whose error estimate exceeds this is rejected and redone with the controller's dt
    ERR_REJECT = 2.0
    #: factor after a Newton failure
    DT_FACTOR_NEWTON_FAILED = 0.25
    #: a step that took this many Newton iterations or more does not grow dt
    NEWTON_ITS_COSTLY = 7
    #: stall: dt below STALL_RATIO * t for STALL_STEPS consecutive accepted steps ends the run (ConvergenceError)
    STALL_RATIO = 1e-8
    STALL_STEPS = 50

    @property
    def order(self) -> int:
        return 2 if abs(self.cfg.theta - 0.5) < 1e-12 else 1

    def _error_norm(self, t_new: float, dt: float) -> Optional[float]:
        """Weighted RMS of the local-error estimate, or None while the history is short.

        Controlled quantities: the density (relative) and the pressure that drives
        the mass flux, ``P = p + q`` (relative, ``dP = p dpi + dq``).  Not ``log p``
        itself: in a freshly jammed core ``T -> 0`` and ``log p`` drops on times
        ~1e-3 while ``q >> p`` carries the pressure, a transient of a frozen
        region that has no effect on the density.
        """
        p = self.order
        if len(self.hist_t) < p + 1:
            return None
        ts = [t_new] + self.hist_t[::-1][: p + 1]
        us = [self.evo.u.x.array] + self.hist_u[::-1][: p + 1]
        dd = _divided_difference(ts, us) * math.factorial(p + 1)     # ~ u^{(p+1)}
        C = 1.0 / 12.0 if p == 2 else abs(self.cfg.theta - 0.5)
        lte = C * dt ** (p + 1) * dd
        e = self.evo
        nt = np.abs(e.u.x.array[e.own_n])
        w_n = lte[e.own_n] / (self.cfg.rtol * nt)
        u = e.u.x.array
        p_th = np.exp(u[e.own_p])
        q = u[e.own_q]
        w_p = (p_th * lte[e.own_p] + lte[e.own_q]) / (self.cfg.rtol * (p_th + np.maximum(q, 0.0)))
        w = [w_n, w_p]
        if e.inertial:
            # the mass flux too, relative to |j| + D P_strip (j vanishes at rest): with theta = 1/2 the
            # friction mode of j (rate -1/eps) is not damped at dt >> eps (Crank-Nicolson's factor -> -1)
            # and flips sign every step unless the step control sees it
            w.append(lte[e.own_j] / (self.cfg.rtol * (np.abs(u[e.own_j]) + e.j_scale)))
        ss = self.comm.allreduce(float(sum(np.sum(x**2) for x in w)), op=MPI.SUM)
        nn = self.comm.allreduce(int(sum(x.size for x in w)), op=MPI.SUM)
        return math.sqrt(ss / max(nn, 1))

    def _push_history(self):
        self.hist_t.append(self.t)
        self.hist_u.append(self.evo.u_n.x.array.copy())
        keep = self.order + 1
        self.hist_t, self.hist_u = self.hist_t[-keep:], self.hist_u[-keep:]

    def _reject_inaccurate(self, err: Optional[float], dt: float) -> bool:
        """A converged step too inaccurate (``err > ERR_REJECT``): reset, count, shrink dt; True if rejected."""
        cfg, evo = self.cfg, self.evo
        if err is not None and err > self.ERR_REJECT and dt > cfg.dt_min:
            # too inaccurate: redo with the controller's smaller step
            evo.u.x.array[:] = evo.u_n.x.array
            self.rejected += 1
            self.dt = max(cfg.dt_min, dt * max(self.DT_FACTOR_MIN,
                                               self.DT_SAFETY * err ** (-1.0 / (self.order + 1))))
            return True
        return False

    def _check_stall(self, dt: float) -> None:
        """Raise :class:`~fegran.base.errors.ConvergenceError` when the accepted steps have collapsed: ``dt < STALL_RATIO t``
        for ``STALL_STEPS`` consecutive steps (a run that would crawl on for ever at dt ~ 1e-7 while
        accepting every step; seen with the inertial model in jammed clusters).  The last accepted state
        is checkpointed first."""
        n = getattr(self, "_stalled", 0)
        self._stalled = n + 1 if (self.t > 0.0 and dt < self.STALL_RATIO * self.t) else 0
        if self._stalled >= self.STALL_STEPS:
            self.checkpoint()
            path = str(self.out / "checkpoint") if self.out is not None else None
            raise ConvergenceError(f"step size collapsed at t = {self.t:.6g}: dt = {dt:.3g} < {self.STALL_RATIO:g} t "
                                   f"for {self.STALL_STEPS} accepted steps ({self.rejected} rejected in all)", path=path)

    def _shrink_after_newton_failure(self, dt: float) -> None:
        self.dt = max(self.cfg.dt_min, self.DT_FACTOR_NEWTON_FAILED * dt)

    def _next_dt(self, dt: float, err: Optional[float], newton_its: int, t_cap: float) -> None:
        """The next step size after an accepted step of size ``dt``."""
        cfg = self.cfg
        # next step size: the local-error controller (x1.25 while the history is too
        # short for an estimate), limited by the Newton effort: the cost of a step is
        # its iteration count, so longer steps pay off up to ~10 iterations
        if err is None:
            grow = self.DT_FACTOR_STARTUP
        elif err == 0.0:
            grow = self.DT_FACTOR_MAX
        else:
            grow = min(self.DT_FACTOR_MAX, max(self.DT_FACTOR_MIN,
                                               self.DT_SAFETY * err ** (-1.0 / (self.order + 1))))
        if newton_its >= self.NEWTON_ITS_COSTLY:
            # costly Newton: do not grow.  (Never shrink for it: Newton effort
            # that does not fall with dt would spiral dt down to nothing.)
            grow = min(grow, 1.0)
        last = dt < self.dt * (1 - 1e-12) and self.t >= t_cap * (1 - 1e-12)
        if not last:        # a last step shortened to hit t_end keeps the controller's dt
            self.dt = min(cfg.dt_max, max(cfg.dt_min, dt * grow))


class SteadyTest:
    """``--until-steady``: the density's relative rate of change below ``steady_tol`` for ``steady_steps``
    consecutive accepted steps (the count ``steady_count`` survives a resume); the inertial model also
    needs the driving pressure and the mass flux to stand still (:meth:`fegran.evolve.model.Evolution.flux_rate`)."""

    def _density_rate(self, dt: float) -> float:
        """``||nt^{k+1} - nt^k||_2 / (dt ||nt^{k+1}||_2)`` of the step just solved (before it is accepted);
        inertial model: the largest of that, the same rate of the driving pressure ``p + q`` and the rate
        of the inertial force (:meth:`fegran.evolve.model.Evolution.flux_rate`)."""
        evo = self.evo
        nt_new = evo.nt_owned(evo.u)
        nt_old = evo.nt_owned(evo.u_n)
        num = self.comm.allreduce(float(np.sum((nt_new - nt_old) ** 2)), op=MPI.SUM)
        den = self.comm.allreduce(float(np.sum(nt_new**2)), op=MPI.SUM)
        rate = math.sqrt(num / den) / dt
        if not evo.inertial:
            return rate
        # a start at rest has d nt/dt = 0 (j = 0) and may have grad p = 0 (uniform p): its first motion is
        # in the pressure (the energy balance), then in j; the driving pressure p + q as in the error norm
        P_new, P_old = (np.exp(u.x.array[evo.own_p]) + u.x.array[evo.own_q] for u in (evo.u, evo.u_n))
        num = self.comm.allreduce(float(np.sum((P_new - P_old) ** 2)), op=MPI.SUM)
        den = self.comm.allreduce(float(np.sum(P_new**2)), op=MPI.SUM)
        return max(rate, math.sqrt(num / den) / dt, evo.flux_rate(dt))

    def _steady_reached(self, rate: float, steady_tol: float, steady_steps: int) -> bool:
        self.steady_count = self.steady_count + 1 if rate < steady_tol else 0
        return self.steady_count >= steady_steps
