r"""Pictures of 2D fields on the physical box: density maps and animations.

pyvista renders the finite-element field off-screen (:func:`render_field`,
exactly the box, no text); matplotlib frames it with axes, colour bar, the
driving wall and the title (:func:`density_figure`).  VTK draws no text:
its text layout aborts (``std::bad_alloc``) in a process where pyvista was
imported after dolfinx without :func:`fegran.base.dolfinx_compat.import_pyvista`,
and matplotlib's axes and colour bars are the ones physicists read anyway.

One set of conventions for every field picture of fegran (demos, report):

* the **physical** box ``[0,1] x [0,Delta]`` (lengths in units of ``L_x``;
  the solvers of :mod:`fegran.steady.problem` work on the reference square,
  ``y = Delta*eta`` is applied here), x to the right, y up, equal scales;
* the colour is the density ``n/n_c = 1/z`` (``n_c`` = hexagonal close
  packing, so 1 is close-packed), colour map :data:`CMAP`, linear scale, a
  vertical colour bar labelled "density n/n_c"; an animation keeps the
  limits fixed for all frames (``clim``);
* the **driving wall x = 1** is a thick red line labelled "driving wall x = 1"
  (the paper draws it on the left; here x points from the elastic wall
  x = 0, where the cluster sits, to the driving wall);
* axes with ticks, titled ``x / L_x`` and ``y / L_x``;
* the title (caller's text) carries the parameters ``L, f, Delta`` and the CR set.

Inputs, all duck-typed (:func:`density_grid`):

* a steady problem (:class:`fegran.steady.problem.SteadyProblem`: ``z, delta,
  mesh, comm``), z interpolated to P1 as :func:`fegran.base.io.write_state` does;
* a time-dependent run (:class:`fegran.evolve.model.Evolution`: ``V0, map_n,
  u_n, cfg``), optionally with another dof array (a saved snapshot);
* the output of :func:`fegran.base.io.read_fields` ``(points, triangles, data)``
  or the path of an XDMF file written by :func:`fegran.base.io.write_state`;
* a pyvista grid read from fegran's VTK output (``pyvista.read`` of a file of
  :func:`fegran.base.io.write_vtk` or a piece of a :class:`fegran.base.io.VTKSeries`),
  or the path of such a ``.vtu``/``.pvtu`` file (not collective).

Under MPI the local pieces are gathered on rank 0, which renders; the
functions return ``None`` on the other ranks.  Collective for dolfinx inputs.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from fegran.base import dolfinx_compat as compat
from fegran.base.atomic import atomic_path, save_figure

PathLike = Union[str, os.PathLike]

#: the density's symbol (colour-bar label, point-data name)
DENSITY_LABEL = "n/n_c"
#: colour map of density pictures (perceptually uniform, readable in grey)
CMAP = "viridis"
#: colour of the driving wall x = 1
WALL_COLOR = "red"
#: point-data name of the density in the grids made here
FIELD = "n/n_c"

_VTK_TRIANGLE = 5


# --------------------------------------------------------------------------- data -> grid
def _local_p1_density(obj, u_array: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(triangles, points on the physical box, n values, Delta)`` of this rank's part of a dolfinx object."""
    import dolfinx.fem

    if hasattr(obj, "map_n") and hasattr(obj, "V0"):          # fegran.evolve.model.Evolution
        V = obj.V0
        arr = obj.u_n.x.array if u_array is None else u_array
        n = np.asarray(arr[obj.map_n], dtype=float)
        delta, physical = float(obj.cfg.delta), True
    elif hasattr(obj, "z") and hasattr(obj, "delta"):          # fegran.steady.problem.SteadyProblem
        V = compat.function_space(obj.mesh, 1)
        z1 = dolfinx.fem.Function(V)
        z1.interpolate(obj.z)
        z1.x.scatter_forward()
        n = 1.0 / np.maximum(z1.x.array, 1.0)                  # P2 may dip below 1 between nodes
        delta, physical = float(obj.delta), False
    else:
        raise TypeError(f"cannot draw a density from {type(obj).__name__}: expected a SteadyProblem, "
                        "an Evolution, read_fields() output or an XDMF path")
    topo, ctypes, geom = compat.vtk_mesh(V)
    ctypes = np.asarray(ctypes)
    if not np.all(ctypes == _VTK_TRIANGLE):
        raise ValueError("density pictures need a P1 triangle mesh")
    tri = np.asarray(topo).reshape(-1, 4)[:, 1:]
    pts = np.array(geom, dtype=float, copy=True)
    if not physical:
        pts[:, 1] *= delta                                     # reference square -> physical box
    return tri, pts, n, delta


def density_grid(obj, u_array: Optional[np.ndarray] = None):
    """A ``pyvista.UnstructuredGrid`` of the density on the physical box, and ``Delta``.

    Returns ``(grid, delta)`` on rank 0 and ``(None, delta)`` on the other
    ranks.  ``u_array``: for an Evolution, a dof array to draw instead of its
    current state (e.g. a saved snapshot).  The grid carries the point array
    :data:`FIELD` (``n/n_c``).
    """
    pyvista = compat.import_pyvista()

    if isinstance(obj, (str, os.PathLike)):
        if Path(obj).suffix in (".vtu", ".pvtu"):
            obj = pyvista.read(str(obj))
        else:
            from fegran.base.io import read_fields

            obj = read_fields(obj)
    if isinstance(obj, pyvista.MultiBlock):                   # a time of a .pvd series: its one block
        obj = obj[0]
    if isinstance(obj, pyvista.DataSet):                      # fegran's VTK output, read back
        pd = obj.point_data
        name = next((k for k in (FIELD, "n", "density") if k in pd), None)
        if name is None and "z" not in pd:
            raise ValueError(f"no density in the VTK data (point arrays {list(pd.keys())})")
        grid = obj.copy()
        grid.point_data[FIELD] = np.asarray(pd[name], dtype=float) if name else 1.0 / np.asarray(pd["z"], dtype=float)
        return grid, float(obj.bounds[3] - obj.bounds[2])
    if isinstance(obj, tuple) and len(obj) == 3:              # (points, triangles, {name: values})
        pts, tri, data = obj
        pts = np.asarray(pts, dtype=float)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        n = np.asarray(data["n"] if "n" in data else 1.0 / np.asarray(data["z"]), dtype=float)
        delta = float(pts[:, 1].max() - pts[:, 1].min())
        cells = np.column_stack([np.full(len(tri), 3), np.asarray(tri)]).ravel()
        grid = pyvista.UnstructuredGrid(cells.astype(np.int64), np.full(len(tri), _VTK_TRIANGLE, np.uint8), pts)
        grid.point_data[FIELD] = n
        return grid, delta

    tri, pts, n, delta = _local_p1_density(obj, u_array)
    comm = obj.comm
    parts = comm.gather((tri, pts, n), root=0)
    if comm.rank != 0:
        return None, delta
    tris, ptss, ns, off = [], [], [], 0
    for t, p, v in parts:                 # ghost vertices repeat across ranks: harmless for drawing
        tris.append(t + off)
        ptss.append(p)
        ns.append(v)
        off += len(p)
    tri = np.concatenate(tris)
    cells = np.column_stack([np.full(len(tri), 3), tri]).ravel().astype(np.int64)
    grid = pyvista.UnstructuredGrid(cells, np.full(len(tri), _VTK_TRIANGLE, np.uint8), np.concatenate(ptss))
    grid.point_data[FIELD] = np.concatenate(ns)
    return grid, delta


# --------------------------------------------------------------------------- grid -> picture
def render_field(grid, delta: float, clim: Sequence[float], px_per_unit: int = 500) -> np.ndarray:
    """The density of ``grid`` rendered by pyvista off-screen: an RGB image of exactly the box.

    ``px_per_unit`` pixels per unit length ``L_x`` (capped so the image is at
    most 1600 pixels tall).  No text is drawn by VTK: axes, colour bar, the
    wall label and the title are added by matplotlib (:func:`density_figure`).
    That keeps VTK's text layout, which aborts with ``std::bad_alloc`` when
    pyvista was imported normally after dolfinx (see
    :func:`fegran.base.dolfinx_compat.import_pyvista`), out of the picture.
    """
    pyvista = compat.import_pyvista()

    s = float(min(px_per_unit, 1600.0 / max(delta, 1e-12)))
    w, h = max(int(round(s)), 16), max(int(round(delta * s)), 16)
    pl = pyvista.Plotter(off_screen=True, window_size=[w, h])
    pl.set_background("white")
    pl.add_mesh(grid, scalars=FIELD, cmap=CMAP, clim=[float(clim[0]), float(clim[1])], show_edges=False,
                lighting=False, show_scalar_bar=False)
    pl.view_xy()
    pl.camera.parallel_projection = True
    pl.camera.focal_point = (0.5, 0.5 * delta, 0.0)
    pl.camera.position = (0.5, 0.5 * delta, 10.0)
    pl.camera.up = (0.0, 1.0, 0.0)
    pl.camera.parallel_scale = 0.5 * delta                     # half the image height, world units
    img = pl.screenshot(return_img=True)
    pl.close()
    return np.asarray(img)[..., :3]


def _clim(grid, clim: Optional[Sequence[float]]) -> Tuple[float, float]:
    if clim is not None:
        return float(clim[0]), float(clim[1])
    v = np.asarray(grid.point_data[FIELD])
    return float(v.min()), float(v.max())


def _box_inches(delta: float, height_max: float = 9.0, width_max: float = 4.2) -> Tuple[float, float]:
    """Size of the box in inches: at most ``width_max`` wide and ``height_max`` tall, true aspect."""
    bw = min(width_max, height_max / delta)
    return bw, bw * delta


def _draw_box(ax, img: np.ndarray, delta: float, title: Optional[str], wall_label: bool = True,
              fontsize: float = 9) -> None:
    """The rendered field on the physical box with axes, the driving wall and a title."""
    ax.imshow(img, extent=(0.0, 1.0, 0.0, delta), origin="upper", interpolation="antialiased")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, delta)
    ax.set_aspect("equal")
    ax.axvline(1.0, color=WALL_COLOR, lw=4, clip_on=False, zorder=5)
    if wall_label:
        ax.text(0.975, 0.5 * delta, "driving wall x = 1", color=WALL_COLOR, rotation=90, ha="right", va="center",
                fontsize=fontsize, fontweight="bold", zorder=6)
    ax.set_xlabel(r"$x / L_x$  (elastic wall at $x = 0$)", fontsize=fontsize)
    ax.set_ylabel(r"$y / L_x$", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    if title:
        ax.set_title(title, fontsize=fontsize)


def _colorbar(fig, ax, clim: Tuple[float, float], cax=None):
    """A colour bar exactly as tall as the box ``ax`` (also with an equal aspect ratio), or in ``cax``."""
    import matplotlib as mpl
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    sm = mpl.cm.ScalarMappable(norm=mpl.colors.Normalize(*clim), cmap=CMAP)
    if cax is None:
        cax = make_axes_locatable(ax).append_axes("right", size=0.16, pad=0.12)
    cb = fig.colorbar(sm, cax=cax)
    cb.set_label(r"density $n/n_c$  (linear; $n_c$: close packing)", fontsize=9)
    cb.ax.tick_params(labelsize=8)
    return cb


def _wrap(title: str, width: int) -> str:
    import re
    import textwrap

    lines = [re.sub(r" ([=<>]) ", "\u00a0\\1\u00a0", line) for line in title.splitlines()]
    return "\n".join(textwrap.fill(line, width) for line in lines)


def density_figure(grid, delta: float, title: str, clim: Optional[Sequence[float]] = None,
                   img: Optional[np.ndarray] = None):
    """A matplotlib figure of the density ``grid`` in fegran's conventions (see module docstring).

    ``img``: a rendering of :func:`render_field` to reuse.  Returns the
    figure (the caller saves and closes it).
    """
    from fegran.figures.base import new_figure

    clim = _clim(grid, clim)
    if img is None:
        img = render_field(grid, delta, clim)
    bw, bh = _box_inches(delta)
    fig_w = bw + 2.3
    fig, ax = new_figure(figsize=(fig_w, bh + 1.5))
    _draw_box(ax, img, delta, _wrap(title, int(fig_w * 72 / 6.2)))
    _colorbar(fig, ax, clim)
    fig.tight_layout()
    return fig


def _save(fig, path: Path, dpi: int = 130) -> Path:
    """Save atomically (:func:`fegran.base.atomic.save_figure`; a reader never sees half a PNG)."""
    return save_figure(fig, path, dpi=dpi)


def density_png(problem_or_fields, path: PathLike, title: str, clim: Optional[Sequence[float]] = None,
                u_array: Optional[np.ndarray] = None) -> Optional[Path]:
    """Density ``n/n_c`` on the physical box, driving wall marked, to a PNG (see module docstring).

    ``problem_or_fields``: a steady problem, an Evolution, ``read_fields``
    output or an XDMF path.  ``title`` should carry the parameters (e.g.
    ``"L = 12500, f = 0.03, Delta = 1 (Grossman CRs): steady state, Yc = +0.053"``);
    it is wrapped, never cut off.  Returns the path on rank 0, ``None``
    elsewhere.  Collective for dolfinx inputs.
    """
    grid, delta = density_grid(problem_or_fields, u_array=u_array)
    if grid is None:
        return None
    return _save(density_figure(grid, delta, title, clim=clim), Path(path))


# --------------------------------------------------------------------------- animations
def movie_formats() -> List[str]:
    """Animation formats this Python can write: ``"gif"`` (imageio), ``"mp4"`` (imageio + ffmpeg)."""
    out = []
    try:
        import imageio  # noqa: F401
    except ImportError:
        return out
    out.append("gif")
    try:
        import imageio_ffmpeg  # noqa: F401
        out.append("mp4")
    except ImportError:
        pass
    return out


def _figure_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def density_animation(grids: Sequence, delta: float, path_stem: PathLike, titles: Sequence[str],
                      clim: Optional[Sequence[float]] = None, fmt: str = "auto", fps: float = 4.0,
                      strip_frames: int = 5, strip_titles: Optional[Sequence[str]] = None,
                      caption: Optional[str] = None, strip_index: Optional[Sequence[int]] = None) -> dict:
    """Frames of the density (one grid per frame) as a GIF or MP4, plus a PNG strip of snapshots.

    ``grids``: pyvista grids of :func:`density_grid` (rank 0); each frame is
    rendered by pyvista (:func:`render_field`) and framed by matplotlib like
    :func:`density_png`, with ``titles[k]``.  ``fmt``: ``"gif"``, ``"mp4"``,
    ``"png"`` (strip only) or ``"auto"`` (GIF if imageio is installed, else
    MP4 if an encoder is, else the PNG strip).  The colour limits are the
    same for every frame (default: the range over all frames), so colours
    compare across time.  The PNG strip (``<stem>_strip.png``: the frames
    ``strip_index``, default ``strip_frames`` frames evenly spaced in the
    sequence, one shared colour bar) is always written: it is what a static
    report can embed.  Its panels carry ``strip_titles`` (default
    ``titles``; give short ones, e.g. the time) and ``caption`` is its
    overall title.  Returns ``{"movie": path or None, "format": ...,
    "strip": path, "frames": n, "clim": [lo, hi]}``.
    """
    from fegran.figures.base import new_figure

    if not grids:
        raise ValueError("no frames")
    avail = movie_formats()
    if fmt == "auto":
        fmt = "gif" if "gif" in avail else ("mp4" if "mp4" in avail else "png")
    if fmt in ("gif", "mp4") and fmt not in avail:
        raise RuntimeError(f"cannot write {fmt}: install imageio{'[ffmpeg]' if fmt == 'mp4' else ''}")
    if clim is None:
        clim = (min(float(np.min(g.point_data[FIELD])) for g in grids),
                max(float(np.max(g.point_data[FIELD])) for g in grids))
    clim = (float(clim[0]), float(clim[1]))
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    imgs = [render_field(g, delta, clim, px_per_unit=400) for g in grids]
    movie = None
    if fmt in ("gif", "mp4"):
        import imageio.v2 as imageio

        frames = []
        for g, im, t in zip(grids, imgs, titles):
            fig = density_figure(g, delta, t, clim=clim, img=im)
            fig.set_dpi(100)
            frames.append(_figure_rgb(fig))
        h = max(f.shape[0] for f in frames) // 2 * 2           # even sizes (MP4 encoders want them)
        w = max(f.shape[1] for f in frames) // 2 * 2
        frames = [np.pad(f, ((0, max(0, h - f.shape[0])), (0, max(0, w - f.shape[1])), (0, 0)),
                         constant_values=255)[:h, :w] for f in frames]
        movie = stem.with_suffix("." + fmt)
        with atomic_path(movie) as tmp:
            if fmt == "gif":
                imageio.mimsave(tmp, frames, format="GIF", duration=1.0 / fps, loop=0)
            else:
                imageio.mimsave(tmp, frames, format="FFMPEG", fps=fps)
    # the static strip: one row of panels, one colour bar
    if strip_index is None:
        idx = np.unique(np.linspace(0, len(grids) - 1, min(strip_frames, len(grids))).round().astype(int))
    else:
        idx = np.unique(np.clip(np.asarray(strip_index, dtype=int), 0, len(grids) - 1))
    bw, bh = _box_inches(delta, height_max=5.0, width_max=2.8)
    m = len(idx)
    fig, axes = new_figure(1, m + 1, figsize=(m * (bw + 0.3) + 1.6, bh + 1.5),
                             gridspec_kw={"width_ratios": [1.0] * m + [0.06]})
    for j, (ax, k) in enumerate(zip(axes[:m], idx)):
        _draw_box(ax, imgs[k], delta, (strip_titles or titles)[k], wall_label=(j == m - 1), fontsize=8)
        if j:
            ax.set_ylabel("")
            ax.tick_params(labelleft=False)
    _colorbar(fig, None, clim, cax=axes[m])
    if caption:
        fig.suptitle(caption, fontsize=10)
    fig.tight_layout()
    # the colour bar as tall as the boxes (equal aspect makes them shorter than their grid cells)
    b0, cb = axes[0].get_position(), axes[m].get_position()
    axes[m].set_position([cb.x0, b0.y0, cb.width, b0.height])
    strip = _save(fig, stem.with_name(stem.name + "_strip.png"))
    return {"movie": None if movie is None else str(movie), "format": fmt, "strip": str(strip),
            "frames": len(grids), "clim": list(clim)}


__all__ = ["DENSITY_LABEL", "CMAP", "WALL_COLOR", "FIELD", "density_grid", "render_field", "density_figure",
           "density_png", "density_animation", "movie_formats"]
