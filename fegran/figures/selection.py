"""The cluster-selection figure: the nucleated cluster count against Delta (``docs/selection.md``).

Measured per seed (:mod:`fegran.evolve.selection`, the maximum count of each run), the count
predicted by the fastest admissible mode ``m pi/Delta`` of the dispersion relation (both signs of
``cos(m pi y/Delta)``: a bar from the smaller to the larger count) and the paper's ``Delta/Delta_c``.
"""
from __future__ import annotations

from typing import List, Optional, Sequence

import numpy as np

from fegran.base.atomic import save_figure
from fegran.figures.base import new_figure


def selection_png(studies: Sequence[dict], path, delta_c: float, predictions: Optional[List[dict]] = None,
                  title: str = "") -> str:
    """``studies``: results of :meth:`fegran.evolve.selection.SelectionStudy.run` (one marker style
    each, labelled by their ``label`` key or their mesh); ``predictions``: of
    :func:`fegran.evolve.selection.predictions`."""
    import matplotlib.ticker

    fig, ax = new_figure(figsize=(6.4, 4.6))
    markers = "osD^v"
    dmax = 0.0
    for i, st in enumerate(studies):
        runs = [r for r in st["runs"] if r["n_nucleated"] is not None]     # runs still in their first stage: none
        d = np.array([r["delta"] for r in runs])
        n = np.array([r["n_nucleated"] for r in runs], dtype=float)
        # one marker per seed; seeds with the same count are spread sideways so that each is seen
        offs = np.zeros_like(d)
        for key in set(zip(d, n)):
            idx = np.flatnonzero((d == key[0]) & (n == key[1]))
            offs[idx] = (np.arange(idx.size) - 0.5 * (idx.size - 1)) * 0.06
        shift = (i - 0.5 * (len(studies) - 1)) * 0.25
        lab = (st.get("label") or f"nx = {st['nx']}") + ": per seed (bar: mean)"
        ax.plot(d + shift + offs, n, markers[i % len(markers)], ms=5, mfc="none", label=lab, color=f"C{i}")
        pd = st["per_delta"]
        ax.plot([p["delta"] + shift for p in pd if p["mean"] is not None],
                [p["mean"] for p in pd if p["mean"] is not None], "_", ms=16, mew=2, color=f"C{i}")
        dmax = max(dmax, float(d.max()))
    if predictions:
        dp = np.array([p["delta"] for p in predictions])
        lo = np.array([min(p["clusters_of_mode"]) for p in predictions])
        hi = np.array([max(p["clusters_of_mode"]) for p in predictions])
        ax.vlines(dp, lo - 0.08, hi + 0.08, color="k", lw=5, alpha=0.35,
                  label="fastest mode $m\\pi/\\Delta$: maxima of $\\pm\\cos(m\\pi y/\\Delta)$")
        for p in predictions:
            ax.annotate(f"m={p['m_fastest']}", (p["delta"], max(p["clusters_of_mode"]) + 0.15), ha="center",
                        fontsize=8)
    dd = np.linspace(0.0, 1.05 * dmax, 50)
    ax.plot(dd, dd / delta_c, ":", color="gray", label=f"$\\Delta/\\Delta_c$ ($\\Delta_c$ = {delta_c:.4g})")
    ax.set_xlabel(r"$\Delta$")
    ax.set_ylabel("clusters after the first stage (max count)")
    ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlim(0, 1.05 * dmax + 0.3)
    ax.set_ylim(0, max(dmax / delta_c, 3) + 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return str(save_figure(fig, path, dpi=130))
