"""Pictures of time-dependent runs: snapshot titles, panels and time series (matplotlib).

* :func:`snapshot_title` -- the title of a density snapshot; the picture is
  fegran's one density picture, :func:`fegran.figures.fields.density_png`,
  which takes the :class:`~fegran.evolve.model.Evolution` directly.
* :func:`snapshot_panel` -- several snapshot PNGs side by side (Fig. 4 of the
  paper).
* :func:`series_png` -- number of clusters, ``Yc`` and ``z_min`` against time.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence, Union

import numpy as np

from fegran.base.atomic import save_figure
from fegran.figures.base import new_figure

PathLike = Union[str, Path]


def snapshot_title(evo, t: float, Yc: Optional[float] = None, n_clusters: Optional[int] = None,
                   parameters: bool = True) -> str:
    """Title of a density snapshot of ``evo`` (an :class:`fegran.evolve.model.Evolution`): parameters, t, Yc, clusters.

    ``parameters=False``: only ``t, Yc, clusters`` (a snapshot of a panel whose title, see
    :func:`snapshot_panel`, carries the parameters once).  The picture itself is fegran's one density
    picture, :func:`fegran.figures.fields.density_png` (which takes ``evo`` directly).
    """
    c = evo.cfg
    title = f"t = {t:.4g}"
    if parameters:
        title = f"L = {c.L:g}, f = {c.f:g}, Delta = {c.delta:g} ({c.crs.name} CRs), mesh {c.nx} x {c.ny}: " + title
    if Yc is not None:
        title += f", Yc = {Yc:+.4f}"
    if n_clusters is not None:
        title += f", clusters: {n_clusters}"
    return title


def snapshot_panel(pngs: Sequence[PathLike], path: PathLike, labels: Optional[Sequence[str]] = None,
                   title: str = "") -> Path:
    """Side-by-side panel of snapshot PNGs (the layout of the paper's Fig. 4).

    Each snapshot keeps its own axes, colour bar and (short) title; ``labels`` add a line under
    each one (never above: that is where the snapshot's title is), ``title`` goes once above all.
    """
    from matplotlib.image import imread

    imgs = [imread(str(p)) for p in pngs]
    h, w = imgs[0].shape[:2]
    width = 3.2 * len(imgs)
    fig, axes = new_figure(1, len(imgs), figsize=(width, 3.2 * h / w + (0.6 if title else 0.0) + (0.3 if labels else 0.0)))
    axes = np.atleast_1d(axes)
    for i, (ax, im) in enumerate(zip(axes, imgs)):
        ax.imshow(im)
        ax.set_axis_off()
        if labels is not None:
            ax.text(0.5, -0.01, labels[i], transform=ax.transAxes, ha="center", va="top", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path, dpi=150)


def series_png(series: Union[Dict[str, List], List[dict]], path: PathLike, title: str = "",
               delta_over_delta_c: Optional[float] = None) -> Path:
    """Cluster count, ``Yc`` and ``z_min`` against time (log time axis)."""
    import matplotlib.ticker

    if isinstance(series, list):
        series = {k: [r[k] for r in series] for k in series[0]}
    t = np.asarray(series["t"], dtype=float)
    keep = t > 0
    fig, axes = new_figure(3, 1, figsize=(7, 7.5), sharex=True)
    axes[0].step(t[keep], np.asarray(series["n_clusters"])[keep], where="post", color="k")
    axes[0].set_ylabel("number of clusters")
    axes[0].yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    if delta_over_delta_c is not None:
        axes[0].axhline(delta_over_delta_c, ls=":", color="gray", label=r"$\Delta/\Delta_c$")
        axes[0].legend(loc="upper right")
    axes[1].plot(t[keep], np.asarray(series["Yc"])[keep], color="C0")
    axes[1].set_ylabel(r"$Y_c$")
    axes[1].axhline(0.0, color="gray", lw=0.5)
    axes[2].semilogy(t[keep], np.asarray(series["z_min"])[keep] - 1.0, color="C3")
    axes[2].set_ylabel(r"$z_{\min} - 1$")
    axes[2].set_xlabel("t (heat-diffusion time units)")
    for ax in axes:
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    if title:
        import textwrap

        axes[0].set_title("\n".join(textwrap.wrap(title, 72)), fontsize=10)   # wrapped, never cut off
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
