"""Constitutive relations: derivatives, dilute limits, the derivation of F, Q, H and L, psi(z).

Every check compares fegran's numbers with an independent computation written
here: finite differences, the physical CRs kappa(n, T, d), I(n, T, d), p(n, T)
of docs/model.md written out in the test, or 2D Chapman-Enskog values.
"""
import math

import numpy as np
import pytest

from fegran.constitutive.relations import (A_GROSSMAN, GAMMA_PAPER, NU_C, L_from_physical, L_paper_to_jr,
                                 get_crs)

SETS = ["grossman", "jr"]
Z = np.array([1.02, 1.3, 2.0, 4.0, 11.0, 140.0, 3.0e3])


# ---------------------------------------------------------------------------
# derivatives against finite differences
# ---------------------------------------------------------------------------
def _fd1(fun, z, h):
    """Fourth-order central difference."""
    return (-fun(z + 2 * h) + 8 * fun(z + h) - 8 * fun(z - h) + fun(z - 2 * h)) / (12 * h)


@pytest.mark.parametrize("name", SETS)
@pytest.mark.parametrize("g", "tFQH")
def test_derivatives_against_finite_differences(name, g):
    crs = get_crs(name)
    d = crs.derivatives(Z, 3)
    h = 1e-3 * (Z - 0.99)                          # stays inside z > 1 near close packing
    val = lambda z: getattr(crs, g)(z)             # noqa: E731
    d1 = lambda z: crs.derivatives(z, 1)[g + "_z1"]  # noqa: E731
    d2 = lambda z: crs.derivatives(z, 2)[g + "_z2"]  # noqa: E731
    np.testing.assert_allclose(d[g], val(Z), rtol=1e-14)
    np.testing.assert_allclose(d[g + "_z1"], _fd1(val, Z, h), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(d[g + "_z2"], _fd1(d1, Z, h), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(d[g + "_z3"], _fd1(d2, Z, h), rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("name", SETS)
def test_psi_derivatives_against_finite_differences_in_psi(name):
    """``(.)_Psi = F^{-1} d/dz`` is d/dpsi: difference Q, H along psi through z_of_psi."""
    crs = get_crs(name)
    z = np.array([1.5, 4.0, 40.0])
    ps = crs.psi(z)
    pd = crs.psi_derivatives(z)
    h = 1e-4 * ps
    for g in "QH":
        fun = lambda p: getattr(crs, g)(crs.z_of_psi(p))  # noqa: E731
        np.testing.assert_allclose(pd[g + "_psi1"], _fd1(fun, ps, h), rtol=1e-6)
        f1 = lambda p: crs.psi_derivatives(crs.z_of_psi(p))[g + "_psi1"]  # noqa: E731
        np.testing.assert_allclose(pd[g + "_psi2"], _fd1(f1, ps, h), rtol=1e-5)


# ---------------------------------------------------------------------------
# the physical CRs of docs/model.md, written here in terms of n, T, d
# ---------------------------------------------------------------------------
D = 1.0                                   # grain diameter (the test's unit of length)
N_C = 2.0 / (math.sqrt(3.0) * D**2)       # hexagonal close packing
ONE_MINUS_R2 = 1e-3


def grossman_physical(n, T, a=A_GROSSMAN, gamma=GAMMA_PAPER):
    """(p, kappa, I) of Grossman, Zhou & Ben-Naim, docs/model.md."""
    p = n * T * (N_C + n) / (N_C - n)
    ell = (N_C - n) / (math.sqrt(8.0) * n * D * (N_C - a * n))
    kappa = n * ell * np.sqrt(T)
    I = ONE_MINUS_R2 * n * T**1.5 / (gamma * ell)
    return p, kappa, I


def jr_physical(n, T):
    """(p, kappa, I) of Jenkins & Richman in the 2D forms of docs/model.md (nu = pi n d^2/4)."""
    nu = math.pi * n * D**2 / 4.0
    G = nu * (1 - 7 * nu / 16) / (1 - nu) ** 2
    p = n * T * (1 + 2 * G)
    kappa = 2 * G / math.sqrt(math.pi) * n * D * np.sqrt(T) * (1 + 9 * math.pi / 16 * (1 + 2 / (3 * G)) ** 2)
    I = 4 / math.sqrt(math.pi) * ONE_MINUS_R2 * G * n * T**1.5 / D
    return p, kappa, I


PHYSICAL = {"grossman": grossman_physical, "jr": jr_physical}


def test_jr_dilute_limits_are_2d_chapman_enskog():
    """kappa -> 2 T^{1/2}/(sqrt(pi) d) and I -> sqrt(pi)(1-r^2) n^2 d T^{3/2}, error O(nu)."""
    T = 2.7
    devs = []
    for nd2 in (1e-4, 1e-5, 1e-6):
        n = nd2 / D**2
        _, kappa, I = jr_physical(n, T)
        kappa0 = 2 * math.sqrt(T) / (math.sqrt(math.pi) * D)
        I0 = math.sqrt(math.pi) * ONE_MINUS_R2 * n**2 * D * T**1.5
        devs.append((abs(kappa / kappa0 - 1), abs(I / I0 - 1)))
    devs = np.array(devs)
    assert np.all(devs[-1] < 1e-5)
    # the deviation is O(nu): a tenfold smaller density gives a tenfold smaller deviation
    np.testing.assert_allclose(devs[:-1] / devs[1:], 10.0, rtol=0.05)


def test_grossman_dilute_forms_and_conversion_of_L():
    """Grossman: kappa -> T^{1/2}/(sqrt(8) d), I -> sqrt(8)(1-r^2) n^2 d T^{3/2}/gamma.

    Same forms as Chapman-Enskog; the ratio of (I/kappa) of the two sets in the
    dilute limit is what converts the paper's L: L_JR/L = pi gamma/16.
    """
    T, n = 1.3, 1e-7 / D**2
    _, kG, IG = grossman_physical(n, T)
    _, kJ, IJ = jr_physical(n, T)
    np.testing.assert_allclose(kG, math.sqrt(T) / (math.sqrt(8) * D), rtol=1e-6)
    np.testing.assert_allclose(IG, math.sqrt(8) * ONE_MINUS_R2 * n**2 * D * T**1.5 / GAMMA_PAPER, rtol=1e-6)
    ratio = (IJ / kJ) / (IG / kG)
    np.testing.assert_allclose(ratio, math.pi * GAMMA_PAPER / 16, rtol=1e-6)
    np.testing.assert_allclose(L_paper_to_jr(12500.0) / 12500.0, math.pi * GAMMA_PAPER / 16, rtol=1e-14)
    assert get_crs("jr").convert_L(12500.0) == L_paper_to_jr(12500.0)
    assert get_crs("grossman").convert_L(12500.0) == 12500.0


@pytest.mark.parametrize("name", SETS)
def test_F_Q_H_and_L_follow_from_the_physical_crs(name):
    """(energy2) from p = const, div(kappa grad T) = I, scaled by L_x (docs/model.md).

    At constant p, T = T0 t(z).  In x = X/L_x, div(kappa T0 t' grad z) = L_x^2 I;
    fegran writes div(F grad z) = L_crs Q.  So, with n = n_c/z:
    p(n, t) is constant, kappa t' / F is constant, L_x^2 I / (L_crs Q) is the
    same constant, and the wall flux n T^{1/2} / H is constant (absorbed in lam).
    """
    crs = get_crs(name)
    Lx_over_d = 300.0
    L_crs = crs.convert_L(L_from_physical(Lx_over_d, ONE_MINUS_R2))
    z = np.geomspace(1.05, 5e3, 25)
    n = N_C / z
    t, F, Q, H = crs.formulas(z, np.sqrt)
    tp = crs.derivatives(z, 1)["t_z1"]
    p, kappa, I = PHYSICAL[name](n, t)
    c_p = p / p[0]
    c_k = kappa * tp / F
    c_i = (Lx_over_d * D) ** 2 * I / (L_crs * Q)
    c_h = n * np.sqrt(t) / H
    np.testing.assert_allclose(c_p, 1.0, rtol=1e-12)
    np.testing.assert_allclose(c_k / c_k[0], 1.0, rtol=1e-12)
    np.testing.assert_allclose(c_i / c_k, 1.0, rtol=1e-12)
    np.testing.assert_allclose(c_h / c_h[0], 1.0, rtol=1e-12)


@pytest.mark.parametrize("name", SETS)
def test_dilute_limits_of_F_Q_H(name):
    """Both sets are normalised to F -> z^{1/2}, Q -> z^{-1/2}, H -> z^{-1/2} (module docstring)."""
    crs = get_crs(name)
    z = np.array([1e6, 1e8])
    np.testing.assert_allclose(crs.F(z) / np.sqrt(z), 1.0, rtol=1e-5)
    np.testing.assert_allclose(crs.Q(z) * np.sqrt(z), 1.0, rtol=1e-5)
    np.testing.assert_allclose(crs.H(z) * np.sqrt(z), 1.0, rtol=1e-5)


# ---------------------------------------------------------------------------
# psi = int_1^z F and its inverse
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", SETS)
def test_psi_round_trip_from_close_packing_to_dilute(name):
    crs = get_crs(name)
    z = 1.0 + np.geomspace(1e-12, 1e6, 181)
    back = crs.z_of_psi(crs.psi(z))
    # relative accuracy in z - 1 (what matters near close packing) and in z
    np.testing.assert_allclose(back - 1.0, z - 1.0, rtol=1e-9)
    np.testing.assert_allclose(back, z, rtol=1e-12)


@pytest.mark.parametrize("name", SETS)
def test_psi_is_the_antiderivative_of_F(name):
    crs = get_crs(name)
    z = np.array([1.001, 1.4, 3.0, 30.0, 1e4])
    h = 1e-4 * (z - 1.0)
    np.testing.assert_allclose(_fd1(crs.psi, z, h), crs.F(z), rtol=1e-8)
    # and psi(1) = 0, so psi(z) - psi(1 + 1e-12) -> integral from close packing
    assert crs.psi(np.array([1.0]))[0] == 0.0


def test_grossman_a_is_a_parameter_and_validated():
    assert get_crs("grossman", 0.2).a == 0.2
    assert get_crs("grossman", 0.2).F(3.0) != get_crs("grossman").F(3.0)
    with pytest.raises(ValueError):
        get_crs("grossman", 1.0)
    np.testing.assert_allclose(NU_C, math.pi / (2 * math.sqrt(3)), rtol=1e-15)
