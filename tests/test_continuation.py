"""Continuation through the symmetry-breaking pitchfork (fegran.continuation.driver) and 2D stability (fegran.steady.stability).

Independent references: the 1D marginal-stability problem (F130)-(F150) of
:mod:`fegran.strip.stability` (its own FE mesh and SLEPc solve) for ``Delta_c =
pi/k_c`` and for the lateral eigenvalues ``sigma_1D + (j pi/Delta)^2`` of the
strip; the mirror symmetry ``eta -> 1 - eta`` for the two broken branches
(traced independently, from ``+phi_c`` and ``-phi_c``); the pitchfork normal
form ``Delta - Delta_bif ~ Yc^2`` near the bifurcation.

Meshes: P1 48x16 puts ``delta_bif`` 0.28 % above ``pi/k_c`` at f = 0.030
(second order: 1.1 % at 24x8, 0.07 % at 96x32); P2 24x8 puts it 2e-5 away.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

L = 12500.0


@pytest.fixture(scope="module")
def ref030():
    from fegran.strip.stability import solve_stability

    return solve_stability(L, 0.030)


@pytest.fixture(scope="module")
def ref034():
    from fegran.strip.stability import solve_stability

    return solve_stability(L, 0.034)


@pytest.fixture(scope="module")
def run030():
    """f = 0.030 (supercritical by the WNL analysis), P1 48x16, Delta 0.7 -> 1.0, both branches."""
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, 0.030, 0.7, nx=48, ny=16)
    return DeltaContinuation(p).run(0.7, 1.0)


# --------------------------------------------------------------------------- fegran.steady.stability on the strip
def test_psi_spectrum_on_strip_is_1d_plus_k2(ref030):
    """Odd/even lateral modes of the strip: sigma_j -> sigma_1D + (j pi/Delta)^2 with refinement (psi metric)."""
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability, strip_lateral_sigma

    delta = 1.5
    errs = []
    for nx, ny in ((24, 8), (48, 16)):
        p = SteadyProblem(L, 0.030, delta, nx=nx, ny=ny, degree=2)
        p.initial_guess()
        SteadySolver(p).solve()
        sp = LinearStability(p, metric="psi", nev=6).solve()
        odd, _ = sp.lowest(-1)
        even, _ = sp.lowest(+1)
        e1 = abs(odd - strip_lateral_sigma(ref030.sigma_min, delta, 1))
        e2 = abs(even - strip_lateral_sigma(ref030.sigma_min, delta, 2))
        errs.append((e1, e2))
    (a1, a2), (b1, b2) = errs
    assert b1 < 0.25 * a1 and b2 < 0.25 * a2          # converging (P2: about 2^4 per halving)
    assert b1 < 1e-3 * abs(ref030.sigma_min) and b2 < 1e-3 * abs(ref030.sigma_min)


def test_quasistatic_strip_stability_counts_lateral_modes(ref030):
    """Growth rates of the strip: stable below Delta_c; at Delta = 3 one unstable mode per j with (j pi/Delta)^2 < k_c^2."""
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    kc2 = -ref030.sigma_min
    p = SteadyProblem(L, 0.030, 0.7, nx=48, ny=32)
    p.initial_guess()
    solver = SteadySolver(p)
    solver.solve()
    stab = LinearStability(p, nev=8)
    below = stab.solve()
    assert below.stable and below.sigma_min > 0.0
    p.delta = 3.0
    solver.solve()
    above = stab.solve()
    expected = sum(1 for j in range(1, 20) if (j * math.pi / 3.0) ** 2 < kc2)     # = 3 at f = 0.030
    assert expected == 3
    assert not above.stable
    assert above.n_unstable == expected
    # all unstable modes are real, with alternating parity (cos(j pi eta): odd, even, odd)
    unst = above.sigma[above.sigma.real < 0]
    assert np.all(np.abs(unst.imag) < 1e-8)
    assert list(np.sign(above.parity[: expected])) == [-1.0, 1.0, -1.0]


def test_quasistatic_growth_rate_matches_time_dependent_model():
    """The unstable quasi-static eigenvalue of the strip at Delta = 1 is the growth rate of fegran.evolve at large D.

    Independent code (mixed (n, log p) time stepping on the physical box);
    the pencil is its D -> inf limit, the finite-D rate is about
    ``sigma D/(D + 800)`` here, so D = 1e5 is within 1 % of the limit.
    """
    from fegran.evolve import EvolveConfig, Evolution
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    delta, n = 1.0, 24
    p = SteadyProblem(L, 0.030, delta, nx=n, ny=n)
    p.initial_guess()
    SteadySolver(p).solve()
    sp = LinearStability(p).solve()
    assert sp.n_unstable == 1 and sp.parity[0] == pytest.approx(-1.0)
    rate_qs = -sp.sigma[0].real

    cfg = EvolveConfig(L=L, f=0.030, delta=delta, nx=n, ny=n, D=1e5, noise=1e-4, adaptive=False, dt0=0.25,
                       theta=0.5)
    ev = Evolution(cfg)
    ev.set_initial_state()
    ts, ys = [], []
    for k in range(1, 181):                       # t = 45: |Yc| grows from ~1e-6 to ~1e-2, still linear
        assert ev.step(cfg.dt0).converged
        ev.accept()
        if k % 4 == 0 and k * cfg.dt0 >= 10.0:    # after the transient of the stable modes
            ts.append(k * cfg.dt0)
            ys.append(abs(ev.diagnostics()["Yc"]))
    rate_td = np.polyfit(ts, np.log(ys), 1)[0]
    assert rate_td == pytest.approx(rate_qs, rel=0.03)


# --------------------------------------------------------------------------- the pitchfork
def test_delta_bif_matches_1d(run030, ref030):
    """delta_bif of the continuation = pi/k_c of the 1D stability problem to 0.5 % (measured: 0.28 %)."""
    assert run030.delta_bif is not None
    assert abs(run030.delta_bif / ref030.delta_c - 1.0) < 5e-3
    # the strip changes stability exactly there (quasi-static growth rates, a different pencil)
    strip = run030.strip.points
    for pt in strip:
        assert pt.stable == (pt.delta < run030.delta_bif)


def test_delta_bif_converges_under_refinement(ref030):
    """The 2D pitchfork approaches the 1D value at second order for P1."""
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    errs = []
    for nx, ny in ((24, 8), (48, 16)):
        p = SteadyProblem(L, 0.030, 0.7, nx=nx, ny=ny)
        c = DeltaContinuation(p, stability=None)
        strip, x0 = c.strip_branch(0.7, 1.0)
        errs.append(abs(c.locate_pitchfork(strip, x0).delta / ref030.delta_c - 1.0))
    assert 3.0 < errs[0] / errs[1] < 5.0


def test_broken_branches_mirror_symmetric_supercritical(run030):
    """Just above delta_bif: |Yc| > 0, the +/- branches are mirror images, Delta - Delta_bif ~ Yc^2, stable."""
    plus, minus = run030.branches
    assert plus.status == minus.status == "reached delta_stop"
    assert not plus.folds and not minus.folds
    assert len(plus.points) == len(minus.points) >= 4
    for a, b in zip(plus.points, minus.points):
        assert a.Yc > 0.0 > b.Yc
        assert abs(a.Yc + b.Yc) < 1e-10 * abs(a.Yc)
        assert abs(a.delta - b.delta) < 1e-10 and abs(a.lam - b.lam) < 1e-10 * a.lam
        assert a.delta > run030.delta_bif                      # supercritical
        assert a.stable and b.stable                           # exchange of stability with the strip
        assert a.clusters == b.clusters == 1                   # one cluster, leaning to a corner
        assert a.y_peak == pytest.approx(a.delta) and b.y_peak == pytest.approx(0.0, abs=1e-12)
        assert a.mass_error < 1e-10
    # the strip is one cluster too (fegran.base.clusters: the same count as the time-dependent runs)
    assert all(p.clusters == 1 and math.isnan(p.y_peak) for p in run030.strip.points)
    # normal form of the pitchfork: (Delta - Delta_bif)/Yc^2 tends to a constant (amplitude steps Yc, 2Yc)
    q = [(p.delta - run030.delta_bif) / p.Yc**2 for p in plus.points[:2]]
    assert q[0] > 0 and abs(q[1] / q[0] - 1.0) < 0.05


def test_subcritical_fold_passed(ref034):
    """f = 0.034 (subcritical): the branch leaves delta_bif backward, folds, and returns; stability changes at the fold."""
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, 0.034, 0.95, nx=48, ny=16)
    res = DeltaContinuation(p).run(0.95, 1.2, branches=(+1,))
    assert abs(res.delta_bif / ref034.delta_c - 1.0) < 5e-3
    br = res.branches[0]
    assert br.status == "reached delta_stop"
    assert len(br.folds) == 1
    fold = br.folds[0]
    assert fold["kind"] == "minimum" and fold["delta"] < res.delta_bif
    assert br.points[0].delta < res.delta_bif                  # subcritical start
    i = next(k for k, pt in enumerate(br.points) if pt.fold)
    assert all(pt.dDelta_ds < 0 for pt in br.points[:i]) and all(pt.dDelta_ds > 0 for pt in br.points[i:])
    assert not any(pt.stable for pt in br.points[:i])         # before the fold: unstable (one real mode)
    assert all(pt.stable for pt in br.points[i + 1:])          # after: stable
    assert br.points[-1].delta == pytest.approx(1.2)


# --------------------------------------------------------------------------- command line
def _cli(args, tmp_path, mpi: int = 0):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "fegran", "continue", *args]
    if mpi:
        cmd = ["mpirun", "-n", str(mpi), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)


def test_cli_continue_json_and_files(tmp_path):
    r = _cli(["--f", "0.030", "--delta-start", "0.75", "--delta-stop", "0.9", "--nx", "24", "--ny", "8",
              "--out", "out", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["delta_bif"] is not None and d["delta_c_1d"] is not None
    names = {p["branch"] for p in d["branch"]}
    assert names == {"strip", "+", "-"}
    for p in d["branch"]:
        for key in ("delta", "Yc", "z_min", "stable", "lam", "close_packed_area", "sign"):
            assert key in p
    for f in ("branch.csv", "branch.json", "branch.png", "end_plus.xdmf", "end_minus.xdmf"):
        assert (tmp_path / "out" / f).is_file()
    rows = (tmp_path / "out" / "branch.csv").read_text().splitlines()
    assert len(rows) == len(d["branch"]) + 1


def test_cli_continue_no_pitchfork_and_bad_input(tmp_path):
    r = _cli(["--f", "0.030", "--delta-start", "0.5", "--delta-stop", "0.7", "--nx", "16", "--ny", "4",
              "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["delta_bif"] is None
    assert {p["branch"] for p in d["branch"]} == {"strip"} and all(p["stable"] for p in d["branch"])
    r = _cli(["--f", "0.030", "--delta-start", "0.9", "--delta-stop", "0.8", "--out", "nothing"], tmp_path)
    assert r.returncode == 2 and "delta-stop" in r.stderr
    assert not (tmp_path / "nothing").exists()


@pytest.mark.mpi
def test_cli_continue_mpi_matches_serial(tmp_path):
    args = ["--f", "0.030", "--delta-start", "0.75", "--delta-stop", "0.9", "--nx", "24", "--ny", "8", "--json"]
    s = _cli(args, tmp_path)
    m = _cli(args, tmp_path, mpi=2)
    assert s.returncode == 0 and m.returncode == 0, m.stderr
    assert len(m.stdout.strip().splitlines()) == 1             # one JSON object, from rank 0
    a, b = json.loads(s.stdout), json.loads(m.stdout)
    assert abs(a["delta_bif"] / b["delta_bif"] - 1.0) < 1e-8
    assert len(a["branch"]) == len(b["branch"])
    for p, q in zip(a["branch"], b["branch"]):
        assert abs(p["lam"] / q["lam"] - 1.0) < 1e-8
        assert abs(p["Yc"] - q["Yc"]) <= 1e-8 * abs(p["Yc"]) + 1e-13     # strip: Yc is round-off
        assert p["stable"] == q["stable"]


# --------------------------------------------------------------------------- far above threshold
@pytest.mark.slow
def test_far_above_threshold_single_close_packed_corner_cluster(ref030):
    """L = 12500, f = 0.030 from the pitchfork to Delta = 3: one corner cluster reaching close packing; strip unstable."""
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, 0.030, 0.7, nx=48, ny=32)
    res = DeltaContinuation(p).run(0.7, 3.0)
    assert abs(res.delta_bif / ref030.delta_c - 1.0) < 5e-3
    strip_end = res.strip.points[-1]
    assert strip_end.delta == pytest.approx(3.0) and not strip_end.stable and strip_end.n_unstable == 3
    for br in res.branches:
        assert br.status == "reached delta_stop", br.status
        pts = br.points
        zmin = np.array([q.z_min for q in pts])
        # passes through the onset of close packing: z_min > 1 first, then the bound z >= 1 active
        onset = int(np.argmax(zmin <= 1.0 + 1e-12))
        assert zmin[0] > 2.0 and onset > 0 and np.all(zmin[onset:] <= 1.0 + 1e-12)
        assert pts[onset - 1].close_packed_dofs == 0 and pts[-1].close_packed_dofs > 0
        end = pts[-1]
        assert end.delta == pytest.approx(3.0)
        assert end.close_packed_area > 0.0
        assert end.clusters == 1
        assert end.y_peak == pytest.approx(3.0 if br.sign > 0 else 0.0, abs=1e-12)     # in a corner
        assert end.mass_error < 1e-10
        assert end.stable is not None
    a, b = (q.points[-1] for q in res.branches)
    assert abs(a.Yc + b.Yc) < 1e-8 and abs(a.close_packed_area - b.close_packed_area) < 1e-10
