"""Time-dependent hydrodynamics (fegran.evolve): conservation, steady limit, orders, resume, CLI.

Each check compares with an independent number: the mass with its initial
value, the relaxed state with the shooting strip of :func:`fegran.strip.shooting.shoot`
(and its convergence under mesh refinement), the theta scheme's error with the
theoretical orders, a resumed run with an unbroken one, the cluster counter
with profiles whose clusters are known.
"""
import json
import subprocess

import numpy as np
import pytest

from conftest import serial_and_two_ranks

from fegran.constitutive.relations import get_crs
from fegran.base.clusters import column_density, count_clusters
from fegran.evolve import EvolveConfig, Evolution, Runner, noise_field
from fegran.base.errors import ParameterError

L_PAPER = 12500.0


def _strip_error(evo: Evolution) -> float:
    """max over the nodes of |z_h - Z(x)|/Z(x), Z from the shooting solver."""
    fd = evo.nodal_fields()
    Z = evo.strip.Z_at(fd["x"])
    return float(np.max(np.abs(fd["z"] - Z) / Z))


# ---------------------------------------------------------------------------
def test_count_clusters_on_known_profiles():
    y = np.linspace(0.0, 5.0, 121)
    assert count_clusters(np.full_like(y, 0.2))[0] == 1                       # strip
    three = 0.1 + sum(np.exp(-((y - c) / 0.2) ** 2) for c in (1.0, 2.5, 4.0))
    n, peaks = count_clusters(three)
    assert n == 3 and np.allclose(y[peaks], [1.0, 2.5, 4.0], atol=0.05)
    corner = 0.1 + np.exp(-(y / 0.4) ** 2)                                  # maximum at the wall y = 0
    n, peaks = count_clusters(corner)
    assert n == 1 and peaks.tolist() == [0]
    small = 0.2 + 0.001 * np.cos(np.pi * y)                                  # below the prominence
    assert count_clusters(small)[0] == 1


def test_column_density_integrates_rows_of_a_graded_grid():
    """rho(y) = ∫ n dx on rows of a graded tensor grid (P2-like extra rows, shuffled points):
    exact for n linear in x, and the mean over y is the mass fraction."""
    rng = np.random.default_rng(1)
    xg = np.linspace(0.0, 1.0, 17) ** 2
    yg = np.linspace(0.0, 2.0, 9)
    X, Y = np.meshgrid(xg, yg)
    n = (1.0 + Y) * (2.0 - X)                                 # ∫_0^1 (2 - x) dx = 3/2
    p = rng.permutation(X.size)
    ys, rho = column_density(X.ravel()[p], Y.ravel()[p], n.ravel()[p])
    np.testing.assert_allclose(ys, yg, atol=1e-14)
    np.testing.assert_allclose(rho, 1.5 * (1.0 + yg), rtol=1e-13)
    # a row that does not reach x = 1 is not a column
    ys2, _ = column_density(np.r_[X.ravel(), 0.0, 0.5], np.r_[Y.ravel(), 0.1, 0.1], np.r_[n.ravel(), 1.0, 1.0])
    assert ys2.size == yg.size


def test_noise_is_mesh_independent_and_unit_rms():
    xi = noise_field(1.2, seed=3)
    x = np.random.default_rng(0).random((2, 200000)) * np.array([[1.0], [1.2]])
    assert abs(np.sqrt(np.mean(xi(x) ** 2)) - 1.0) < 0.02
    assert np.array_equal(xi(x[:, :5]), noise_field(1.2, seed=3)(x[:, :5]))
    assert not np.allclose(xi(x[:, :5]), noise_field(1.2, seed=4)(x[:, :5]))


def test_invalid_parameters_raise():
    with pytest.raises(ParameterError):
        EvolveConfig(L=L_PAPER, f=0.5, delta=1.0).validate()             # f > f_max(L)
    with pytest.raises(ParameterError):
        EvolveConfig(L=L_PAPER, f=0.03, delta=1.0, theta=0.3).validate()
    with pytest.raises(ParameterError):
        EvolveConfig(L=L_PAPER, f=0.03, delta=-1.0).validate()


# ---------------------------------------------------------------------------
def test_mass_conserved_to_round_off():
    """A strong transient (uniform start, 10 % noise, large adaptive steps) keeps ∫nt to ~1e-15."""
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=8, ny=8, init="uniform", noise=0.1, seed=1)
    evo = Evolution(cfg)
    run = Runner(evo, progress=False)
    res = run.run(t_end=3000.0)
    assert res.steps > 20
    masses = np.array([r["mass"] for r in run.series])
    assert abs(masses[0] - cfg.f * cfg.delta) < 1e-14 * cfg.f * cfg.delta     # initial scaling
    # the density moved a lot (so conservation is not trivial) ...
    assert max(r["z_min"] for r in run.series) - min(r["z_min"] for r in run.series) > 1.0
    # ... and the mass did not: each step's defect is a sum of LU round-off
    assert res.mass_drift < 50 * np.finfo(float).eps * res.steps ** 0.5
    assert np.max(np.abs(masses - masses[0])) / masses[0] == pytest.approx(res.mass_drift)


@pytest.mark.parametrize("crs_name, meshes, err_fine", [("grossman", (12, 24), 3.5e-3), ("jr", (24, 48), 7e-4)])
def test_relaxes_to_strip_second_order_in_space(crs_name, meshes, err_fine):
    """Below threshold (Delta = 0.7 < Delta_c = 0.8412 at f = 0.030) the run ends on the strip.

    The discrete steady state is the P1 solution of (energy2)-(F60) in nt; its
    nodal error against the shooting strip Z(x) is O(h^2) on the graded mesh
    (h ~ 1/nx): measured 9.9e-3 (nx = 12), 2.3e-3 (24) with the Grossman
    CRs; 4.2e-3, 1.4e-3, 4.2e-4 (12, 24, 48) with JR (same physical box,
    L_JR = 5547, which the solver gets from ``crs.convert_L`` and never
    branches on; JR is pre-asymptotic on the coarsest mesh, so its pair is
    24/48).  The tolerances allow 50 % on the finer error and ask for a
    refinement ratio > 3 (4 for exact second order).
    """
    crs = get_crs(crs_name)
    errs, pratios = [], []
    for nx in meshes:
        cfg = EvolveConfig(L=crs.convert_L(L_PAPER), f=0.030, delta=0.7, crs=crs, nx=nx, ny=2, seed=0)
        evo = Evolution(cfg)
        res = Runner(evo, progress=False).run(t_end=1e5, until_steady=True, steady_tol=1e-7)
        assert res.steady and res.n_clusters_final == 1 and abs(res.Yc_final) < 1e-4
        errs.append(_strip_error(evo))
        p = evo.nodal_fields()["p"]
        pratios.append(abs(np.mean(p) / evo.P_strip - 1.0))       # P = 1/(L lam) of the strip
        # steady: mechanical equilibrium, p uniform up to the remaining slow transient
        assert np.ptp(p) / np.mean(p) < 1e-4
    assert errs[1] < err_fine, errs
    assert errs[0] / errs[1] > 3.0, errs
    assert pratios[1] < pratios[0] and pratios[1] < 1e-3


@pytest.mark.parametrize("theta, order", [(0.5, 2.0), (1.0, 1.0)])
def test_temporal_convergence_order(theta, order):
    """Fixed-dt runs over [1, 2] from a relaxed state; successive differences give the order."""
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=8, ny=6, noise=0.05, init="uniform", seed=0)
    evo = Evolution(cfg)
    Runner(evo, progress=False).run(t_end=1.0)      # pass the initial layer (incompatible data)
    u0 = evo.u_n.x.array.copy()
    evo.th.value = theta
    idx = np.concatenate([evo.own_n, evo.own_p])
    sols = []
    for n in (8, 16, 32, 64):
        evo.u_n.x.array[:] = u0
        for _ in range(n):
            assert evo.step(1.0 / n).converged
            evo.accept()
        sols.append(evo.u_n.x.array[idx].copy())
    e = [np.max(np.abs(a - b)) for a, b in zip(sols[:-1], sols[1:])]
    p = np.log2(e[-2] / e[-1])
    assert abs(p - order) < 0.15, (e, p)


def test_resume_equals_unbroken_run(tmp_path):
    cfg = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=8, ny=8, seed=2, noise=0.05)
    full = Runner(Evolution(cfg), out=tmp_path / "a", checkpoint_every=5, snapshot_every=5, progress=False)
    ra = full.run(t_end=2000.0)
    # the same run, interrupted after 12 steps (last checkpoint at step 10), then resumed
    part = Runner(Evolution(cfg), out=tmp_path / "b", checkpoint_every=5, snapshot_every=5, progress=False)
    part.run(t_end=2000.0, max_steps=12)
    resumed = Runner(Evolution(cfg), out=tmp_path / "b", checkpoint_every=5, snapshot_every=5, progress=False)
    rb = resumed.run(t_end=2000.0, resume=True)
    assert rb.steps == ra.steps > 12
    assert np.array_equal(resumed.evo.u_n.x.array, full.evo.u_n.x.array)
    assert [r["t"] for r in resumed.series] == [r["t"] for r in full.series]
    assert [r["Yc"] for r in resumed.series] == [r["Yc"] for r in full.series]
    assert len(rb.snapshots) == len(ra.snapshots)
    assert (tmp_path / "b" / "density.xdmf").exists() and (tmp_path / "b" / "series.csv").exists()
    # a checkpoint of different parameters is refused
    other = EvolveConfig(L=L_PAPER, f=0.03, delta=1.2, nx=8, ny=8, seed=3, noise=0.05)
    with pytest.raises(ParameterError):
        Runner(Evolution(other), out=tmp_path / "b", progress=False).run(t_end=3000.0, resume=True)


# ---------------------------------------------------------------------------
def test_cli_keys_and_outputs(tmp_path, fegran_cmd):
    out = tmp_path / "run"
    p = subprocess.run(fegran_cmd + ["evolve", "--L", "12500", "--f", "0.03", "--delta", "1.2", "--nx", "6",
                                     "--ny", "6", "--t-end", "50", "--out", str(out), "--json", "--no-progress",
                                     "--seed", "1"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for k in ("t_end", "steps", "mass_drift", "Yc_final", "n_clusters_final", "z_min_final", "series"):
        assert k in d
    assert d["t_end"] == pytest.approx(50.0) and d["steps"] > 0 and d["mass_drift"] < 1e-12
    header = (out / "series.csv").read_text().splitlines()[0].split(",")
    assert {"t", "dt", "Yc", "n_clusters", "z_min"} <= set(header)
    assert (out / "density.xdmf").exists() and list((out / "png").glob("*.png"))
    # a second run into the same directory without --resume is refused
    q = subprocess.run(fegran_cmd + ["evolve", "--delta", "1.2", "--t-end", "50", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert q.returncode == 2


@pytest.mark.parametrize("bad", [["--f", "0.5"], ["--delta", "-1"], ["--theta", "0.3"], ["--nx", "1"],
                                 ["--t-end", "-3"], ["--noise", "2"]])
def test_cli_bad_input_exit_2_nothing_written(tmp_path, fegran_cmd, bad):
    out = tmp_path / "never"
    args = {"--f": "0.03", "--delta": "1.2", "--t-end": "10", "--nx": "6"}
    args.update(zip(bad[::2], bad[1::2]))                     # the one bad value replaces a good one
    argv = fegran_cmd + ["evolve", "--out", str(out), "--json"] + [x for kv in args.items() for x in kv]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert not out.exists()


@pytest.mark.mpi
def test_mpi_two_ranks_match_serial(tmp_path, fegran_cmd):
    """The same run on 2 ranks (PNG gathered on rank 0, checkpoints per rank) gives the serial numbers."""
    import shutil

    if shutil.which("mpirun") is None:
        pytest.skip("no mpirun")
    argv = ["evolve", "--f", "0.03", "--delta", "1.2", "--nx", "8", "--t-end", "2000", "--json", "--no-progress",
            "--snapshot-every", "20"]
    out = serial_and_two_ranks(fegran_cmd, argv, tmp_path)
    assert out[2]["steps"] == out[1]["steps"]
    assert out[2]["Yc_final"] == pytest.approx(out[1]["Yc_final"], rel=1e-8, abs=1e-12)
    assert out[2]["z_min_final"] == pytest.approx(out[1]["z_min_final"], rel=1e-10)
    assert out[2]["mass_drift"] < 1e-13
    assert (tmp_path / "r2" / "checkpoint" / "rank1.npz").exists()
    assert list((tmp_path / "r2" / "png").glob("*.png"))
