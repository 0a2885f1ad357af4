"""The dispersion relation sigma(k) of the strip (fegran.evolve.dispersion) against independent methods.

* SLEPc's leading eigenvalues against a dense QZ (scipy) of the same pencil;
* the zero crossing k_c against the shooting k_c of (F130)-(F150) (fegran.strip.stability,
  a different equation, a different solver): second order in h, 1e-6 after Richardson;
  and independent of D (the sigma = 0 problem has no D in it);
* k = 0: no unstable mode once the mass mode is set aside;
* the fitted rate of a time-dependent run started on one mode (fegran.evolve on the 2D
  mesh, Newton in time) against sigma(m pi/Delta): an unstable and a stable mode at two (L, f).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from conftest import mpirun_env

from fegran.evolve.dispersion import Dispersion

L = 12500.0


@pytest.fixture(scope="module")
def d030():
    return Dispersion(L, 0.030, cells=48)


def _dense(d, k):
    A, B = d.matrices(k)
    # copy out of each dense Mat while it is alive: petsc4py 3.22's getDenseArray is a view
    # into the Mat's storage, which a temporary's garbage collection frees (A then reads as B)
    Ad, Bd = (M.copy().convert("dense") for M in (A, B))
    ev = sla.eigvals(Ad.getDenseArray().copy(), Bd.getDenseArray().copy())
    ev = ev[np.isfinite(ev)]
    return ev[np.argsort(-ev.real)]


@pytest.mark.parametrize("k", [0.0, 1.0, 3.0, 6.0])
def test_slepc_leading_rates_match_dense_qz(d030, k):
    """Shift-invert Krylov-Schur (retargeted) finds the rates of largest real part of the QZ spectrum."""
    s = np.array(d030.sigma(k, nev=3))
    ev = _dense(d030, k)
    if k == 0.0:                 # QZ also has the mass mode sigma = 0 (d strip/df), set aside by Dispersion
        assert abs(ev[0]) < 1e-10 * abs(ev[1])
        ev = ev[1:]
    assert np.allclose(s, ev[:3], rtol=1e-8, atol=1e-13)


def test_1d_lumping_is_the_vertex_rule(d030):
    """B's density block is diagonal with the trapezoid weights (h_{i-1} + h_i)/2 of the graded mesh,
    as Evolution's vertex rule on the 2D mesh (compat.vertex_measure spells it per dolfinx version)."""
    Bm = d030.B.copy().convert("dense")
    B = Bm.getDenseArray().copy()
    i = d030.map_n
    Bnn = B[np.ix_(i, i)]
    assert np.count_nonzero(Bnn - np.diag(np.diag(Bnn))) == 0
    x = d030.W.sub(0).collapse()[0].tabulate_dof_coordinates()[:, 0]
    o = np.argsort(x)
    h = np.diff(x[o])
    w = np.zeros(x.size)
    w[o[:-1]] += 0.5 * h
    w[o[1:]] += 0.5 * h
    assert np.allclose(d030._w_mass, w, rtol=1e-13, atol=0)
    assert np.allclose(np.diag(Bnn), w, rtol=1e-13, atol=0)        # d(nt)/d(nt) = 1 in the storage row


def test_strip_k0_has_no_unstable_mode(d030):
    """At k = 0 (fixed mass) every rate is negative: the strip is stable against y-independent changes."""
    s = d030.sigma(0.0, nev=4)
    assert all(x.real < 0 for x in s)
    assert d030.q_active is False           # z_min > 1/nt_jam on this strip: q = 0 and dq = 0


@pytest.mark.parametrize("crs_name, f", [("grossman", 0.030), ("jr", 0.0378)])
def test_k_c_equals_marginal_stability_k_c(crs_name, f):
    """The zero crossing converges at h^2 to the shooting k_c of (F130)-(F150); Richardson: 1e-6 relative."""
    from fegran.constitutive.relations import get_crs
    from fegran.strip.stability import sigma_min

    crs = get_crs(crs_name)
    Lc = crs.convert_L(L)
    kref = math.sqrt(-sigma_min(Lc, f, crs, method="shooting"))
    kc = [Dispersion(Lc, f, crs, cells=n).k_c() for n in (100, 200, 400)]
    err = [abs(k / kref - 1.0) for k in kc]
    assert 3.6 < err[0] / err[1] < 4.4 and 3.6 < err[1] / err[2] < 4.4      # second order (measured 4.00)
    rich = (4.0 * kc[2] - kc[1]) / 3.0
    assert abs(rich / kref - 1.0) < 1e-6


def test_k_c_independent_of_D():
    """sigma = 0 forces d(p + q) = 0: the crossing is the steady linearised problem, for every D."""
    k1 = Dispersion(L, 0.030, cells=60, D=1.0).k_c()
    k2 = Dispersion(L, 0.030, cells=60, D=300.0).k_c()
    assert abs(k1 / k2 - 1.0) < 1e-9


def test_sigma_linear_in_D_only_for_small_D():
    """sigma/D tends to a constant as D -> 0 and sigma to a finite limit as D -> inf (not linear)."""
    s = {D: Dispersion(L, 0.030, cells=40, D=D).sigma(math.pi).real for D in (1e-2, 1e-1, 1e4, 1e5, 1e6)}
    assert abs((s[1e-1] / 1e-1) / (s[1e-2] / 1e-2) - 1.0) < 0.01
    assert s[1e5] / 1e5 < 0.5 * s[1e-2] / 1e-2                       # far from linear there
    assert abs(s[1e6] / s[1e5] - 1.0) < 0.02                          # saturating


def test_modes_and_fastest(d030):
    """modes(): the admissible k = m pi/Delta, their rates as sigma(k), the fastest the largest."""
    md = d030.modes(5.0, m_max=8)
    assert [r["m"] for r in md["modes"]] == list(range(1, 9))
    for r in md["modes"]:
        assert r["k"] == pytest.approx(r["m"] * math.pi / 5.0)
    best = max(md["modes"], key=lambda r: r["sigma"])
    assert md["fastest_mode"]["m"] == best["m"]
    k_max, s_max = d030.k_max()
    assert s_max >= best["sigma"] - 1e-15                     # the maximum over all k bounds the discrete ones
    assert abs(best["k"] - k_max) < math.pi / 5.0            # and the fastest admissible mode is next to k_max


@pytest.mark.parametrize("f, delta, m, ny, unstable", [(0.030, 2.0, 1, 12, True), (0.030, 1.0, 2, 32, False),
                                                       (0.020, 4.0, 1, 24, True), (0.020, 1.0, 1, 8, False)])
def test_evolve_mode_rate_matches_dispersion(f, delta, m, ny, unstable):
    """A 2D run from the strip plus one eigenmode grows/decays at sigma(m pi/Delta) of its x-mesh, to 2 %.

    Measured (nx = 16): -1.09 %, -0.90 %, +0.25 %, -0.53 %; the difference is the 2D run's mesh
    (6.1 %, 2.6 %, 1.25 % at ny = 18, 36, 72 for m = 3, Delta = 2), see docs/dispersion.md.
    """
    from fegran.evolve import EvolveConfig
    from fegran.evolve.growth import mode_growth

    cfg = EvolveConfig(L=L, f=f, delta=delta, nx=16, ny=ny, init_mode=m, init_amplitude=1e-3)
    r = mode_growth(cfg, growth=0.5, dt_factor=0.01)
    assert (r["sigma"] > 0) == unstable
    assert abs(r["rel_diff"]) < 0.02
    assert r["fit"]["sign_changes"] == 0


def test_cli_dispersion(tmp_path):
    """``fegran dispersion --json``: the issue's keys, a PNG, and input errors exit 2 writing nothing."""
    from pngcheck import assert_png

    out = tmp_path / "d"
    cmd = [sys.executable, "-m", "fegran", "dispersion", "--L", "12500", "--f", "0.03", "--cells", "40",
           "--nk", "12", "--delta", "3", "--out", str(out), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in ("k", "sigma", "sigma_imag", "k_c", "k_max", "sigma_max", "modes", "fastest_mode"):
        assert key in d
    assert len(d["k"]) == len(d["sigma"]) == 12
    assert d["sigma"][0] < 0 < d["sigma_max"]
    assert (out / "dispersion.json").exists()
    assert_png(out / "dispersion.png", colours=[(0.122, 0.467, 0.706)])
    bad = tmp_path / "bad"
    p = subprocess.run(cmd[:-3] + ["--D", "-1", "--out", str(bad), "--json"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and "D must be in" in p.stderr
    assert not bad.exists()


def _evolve_mode_argv(out):
    return ["evolve", "--L", "12500", "--f", "0.03", "--delta", "2", "--nx", "16", "--ny", "12", "--init-mode", "1",
            "--init-amplitude", "1e-3", "--t-end", "2400", "--fixed-dt", "--dt0", "40", "--no-png", "--no-progress",
            "--json", "--out", str(out)]


def _run_mode_cli(fegran_cmd, out, pre=()):
    p = subprocess.run(list(pre) + fegran_cmd + _evolve_mode_argv(out), capture_output=True, text=True, timeout=600,
                       env=mpirun_env())
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)["mode"]


def test_cli_evolve_init_mode(tmp_path, fegran_cmd):
    """``fegran evolve --init-mode``: the series carries the mode's amplitude, the JSON its fitted rate,
    which matches the dispersion relation on the run's x-mesh (constant dt: sigma dt = 0.01)."""
    d = _run_mode_cli(fegran_cmd, tmp_path / "r1")
    assert d["m"] == 1 and d["sigma"] > 0
    assert abs(d["rel_diff"]) < 0.02
    assert "mode_amplitude" in (tmp_path / "r1" / "series.csv").read_text().splitlines()[0]
    bad = subprocess.run(fegran_cmd + _evolve_mode_argv(tmp_path / "bad")[:-2] + ["--init-mode", "7", "--out",
                         str(tmp_path / "bad")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "init_mode" in bad.stderr and not (tmp_path / "bad").exists()


@pytest.mark.slow
@pytest.mark.mpi
def test_cli_evolve_init_mode_two_ranks_match_serial(tmp_path, fegran_cmd):
    """The --init-mode start (a 1D eigenproblem on every rank, interpolated onto the owned dofs) and the
    fitted rate do not depend on the number of ranks."""
    import shutil

    if shutil.which("mpirun") is None:
        pytest.skip("no mpirun")
    d1 = _run_mode_cli(fegran_cmd, tmp_path / "r1")
    d2 = _run_mode_cli(fegran_cmd, tmp_path / "r2", pre=("mpirun", "-n", "2"))
    assert d2["sigma"] == pytest.approx(d1["sigma"], rel=1e-10)
    assert d2["sigma_fit"] == pytest.approx(d1["sigma_fit"], rel=1e-8)


@pytest.mark.slow
def test_sigma_max_and_k_max_converge():
    """sigma_max and k_max converge at h^2 (ratios of successive differences ~4 per halving)."""
    r = [Dispersion(L, 0.030, cells=n).k_max() for n in (100, 200, 400, 800)]
    ds = [abs(r[j + 1][1] - r[j][1]) for j in range(3)]
    assert 3.3 < ds[0] / ds[1] < 4.7 and 3.3 < ds[1] / ds[2] < 4.7
    # k_max sits on a flat maximum (its error is the root of sigma's): monotone and small
    dk = [abs(r[j + 1][0] - r[j][0]) for j in range(3)]
    assert dk[2] < dk[1] < dk[0] and dk[2] < 1e-4 * r[-1][0]


def test_large_D_limit_is_the_quasistatic_rate():
    """sigma(D -> inf) is the quasi-static rate of fegran.steady.stability on the 2D strip (another pencil,
    another mesh): Richardson of 24^2 and 48^2 P1 against the 1D rate at D = 1e8, to 1e-3."""
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import spectrum

    rates = []
    for n in (24, 48):
        p = SteadyProblem(L, 0.030, 1.0, nx=n, ny=n)
        p.initial_guess()
        SteadySolver(p).solve()
        rates.append(-spectrum(p).sigma[0].real)
    qs = (4.0 * rates[1] - rates[0]) / 3.0
    s_inf = Dispersion(L, 0.030, cells=200, D=1e8).sigma(math.pi).real
    assert abs(s_inf / qs - 1.0) < 1e-3


@pytest.mark.slow
def test_reproduce_stage_dynamics(tmp_path):
    """The reproduce stage (quick): its numbers pass the checks above and its report section and figures exist."""
    import fegran.reproduce as rp
    from pngcheck import assert_png

    res = rp.reproduce(tmp_path, mode="quick", only=["dynamics"])["stages"]["dynamics"]
    assert abs(res["k_c"]["rel_err_richardson"]) < 1e-6 and abs(res["k_c"]["D100_vs_D1"]) < 1e-9
    assert abs(res["sigma_D"]["inf_vs_quasistatic"]) < 1e-3
    assert all(abs(r["rel_diff"]) < 0.02 for r in res["mode_runs"])
    sd = res["slowing_down"]
    assert sd["c"] > 0 and all(abs(r["rel_diff"]) < 0.02 for r in sd["runs"])
    assert all(np.sign(r["sigma_fit"]) == np.sign(r["eps"]) for r in sd["runs"])    # decay below, growth above
    report = (tmp_path / "report.md").read_text()
    assert "## Linear dynamics of the strip" in report
    assert_png(res["png_dispersion"], colours=[(0.122, 0.467, 0.706)])
    assert_png(sd["png"])
    # the inertial part: k_c independent of tau, the fixed point of the friction pencil, the 2D run
    inr = res["inertial"]
    assert all(abs(r["k_c"] / inr["scan"]["friction"]["k_c"] - 1.0) < 1e-9 for r in inr["scan"]["rows"])
    assert all(abs(x["rel_diff"]) < 1e-3 for x in inr["fixed_point"])
    assert all(abs(x["rel_diff"]) < 0.02 for x in inr["runs"])
    assert "### Inertia: the inertial model's dispersion relation" in report
    assert_png(inr["scan"]["png"], colours=[(0.122, 0.467, 0.706)])


def test_cli_dispersion_failure_is_one_json_object_exit_3(tmp_path, capsys, monkeypatch):
    """A solver failure: exit 3, one JSON object with converged = false and the history, no result file."""
    from fegran.base.errors import ConvergenceError
    from fegran.cli import main
    import fegran.evolve.dispersion as dmod

    def fail(self, *a, **k):
        raise ConvergenceError("forced", history=[1e-3, 1e-5])

    monkeypatch.setattr(dmod.Dispersion, "_steady", fail)
    out = tmp_path / "d"
    assert main(["dispersion", "--f", "0.03", "--cells", "20", "--out", str(out), "--json"]) == 3
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d["converged"] is False and d["history"] == [1e-3, 1e-5] and "forced" in d["error"]
    assert not (out / "dispersion.json").exists()
