"""Weakly nonlinear analysis: three independent computations of C must agree.

* route (a): initial-value problems + quadrature, Wronskian solvability (F350/F360);
* route (b): Chebyshev collocation, bordered (phi_0, mu_2) system, discrete Fredholm adjoint;
* the Fourier-Galerkin branch of the full nonlinear problem, which uses no part
  of the derivation: k^2(a) fitted near threshold gives C directly.

Then the consequences: sign of B against the fold / no fold of the branch,
MT420 against the branch's centre of mass, the zeros of B, and the CLI.
"""
import json
import math
import subprocess

import numpy as np
import pytest

from fegran.constitutive.relations import get_crs
from fegran.strip.fourier import FourierGalerkin, cheb01
from fegran.strip.shooting import shoot
from fegran.strip.stability import instability_interval, sigma_min
from fegran.wnl.coefficients import (B_curve, galerkin_check,
                        wnl_coefficients)
from conftest import json_failure

L = 12500.0
GROSS = get_crs("grossman")


@pytest.fixture(scope="module")
def routes():
    out = {}
    for f in (0.030, 0.034):
        out[f] = (wnl_coefficients(L, f, GROSS, "ivp"), wnl_coefficients(L, f, GROSS, "chebyshev"))
    return out


@pytest.mark.parametrize("f", [0.030, 0.034])
def test_routes_a_and_b_agree(routes, f):
    a, b = routes[f]
    assert abs(a.kc - b.kc) < 1e-9 * a.kc
    assert abs(a.lam - b.lam) < 1e-9 * a.lam
    for name in ("C", "B", "f1_integral", "mu2", "phi0_at_0", "phi2_at_0", "int_Y2"):
        va, vb = getattr(a, name), getattr(b, name)
        assert abs(va - vb) <= 1e-6 * abs(va), (name, va, vb)
    assert a.bifurcation == b.bifurcation
    assert abs(a.check) < 1e-8          # Y obeys the Robin condition (F150) at the shooting sigma_min


def test_chebyshev_route_converges():
    Cs = [wnl_coefficients(L, 0.034, GROSS, "chebyshev", n_x=n).C for n in (48, 64, 96, 128)]
    d = np.abs(np.diff(Cs))
    assert d[1] < 0.1 * d[0] and d[2] < 0.1 * d[1]
    assert d[2] < 1e-8 * abs(Cs[-1])


def test_mass_integral_f1_is_the_mass_derivative(routes):
    """f_1 of (MT420) is minus twice the first-order change of the mass (F60) along Y, by differences.

    ``∫_0^1 dx/z(Psi + eps Y)`` is evaluated by quadrature on the shooting strip
    state and the FE eigenfunction (``fegran.strip.stability``), with no WNL code: its
    derivative in eps must be ``-f_1/2`` (F260 at first order).
    """
    from scipy.integrate import quad

    from fegran.strip.stability import solve_stability

    a, _ = routes[0.030]
    st = shoot(L, 0.030, GROSS)
    Y = solve_stability(L, 0.030, GROSS, state=st, cells=400).Y_at
    num = lambda a: float(np.asarray(a).reshape(-1)[0])     # noqa: E731  (one-element arrays -> float)
    mass = lambda e: quad(lambda x: 1.0 / num(GROSS.z_of_psi(num(GROSS.psi(st.Z_at(x))) + e * num(Y(x)))),  # noqa: E731
                          0.0, 1.0, epsabs=1e-13, epsrel=1e-12, limit=200, points=[1e-3, 1e-2, 0.1])[0]
    h = 1e-3 * float(GROSS.psi(st.z0))
    d1 = (mass(h) - mass(-h)) / (2 * h)
    assert d1 == pytest.approx(-0.5 * a.f1_integral, rel=1e-5)


def test_chebyshev_weights_and_derivatives():
    x, D1, D2, w = cheb01(24)
    assert abs(w @ np.exp(x) - (math.e - 1)) < 1e-14
    assert np.max(np.abs(D2 @ np.sin(3 * x) + 9 * np.sin(3 * x))) < 1e-9


def test_galerkin_strip_and_eigenvalue_match_shooting():
    st = shoot(L, 0.030, GROSS)
    fg = FourierGalerkin(L, 0.030, GROSS, n_modes=0, n_x=96, n_theta=1)
    s = fg.solve_strip()
    assert abs(s.z[0, 0] - st.z0) < 1e-10 * st.z0
    assert abs(s.z[-1, 0] - st.z1) < 1e-10 * st.z1
    assert abs(s.lam - st.lam) < 1e-10 * st.lam
    sig_b, _ = fg.linear_mode()
    sig_a = sigma_min(L, 0.030, GROSS, method="shooting", state=st, rtol=1e-12)   # independent of collocation
    assert abs(sig_a - sig_b) < 1e-9 * abs(sig_a)


@pytest.mark.parametrize("f", [0.030, 0.034])
def test_fourier_galerkin_branch_gives_C(routes, f):
    """Derivation-free: the fitted k_c^2 - k^2 = C |A|^2 of the nonlinear branch."""
    a, b = routes[f]
    g = galerkin_check(L, f, GROSS, n_modes=4, n_x=96)
    assert abs(g.kc2 - b.kc**2) < 1e-9 * b.kc**2
    assert abs(g.C - a.C) < 1e-5 * abs(a.C), (g.C, a.C)
    assert g.psi_consistency < 1e-12
    # leading-order centre of mass (W14): Y_c = 2 A f_1/(pi^2 f) with a = phi_1(0) = 2 A
    assert abs(g.yc[0] / g.amplitudes[0] - 0.5 * a.yc_per_amplitude) < 1e-4 * a.yc_per_amplitude


@pytest.fixture(scope="module")
def branch_030():
    fg = FourierGalerkin(L, 0.030, GROSS, n_modes=6, n_x=64)
    psi0 = fg.solve_strip().Phi[0, 0]
    amps = psi0 * np.concatenate([np.geomspace(1e-3, 0.1, 5), np.linspace(0.15, 0.7, 12)])
    return fg.branch(amps)


def test_mt420_against_galerkin_branch(routes, branch_030):
    """|Y_c|/|Y_c|_MT420 -> 1 as eps -> 0; within 3 % up to eps = 0.02 at f = 0.030 (B > 0)."""
    a, _ = routes[0.030]
    assert a.B > 0
    eps = np.array([s.delta / a.delta_c - 1.0 for s in branch_030])
    yc = np.abs([s.yc for s in branch_030])
    ratio = yc / (a.yc_coefficient * np.sqrt(eps))
    assert np.all(eps > 0) and np.all(np.diff(eps) > 0)      # supercritical: Delta > Delta_c, no fold
    small = eps < 1e-4
    assert small.sum() >= 3 and np.all(np.abs(ratio[small] - 1) < 1e-3)
    assert np.all(np.abs(ratio[eps <= 0.02] - 1) < 0.03)
    assert eps.max() > 0.02


def test_subcritical_branch_folds(routes):
    """f = 0.034 (B < 0): the branch leaves at Delta < Delta_c and turns back at a fold."""
    a, _ = routes[0.034]
    assert a.B < 0
    fg = FourierGalerkin(L, 0.034, GROSS, n_modes=6, n_x=64)
    psi0 = fg.solve_strip().Phi[0, 0]
    br = fg.branch(psi0 * np.linspace(0.05, 1.3, 26))
    d = np.array([s.delta for s in br])
    assert d[0] < a.delta_c
    i = int(np.argmin(d))
    assert 0 < i < d.size - 1                      # a fold (minimum of Delta) inside the traced range
    assert d[i] < a.delta_c and d[-1] > d[i]


@pytest.mark.parametrize("f", [0.010, 0.020])
def test_sign_of_B_matches_branch_direction(f):
    r = wnl_coefficients(L, f, GROSS, "chebyshev")
    g = galerkin_check(L, f, GROSS, n_modes=4, n_x=64, n_points=5)
    side = np.sign(g.kc2 - g.kappa[0])            # + : branch at k < k_c (Delta > Delta_c)
    assert side == np.sign(r.B)
    assert abs(g.C - r.C) < 1e-4 * abs(r.C)


def test_zeros_of_B_inside_instability_interval():
    f1, f2 = instability_interval(L, GROSS, method="chebyshev")
    for fe in (f1, f2):     # ends (by collocation): the independent shooting sigma_min changes sign there
        s_lo, s_hi = (sigma_min(L, ff, GROSS, method="shooting", rtol=1e-12) for ff in (fe * (1 - 1e-3), fe * (1 + 1e-3)))
        assert s_lo * s_hi < 0
    cur = B_curve(L, GROSS, n=17, interval=(f1, f2))
    assert len(cur.zeros) >= 1
    for z0 in cur.zeros:
        assert f1 < z0 < f2
        lo = wnl_coefficients(L, z0 * (1 - 1e-4), GROSS, "ivp").B
        hi = wnl_coefficients(L, z0 * (1 + 1e-4), GROSS, "ivp").B
        assert lo * hi < 0, (z0, lo, hi)
    # the sub/supercritical intervals tile the instability interval
    iv = sorted(cur.supercritical + cur.subcritical)
    assert abs(iv[0][0] - f1) < 1e-14 and abs(iv[-1][1] - f2) < 1e-14
    assert all(abs(iv[i][1] - iv[i + 1][0]) < 1e-14 for i in range(len(iv) - 1))


def test_jr_routes_agree():
    jr = get_crs("jr")
    Ljr = jr.convert_L(L)
    a = wnl_coefficients(Ljr, 0.040, jr, "ivp")
    b = wnl_coefficients(Ljr, 0.040, jr, "chebyshev")
    assert abs(a.C - b.C) < 1e-6 * abs(a.C) and abs(a.kc - b.kc) < 1e-9 * a.kc


def test_cli_wnl_json(fegran_cmd):
    p = subprocess.run(fegran_cmd + ["wnl", "--L", "12500", "--f", "0.03", "--json", "--method", "chebyshev"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for k in ("C", "B", "kc", "delta_c", "bifurcation", "yc_coefficient"):
        assert k in d
    assert d["bifurcation"] in ("supercritical", "subcritical")
    assert (d["B"] > 0) == (d["bifurcation"] == "supercritical")
    # the CLI's route (b) against route (a) through the Python API, and Delta_c against docs/model.md's table
    a = wnl_coefficients(L, 0.03, GROSS, "ivp")
    assert d["yc_coefficient"] == pytest.approx(a.yc_coefficient, rel=1e-7)
    assert d["delta_c"] == pytest.approx(0.8412, rel=2e-4)


def test_cli_wnl_subcritical_null_and_stable_exit(fegran_cmd):
    p = subprocess.run(fegran_cmd + ["wnl", "--f", "0.034", "--json", "--method", "chebyshev"],
                       capture_output=True, text=True, timeout=120)
    d = json.loads(p.stdout)
    assert d["bifurcation"] == "subcritical" and d["yc_coefficient"] is None
    p = subprocess.run(fegran_cmd + ["wnl", "--f", "0.0378", "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "instability interval" in p.stderr
    assert "instability interval" in json_failure(p.stdout, 2)["error"]


def test_cli_wnl_curve(fegran_cmd, tmp_path):
    p = subprocess.run(fegran_cmd + ["wnl-curve", "--L", "12500", "--n", "9", "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert len(d["f"]) == len(d["B"]) == len(d["delta_c"]) == 9
    for k in ("supercritical", "subcritical", "zeros", "instability_interval", "png", "f_star"):
        assert k in d
    assert d["png"].endswith(".png") and (tmp_path / d["png"].split("/")[-1]).stat().st_size > 10000
    for s in d["f_star"]:
        assert abs(s["delta_c"] - 1.28) < 1e-8
