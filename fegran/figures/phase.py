"""The (L, f) phase diagram (:mod:`fegran.wnl.phase`): regions, boundaries, Delta_c contours, marked points."""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from fegran.figures.base import _savefig_atomic, _title, crs_label, new_figure

#: region colours (infeasible, stable strip, supercritical, subcritical); tests/pngcheck looks for them
COLOURS = {"infeasible": "#9e9e9e", "stable": "#cfe3f7", "supercritical": "#7fd17f", "subcritical": "#f4a261"}


def _region_code(p: dict, f: np.ndarray) -> np.ndarray:
    """0..3 (infeasible, stable, supercritical, subcritical) of the f values at one record's L."""
    c = np.where(f >= p["f_max"], 0, 1)
    for a, b in p["supercritical"]:
        c = np.where((f > a) & (f < b), 2, c)
    for a, b in p["subcritical"]:
        c = np.where((f > a) & (f < b), 3, c)
    return c


def phase_diagram_png(d: dict, path: Union[str, Path], dpi: int = 150) -> Path:
    """The diagram ``d`` (:meth:`fegran.wnl.phase.Diagram.as_dict`) on log-log axes.

    Each L column is coloured from its own root-found boundaries (between
    grid L values the column of the nearer one); lines: ``f_max``, ``f1``,
    ``f2``, the zeros of B, the Delta_c contours; markers: the paper's point
    (star) and the matched f* (Delta_c(f*) = 1.28, circles).
    """
    pts = d["points"]
    L = np.array([p["L"] for p in pts])
    fmax = np.array([p["f_max"] for p in pts])
    f1 = np.array([np.nan if p["f1"] is None else p["f1"] for p in pts])
    f_lo = max(1e-7, 0.3 * np.nanmin(np.concatenate([f1, fmax])))
    f = np.geomspace(f_lo, 1.0, 600)
    edges = np.sqrt(L[1:] * L[:-1]) if L.size > 1 else np.array([])
    Le = np.concatenate([[L[0] / 1.2], edges, [L[-1] * 1.2]])
    code = np.array([_region_code(p, f) for p in pts]).T
    fig, ax = new_figure(figsize=(7.5, 5.2))
    cmap = ListedColormap([COLOURS[k] for k in ("infeasible", "stable", "supercritical", "subcritical")])
    ax.pcolormesh(Le, f, code[:-1], cmap=cmap, vmin=-0.5, vmax=3.5, shading="flat")
    ax.plot(L, fmax, "k-", lw=1.2, label="f_max(L)")
    ax.plot(L, f1, "b-", lw=1.0, label="f1, f2 (sigma_min = 0)")
    ax.plot(L, [np.nan if p["f2"] is None else p["f2"] for p in pts], "b-", lw=1.0)
    zl, zf = [], []
    for p in pts:
        for z in p["B_zeros"]:
            zl.append(p["L"])
            zf.append(z)
    if zl:
        ax.plot(zl, zf, "k.", ms=3, label="B = 0 (roots)")
    styles = ["-", "--", "-.", ":", (0, (5, 1, 1, 1))]
    for n, (lvl, rows) in enumerate(sorted(d["delta_c_contours"].items(), key=lambda kv: float(kv[0]))):
        if not rows:
            continue
        r = np.array(rows)
        xs = np.concatenate([r[:, 0], r[::-1, 0]])
        ys = np.concatenate([r[:, 1], r[::-1, 2]])
        ax.plot(xs, ys, color="#5b2a86", ls=styles[n % len(styles)], lw=1.0, label=f"Delta_c = {lvl}")
    m = d["marked"]
    ax.plot([m["paper"]["L"]], [m["paper"]["f"]], "r*", ms=12, mec="k", label=f"paper's point ({m['paper']['region']})")
    if m["f_star"]:
        ax.plot([x["L"] for x in m["f_star"]], [x["f"] for x in m["f_star"]], "o", mfc="none", mec="r", mew=1.5,
                ms=8, label="matched f* (Delta_c = 1.28)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(Le[0], Le[-1])
    ax.set_ylim(f_lo, 1.0)
    ax.set_xlabel("L (the paper's)")
    ax.set_ylabel("area fraction f")
    h, _ = ax.get_legend_handles_labels()
    h += [Patch(color=COLOURS[k], label=k if k != "stable" else "stable strip") for k in COLOURS]
    ax.legend(handles=h, fontsize=6.5, loc="lower left", ncol=2, framealpha=0.9)
    s = d["settings"]
    _title(ax, f"(L, f) phase diagram, {crs_label(s['crs'])}: {len(pts)} L values, nf = {s['nf']}; "
               "boundaries by root finding at each L")
    return Path(_savefig_atomic(fig, path, dpi=dpi))


__all__ = ["phase_diagram_png", "COLOURS"]
