"""The strip state: shooting against docs/model.md's table, FE against shooting, FE convergence order."""
import math

import numpy as np
import pytest
from scipy.integrate import trapezoid

from fegran.constitutive.relations import get_crs
from fegran.base.errors import ParameterError
from fegran.strip.shooting import MassTable, check_f, f_max, shoot
from fegran.strip.fe import errors_against, solve_strip_fe

# docs/model.md, "Reference values with these CRs" (independent shooting, tolerances 1e-11)
TABLE = [  # L, f, z(0), z(1)
    (12500.0, 0.0378, 2.69556, 139.657),
    (12500.0, 0.034, 4.01332, 139.599),
    (12500.0, 0.030, 6.31544, 138.780),
]


@pytest.mark.parametrize("L,f,z0,z1", TABLE)
def test_shooting_matches_reference_table(L, f, z0, z1):
    s = shoot(L, f, get_crs("grossman"))
    # the table has 6 significant digits: 1e-4 relative is a real check, not a fit
    assert s.z0 == pytest.approx(z0, rel=1e-4)
    assert s.z1 == pytest.approx(z1, rel=1e-4)


@pytest.mark.parametrize("L,f,z0,z1", TABLE)
def test_fe_matches_reference_table(L, f, z0, z1):
    s = solve_strip_fe(L, f, get_crs("grossman"), cells=200, degree=2)
    assert s.method == "fe"
    assert s.z0 == pytest.approx(z0, rel=1e-4)
    assert s.z1 == pytest.approx(z1, rel=1e-4)


@pytest.mark.parametrize("name", ["grossman", "jr"])
def test_strip_state_identities(name):
    """Mass (F60) and the integrated equation (F40): F Z'(1) = L ∫Q = L lam H(Z(1))."""
    crs = get_crs(name)
    L = crs.convert_L(12500.0)
    s = shoot(L, 0.03, crs)
    x = np.linspace(0.0, 1.0, 20001)
    Z = s.Z_at(x)
    assert np.all(np.diff(Z) > 0)            # dense at the elastic wall x = 0
    assert trapezoid(1.0 / Z, x) == pytest.approx(0.03, rel=1e-7)
    assert trapezoid(crs.Q(Z), x) == pytest.approx(s.int_Q, rel=1e-7)
    fe = solve_strip_fe(L, 0.03, crs, cells=100, degree=2, initial=s)
    # v = 1 in the weak form: the discrete multiplier equals ∫Q/H(z(1)) exactly (same quadrature)
    assert fe.lam_h == pytest.approx(fe.lam, rel=1e-10)
    assert fe.lam == pytest.approx(s.lam, rel=1e-7)


def test_f_range_and_bad_parameters():
    crs = get_crs("grossman")
    fm = f_max(12500.0, crs)
    # f_max is the limit z(0) -> 1: a state just below it has z(0) close to 1
    assert 1.0 < shoot(12500.0, fm * (1 - 1e-6), crs).z0 < 1.01
    for f in (0.0, -0.01, fm, 1.2 * fm):
        with pytest.raises(ParameterError, match=r"f must be in \(0, f_max"):
            check_f(12500.0, f, crs)
    with pytest.raises(ParameterError, match="L must be > 0"):
        shoot(-1.0, 0.03, crs)
    with pytest.raises(ParameterError):
        solve_strip_fe(12500.0, 1.01 * fm, crs)


@pytest.mark.parametrize("name", ["grossman", "jr"])
def test_fe_from_simple_guess_converges_to_the_same_solution(name):
    crs = get_crs(name)
    L = crs.convert_L(12500.0)
    a = solve_strip_fe(L, 0.034, crs, cells=100, degree=2, initial="shooting")
    b = solve_strip_fe(L, 0.034, crs, cells=100, degree=2, initial="guess")
    assert len(b.newton_steps) > len(a.newton_steps)      # it really started far away
    np.testing.assert_allclose(b.Z, a.Z, rtol=1e-10)


def _orders(errors, cells):
    e = np.asarray(errors)
    return np.log(e[:-1] / e[1:]) / np.log(np.asarray(cells[1:]) / np.asarray(cells[:-1]))


@pytest.mark.parametrize("name", ["grossman", "jr"])
@pytest.mark.parametrize("degree,l2_band,z0_band", [(1, (1.85, 2.15), (1.85, 2.15)),
                                                      (2, (2.8, 3.2), (3.6, 4.4))])
def test_fe_convergence_order(name, degree, l2_band, z0_band):
    """L2 error of z_h against shooting falls like h^{p+1}; the nodal value z(0) like h^{2p}.

    (1D Galerkin nodes superconverge.)  The mesh grading is fixed, so halving
    every cell halves h.
    """
    crs = get_crs(name)
    L, f = crs.convert_L(12500.0), 0.034
    ref = shoot(L, f, crs)
    cells = [25, 50, 100, 200]
    errs = [errors_against(solve_strip_fe(L, f, crs, cells=c, degree=degree, initial=ref), ref) for c in cells]
    l2 = _orders([e["L2"] for e in errs], cells)
    z0 = _orders([e["z0"] for e in errs], cells)
    print(f"{name} P{degree}: L2 orders {np.round(l2, 3)}, z0 orders {np.round(z0, 3)}")
    # the asymptotic orders, on the two finest pairs
    assert l2_band[0] < l2[-1] < l2_band[1] and l2_band[0] < l2[-2] < l2_band[1]
    assert z0_band[0] < z0[-1] < z0_band[1]
    assert errs[-1]["L2"] < (1e-3 if degree == 1 else 1e-6)


def test_fe_state_evaluates_the_fe_function():
    crs = get_crs("grossman")
    s = solve_strip_fe(12500.0, 0.034, crs, cells=50, degree=2)
    ref = shoot(12500.0, 0.034, crs)
    x = np.array([0.0, 0.0137, 0.5, 1.0])
    # between nodes the P2 function is used, not a linear interpolation of its nodes
    np.testing.assert_allclose(s.Z_at(x), ref.Z_at(x), rtol=2e-5)
    assert math.isclose(s.Z_at(np.array([1.0]))[0], s.z1, rel_tol=1e-14)


@pytest.mark.parametrize("name", ["grossman", "jr"])
def test_shooting_continued_in_f_finds_the_root_from_scratch(name):
    """shoot(table=...) over a scan of (0, f_max) and a cluster of nearby f (as Brent's method asks for):
    the z0 of the search from scratch, to the round-off of the masses, in a fraction of the integrations."""
    crs = get_crs(name)
    L = crs.convert_L(1e5)
    fm = f_max(L, crs)
    fs = np.concatenate([fm * np.geomspace(1e-4, 0.999, 14), 0.4 * fm * (1 + np.array([0, 1e-3, -1e-6, 1e-9]))])
    table = MassTable(L, crs)
    from_scratch = 0
    x = np.linspace(0.0, 1.0, 11)
    for f in fs:
        fresh = MassTable(L, crs)              # empty: Brent's method on the whole bracket of z0, as shoot(L, f)
        ref = shoot(L, f, crs, table=fresh)
        from_scratch += fresh.integrations
        st = shoot(L, f, crs, table=table)
        assert st.z0 == pytest.approx(ref.z0, rel=1e-12), f
        assert st.z1 == pytest.approx(ref.z1, rel=1e-11) and st.int_Q == pytest.approx(ref.int_Q, rel=1e-11)
        assert np.allclose(st.Z_at(x), ref.Z_at(x), rtol=1e-11, atol=0)
    assert from_scratch >= 12 * len(fs) and table.integrations <= from_scratch / 2.5
    with pytest.raises(ValueError, match="mass table is for L"):
        shoot(2 * L, 0.5 * f_max(2 * L, crs), crs, table=table)
