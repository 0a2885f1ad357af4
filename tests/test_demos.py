"""The demos in ``demos/`` run, on tiny settings, so that they cannot rot (dolfinx's ``python/demo/test.py``).

The demos are discovered (``demos/demo_*.py``), not listed: each one runs in a
subprocess serially (``--tiny``) and under ``mpirun -n 2`` (``FEGRAN_DEMO_TINY=1``,
so both ways of asking for the tiny setting are used).  A demo prints a JSON
summary as its last line (``demo result: {...}``).  A new demo needs nothing
here to be run; the checks registered below for the known demos compare its
numbers with references that do not come from the demo's own method, on 1 and
on 2 ranks:

* strip/stability: docs/model.md's table (shooting, tolerance 1e-11) and shooting vs FE;
* steady 2D: the weakly nonlinear prediction MT420 (1D ODEs) and serial vs MPI;
* continuation: the 1D critical aspect ratio, MT420, the mirror symmetry of the branches;
* time-dependent: exact mass conservation, the quasi-static growth rate of
  ``fegran.steady.stability``, and the steady solver started from the final state;
* every demo's VTK output, read here with pyvista: against shooting (strip),
  the XDMF file beside it (steady), the mirror symmetry (continuation), the
  snapshot times of the run (time-dependent).

``env=dict(os.environ)``: mpirun started from a process that has initialised MPI
exits 1 silently unless it gets the environment explicitly.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pngcheck import LINE_BLUE, WALL_RED, assert_png as _assert_png, viridis_ends

ROOT = Path(__file__).resolve().parents[1]
DEMOS = ROOT / "demos"
DEMO_NAMES = sorted(p.name for p in DEMOS.glob("demo_*.py"))
CHECKS = {}           #: demo file name -> check(result, out_dir, ranks)


def run_demo(name: str, out: Path, mpi: int = 0, tiny_by_env: bool = False, timeout: float = 300) -> dict:
    """Run ``demos/<name>`` and return its JSON summary (the ``demo result:`` line)."""
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    cmd = [sys.executable, str(DEMOS / name), "--out", str(out)]
    if tiny_by_env:
        env["FEGRAN_DEMO_TINY"] = "1"
    else:
        cmd.append("--tiny")
    if mpi:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   OMPI_MCA_rmaps_base_oversubscribe="1")
        cmd = ["mpirun", "-n", str(mpi)] + cmd
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=str(ROOT))
    assert p.returncode == 0, f"{name} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("demo result:")]
    assert len(lines) == 1, f"{name}: expected one 'demo result:' line (rank 0 only), got {len(lines)}"
    return json.loads(lines[0][len("demo result:"):])


def checks(name: str):
    def deco(fn):
        CHECKS[name] = fn
        return fn
    return deco


def density_png_ok(path) -> None:
    """A density picture: the red driving wall and both ends of the colour map (limits = data range)."""
    _assert_png(path, colours=[WALL_RED] + viridis_ends())


_SERIAL = {}


def serial_result(name: str, tmp_path_factory) -> dict:
    """The serial run of a demo (cached: the MPI test compares with it)."""
    if name not in _SERIAL:
        out = tmp_path_factory.mktemp(name.replace(".py", "") + "_serial")
        _SERIAL[name] = (run_demo(name, out), out)
    return _SERIAL[name]


def test_the_demos_are_discovered():
    assert {"demo_strip_stability.py", "demo_steady2d.py", "demo_continuation.py", "demo_evolve.py"} <= set(DEMO_NAMES)


@pytest.mark.parametrize("name", DEMO_NAMES)
def test_demo_serial(name, tmp_path_factory):
    d, out = serial_result(name, tmp_path_factory)
    if name in CHECKS:
        CHECKS[name](d, out, 1)


@pytest.mark.mpi
@pytest.mark.parametrize("name", DEMO_NAMES)
def test_demo_mpi(name, tmp_path, tmp_path_factory):
    d = run_demo(name, tmp_path, mpi=2, tiny_by_env=True)
    if name in CHECKS:
        CHECKS[name](d, tmp_path, 2)
    # the same discrete problems on any partition: the headline numbers agree with the serial run
    serial, _ = serial_result(name, tmp_path_factory)
    for k in ("sigma_min", "delta_c", "Yc", "lam", "delta_bif", "mass_drift"):
        if isinstance(serial.get(k), float) and k != "mass_drift":
            assert d[k] == pytest.approx(serial[k], rel=1e-6, abs=1e-12), k


# --------------------------------------------------------------------------- strip + stability
@checks("demo_strip_stability.py")
def check_strip_stability(d: dict, out: Path, ranks: int) -> None:
    # docs/model.md, reference table (shooting, 1e-11): z(0) = 6.31544, sigma_min = -13.948 at f = 0.030,
    # sigma_min = +0.514 (stable) at f = 0.0378
    assert d["z0_shooting"] == pytest.approx(6.31544, abs=1e-5)
    assert abs(d["z0_fe"] - d["z0_shooting"]) < 1e-5 * d["z0_shooting"]
    assert abs(d["lam_fe"] - d["lam_shooting"]) < 1e-7 * d["lam_shooting"]
    assert d["sigma_min"] == pytest.approx(-13.948, abs=2e-3)
    assert d["delta_c"] == pytest.approx(0.8412, abs=2e-4)
    assert d["sigma_min_paper_f"] == pytest.approx(0.514, abs=2e-3)
    # docs/model.md: the upper end of the instability interval is f2 ~ 0.037, below the paper's 0.0378
    assert 0.0 < d["f1"] < 1e-3 and 0.036 < d["f2"] < 0.0378
    # Delta_c(0.030) = 0.84 < 1.28, so the two crossings Delta_c = 1.28 bracket f = 0.030
    lo, hi = d["f_star"]
    assert d["f1"] < lo < 0.030 < hi < d["f2"]
    strip_png, curve_png = d["png"]
    _assert_png(strip_png, colours=[WALL_RED])        # the driving wall x = 1
    _assert_png(curve_png, colours=[LINE_BLUE])       # the Delta_c(f) curve
    # the VTK file the figure is drawn from: the FE nodes against shooting
    from fegran.base.dolfinx_compat import import_pyvista
    from fegran.constitutive.relations import get_crs
    from fegran.strip.shooting import shoot

    assert d["vtk"] == str(out / "strip_state.vtu")
    grid = import_pyvista().read(d["vtk"])
    x = np.asarray(grid.points)[:, 0]
    Z = shoot(12500.0, 0.030, get_crs("grossman")).Z_at(x)
    np.testing.assert_allclose(grid.point_data["z"], Z, rtol=2e-6)
    np.testing.assert_allclose(grid.point_data["n"], 1.0 / np.asarray(grid.point_data["z"]), rtol=1e-15)
    assert np.asarray(grid.point_data["Y"])[np.argmin(x)] == pytest.approx(1.0, abs=1e-6)   # Y(0) = 1 (F140)


# --------------------------------------------------------------------------- steady 2D
@checks("demo_steady2d.py")
def check_steady(d: dict, out: Path, ranks: int) -> None:
    from fegran.base.io import read_fields

    assert d["ranks"] == ranks
    # the finite start breaks the symmetry, the small one falls back to the strip
    assert abs(d["Yc"]) > 0.03 and abs(d["Yc_small_start"]) < 1e-10
    # MT420 (weakly nonlinear, 1D ODEs): -3 % on the tiny mesh at Delta/Delta_c = 1.19
    assert abs(abs(d["Yc"]) / d["Yc_mt420"] - 1.0) < 0.10
    assert d["mass_error"] < 1e-10 and d["z_min"] >= 1.0
    xdmf = Path(d["xdmf"])
    assert xdmf == out / "steady2d.xdmf" and xdmf.with_suffix(".h5").is_file()
    pts, tri, data = read_fields(xdmf)
    assert {"z", "n", "T", "psi"} <= set(data)
    np.testing.assert_allclose(data["n"], 1.0 / data["z"], rtol=1e-12)
    assert pts[:, 1].max() == pytest.approx(1.0)                  # physical box, Delta = 1
    assert data["n"].max() == pytest.approx(1.0 / d["z_min"], rel=1e-9)
    density_png_ok(d["png"])
    # the VTK file (the figure's source): one UnstructuredGrid with the XDMF file's fields
    from scipy.spatial import cKDTree

    from fegran.base.dolfinx_compat import import_pyvista

    pv = import_pyvista()
    vtk = Path(d["vtk"])
    assert vtk == out / ("steady2d.vtu" if ranks == 1 else "steady2d.pvtu")
    grid = pv.read(vtk)
    assert isinstance(grid, pv.UnstructuredGrid) and d["vtk_read"]["type"] == "UnstructuredGrid"
    dist, idx = cKDTree(pts[:, :2]).query(np.asarray(grid.points)[:, :2])
    assert dist.max() < 1e-14
    for name in ("z", "n", "T", "psi"):
        np.testing.assert_allclose(grid.point_data[name], data[name][idx], rtol=1e-14, atol=0, err_msg=name)


# --------------------------------------------------------------------------- continuation
@checks("demo_continuation.py")
def check_continuation(d: dict, out: Path, ranks: int) -> None:
    # the 2D pitchfork against the 1D Delta_c = pi/k_c: 1.3 % on the tiny P1 16x8 mesh
    assert abs(d["delta_bif"] / d["delta_c"] - 1.0) < 0.02
    assert d["branch_status"] == ["reached delta_stop", "reached delta_stop"]
    assert d["mirror_error"] < 1e-8                                 # + and - branches are mirror images
    # MT420 at the end of the branch (Delta/Delta_c = 1.13): -8 % on the tiny mesh
    assert d["Yc_end"] > 0 and abs(d["Yc_end"] / d["Yc_mt420_end"] - 1.0) < 0.15
    _assert_png(d["png"])
    _assert_png(d["png_end"])
    # the end states as VTK: the physical box at Delta_end, mirror images of each other
    from scipy.spatial import cKDTree

    from fegran.base.dolfinx_compat import import_pyvista

    pv = import_pyvista()
    gp, gm = pv.read(d["vtk"]["+"]), pv.read(d["vtk"]["-"])
    assert Path(d["vtk"]["+"]).parent == out and Path(d["vtk"]["+"]).stem == "continuation_end_plus"
    pm = np.asarray(gm.points)
    assert pm[:, 1].max() == pytest.approx(d["delta_end"], rel=1e-14)
    dist, idx = cKDTree(np.asarray(gp.points)[:, :2]).query(np.column_stack([pm[:, 0], d["delta_end"] - pm[:, 1]]))
    assert dist.max() < 1e-12
    np.testing.assert_allclose(gm.point_data["n"], np.asarray(gp.point_data["n"])[idx], rtol=1e-9)
    assert np.ptp(gp.point_data["n"]) > 0.1


# --------------------------------------------------------------------------- time-dependent
@checks("demo_evolve.py")
def check_evolve(d: dict, out: Path, ranks: int) -> None:
    assert d["mass_drift"] < 1e-12                                  # exact mass conservation
    assert d["rate_final"] < 1e-5                                   # the run reached its steady state
    # exponential growth of |Yc| at the quasi-static rate of the strip (fegran.steady.stability): 2 % here
    assert abs(d["growth_rate"] / d["growth_rate_quasistatic"] - 1.0) < 0.10
    # the steady solver accepts the final state (a few Newton steps, same state to discretisation error)
    assert d["newton_steps_steady"] <= 6
    assert abs(d["Yc_final"]) > 0.03 and abs(d["Yc_final"] / d["Yc_steady"] - 1.0) < 0.05
    assert Path(d["xdmf"]).is_file()
    _assert_png(d["strip"], colours=[WALL_RED])
    # the VTK series the animation is made from: the run's snapshot times, exactly
    from fegran.base.dolfinx_compat import import_pyvista

    assert d["vtk"] == str(out / "evolve" / "density.pvd")
    reader = import_pyvista().get_reader(d["vtk"])
    snapshots = json.loads((out / "evolve" / "result.json").read_text())["snapshots"]
    assert list(reader.time_values) == [s["t"] for s in snapshots] == d["vtk_times"]
    assert len(d["vtk_times"]) == d["frames"]
    try:
        import imageio.v3 as iio
    except ImportError:
        assert d["movie_format"] == "png" and d["movie"] is None
    else:
        assert d["movie_format"] == "gif"
        frames = iio.imread(d["movie"], index=None)
        assert frames.shape[0] == d["frames"] >= 5
        assert not np.array_equal(frames[0], frames[-1])            # the picture changes


# --------------------------------------------------------------------------- the study through fegran.api
@checks("demo_study.py")
def check_study(d: dict, out: Path, ranks: int) -> None:
    # docs/model.md, reference table (shooting): z(0) = 6.31544, sigma_min = -13.948 at f = 0.030
    assert d["z0"] == pytest.approx(6.31544, abs=1e-5)
    assert d["sigma_min"] == pytest.approx(-13.948, abs=2e-3) and d["delta_c"] == pytest.approx(0.8412, abs=2e-4)
    # the time-dependent model linearised on its P1 x-mesh against the SLEPc stability problem: k_c = pi/Delta_c
    assert abs(d["k_c"] * d["delta_c"] / np.pi - 1.0) < 2e-3
    # the 2D pitchfork against the 1D Delta_c (tiny P1 16x8: 1.3 %), the 2D state against MT420 (1D ODEs)
    assert abs(d["delta_bif"] / d["delta_c"] - 1.0) < 0.03
    assert d["B"] > 0 and abs(abs(d["Yc"]) / d["Yc_mt420"] - 1.0) < 0.10
    # the run: exact mass conservation, the symmetry broken by the time it ends
    assert d["mass_drift"] < 1e-12 and abs(d["Yc_final"]) > 0.03
    for png in d["png"]:
        _assert_png(png)
