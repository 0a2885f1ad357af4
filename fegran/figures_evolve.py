"""Pictures of time-dependent runs: density snapshots (pyvista, off-screen) and time series (matplotlib).

* :func:`density_png` -- the density ``n/n_c`` on the physical box
  ``[0,1] x [0,Delta]``, the driving wall x = 1 drawn in red, a labelled
  colour bar, time and ``Yc`` in the title.  Works under MPI (the local
  meshes are gathered on rank 0, which renders).
* :func:`snapshot_panel` -- several snapshot PNGs side by side (Fig. 4 of the
  paper).
* :func:`series_png` -- number of clusters, ``Yc`` and ``z_min`` against time.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence, Union

import numpy as np

from . import _dolfinx_compat as compat

PathLike = Union[str, Path]


def _gather_vtk(V, values: np.ndarray, comm):
    """Local VTK meshes of ``V`` and nodal ``values`` merged on rank 0 (ghosts may repeat: harmless)."""
    topo, ctypes, geom = compat.vtk_mesh(V)
    parts = comm.gather((np.asarray(topo), np.asarray(ctypes), np.asarray(geom), np.asarray(values)), root=0)
    if comm.rank != 0:
        return None
    tops, cts, geos, vals = [], [], [], []
    off = 0
    for topo, ctypes, geom, v in parts:
        t = topo.reshape(-1, 4).copy()        # triangles: [3, i, j, k]
        t[:, 1:] += off
        tops.append(t.ravel())
        cts.append(ctypes)
        geos.append(geom)
        vals.append(v)
        off += geom.shape[0]
    # VTK wants int64 connectivity and uint8 cell types
    return (np.concatenate(tops).astype(np.int64), np.concatenate(cts).astype(np.uint8),
            np.concatenate(geos), np.concatenate(vals))


def density_png(evo, path: PathLike, t: float, Yc: Optional[float] = None, n_clusters: Optional[int] = None,
                u_array: Optional[np.ndarray] = None, clim: Optional[Sequence[float]] = None) -> Optional[Path]:
    """Render the density of ``evo`` (an :class:`fegran.evolve.Evolution`) to ``path``.

    ``u_array`` overrides the state (a saved snapshot's local dofs).  Returns
    the path on rank 0, None elsewhere.
    """
    from ._dolfinx_compat import import_pyvista

    pyvista = import_pyvista()
    arr = evo.u_n.x.array if u_array is None else u_array
    nt = arr[evo.map_n]
    merged = _gather_vtk(evo.V0, nt, evo.comm)
    if merged is None:
        return None
    topo, ctypes, geom, vals = merged
    grid = pyvista.UnstructuredGrid(topo, ctypes, geom)
    grid.point_data["n/n_c"] = vals
    delta = float(evo.cfg.delta)
    lo, hi = (float(np.min(vals)), float(np.max(vals))) if clim is None else map(float, clim)
    # pyvista renders the field and the walls; the colour bar, axes and labels are drawn
    # by matplotlib around the rendered image (physical axes for free).  VTK's own text
    # (scalar-bar labels) aborts with std::bad_alloc when VTK was loaded after dolfinx,
    # whose RTLD_GLOBAL import exposes its C++ symbols to VTK; the image itself is safe.
    px = 600
    pl = pyvista.Plotter(off_screen=True, window_size=(px, int(min(max(px * delta, 200), 2400))))
    pl.set_background("white")
    pl.add_mesh(grid, scalars="n/n_c", cmap="viridis", clim=(lo, hi), show_scalar_bar=False)
    pl.add_mesh(pyvista.Line((1.0, 0.0, 0.01), (1.0, delta, 0.01)), color="red", line_width=8)
    corners = np.array([[0, 0, 0.01], [1, 0, 0.01], [1, delta, 0.01], [0, delta, 0.01], [0, 0, 0.01]], dtype=float)
    pl.add_mesh(pyvista.lines_from_points(corners), color="black", line_width=1)
    pl.view_xy()
    pl.camera.parallel_projection = True
    pl.camera.focal_point = (0.5, 0.5 * delta, 0.0)
    pl.camera.position = (0.5, 0.5 * delta, 10.0)
    pl.camera.parallel_scale = 0.5 * delta * 1.02        # half the image height, in world units
    img = pl.screenshot(return_img=True)
    pl.close()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    h, w = img.shape[:2]
    half_w = 0.5 * delta * 1.02 * w / h                  # world half-width of the image
    extent = (0.5 - half_w, 0.5 + half_w, 0.5 * delta - 0.51 * delta, 0.5 * delta + 0.51 * delta)
    fig, ax = plt.subplots(figsize=(4.2, 0.9 + 3.2 * min(delta, 5.0) / 1.2 ** 0.5 / 1.6))
    ax.imshow(img, extent=extent)
    ax.set_xlim(-0.02, 1.08)
    ax.set_ylim(-0.02 * delta, 1.02 * delta)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.text(1.03, 0.5 * delta, "driving wall x = 1", color="red", rotation=90, va="center", ha="left", fontsize=8)
    cb = fig.colorbar(ScalarMappable(norm=Normalize(lo, hi), cmap="viridis"), ax=ax, fraction=0.08, pad=0.08)
    cb.set_label("density n/n_c")
    title = f"L={evo.cfg.L:g}, f={evo.cfg.f:g}, $\\Delta$={delta:g}\nt = {t:.4g}"
    if Yc is not None:
        title += f", $Y_c$ = {Yc:+.4f}"
    if n_clusters is not None:
        title += f", clusters: {n_clusters}"
    ax.set_title(title, fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def snapshot_panel(pngs: Sequence[PathLike], path: PathLike, labels: Optional[Sequence[str]] = None) -> Path:
    """Side-by-side panel of snapshot PNGs (the layout of the paper's Fig. 4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    imgs = [plt.imread(str(p)) for p in pngs]
    fig, axes = plt.subplots(1, len(imgs), figsize=(2.6 * len(imgs), 2.6 * imgs[0].shape[0] / imgs[0].shape[1]))
    axes = np.atleast_1d(axes)
    for i, (ax, im) in enumerate(zip(axes, imgs)):
        ax.imshow(im)
        ax.set_axis_off()
        if labels is not None:
            ax.set_title(labels[i], fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def series_png(series: Union[Dict[str, List], List[dict]], path: PathLike, title: str = "",
               delta_over_delta_c: Optional[float] = None) -> Path:
    """Cluster count, ``Yc`` and ``z_min`` against time (log time axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    if isinstance(series, list):
        series = {k: [r[k] for r in series] for k in series[0]}
    t = np.asarray(series["t"], dtype=float)
    keep = t > 0
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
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
        axes[0].set_title(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
