"""Marginal stability (F130)-(F150): SLEPc against shooting, docs/model.md's table, the marginal curve."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fegran.constitutive.relations import get_crs
from pngcheck import LINE_BLUE, assert_png
from fegran.figures.base import marginal_curve_png
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.strip.stability import (delta_c_crossings, instability_interval, marginal_curve, robin_beta, sigma_min,
                              sigma_with_noise, solve_stability)
from fegran.strip.shooting import shoot
from fegran.strip.fe import solve_strip_fe

L_PAPER = 12500.0
# docs/model.md's table (independent shooting): f, sigma_min, Delta_c (None: stable)
TABLE = [(0.0378, 0.514, None), (0.034, -8.111, 1.1031), (0.030, -13.948, 0.8412)]


@pytest.mark.parametrize("f,sigma,delta_c", TABLE)
def test_reference_table(f, sigma, delta_c):
    r = solve_stability(L_PAPER, f, get_crs("grossman"))
    assert r.sigma_min == pytest.approx(sigma, abs=1e-3)        # the table's 3 decimals
    if delta_c is None:
        assert not r.unstable and r.kc is None and r.delta_c is None
    else:
        assert r.unstable
        assert r.delta_c == pytest.approx(delta_c, rel=1e-3)
        # k_c against the independent Pruefer shooting (not its definition sqrt(-sigma_min))
        assert r.kc == pytest.approx(math.sqrt(-sigma_min(L_PAPER, f, get_crs("grossman"), method="shooting")),
                                     rel=1e-7)


@pytest.mark.parametrize("name,f", [("grossman", 0.034), ("grossman", 0.0378), ("jr", 0.05)])
def test_slepc_against_shooting(name, f):
    """The FE error is what the mesh predicts: |sigma_200 - sigma_shoot| <= 2 |sigma_100 - sigma_200|.

    (For an error ~ h^q, q >= 1, the difference of two meshes bounds the
    finer one's error.)  Both computations linearise about the same shooting
    strip state.
    """
    crs = get_crs(name)
    L = crs.convert_L(L_PAPER)
    s = shoot(L, f, crs)
    ref = sigma_min(L, f, crs, state=s, method="shooting", rtol=1e-12)
    s100 = solve_stability(L, f, crs, state=s, cells=100).sigma_min
    s200 = solve_stability(L, f, crs, state=s, cells=200).sigma_min
    assert abs(s200 - ref) <= 2 * abs(s100 - s200) + 1e-10
    assert abs(s200 - ref) < 1e-6 * max(1.0, abs(ref))


def test_eigenfunction_is_the_lowest_mode_and_matches_the_ivp():
    """Y(0) = 1 (F140 normalisation), no zero on [0, 1], and Y agrees with the IVP
    phi'' = (L Q_Psi - sigma) phi, phi(0) = 1, phi'(0) = 0 integrated at the shooting sigma."""
    crs = get_crs("grossman")
    s = shoot(L_PAPER, 0.034, crs)
    r = solve_stability(L_PAPER, 0.034, crs, state=s)
    sig = sigma_min(L_PAPER, 0.034, crs, state=s, method="shooting", rtol=1e-12)

    def rhs(x, y):
        return [y[1], (L_PAPER * float(crs.Q_psi(s.Z_at(x))) - sig) * y[0]]

    x = np.linspace(0.0, 1.0, 41)
    ivp = solve_ivp(rhs, (0.0, 1.0), [1.0, 0.0], t_eval=x, rtol=1e-11, atol=1e-12, method="DOP853")
    Y = r.Y_at(x)
    assert Y[0] == pytest.approx(1.0, abs=1e-14)
    assert np.all(Y > 0)
    np.testing.assert_allclose(Y, ivp.y[0], rtol=1e-5, atol=1e-6 * np.max(np.abs(Y)))
    # the IVP solution meets the Robin condition (F150) at x = 1
    assert ivp.y[1, -1] == pytest.approx(robin_beta(s) * ivp.y[0, -1], rel=1e-6)
    # higher modes: sorted, and the second one has a larger eigenvalue
    assert np.all(np.diff(r.sigma) > 0)


def test_fe_state_and_shooting_state_give_the_same_spectrum():
    crs = get_crs("grossman")
    fe = solve_strip_fe(L_PAPER, 0.030, crs, cells=200, degree=2)
    a = solve_stability(L_PAPER, 0.030, crs, state=fe, cells=200).sigma_min
    b = solve_stability(L_PAPER, 0.030, crs, cells=200).sigma_min
    assert a == pytest.approx(b, abs=1e-6)


def test_instability_interval_brackets_sign_changes_of_the_shooting_sigma():
    """f1, f2 by FE root-finding; checked by the independent shooting sigma just outside/inside."""
    crs = get_crs("grossman")
    f1, f2 = instability_interval(L_PAPER, crs)
    assert 0 < f1 < 0.030 < 0.034 < f2 < 0.0378          # docs/model.md: f2 ~ 0.037, 0.0378 stable
    for fb, d in ((f1, 1e-2), (f2, 1e-3)):
        below = sigma_min(L_PAPER, fb * (1 - d), crs, method="shooting", rtol=1e-12)
        above = sigma_min(L_PAPER, fb * (1 + d), crs, method="shooting", rtol=1e-12)
        assert below * above < 0
    assert sigma_min(L_PAPER, f2 * (1 + 1e-3), crs, method="shooting", rtol=1e-12) > 0


@pytest.mark.parametrize("name,f", [("grossman", 0.030), ("grossman", 0.0378), ("jr", 0.05)])
def test_the_three_methods_agree(name, f):
    """FE (P2, 400 cells), Chebyshev collocation and Pruefer shooting: three discretisations, one number."""
    crs = get_crs(name)
    L = crs.convert_L(L_PAPER)
    ref = sigma_min(L, f, crs, method="shooting", rtol=1e-12)
    assert sigma_min(L, f, crs, method="chebyshev") == pytest.approx(ref, rel=1e-8, abs=1e-9)
    assert sigma_min(L, f, crs, method="fe", cells=400) == pytest.approx(ref, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("method", ["fe", "chebyshev", "shooting"])
def test_one_error_contract(method):
    """Every method: f outside (0, f_max) and an unknown method are ParameterErrors (CLI exit 2), never NaN."""
    crs = get_crs("grossman")
    for f in (0.0, -0.01, 0.9, float("nan")):
        with pytest.raises(ParameterError):
            sigma_min(L_PAPER, f, crs, method=method)
    with pytest.raises(ParameterError):
        sigma_min(-1.0, 0.03, crs, method=method)
    with pytest.raises(ParameterError):
        instability_interval(L_PAPER, crs, method="finite-volume")
    assert issubclass(ConvergenceError, Exception)


def test_f_star_is_method_independent():
    """The one f* finder (Delta_c(f*) = 1.28) on FE and on collocation sigma: the same two area fractions
    (docs/wnl.md's f* = 0.023152 and 0.034636), and Delta_c there is 1.28 by the independent shooting."""
    crs = get_crs("grossman")
    iv = instability_interval(L_PAPER, crs, method="chebyshev")
    f_ch = delta_c_crossings(L_PAPER, 1.28, crs, method="chebyshev", interval=iv)
    f_fe = delta_c_crossings(L_PAPER, 1.28, crs, method="fe", interval=iv, cells=400)
    assert len(f_ch) == len(f_fe) == 2
    np.testing.assert_allclose(f_fe, f_ch, rtol=1e-6)
    np.testing.assert_allclose(f_ch, [0.023152, 0.034636], atol=1e-6)
    for fs in f_ch:
        sig = sigma_min(L_PAPER, fs, crs, method="shooting", rtol=1e-12)
        assert math.pi / math.sqrt(-sig) == pytest.approx(1.28, rel=1e-8)


def test_no_instability_at_small_L():
    """Below a critical L the strip is stable for every f: no interval, empty curve."""
    crs = get_crs("grossman")
    mc = marginal_curve(10.0, crs, n=5, n_scan=12)
    assert mc.f1 is None and mc.f2 is None and len(mc.f) == 0
    # it is stable, not unresolved: sigma_min is clearly positive everywhere on a grid
    fm = mc.f_max
    assert all(solve_stability(10.0, f, crs).sigma_min > 1e-3 for f in (0.2 * fm, 0.5 * fm, 0.8 * fm))


def test_marginal_curve_and_png(tmp_path):
    crs = get_crs("grossman")
    f1, f2 = 0.0003335, 0.03725                 # any interval inside: the curve is evaluated at interior points
    mc = marginal_curve(L_PAPER, crs, n=6, interval=(f1, f2))
    assert len(mc.f) == 6 and np.all(np.diff(mc.f) > 0) and f1 < mc.f[0] and mc.f[-1] < f2
    for f, dc in zip(mc.f[[1, 3]], mc.delta_c[[1, 3]]):
        assert dc == pytest.approx(solve_stability(L_PAPER, f, crs).delta_c, rel=1e-12)
    png = marginal_curve_png(mc, tmp_path / "mc.png")
    assert png.exists() and png.stat().st_size > 10_000
    assert_png(png, colours=[LINE_BLUE])                    # the Delta_c(f) curve is drawn


def test_bordered_newton_converges_where_the_z_block_is_singular():
    """At f2 the k = 0 operator of (F130)-(F150) has a zero eigenvalue.  It is the z-block of the
    strip Newton system (in psi variables), so that block is singular there; the bordered
    system (with the mass row) is not, and Newton still converges quadratically."""
    import scipy.linalg
    import scipy.sparse
    import dolfinx.fem.petsc
    from fegran.strip.fe import _solver

    crs = get_crs("grossman")
    f2 = brentq(lambda f: solve_stability(L_PAPER, f, crs).sigma_min, 0.0370, 0.0375, xtol=1e-13)
    s = solve_strip_fe(L_PAPER, f2, crs, cells=50, degree=2)
    assert s.newton_steps[-1] < 1e-11 and len(s.newton_steps) <= 4
    S = _solver(crs, 50, 2, 3.0)
    S._A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(S._A, S.J)
    S._A.assemble()
    ai, aj, av = S._A.getValuesCSR()
    sv = scipy.linalg.svdvals(scipy.sparse.csr_matrix((av, aj, ai)).toarray())
    assert sv[-1] / sv[0] < 1e-8                         # singular to round-off at f2 ...
    s_mid = solve_strip_fe(L_PAPER, 0.030, crs, cells=50, degree=2)
    S._A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(S._A, S.J)
    S._A.assemble()
    ai, aj, av = S._A.getValuesCSR()
    sv = scipy.linalg.svdvals(scipy.sparse.csr_matrix((av, aj, ai)).toarray())
    assert sv[-1] / sv[0] > 1e-6 and s_mid.newton_steps[-1] < 1e-11   # ... and regular inside


@pytest.mark.parametrize("name,method", [("grossman", "fe"), ("grossman", "chebyshev"), ("grossman", "shooting"),
                                         ("jr", "chebyshev")])
def test_sweep_continues_the_strip_states_without_changing_sigma(name, method):
    """sigma_min with a StripSweep (every strip state continued from the ones solved before at this L)
    against sigma_min from scratch, on a scan and a cluster of nearby f as a root search asks for."""
    from fegran.strip.shooting import f_max
    from fegran.strip.sweep import StripSweep

    crs = get_crs(name)
    L = crs.convert_L(L_PAPER)
    fm = f_max(L, crs)
    sweep = StripSweep(L, crs)
    for f in fm * np.array([0.9, 0.5, 0.05, 0.6, 0.6 * (1 + 1e-7)]):
        s, noise = sigma_with_noise(L, f, crs, method, sweep=sweep)
        ref = sigma_with_noise(L, f, crs, method)[0]
        assert abs(s - ref) <= 1e-9 * abs(ref) + noise, (f, s, ref, noise)   # below the round-off floor
        assert sigma_min(L, f, crs, method, sweep=sweep) == s             # remembered, not recomputed
    with pytest.raises(ValueError, match="this sweep is for L"):
        sigma_min(2 * L, 0.5 * f_max(2 * L, crs), crs, method, sweep=sweep)
