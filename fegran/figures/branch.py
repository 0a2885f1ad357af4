"""Figure of a continuation run: the bifurcation diagram ``Y_c(Delta)`` and the approach to close packing.

Takes the computed data (a :class:`fegran.continuation.records.ContinuationResult`),
never recomputes; writes one PNG and returns its path.  Stable points are
filled, unstable points open (stability from the quasi-static growth rates of
:mod:`fegran.steady.stability`); the strip branch is the line ``Y_c = 0``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import numpy as np

from fegran.base.atomic import save_figure
from fegran.figures.base import new_figure

_COLOR = {"strip": "0.35", "+": "C0", "-": "C3"}


def _scatter(ax, x, y, stable, color, label):
    """Filled markers where stable, open where unstable, grey where unknown."""
    stable = np.array([np.nan if s is None else float(s) for s in stable])
    ax.plot(x, y, "-", color=color, lw=1.0, label=label)
    for mask, face in ((stable == 1.0, color), (stable == 0.0, "white")):
        if np.any(mask):
            ax.plot(np.asarray(x)[mask], np.asarray(y)[mask], "o", ms=3.5, mfc=face, mec=color, lw=0)
    unknown = np.isnan(stable)
    if np.any(unknown):
        ax.plot(np.asarray(x)[unknown], np.asarray(y)[unknown], ".", color="0.6", ms=3)


def branch_png(result, path: Union[str, Path], delta_c_1d: Optional[float] = None,
               wnl_coefficient: Optional[float] = None, title: str = "", dpi: int = 150) -> Path:
    """Two panels: ``Y_c`` against ``Delta`` (cmass) and ``z_min``, close-packed area against ``Delta``.

    ``delta_c_1d``: ``pi/k_c`` of the 1D stability problem (dotted line);
    ``wnl_coefficient``: ``c`` of the weakly nonlinear curve
    ``|Y_c| = c (Delta/Delta_c - 1)^{1/2}`` (MT420), drawn about
    ``delta_c_1d`` when both are given (supercritical case only).
    """
    path = Path(path)
    fig, (ax, bx) = new_figure(1, 2, figsize=(10.0, 4.2))
    cx = bx.twinx()
    for br in [result.strip] + list(result.branches):
        d = br.column("delta")
        _scatter(ax, d, br.column("Yc"), [p.stable for p in br.points], _COLOR.get(br.name, "k"),
                 "strip" if br.name == "strip" else f"branch {br.name}")
        if br.name != "strip":
            bx.plot(d, br.column("z_min"), "-", color=_COLOR.get(br.name, "k"), label=f"$z_{{min}}$ ({br.name})")
            area = br.column("close_packed_area")
            if np.any(area > 0):
                cx.plot(d, area, "--", color=_COLOR.get(br.name, "k"), label=f"close-packed area ({br.name})")
        for fo in br.folds:
            ax.axvline(fo["delta"], color=_COLOR.get(br.name, "k"), ls=":", lw=0.8)
    pf = result.pitchfork
    if pf is not None:
        ax.plot([pf.delta], [0.0], "k*", ms=9, label=rf"pitchfork $\Delta_{{bif}}$ = {pf.delta:.5g}")
    if delta_c_1d is not None:
        ax.axvline(delta_c_1d, color="k", ls="--", lw=0.7, label=rf"1D $\pi/k_c$ = {delta_c_1d:.5g}")
        if wnl_coefficient is not None:
            dmax = max(float(np.max(b.column("delta"))) for b in result.branches) if result.branches else delta_c_1d
            dd = np.linspace(delta_c_1d, min(dmax, 1.5 * delta_c_1d), 200)
            yy = wnl_coefficient * np.sqrt(dd / delta_c_1d - 1.0)
            ax.plot(dd, yy, "k-.", lw=0.9, label="weakly nonlinear (MT420)")
            ax.plot(dd, -yy, "k-.", lw=0.9)
    ax.set_xlabel(r"aspect ratio $\Delta$")
    ax.set_ylabel(r"centre of mass $Y_c$ (cmass)")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    bx.set_xlabel(r"aspect ratio $\Delta$")
    bx.set_ylabel(r"densest point $z_{\min}$ ($z = 1$: close packing)")
    bx.axhline(1.0, color="0.5", lw=0.7)
    cx.set_ylabel(r"close-packed area (units $L_x^2$)")
    bx.grid(alpha=0.3)
    handles = bx.get_legend_handles_labels()[0] + cx.get_legend_handles_labels()[0]
    if handles:
        bx.legend(handles=handles, fontsize=7, loc="upper right")
    fig.suptitle(title + "\nfilled: stable, open: unstable (quasi-static growth rates)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)
