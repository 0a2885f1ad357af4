"""Figures of the weakly nonlinear analysis (to be merged into :mod:`fegran.figures`).

:func:`plot_wnl_curve` is the paper's Fig. 1: the marginal curve
``Delta_c(f) = pi/k_c(f)`` and the bifurcation parameter ``B(f)`` of (MT420)
on a shared f axis, with the paper's ``f = 0.0378`` marked.
:func:`plot_bifurcation_curve` is the paper's Fig. 3 line, MT420, with
points of a computed branch.
"""
from __future__ import annotations

import math
import os
import tempfile
from typing import Iterable, Optional, Sequence

import numpy as np


def _savefig_atomic(fig, path: str, dpi: int = 150) -> str:
    """Write the PNG next to ``path`` under a temporary name, then rename (nothing half-written)."""
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=os.path.dirname(path))
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def plot_wnl_curve(curve, path: str, f_mark: float = 0.0378,
                   f_star: Optional[Sequence[float]] = None, title: Optional[str] = None,
                   delta_star: float = 1.28) -> str:
    """Delta_c(f) (top, log axis) and B(f) (bottom, symmetric-log axis) on a shared f axis.

    ``curve``: a :class:`fegran.wnl.WNLCurve` or its ``as_dict()``.  Shades
    the supercritical intervals (B > 0), marks the zeros of B, the matched
    ``f*`` (``Delta_c = delta_star``) if given, and ``f = f_mark`` by a dash-dot
    line.  Returns the absolute PNG path.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = curve if isinstance(curve, dict) else curve.as_dict()
    f = np.asarray(d["f"], dtype=float)
    B = np.asarray(d["B"], dtype=float)
    dc = np.asarray(d["delta_c"], dtype=float)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.0, 6.0))
    a1.semilogy(f, dc, "k-", lw=1.5)
    a1.set_ylabel(r"$\Delta_c = \pi/k_c$")
    a2.plot(f, B, "b-", lw=1.5)
    a2.set_yscale("symlog", linthresh=1.0)
    a2.axhline(0.0, color="0.5", lw=0.8)
    a2.set_ylabel(r"$B = C f^2/(2 k_c^2 f_1^2)$")
    a2.set_xlabel(r"area fraction $f$")
    for lo, hi in d.get("supercritical", []):
        for ax in (a1, a2):
            ax.axvspan(lo, hi, color="tab:green", alpha=0.12, lw=0)
    for z in d.get("zeros", []):
        a2.plot([z], [0.0], "ro", ms=5)
    for i, fs in enumerate(f_star or []):
        for ax in (a1, a2):
            ax.axvline(fs, color="tab:orange", ls=":", lw=1.2,
                       label=(r"matched $f^*$ ($\Delta_c = %g$)" % delta_star) if (ax is a1 and i == 0) else None)
        a1.axhline(delta_star, color="tab:orange", ls=":", lw=0.8)
    lo, hi = d["instability_interval"]
    xmin = min(float(np.nanmin(f)), lo if math.isfinite(lo) else np.inf)
    xmax = max(float(np.nanmax(f)), hi if math.isfinite(hi) else -np.inf, f_mark * 1.01)
    for ax in (a1, a2):
        ax.axvline(f_mark, color="k", ls="-.", lw=1.0, label=(f"f = {f_mark:g}" if ax is a1 else None))
        ax.set_xlim(xmin - 0.01 * (xmax - xmin), xmax + 0.01 * (xmax - xmin))
        ax.grid(alpha=0.3)
    a1.legend(loc="upper center", fontsize=8)
    a1.set_title(title or f"L = {d['L']:g} ({d['crs']} CRs): green = supercritical (B > 0)")
    fig.tight_layout()
    out = _savefig_atomic(fig, path)
    plt.close(fig)
    return out


def plot_bifurcation_curve(delta_c: float, yc_coefficient: float, path: str,
                           delta: Optional[Iterable[float]] = None, yc: Optional[Iterable[float]] = None,
                           label: str = "computed branch", title: Optional[str] = None) -> str:
    """MT420 ``|Y_c| = 2/(pi^2 B^(1/2)) (Delta/Delta_c - 1)^(1/2)`` (line) with branch points (squares)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    dmax = delta_c * 1.1
    if delta is not None:
        delta = np.asarray(list(delta), dtype=float)
        yc = np.abs(np.asarray(list(yc), dtype=float))
        dmax = max(dmax, float(np.max(delta)))
        ax.plot(delta, yc, "s", mfc="none", label=label)
    dd = np.linspace(delta_c, dmax, 200)
    ax.plot(dd, yc_coefficient * np.sqrt(dd / delta_c - 1.0), "k-", label="MT420")
    ax.set_xlabel(r"aspect ratio $\Delta$")
    ax.set_ylabel(r"$|Y_c|$")
    ax.legend()
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    out = _savefig_atomic(fig, path)
    plt.close(fig)
    return out
