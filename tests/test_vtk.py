"""VTK output (:func:`fegran.base.io.write_vtk`, :class:`fegran.base.io.VTKSeries`): what pyvista reads back is dolfinx's state.

Every check reads the files with pyvista (``pyvista.read``, ``pyvista.get_reader``
for the ``.pvd`` series) and compares the point arrays, point by point matched
by coordinates, with values computed without the VTK writer:

* steady state: dolfinx's own ``Function.eval`` of z at the reference point
  ``(x, y/Delta)`` of every point read (so the physical-box mapping is checked
  too), and ``n = 1/z``, ``T = t(z)/<t>_wall``, ``psi = psi(z)`` from the CRs;
  the cell areas add up to the box's area ``Delta``;
* a series: an analytic P1-exact field at the points read, at every time, and
  the times read equal the times written, bit for bit;
* ``fegran evolve``'s series: the times of its snapshots (``result.json``) and
  its owned nodal density/temperature (``Evolution.nodal_fields``);
* the CLI's ``steady.vtu`` against the XDMF file beside it (dolfinx's writer,
  read with meshio/h5py).

Serially in this process, and on 2 ranks (``mpirun -n 2``: ``.pvtu`` with one piece
per rank) in a subprocess whose files are checked here against this process's
serial computation of the same state.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import mpirun_env
from mpi4py import MPI
from scipy.spatial import cKDTree

from fegran.base.dolfinx_compat import eval_at_points, import_pyvista
from fegran.constitutive.relations import get_crs

pv = import_pyvista()

L_PAPER, F, DELTA = 12500.0, 0.030, 0.7


def _steady_problem(comm=MPI.COMM_SELF, degree=2):
    """A non-trivial 2D state (strip + a finite lateral mode), the same on any partition (no solve)."""
    from fegran.steady.problem import SteadyProblem

    prob = SteadyProblem(L_PAPER, F, DELTA, crs=get_crs("grossman"), nx=10, ny=6, degree=degree, comm=comm)
    prob.initial_guess(perturb=6.0)
    return prob


def _expected_fields(prob, points: np.ndarray) -> dict:
    """z, n, T, psi at physical ``points`` from dolfinx's z (serial problem) and the CRs."""
    ref = np.column_stack([points[:, 0], points[:, 1] / prob.delta, np.zeros(len(points))])
    z = eval_at_points(prob.z, ref)
    assert not np.isnan(z).any()
    crs = prob.crs
    return {"z": z, "n": 1.0 / z, "T": crs.t(np.maximum(z, 1.0)) / prob.wall_temperature(),
            "psi": crs.psi(np.maximum(z, 1.0))}


def _check_steady_grid(grid, prob) -> None:
    assert isinstance(grid, pv.UnstructuredGrid)
    assert {"z", "n", "T", "psi"} <= set(grid.point_data.keys())
    pts = np.asarray(grid.points)
    # the physical box [0,1] x [0,Delta], every cell once
    assert pts[:, 0].min() == 0.0 and pts[:, 0].max() == pytest.approx(1.0, abs=1e-15)
    assert pts[:, 1].min() == 0.0 and pts[:, 1].max() == pytest.approx(DELTA, rel=1e-15)
    assert grid.n_cells == prob.mesh.topology.index_map(2).size_global
    assert float(np.sum(grid.compute_cell_sizes()["Area"])) == pytest.approx(DELTA, rel=1e-13)
    exp = _expected_fields(prob, pts)
    assert np.ptp(exp["z"]) > 1.0                               # a field worth comparing
    for name, ref in exp.items():
        np.testing.assert_allclose(np.asarray(grid.point_data[name]), ref, rtol=1e-12, atol=0, err_msg=name)


# --------------------------------------------------------------------------- serial
def test_steady_vtu_serial_matches_dolfinx(tmp_path):
    from fegran.base.io import write_vtk

    prob = _steady_problem()
    path = write_vtk(tmp_path / "state.vtu", prob)
    assert path == tmp_path / "state.vtu" and path.is_file()
    _check_steady_grid(pv.read(path), prob)
    # the solver's reference square is untouched by the write (bit for bit)
    x = prob.mesh.geometry.x
    assert x[:, 1].max() == 1.0


def _p1_field(x, y, t):
    """Linear in x and y (exact in P1 at any point), changing with t."""
    return 1.0 + 2.0 * x - 3.0 * y + t * (x + 5.0 * y)


TIMES = [0.0, 1e-4 / 3, 0.1, 12.5 + 1.0 / 7, 1.0e6 / 3]


def _write_series(out: Path, comm) -> list:
    import dolfinx.fem

    from fegran.base.dolfinx_compat import function_space
    from fegran.base.io import VTKSeries
    from fegran.base.mesh import graded_box

    msh = graded_box(6, 4, 3.0, height=DELTA, comm=comm)
    V = function_space(msh, 1)
    a = dolfinx.fem.Function(V, name="a")
    b = dolfinx.fem.Function(V, name="minus a")
    series = VTKSeries(out / "series.pvd", comm)
    for t in TIMES:
        a.interpolate(lambda X, t=t: _p1_field(X[0], X[1], t))
        b.x.array[:] = -a.x.array
        series.write([a, b], t)
    return series.times


def _check_series(pvd: Path, n_cells: int) -> None:
    reader = pv.get_reader(str(pvd))
    assert list(reader.time_values) == TIMES                      # exactly the times written
    for t in TIMES:
        reader.set_active_time_value(t)
        block = reader.read()
        grid = block[0] if isinstance(block, pv.MultiBlock) else block
        assert grid.n_cells == n_cells
        p = np.asarray(grid.points)
        exact = _p1_field(p[:, 0], p[:, 1], t)
        np.testing.assert_allclose(np.asarray(grid.point_data["a"]), exact, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(np.asarray(grid.point_data["minus a"]), -np.asarray(grid.point_data["a"]))


def test_series_times_and_values_serial(tmp_path):
    times = _write_series(tmp_path, MPI.COMM_SELF)
    assert times == TIMES
    _check_series(tmp_path / "series.pvd", 6 * 4 * 4)           # crossed diagonals: 4 triangles per rectangle
    # a new series of the same name starts from nothing: no piece of the old one is left
    from fegran.base.io import VTKSeries

    VTKSeries(tmp_path / "series.pvd", MPI.COMM_SELF)
    assert list((tmp_path / "series_vtk").iterdir()) == [] and not (tmp_path / "series.pvd").exists()


def test_evolve_runner_series_has_snapshot_times_and_values(tmp_path):
    from fegran.evolve import EvolveConfig, Evolution, Runner

    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=6, ny=6, seed=1, noise=0.05)
    evo = Evolution(cfg, MPI.COMM_SELF)
    runner = Runner(evo, out=tmp_path / "run", checkpoint_every=0, snapshot_every=3, progress=False)
    res = runner.run(t_end=20.0)
    assert res.vtk == str(tmp_path / "run" / "density.pvd")
    reader = pv.get_reader(res.vtk)
    times = [s["t"] for s in json.loads((tmp_path / "run" / "result.json").read_text())["snapshots"]]
    assert len(times) >= 3 and list(reader.time_values) == times
    reader.set_active_time_value(times[-1])
    grid = reader.read()[0]
    nodal = evo.nodal_fields(evo.u_n)                          # the final state, owned dofs
    dist, idx = cKDTree(np.column_stack([nodal["x"], nodal["y"]])).query(np.asarray(grid.points)[:, :2])
    assert dist.max() < 1e-14
    np.testing.assert_allclose(grid.point_data["density"], nodal["nt"][idx], rtol=1e-14)
    np.testing.assert_allclose(grid.point_data["temperature"], nodal["T"][idx], rtol=1e-13)


def test_cli_steady_vtk_beside_xdmf(tmp_path, fegran_cmd):
    """``fegran steady --out``: steady.vtu holds the fields of steady.xdmf; ``--no-vtk`` leaves no VTK file."""
    from fegran.base.io import read_fields

    out = tmp_path / "s"
    argv = fegran_cmd + ["steady", "--f", "0.03", "--delta", "0.9", "--nx", "12", "--ny", "6", "--perturb", "6",
                         "--out", str(out), "--json"]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    assert d["vtk"] == str(out / "steady.vtu") == d["files"]["vtk"]
    assert json.loads((out / "steady.json").read_text())["vtk"] == d["vtk"]
    grid = pv.read(d["vtk"])
    pts, _, data = read_fields(out / "steady.xdmf")              # dolfinx's XDMF writer
    dist, idx = cKDTree(pts[:, :2]).query(np.asarray(grid.points)[:, :2])
    assert dist.max() < 1e-14 and grid.n_points == len(pts)
    for name in ("z", "n", "T", "psi"):            # dolfinx 0.5's XDMF writer re-evaluates P1 at the nodes: 1 ulp
        np.testing.assert_allclose(np.asarray(grid.point_data[name]), data[name][idx], rtol=1e-14, atol=0)
    q = subprocess.run(argv + ["--no-vtk"], capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr[-2000:]
    assert json.loads(q.stdout)["vtk"] is None and not list(out.glob("*vtu"))


# --------------------------------------------------------------------------- 2 ranks
MPI_SCRIPT = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    from mpi4py import MPI
    sys.path.insert(0, {tests!r})
    import test_vtk as T
    from fegran.base.io import write_vtk
    comm = MPI.COMM_WORLD
    out = Path(sys.argv[1])
    prob = T._steady_problem(comm)
    steady = write_vtk(out / "state", prob)
    times = T._write_series(out, comm)
    if comm.rank == 0:
        (out / "ranks.json").write_text(json.dumps({{"steady": str(steady), "times": times, "ranks": comm.size}}))
""")


@pytest.mark.mpi
def test_two_ranks_pvtu_and_series(tmp_path):
    if shutil.which("mpirun") is None:
        pytest.skip("no mpirun")
    from fegran.base.io import write_vtk

    (tmp_path / "state.vtu").write_text("a file of an earlier serial run")
    script = tmp_path / "run.py"
    script.write_text(MPI_SCRIPT.format(tests=str(Path(__file__).resolve().parent)))
    p = subprocess.run(["mpirun", "-n", "2", sys.executable, str(script), str(tmp_path)], capture_output=True,
                       text=True, timeout=300, env=mpirun_env())
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    info = json.loads((tmp_path / "ranks.json").read_text())
    assert info["ranks"] == 2 and info["times"] == TIMES
    # steady: a .pvtu naming one piece per rank; the stale serial .vtu is gone
    assert info["steady"] == str(tmp_path / "state.pvtu")
    assert sorted(q.name for q in tmp_path.glob("state*")) == ["state.pvtu", "state_p0.vtu", "state_p1.vtu"]
    grid = pv.read(info["steady"])
    prob = _steady_problem(MPI.COMM_SELF)                       # the same state, serial, in this process
    _check_steady_grid(grid, prob)
    assert grid.n_points > prob.mesh.geometry.index_map().size_global   # partition-boundary points repeat
    # series: .pvtu per time, pieces per rank
    assert len(list((tmp_path / "series_vtk").glob("*.pvtu"))) == len(TIMES)
    assert len(list((tmp_path / "series_vtk").glob("*_p1.vtu"))) == len(TIMES)
    _check_series(tmp_path / "series.pvd", 6 * 4 * 4)
    # a serial write under the same name replaces the .pvtu and its pieces by one .vtu
    write_vtk(tmp_path / "state", prob)
    assert sorted(q.name for q in tmp_path.glob("state*")) == ["state.vtu"]


def test_cli_continue_end_states_vtk(tmp_path, fegran_cmd):
    """``fegran continue --out``: end_plus/end_minus.vtu hold the XDMF end states, mirror images on the box."""
    from fegran.base.io import read_fields

    out = tmp_path / "c"
    p = subprocess.run(fegran_cmd + ["continue", "--f", "0.03", "--delta-start", "0.75", "--delta-stop", "0.9",
                                     "--nx", "10", "--ny", "4", "--stability", "none", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    assert d["vtk"] == {"end_plus": str(out / "end_plus.vtu"), "end_minus": str(out / "end_minus.vtu")}
    grids = {k: pv.read(v) for k, v in d["vtk"].items()}
    delta_end = {b: max(q["delta"] for q in d["branch"] if q["branch"] == b) for b in ("+", "-")}
    for name, b in (("end_plus", "+"), ("end_minus", "-")):
        g = grids[name]
        pts, _, data = read_fields(out / f"{name}.xdmf")
        assert np.asarray(g.points)[:, 1].max() == pytest.approx(delta_end[b], rel=1e-14)
        dist, idx = cKDTree(pts[:, :2]).query(np.asarray(g.points)[:, :2])
        assert dist.max() < 1e-14
        np.testing.assert_allclose(g.point_data["n"], data["n"][idx], rtol=1e-14, atol=0)
    # the two end states are mirror images (same Delta): n_-(x, y) = n_+(x, Delta - y)
    gp, gm = grids["end_plus"], grids["end_minus"]
    pm = np.asarray(gm.points)
    _, idx = cKDTree(np.asarray(gp.points)[:, :2]).query(np.column_stack([pm[:, 0], delta_end["-"] - pm[:, 1]]))
    np.testing.assert_allclose(gm.point_data["n"], np.asarray(gp.point_data["n"])[idx], rtol=1e-8)
    assert np.abs(np.asarray(gm.point_data["n"]) - np.asarray(gp.point_data["n"])).max() > 1e-3   # not symmetric


def test_evolve_resume_rebuilds_the_series(tmp_path):
    """An interrupted run resumed from its checkpoint: its .pvd lists exactly the snapshots of the run."""
    from fegran.evolve import EvolveConfig, Evolution, Runner

    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=6, ny=6, seed=2, noise=0.05)
    out = tmp_path / "run"
    Runner(Evolution(cfg, MPI.COMM_SELF), out=out, checkpoint_every=4, snapshot_every=3,
           progress=False).run(t_end=50.0, max_steps=10)        # killed after 10 steps (checkpoint at 8)
    res = Runner(Evolution(cfg, MPI.COMM_SELF), out=out, checkpoint_every=4, snapshot_every=3,
                 progress=False).run(t_end=50.0, resume=True)
    times = [s["t"] for s in res.snapshots]
    assert list(pv.get_reader(res.vtk).time_values) == times and len(times) >= 3
    assert len(list((out / "vtk").glob("*.vtu"))) == len(times)   # no piece of the interrupted segment is left
