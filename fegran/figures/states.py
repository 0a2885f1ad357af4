"""The bifurcation diagram with every branch (:mod:`fegran.continuation.diagram`) and the states found by deflation.

Takes computed data only (``Diagram.as_dict()`` and ``StatesResult`` dicts),
writes one PNG.  Left: ``Y_c`` (cmass) against Delta (the strip and the odd
branches; even branches are mirror-symmetric, ``Y_c = 0``); right: the lateral
amplitude ``A_m`` of each branch's own mode (``m`` of its pitchfork; the
strip is 0), which separates the even branches (clusters at the walls vs
in the middle) that ``Y_c = 0`` does not.  Stable parts solid, unstable
parts dashed (quasi-static growth rates); mirror images of odd branches
(``y -> Delta - y``) are drawn with the same style.  Pitchforks: stars;
folds: dotted verticals; states found by deflation at a fixed Delta: filled
circles if stable, open if unstable.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

import numpy as np

from fegran.base.atomic import save_figure
from fegran.figures.base import new_figure

_COLORS = ["0.35", "C0", "C2", "C1", "C4", "C5", "C6"]


def _segments(ax, x, y, stable, color, label):
    """Solid where stable, dashed where unstable (a segment takes the style of its left point)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    i, first = 0, True
    while i < len(x) - 1:                 # one line per run of equal stability (dashes stay visible)
        j = i
        while j + 1 < len(x) - 1 and stable[j + 1] == stable[i]:
            j += 1
        ax.plot(x[i:j + 2], y[i:j + 2], "-" if stable[i] else "--", color=color, lw=1.3,
                label=label if first else None)
        first = False
        i = j + 1
    if len(x) == 1:
        ax.plot(x, y, "o" if stable[0] else "x", color=color, label=label)


def _m_of(name: str) -> int:
    return int(name[1:-1]) if name.startswith("m") else 0


def diagram_png(diagram: dict, path: Union[str, Path], states: Sequence[dict] = (), title: str = "",
                dpi: int = 150) -> Path:
    """Two panels (module docstring); ``states``: ``StatesResult.as_dict()`` of deflation runs to overlay."""
    path = Path(path)
    fig, (ax, bx) = new_figure(1, 2, figsize=(11.0, 4.4))
    branches = [diagram["strip"]] + list(diagram["branches"])
    for br in branches:
        pts = br["points"]
        if not pts:
            continue
        m = _m_of(br["name"])
        color = _COLORS[m % len(_COLORS)]
        d = [p["delta"] for p in pts]
        st = [bool(p["stable"]) for p in pts]
        yc = [p["Yc"] for p in pts]
        am = [0.0 if m == 0 else p["extra"].get(f"A{m}", np.nan) for p in pts]
        label = "strip" if m == 0 else f"m = {m}"
        if br["name"].endswith("-") and m % 2 == 0:
            label = None
        if m == 0 or m % 2:               # even branches have Yc = 0 (mirror-symmetric): right panel only
            _segments(ax, d, yc, st, color, label)
        _segments(bx, d, am, st, color, label)
        if br["name"] in diagram.get("mirrored", {}):          # the untraced mirror image of an odd branch
            _segments(ax, d, [-v for v in yc], st, color, None)
            _segments(bx, d, [-v for v in am], st, color, None)
        for fo in br.get("folds", []):
            for a in (ax, bx):
                a.axvline(fo["delta"], color=color, ls=":", lw=0.8)
    for pf in diagram["pitchforks"]:
        for a in (ax, bx):
            a.plot([pf["delta_2d"]], [0.0], "k*", ms=8)
    for ch in diagram.get("stability_changes", []):
        ax.axvline(ch["delta"], color="k", ls="-.", lw=0.6)
    for res in states:
        for s in res["states"]:
            face = "k" if s.get("stable") else "white"
            ax.plot([res["delta"]], [s["Yc"]], "o", ms=6, mfc=face, mec="k", zorder=5)
    ax.plot([], [], "k*", ms=8, label="pitchfork (2D)")
    ax.plot([], [], "-", color="k", label="stable")
    ax.plot([], [], "--", color="k", label="unstable")
    if states:
        ax.plot([], [], "o", mfc="k", mec="k", label="deflation: stable")
        ax.plot([], [], "o", mfc="white", mec="k", label="deflation: unstable")
    ax.set_xlabel(r"$\Delta = L_y/L_x$")
    ax.set_ylabel(r"$Y_c$ (cmass)")
    bx.set_xlabel(r"$\Delta$")
    bx.set_ylabel(r"$A_m$: $\cos(m\pi y/\Delta)$ content of $n$ (branch's own m)")
    ax.legend(fontsize=7, loc="best")
    bx.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=9)
    save_figure(fig, path, dpi=dpi)
    return path
