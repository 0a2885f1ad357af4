r"""Growth (or decay) rates of one lateral mode measured in time-dependent runs.

:func:`fit_growth_rate` fits ``A(t) = A_0 e^{sigma t}`` to a mode amplitude in its
linear stage (least squares on ``log|A|``); :func:`mode_growth` runs
:class:`fegran.evolve.model.Evolution` from the strip plus one eigenmode
(``EvolveConfig.init_mode``) with a constant step and returns the fitted rate
beside the dispersion relation's ``sigma(m pi/Delta)`` on the run's own x-mesh, for
either model (``EvolveConfig.model``; the inertial start sets the mass flux ``j`` of
the eigenmode too, so the weakly damped sound modes, rate ~ ``-1/(2 eps)``, are not excited).

Time discretisation.  Backward Euler multiplies a mode by ``1/(1 - sigma dt)``
per step, i.e. a measured rate ``-log(1 - sigma dt)/dt = sigma (1 + sigma dt/2 + ...)``;
:func:`mode_growth` takes ``dt = dt_factor/|sigma|`` (default 0.002: a bias
of 0.1 %) and reports the fit against ``sigma`` itself, without correcting it.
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


__all__ = ["fit_growth_rate", "mode_growth"]
