"""The demos in ``demos/`` run, on tiny settings, so that they cannot rot (dolfinx's ``python/demo/test.py``).

Each demo runs in a subprocess with ``--tiny`` (one through ``FEGRAN_DEMO_TINY=1``
instead), the steady-state demo also under ``mpirun -n 2``.  A demo prints a JSON
summary as its last line (``demo result: {...}``); the checks compare its numbers
with references that do not come from the demo's own method:

* strip/stability: docs/model.md's table (shooting, tolerance 1e-11) and shooting vs FE;
* steady 2D: the weakly nonlinear prediction MT420 (1D ODEs) and serial vs MPI;
* continuation: the 1D critical aspect ratio, MT420, the mirror symmetry of the branches;
* time-dependent: exact mass conservation, the quasi-static growth rate of
  ``fegran.stability2d``, and the steady solver started from the final state.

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

ROOT = Path(__file__).resolve().parents[1]
DEMOS = ROOT / "demos"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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


def assert_png(path) -> None:
    path = Path(path)
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000, path


# --------------------------------------------------------------------------- strip + stability
def test_demo_strip_stability(tmp_path):
    d = run_demo("demo_strip_stability.py", tmp_path)
    assert d["tiny"] is True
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
    for p in d["png"]:
        assert_png(p)


# --------------------------------------------------------------------------- steady 2D
@pytest.fixture(scope="module")
def steady_serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("steady_serial")
    return run_demo("demo_steady2d.py", out), out


def _check_steady(d: dict, out: Path) -> None:
    from fegran.io import read_fields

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
    assert_png(d["png"])


def test_demo_steady2d(steady_serial):
    d, out = steady_serial
    assert d["ranks"] == 1
    _check_steady(d, out)


@pytest.mark.mpi
def test_demo_steady2d_mpi(steady_serial, tmp_path):
    d = run_demo("demo_steady2d.py", tmp_path, mpi=2)
    assert d["ranks"] == 2
    _check_steady(d, tmp_path)
    serial, _ = steady_serial
    assert d["Yc"] == pytest.approx(serial["Yc"], rel=1e-8)       # same discrete problem, any partition
    assert d["lam"] == pytest.approx(serial["lam"], rel=1e-10)


# --------------------------------------------------------------------------- continuation
def test_demo_continuation(tmp_path):
    d = run_demo("demo_continuation.py", tmp_path, tiny_by_env=True)
    assert d["tiny"] is True                                        # FEGRAN_DEMO_TINY=1 works
    # the 2D pitchfork against the 1D Delta_c = pi/k_c: 1.3 % on the tiny P1 16x8 mesh
    assert abs(d["delta_bif"] / d["delta_c"] - 1.0) < 0.02
    assert d["branch_status"] == ["reached delta_stop", "reached delta_stop"]
    assert d["mirror_error"] < 1e-8                                 # + and - branches are mirror images
    # MT420 at the end of the branch (Delta/Delta_c = 1.13): -8 % on the tiny mesh
    assert d["Yc_end"] > 0 and abs(d["Yc_end"] / d["Yc_mt420_end"] - 1.0) < 0.15
    assert_png(d["png"])


# --------------------------------------------------------------------------- time-dependent
def test_demo_evolve(tmp_path):
    d = run_demo("demo_evolve.py", tmp_path)
    assert d["mass_drift"] < 1e-12                                  # exact mass conservation
    assert d["rate_final"] < 1e-5                                   # the run reached its steady state
    # exponential growth of |Yc| at the quasi-static rate of the strip (stability2d): 2 % here
    assert abs(d["growth_rate"] / d["growth_rate_quasistatic"] - 1.0) < 0.10
    # the steady solver accepts the final state (a few Newton steps, same state to discretisation error)
    assert d["newton_steps_steady"] <= 6
    assert abs(d["Yc_final"]) > 0.03 and abs(d["Yc_final"] / d["Yc_steady"] - 1.0) < 0.05
    assert Path(d["xdmf"]).is_file()
    assert_png(d["strip"])
    try:
        import imageio.v3 as iio
    except ImportError:
        assert d["movie_format"] == "png" and d["movie"] is None
    else:
        assert d["movie_format"] == "gif"
        frames = iio.imread(d["movie"], index=None)
        assert frames.shape[0] == d["frames"] >= 5
        assert not np.array_equal(frames[0], frames[-1])            # the picture changes
