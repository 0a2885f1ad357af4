"""Figures: the field pictures put the right colour at the right place; the curve figures are written.

The check of :func:`fegran.figures.fields.render_field` is independent of the
plotting code: a field known in closed form is rendered, and the colour of
pixels at known physical points is compared with the colour map applied to
the exact value (a flipped y axis, a wrong aspect ratio or a wrong colour
scale all fail it).
"""
from __future__ import annotations

import numpy as np
import pytest

from pngcheck import WALL_RED, assert_png, viridis_ends


def _box_grid(delta: float, n: int = 20):
    """(points, triangles, {"n": values}) of [0,1] x [0,delta] with a field linear in x and y."""
    m = int(round(n * delta))
    X, Y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, delta, m + 1))
    pts = np.column_stack([X.ravel(), Y.ravel()])
    tri = [[a, a + 1, a + n + 2] for j in range(m) for i in range(n) for a in [j * (n + 1) + i]]
    tri += [[a, a + n + 2, a + n + 1] for j in range(m) for i in range(n) for a in [j * (n + 1) + i]]
    exact = lambda x, y: 0.1 + 0.3 * x + 0.2 * y / delta  # noqa: E731  (P1-exact)
    return (pts, np.array(tri), {"n": exact(pts[:, 0], pts[:, 1])}), exact


@pytest.mark.parametrize("delta", [0.5, 2.0])
def test_render_field_colours_at_known_points(delta):
    import matplotlib

    from fegran.figures.fields import CMAP, density_grid, render_field

    fields, exact = _box_grid(delta)
    grid, d = density_grid(fields)
    assert d == pytest.approx(delta)
    clim = (0.1, 0.6)
    img = render_field(grid, delta, clim, px_per_unit=200).astype(float) / 255.0
    h, w = img.shape[:2]
    assert h / w == pytest.approx(delta, rel=0.02)          # the box, at its true aspect ratio
    cmap = matplotlib.colormaps[CMAP]
    for x, y in [(0.2, 0.2 * delta), (0.8, 0.3 * delta), (0.5, 0.9 * delta), (0.1, 0.7 * delta)]:
        px = img[int((1.0 - y / delta) * (h - 1)), int(x * (w - 1))]      # row 0 is the top (y = Delta)
        want = np.array(cmap((exact(x, y) - clim[0]) / (clim[1] - clim[0]))[:3])
        assert np.abs(px - want).max() < 0.04, (x, y, px, want)


def test_density_png_from_problem_and_from_xdmf(tmp_path):
    from fegran.figures.fields import FIELD, density_grid, density_png
    from fegran.base.io import write_state
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    p = SteadyProblem(12500.0, 0.030, 1.5, nx=12, ny=8)
    p.initial_guess()
    SteadySolver(p).solve()
    grid, delta = density_grid(p)
    zmin, zmax = p.z_range()
    v = np.asarray(grid.point_data[FIELD])
    assert delta == 1.5 and grid.points[:, 1].max() == pytest.approx(1.5)    # the physical box
    assert v.max() == pytest.approx(1.0 / zmin) and v.min() == pytest.approx(1.0 / zmax)
    xdmf = write_state(tmp_path / "s.xdmf", p)
    for src, name in ((p, "a.png"), (xdmf, "b.png")):
        out = density_png(src, tmp_path / name, "L = 12500, f = 0.03, Delta = 1.5: strip state")
        # the picture shows the driving wall and the whole density range (colour limits = data range)
        assert_png(out, colours=[WALL_RED] + viridis_ends())
    assert not list(tmp_path.glob(".*tmp*"))                # no temporary files left behind


def test_density_animation_png_strip_without_movie(tmp_path):
    from fegran.figures.fields import density_animation, density_grid

    grids = []
    for k in range(4):
        fields, _ = _box_grid(1.0, n=8)
        fields[2]["n"] = fields[2]["n"] * (1 + 0.2 * k)
        grids.append(density_grid(fields)[0])
    r = density_animation(grids, 1.0, tmp_path / "anim", [f"frame {k}" for k in range(4)], fmt="png",
                          caption="test strip")
    assert r["movie"] is None and r["format"] == "png" and r["frames"] == 4
    assert r["clim"] == pytest.approx([0.1, 0.6 * 1.6])     # the range over all frames
    assert_png(tmp_path / "anim_strip.png", colours=[WALL_RED] + viridis_ends())


def test_curve_figures_are_written(tmp_path):
    from fegran.figures.base import plot_bifurcation_curve, plot_wnl_curve

    f = np.linspace(0.001, 0.037, 12)
    curve = {"L": 12500.0, "crs": "grossman", "f": f, "B": np.sin(40 * f) * 10, "delta_c": 1 + 1 / (f * 100),
             "instability_interval": (0.0005, 0.0372), "supercritical": [(0.01, 0.03)], "zeros": [0.01, 0.03]}
    a = plot_wnl_curve(curve, tmp_path / "wnl.png", f_star=[0.02, 0.034],
                       title="a very long title " * 8)       # wrapped, not cut off
    b = plot_bifurcation_curve(0.84, 0.124, tmp_path / "bif.png", delta=[0.9, 1.0], yc=[0.03, -0.05],
                               series=[([0.86, 0.95], [0.02, 0.04], "branch", [True, False])],
                               delta_bif=0.85, L=12500.0, f=0.03, crs="grossman")
    assert_png(a, colours=[(0.0, 0.0, 1.0), WALL_RED])       # the B(f) line (blue) and its zeros (red dots)
    assert_png(b)
