"""The inertial model's dispersion relation (fegran.evolve.dispersion, model="inertial") against independent methods.

* the fixed point sigma = sigma_friction(k; D/(1 + eps sigma)) solved with the *friction* pencil at a modified
  mobility (the linearised momentum row, solved for dj): equal to the inertial pencil's rate up to the DG0
  projection of k dP, a difference that falls as h^2;
* k_c does not depend on tau (sigma = 0 leaves no inertia in the momentum row);
* SLEPc's leading rates against a dense QZ of the inertial pencil;
* the DG0 block layout of the 2D run's mass flux that Evolution._set_mode_state assumes, against UFL;
* the fitted rate of a 2D inertial run started on one eigenmode against the
  inertial dispersion relation on the run's x-mesh (tau = 1000, where inertia changes sigma by ~20 %).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from fegran.evolve.dispersion import Dispersion, sigma_reduced_mobility
from fegran.evolve.forms import InertialForms

L = 12500.0
F = 0.030


def test_fixed_point_of_the_friction_pencil_matches_the_inertial_pencil_at_h2():
    """sigma_inertial(k) against sigma_friction(k; D/(1 + eps sigma)) on 25, 50, 100 cells: the relative
    difference is 1e-5 (k = 2.3, 100 cells) and falls by 4 per halving of h (measured 4.02, 4.00 at
    tau = 1e3; both k inside the unstable band, where the rate is real)."""
    diffs = {1.0: [], 2.3: []}
    for n in (25, 50, 100):
        df = Dispersion(L, F, cells=n)
        di = Dispersion(L, F, cells=n, model="inertial", tau=1e3)
        for k in diffs:
            s_fp = sigma_reduced_mobility(df, k, 1e3)
            s_in = di.sigma(k)
            assert s_in.imag == 0.0
            diffs[k].append(abs(s_in.real / s_fp - 1.0))
        assert df.model.D.value == 1.0             # the mobility is restored
    for k, d in diffs.items():
        assert 3.5 < d[0] / d[1] < 4.5 and 3.5 < d[1] / d[2] < 4.5, (k, d)
    assert diffs[2.3][2] < 5e-5
    # inertia is a large effect here: the friction rate itself is 25 % above the inertial one
    assert Dispersion(L, F, cells=100).sigma(2.3).real / s_in.real - 1.0 > 0.2


def test_fixed_point_at_large_tau():
    """tau = 1e4 (the rate halves): the two routes agree to 1e-4 already on 50 cells."""
    df = Dispersion(L, F, cells=50)
    di = Dispersion(L, F, cells=50, model="inertial", tau=1e4)
    s_fp = sigma_reduced_mobility(df, 2.3, 1e4)
    assert abs(di.sigma(2.3).real / s_fp - 1.0) < 1e-4
    assert s_fp < 0.5 * df.sigma(2.3).real


def test_k_c_independent_of_tau():
    """At sigma = 0 the momentum row is the friction model's: k_c is the same for every tau (to Brent's tolerance)."""
    k_f = Dispersion(L, F, cells=30).k_c()
    for tau in (1e4,):
        assert abs(Dispersion(L, F, cells=30, model="inertial", tau=tau).k_c() / k_f - 1.0) < 1e-9


def _dense_eigs(d, k):
    A, B = d.matrices(k)
    # copy out of each dense Mat while it is alive: on petsc4py 3.22 getDenseArray is a view of the Mat
    Ad, Bd = (M.copy().convert("dense") for M in (A, B))
    ev = sla.eigvals(Ad.getDenseArray().copy(), Bd.getDenseArray().copy())
    ev = ev[np.isfinite(ev)]
    return ev[np.argsort(-ev.real)]


@pytest.fixture(scope="module")
def d_in():
    return Dispersion(L, F, cells=30, model="inertial", tau=1e3)


@pytest.mark.parametrize("k", [0.5, 2.3, 3.9])
def test_inertial_slepc_leading_rate_matches_dense_qz(d_in, k):
    """The leading rate (real: the lateral branch; unstable at 0.5, 2.3, stable at 3.9) is QZ's of the same
    pencil, and the next ones are the weakly damped sound pair at Re ~ -1/(2 eps)."""
    s = d_in.sigma(k, nev=3)
    ev = _dense_eigs(d_in, k)
    assert s[0].imag == 0.0 and abs(ev[0].imag) < 1e-12
    assert s[0].real == pytest.approx(ev[0].real, rel=1e-8)
    assert abs(ev[1].real + 0.5e-3) < 0.02 * 0.5e-3 and abs(ev[1].imag) > 0       # a sound pair
    assert s[1].real == pytest.approx(ev[1].real, rel=1e-4)


def test_dg0_block_layout_of_the_mass_flux():
    """Evolution's mass flux j (DG0, W.sub(3).collapse()): node i's (jx, jy) at 2i, 2i + 1 of the collapsed array
    and Vj.tabulate_dof_coordinates()[i] its cell midpoint -- filled by that layout, read back through UFL."""
    import dolfinx
    import ufl
    from mpi4py import MPI

    from fegran.base import dolfinx_compat as compat
    from fegran.evolve import EvolveConfig
    from fegran.evolve.model import Evolution

    evo = Evolution(EvolveConfig(L=L, f=F, delta=2.0, nx=6, ny=5, model="inertial"), MPI.COMM_SELF)
    c = evo.Vj.tabulate_dof_coordinates()
    assert c.shape[0] * 2 == evo.map_j.size
    comp, node = np.arange(evo.map_j.size) % 2, np.arange(evo.map_j.size) // 2
    a = evo.u.x.array
    a[:] = 0.0
    a[evo.map_j] = np.where(comp == 0, np.sin(3.0 * c[node, 0]), np.cos(2.0 * c[node, 1]))
    j = ufl.split(evo.u)[InertialForms.J]
    V0 = compat.function_space(evo.msh, 0, "DG")
    dx = ufl.dx(domain=evo.msh)
    for i, fun in ((0, lambda x: np.sin(3.0 * x[0])), (1, lambda x: np.cos(2.0 * x[1]))):
        g = dolfinx.fem.Function(V0)
        g.interpolate(fun)                 # DG0 interpolation: the value at the cell midpoint
        err = dolfinx.fem.assemble_scalar(dolfinx.fem.form((j[i] - g) ** 2 * dx))
        ref = dolfinx.fem.assemble_scalar(dolfinx.fem.form(g ** 2 * dx))
        assert err < 1e-28 * ref
    mf = evo.mass_flux()
    assert np.array_equal(mf["jx"], np.sin(3.0 * mf["x"])) and np.array_equal(mf["jy"], np.cos(2.0 * mf["y"]))


def test_mode_start_mass_flux_is_the_momentum_balance_of_its_fields():
    """The --init-mode start of an inertial run: its j (the 1D eigenvector's cell values, placed by the DG0
    layout and the lateral-mode convention j = (jx cos ky, -jy sin ky)) against -D grad(P)/(1 + eps sigma)
    of the started 2D fields (UFL), the linearised momentum row: the difference is the 2D mesh's (triangle
    gradients of the crossed cells against the 1D cell slope), first order (measured jx 35 %, 18 %; jy 3.0 %,
    1.5 % on 16x12, 32x24), while the other sign of jy would be off by 200 %."""
    import dolfinx
    import ufl
    from mpi4py import MPI

    from fegran.evolve import EvolveConfig
    from fegran.evolve.model import Evolution

    err = []
    for nx, ny in ((16, 12), (32, 24)):
        cfg = EvolveConfig(L=L, f=F, delta=2.0, nx=nx, ny=ny, model="inertial", tau=1e3, init_mode=1,
                           init_amplitude=1e-3)
        evo = Evolution(cfg, MPI.COMM_SELF)
        evo.set_initial_state()
        s = evo.mode_sigma
        assert s.imag == 0.0 and s.real > 0
        nt, pi, q, P, j = ufl.split(evo.u)
        jm = -cfg.D * ufl.grad(P) / (1.0 + cfg.tau * s.real)       # the force: the nodal P's gradient
        dx = ufl.dx(domain=evo.msh)

        def integral(e):
            return dolfinx.fem.assemble_scalar(dolfinx.fem.form(e * dx))

        err.append([math.sqrt(integral((j[i] - jm[i]) ** 2) / integral(jm[i] ** 2)) for i in (0, 1)])
        flip = math.sqrt(integral((j[1] + jm[1]) ** 2) / integral(jm[1] ** 2))
        assert abs(flip - 2.0) < 0.01
    for i in (0, 1):
        assert 1.8 < err[0][i] / err[1][i] < 2.2
    assert err[1][0] < 0.2 and err[1][1] < 0.02


def _growth(nx, ny, delta, m, tau=1e3):
    from fegran.evolve import EvolveConfig
    from fegran.evolve.growth import mode_growth

    cfg = EvolveConfig(L=L, f=F, delta=delta, nx=nx, ny=ny, init_mode=m, init_amplitude=1e-3, model="inertial",
                       tau=tau)
    return mode_growth(cfg, growth=0.5, dt_factor=0.01)


def test_inertial_run_unstable_mode_rate_matches_dispersion():
    """Verification (c): Delta = 2, m = 1, tau = 1e3, 16x12: the fitted rate of the 2D inertial run against the
    inertial dispersion relation on its x-mesh, to 2 % (measured -0.61 %; the friction rate is 20 % higher)."""
    r = _growth(16, 12, 2.0, 1)
    assert r["model"] == "inertial" and r["tau"] == 1e3 and r["sigma"] > 0
    assert abs(r["rel_diff"]) < 0.02
    assert r["fit"]["sign_changes"] == 0
    s_fric = Dispersion(L, F, cells=16).sigma(math.pi / 2.0).real
    assert s_fric / r["sigma_fit"] - 1.0 > 0.15        # the run sees the inertia, not the friction model's rate


@pytest.mark.slow
def test_inertial_run_mode_rates_converge_with_the_mesh():
    """Verification (c) on two meshes, tau = 1e3.  Unstable mode (Delta = 2, m = 1) on 16x12 and 24x18: within
    2 % and falling (measured -0.61 %, +0.0008 %).  Stable mode (Delta = 1.6, m = 2, k = 3.93 just above k_c,
    a real rate) on 16x24 and 24x36: falling (measured -10.3 %, -5.0 %), not yet 2 %; the friction model's
    run of the same mode on the same meshes is off by as much (-11.7 %, -5.5 %): near k_c sigma is small and
    steep in k, and the 2D y-mesh shifts it -- the mesh's error, not the inertia's."""
    from fegran.evolve import EvolveConfig
    from fegran.evolve.growth import mode_growth

    u16, u24 = _growth(16, 12, 2.0, 1), _growth(24, 18, 2.0, 1)
    assert abs(u24["rel_diff"]) < abs(u16["rel_diff"]) < 0.02
    e_in, e_fr = [], []
    for nx, ny in ((16, 24), (24, 36)):
        r = _growth(nx, ny, 1.6, 2)
        assert r["sigma"] < 0 and r["sigma_imag"] == 0.0 and r["fit"]["sign_changes"] == 0
        e_in.append(r["rel_diff"])
        cfg = EvolveConfig(L=L, f=F, delta=1.6, nx=nx, ny=ny, init_mode=2, init_amplitude=1e-3)
        e_fr.append(mode_growth(cfg, growth=0.5, dt_factor=0.01)["rel_diff"])
    assert abs(e_in[1]) < 0.6 * abs(e_in[0])
    assert all(abs(a - b) < 0.02 for a, b in zip(e_in, e_fr))


def test_cli_dispersion_inertial(tmp_path):
    """``fegran dispersion --model inertial --tau-scan``: model/tau keys, the scan and its PNG; --tau with the
    friction model and a bad --tau-scan exit 2 writing nothing."""
    from pngcheck import assert_png

    out = tmp_path / "d"
    cmd = [sys.executable, "-m", "fegran", "dispersion", "--L", "12500", "--f", "0.03", "--cells", "30", "--nk", "6",
           "--model", "inertial", "--tau", "1000", "--tau-scan", "1000", "--delta", "5", "--out", str(out), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in ("k", "sigma", "sigma_imag", "k_c", "k_max", "sigma_max", "modes", "fastest_mode", "model", "tau",
                "tau_scan"):
        assert key in d
    assert d["model"] == "inertial" and d["tau"] == 1000.0
    # the scan (fegran.evolve.dispersion.tau_scan): sigma_max falls with tau, k_c stays, the ranking of the
    # unstable admissible modes at Delta = 5 is the friction model's
    sc = d["tau_scan"]
    fr, rows = sc["friction"], sc["rows"]
    assert [r["tau"] for r in rows] == [1000.0] and fr["tau"] is None
    assert fr["sigma_max"] > 1.2 * rows[0]["sigma_max"] > 0
    for r in rows:
        assert abs(r["k_c"] / fr["k_c"] - 1.0) < 1e-9
        assert r["ranking"] == fr["ranking"] and len(r["modes"]) == len(fr["modes"])
    assert fr["ranking"][0] == fr["fastest_mode"]["m"]
    assert rows[0]["sigma_max"] == pytest.approx(d["sigma_max"], rel=1e-8)      # the same pencil twice
    assert_png(out / "dispersion_tau.png", colours=[(0.122, 0.467, 0.706)])



@pytest.mark.parametrize("extra, word", [(["--tau", "10"], "tau"), (["--model", "inertial", "--tau", "0"], "tau"),
                                         (["--model", "inertial", "--tau-scan", "1,-3"], "tau-scan"),
                                         (["--tau-scan", "1,10"], "tau-scan")])
def test_cli_dispersion_inertial_bad_input(tmp_path, capsys, extra, word):
    """--tau (and --tau-scan) only with --model inertial, each in its range: exit 2, one JSON object naming
    the parameter, nothing written."""
    from fegran.cli import main

    bad = tmp_path / "bad"
    with pytest.raises(SystemExit) as e:
        main(["dispersion", "--f", "0.03", "--cells", "20", *extra, "--out", str(bad), "--json"])
    assert e.value.code == 2
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and word in json.loads(lines[0])["error"]
    assert not bad.exists()
