r"""Growth (or decay) rates of one lateral mode measured in time-dependent runs (docs/dispersion.md).

:func:`fit_growth_rate` fits ``A(t) = A_0 e^{sigma t}`` to a mode amplitude in its linear stage
(least squares on ``log|A|``: for runs with small constant steps); :func:`step_growth_rate` inverts
the theta scheme's amplification of each step (for adaptive runs, whose late steps have
``|sigma| dt >> 1``); :func:`mode_growth` runs :class:`fegran.evolve.model.Evolution` from the strip
plus one eigenmode with a constant step and returns the fitted rate beside the dispersion relation's
``sigma(m pi/Delta)`` on the run's own x-mesh, for either model.  Backward Euler's bias
``-log(1 - sigma dt)/dt = sigma (1 + sigma dt/2 + ...)`` is not corrected there: ``dt = dt_factor/|sigma|``.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Optional

import numpy as np

from fegran.base.errors import ParameterError
from fegran.evolve.config import EvolveConfig
from fegran.evolve.model import Evolution


def fit_growth_rate(t, a, t_min: Optional[float] = None, t_max: Optional[float] = None,
                    a_max_ratio: float = 20.0) -> dict:
    """Exponential rate of ``a(t)`` in its linear stage: least squares of ``log|a|`` on ``t``.

    The window is ``[t_min, t_max]`` (default: the whole series), cut where ``|a|``
    first exceeds ``a_max_ratio |a(t_min)|``: the linear stage ends when the mode has
    grown enough for its quadratic terms to matter (with a start of 1e-3, a factor 20
    keeps them below ~2 % of the linear ones; the fit reports the window it used).
    Returns ``rate``, its standard error, the window, the number of points,
    ``spread`` (the largest relative deviation of the local rates, successive
    differences of ``log|a|``, from ``rate``: small when the series is one
    exponential) and ``sign_changes`` of ``a`` in the window (an oscillating mode
    is not one exponential).
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(a, dtype=float)
    if t.shape != a.shape or t.size < 3:
        raise ParameterError("t, a", t.size, "arrays of one length >= 3")
    sel = np.ones(t.size, bool)
    if t_min is not None:
        sel &= t >= t_min
    if t_max is not None:
        sel &= t <= t_max
    idx = np.nonzero(sel & (np.abs(a) > 0))[0]
    if idx.size < 3:
        raise ParameterError("t_min, t_max", (t_min, t_max), "a window holding >= 3 nonzero samples")
    a0 = abs(a[idx[0]])
    big = np.nonzero(np.abs(a[idx]) > a_max_ratio * a0)[0]
    if big.size:
        idx = idx[: max(big[0], 3)]
    tt, ya = t[idx], np.log(np.abs(a[idx]))
    X = np.vstack([tt, np.ones_like(tt)]).T
    coef, res, *_ = np.linalg.lstsq(X, ya, rcond=None)
    rate = float(coef[0])
    r = ya - X @ coef
    dof = max(tt.size - 2, 1)
    se = float(math.sqrt(float(r @ r) / dof / float(np.sum((tt - tt.mean()) ** 2))))
    local = np.diff(ya) / np.diff(tt)
    spread = float(np.max(np.abs(local - rate)) / abs(rate)) if rate != 0 else float("inf")
    return {"rate": rate, "stderr": se, "t_window": [float(tt[0]), float(tt[-1])], "n": int(tt.size),
            "spread": spread, "sign_changes": int(np.sum(np.diff(np.sign(a[idx])) != 0))}


def step_growth_rate(t, a, theta: float = 1.0, floor: float = 1e-12) -> Optional[dict]:
    """Growth rate ``sigma`` of ``|a|(t)`` in the linear regime of a run with any steps (median of per-step rates).

    Per accepted step, the rate of the theta scheme's amplification ``g = |a_{k+1}|/|a_k|`` of one
    linear mode, ``g = (1 + (1-theta) sigma dt)/(1 - theta sigma dt)``, solved for ``sigma``: this is the
    eigenvalue of the spatially discrete problem whatever ``sigma dt`` (backward Euler's late steps have
    ``|sigma| dt >> 1``, where ``ln g/dt`` would underestimate a decay tenfold).  The median over a window:
    a run that grows (``max |a| > 5 |a(0)|``) on ``[t_x/4, t_x]``, ``t_x`` the time ``|a|`` reaches 20 %
    of its maximum (before saturation); any other run on ``[t_last/4, t_last]``, ``t_last`` its last point
    above ``floor`` (a decayed mode's round-off level).  ``None`` without a step in the window.
    """
    t = np.asarray(t, dtype=float)
    y = np.abs(np.asarray(a, dtype=float))
    ok = y > floor
    if not np.any(ok):
        return None
    if y.max() > 5.0 * y[0]:
        t_hi = t[np.flatnonzero(y >= 0.2 * y.max())[0]]
    else:
        t_hi = t[ok][-1]
    win = ok & (t >= 0.25 * t_hi) & (t <= t_hi)
    idx = np.flatnonzero(win[:-1] & win[1:])
    if idx.size == 0:
        return None
    dt = t[idx + 1] - t[idx]
    g = y[idx + 1] / y[idx]
    sig = (g - 1.0) / (dt * (theta * g + 1.0 - theta))
    return {"sigma": float(np.median(sig)), "spread": float(np.ptp(sig)), "t_from": float(t[idx[0]]),
            "t_to": float(t[idx[-1] + 1]), "steps": int(idx.size)}


def mode_growth(cfg: EvolveConfig, growth: float = 2.0, dt_factor: float = 0.002, steps_max: int = 5000,
                comm=None) -> dict:
    """Run ``cfg`` (``init_mode`` set) with constant steps until ``|A_m|`` changed by ``e^growth``; fit its rate.

    Returns ``sigma_fit`` (:func:`fit_growth_rate`), ``sigma`` (the dispersion relation on
    the run's x-mesh), their relative difference, ``t, A`` and the wall time.
    """
    from mpi4py import MPI

    if cfg.init_mode is None:
        raise ParameterError("init_mode", None, "an integer >= 1 (the mode whose rate is measured)")
    comm = MPI.COMM_WORLD if comm is None else comm
    t0 = time.perf_counter()
    evo = Evolution(replace(cfg, adaptive=False), comm)
    evo.set_initial_state()
    sigma = evo.mode_sigma.real
    dt = dt_factor / abs(sigma)
    n_steps = min(int(math.ceil(growth / (abs(sigma) * dt))), steps_max)
    m = cfg.init_mode
    ts, As = [0.0], [evo.mode_amplitude(m)]
    t = 0.0
    for i in range(n_steps):
        res = evo.step(dt)
        if not res.converged:
            from fegran.base.errors import ConvergenceError
            raise ConvergenceError(f"mode_growth: Newton failed at t = {t:g} (dt = {dt:g})",
                                   history=[{"t": tt, "A": aa} for tt, aa in zip(ts, As)])
        evo.accept()
        t += dt
        ts.append(t)
        As.append(evo.mode_amplitude(m))
    out = {"m": m, "k": m * math.pi / cfg.delta, "sigma": sigma, "sigma_imag": evo.mode_sigma.imag,
           "dt": dt, "steps": n_steps, "nx": cfg.nx, "ny": cfg.ny, "delta": cfg.delta, "L": cfg.L, "f": cfg.f,
           "D": cfg.D, "model": cfg.model, "tau": cfg.tau if cfg.model == "inertial" else None}
    if comm.rank == 0:
        # the first tenth is left out: the start is the 1D discrete strip interpolated onto the
        # 2D mesh (whose crossed cells have extra mid-cell nodes), and its own strip differs
        # at O(h^2); that difference relaxes at the thermal rates within a few steps
        fit = fit_growth_rate(ts, As, t_min=0.1 * t)
        out.update({"sigma_fit": fit["rate"], "fit": fit, "rel_diff": (fit["rate"] - sigma) / abs(sigma),
                    "t": ts, "A": As})
    out = comm.bcast(out, root=0)
    out["wall_time"] = time.perf_counter() - t0
    return out


__all__ = ["fit_growth_rate", "step_growth_rate", "mode_growth"]
