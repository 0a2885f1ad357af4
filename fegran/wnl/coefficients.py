r"""Weakly nonlinear analysis of the symmetry-breaking bifurcation of the strip state.

Derivation: ``docs/wnl.md`` (equation labels ``W1``... there; the paper's
labels in brackets).  At fixed ``(L, f)`` with ``k = pi/Delta`` near the
critical ``k_c`` and the paper's amplitude convention

.. math::  \psi = \Psi(x) + [A\,Y(x) e^{iky} + c.c.] + \phi_0(x) + [\phi_2(x) e^{2iky} + c.c.] + O(A^3),
           \qquad Y(0) = 1                                                       \qquad (W1)

the solvability condition of the ``e^{iky}`` equation at ``O(A^3)`` gives
``k_c^2 - k^2 = C |A|^2`` (F400) with

.. math::
   C\int_0^1 Y^2 dx = \mathcal{L}\int_0^1\Big[Q_{\Psi\Psi} Y^2(\phi_0+\phi_2) + \tfrac12 Q_{\Psi\Psi\Psi} Y^4\Big]dx
   - \mathcal{L}\,Y(1)^2\Big[\lambda(H_{\Psi\Psi}(\phi_0+\phi_2) + \tfrac12 H_{\Psi\Psi\Psi}Y^2) + \mu_2 H_\Psi\Big]_{x=1}
   \qquad (W12)

where ``phi_0`` solves (F200) with ``phi_0'(0) = 0`` and the mass condition
(F260), ``phi_2`` solves (F220) with (F230), (F250), and
``mu_2 = [∫(Q_Psi phi_0 + Q_PsiPsi Y^2) dx - lam (H_Psi phi_0 + H_PsiPsi Y^2)(1)]/H(1)``
is the second-order change of the multiplier ``lam`` (W9).  The centre of mass
(cmass) is ``Y_c = 2 A f_1/(pi^2 f) + O(A^3)`` with ``f_1 = 2∫ Y Z^{-2} F^{-1} dx``
(W14), which gives (MT420) with ``B = C f^2/(2 k_c^2 f_1^2)``.  ``C > 0``
(``B > 0``): supercritical.

Two independent numerical routes:

* ``method="ivp"`` (the paper's): the critical ``sigma_min`` by Pruefer-angle
  shooting (``fegran.strip.stability.sigma_min(method="shooting")``; the Sturm
  count makes it the *lowest* eigenvalue), then one DOP853
  integration (rtol 1e-12) of the strip ODE together with the fundamental
  solutions ``Y_0 = Y, Y_1`` (F370, F380), the homogeneous and particular
  solutions for ``phi_0`` and ``phi_2`` and all the integrals as quadrature
  states; ``phi_0`` from (F260), ``phi_2`` from (F250), ``C`` from the
  Wronskian form (F350)/(F360).
* ``method="chebyshev"``: Chebyshev collocation of the same boundary-value
  problems on [0, 1] (strip by Newton, :mod:`fegran.strip.fourier`), the
  eigenproblem by elimination of boundary values, ``(phi_0, mu_2)`` from one
  bordered system (the multiplier formulation of (F40), mass row (F260)),
  ``phi_2`` from its Robin problem, and ``C`` from the discrete Fredholm
  alternative: the left null vector of the singular collocation matrix at
  ``k_c`` applied to the ``O(A^3)`` right-hand side.

A third, derivation-free check is the Fourier-Galerkin branch of the full
nonlinear problem (:mod:`fegran.strip.fourier`, :func:`galerkin_check`).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import List, Optional, Tuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.strip.fourier import N_X_DEFAULT, FourierGalerkin, chebyshev_eigen, fit_bifurcation
from fegran.strip.stability import instability_interval, sigma_min
from fegran.strip.shooting import check_f, shoot
from fegran.strip.sweep import StripSweep

RTOL = 1e-12
ATOL = 1e-15


@dataclass
class WNLResult:
    """Coefficients of the amplitude equation ``k_c^2 - k^2 = C |A|^2`` at one (L, f)."""

    L: float
    f: float
    crs: str
    method: str
    sigma_min: float          #: lowest eigenvalue of -phi'' + L Q_Psi phi (F130-F150)
    kc: float                 #: k_c = (-sigma_min)^(1/2)
    delta_c: float            #: Delta_c = pi/k_c
    C: float                  #: (F400), paper's amplitude A (W1)
    B: float                  #: C f^2/(2 k_c^2 f_1^2) (MT420)
    f1_integral: float        #: f_1 = 2 ∫ Y Z^-2 F^-1 dx (W14)
    yc_per_amplitude: float   #: Y_c/A = 2 f_1/(pi^2 f) at leading order (W14)
    yc_coefficient: Optional[float]   #: 2/(pi^2 B^(1/2)) when B > 0, else None (MT420)
    bifurcation: str          #: "supercritical" (C > 0) or "subcritical" (C < 0)
    lam: float                #: lam = ∫Q/H(Z(1))
    mu2: float                #: second-order change of lam per ``|A|^2`` (W9)
    phi0_at_0: float          #: phi_0(0) per ``|A|^2``
    phi2_at_0: float          #: phi_2(0) per ``|A|^2``
    Y_at_1: float             #: Y(1)
    int_Y2: float             #: ∫ Y^2 dx
    check: float              #: route check: Robin residual of Y (ivp) / null-space ratio (chebyshev)
    seconds: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def _finish(L, f, crs, method, sigma, C, f1, lam, mu2, p00, p20, Y1, SYY, check, t0) -> WNLResult:
    kc = math.sqrt(-sigma)
    B = C * f * f / (2.0 * kc * kc * f1 * f1)
    return WNLResult(L=L, f=f, crs=crs.name, method=method, sigma_min=sigma, kc=kc, delta_c=math.pi / kc,
                     C=C, B=B, f1_integral=f1, yc_per_amplitude=2.0 * f1 / (math.pi**2 * f),
                     yc_coefficient=(2.0 / (math.pi**2 * math.sqrt(B)) if B > 0 else None),
                     bifurcation="supercritical" if C > 0 else "subcritical", lam=lam, mu2=mu2,
                     phi0_at_0=p00, phi2_at_0=p20, Y_at_1=Y1, int_Y2=SYY, check=check,
                     seconds=time.perf_counter() - t0)


def _stable_error(L, f, crs, sigma):
    return ParameterError("f", f, f"inside the instability interval of L = {L:g} ({crs.name} CRs): "
                          f"the strip is linearly stable here (sigma_min = {sigma:.6g} >= 0)")


# ---------------------------------------------------------------------------
# Route (a): initial-value problems and quadrature (the paper's Appendix)
# ---------------------------------------------------------------------------


def _wnl_ivp(L: float, f: float, crs: CRSet, sweep: Optional[StripSweep] = None) -> WNLResult:
    """Route (a): (W7) by Pruefer shooting, then (W8)-(W16) from one initial-value integration.

    ``phi_0 = p_0 + c_0 w_0`` (W8) with ``c_0`` from the mass condition (W10)
    [F260]; ``phi_2 = p_2 + c_2 v`` (W11) with ``c_2`` from its Robin condition
    [F250]; ``mu2`` from (W12); ``C`` from (F350)/(F360) with the computed
    second fundamental solution ``Y_1`` (F380).
    """
    t0 = time.perf_counter()
    st = sweep.shoot(f) if sweep is not None else shoot(L, f, crs)
    sigma = sigma_min(L, f, crs, method="shooting", state=st, rtol=RTOL)
    if sigma >= 0:
        raise _stable_error(L, f, crs, sigma)
    kc2 = -sigma

    def rhs(x, s):
        z, w, Y, Yp, Y1, Y1p, w0, w0p, p0, p0p, v, vp, p2, p2p = s[:14]
        _, F, Q, _ = crs.formulas(z, np.sqrt)
        d = crs.psi_derivatives(z)
        Q1, Q2, Q3, Fp = float(d["Q_psi1"]), float(d["Q_psi2"]), float(d["Q_psi3"]), float(d["F_psi1"])
        V = L * Q1
        Y2 = Y * Y
        zzF = 1.0 / (z * z * F)
        G2 = 1.0 / (z**3 * F * F) + Fp / (2.0 * z * z * F * F)     # (1/z)_PsiPsi / 2   (F260)
        return [w / F, L * Q,
                Yp, (V + kc2) * Y,                                  # Y = Y_0   (F130, F370)
                Y1p, (V + kc2) * Y1,                                # Y_1       (F130, F380)
                w0p, V * w0,                                        # homogeneous (F200)
                p0p, V * p0 + L * Q2 * Y2,                          # particular  (F200)
                vp, (V + 4 * kc2) * v,                              # homogeneous (F220)
                p2p, (V + 4 * kc2) * p2 + 0.5 * L * Q2 * Y2,        # particular  (F220)
                Y2, Y * zzF, 2.0 * G2 * Y2, w0 * zzF, p0 * zzF,
                Q2 * Y2 * p0, Q2 * Y2 * w0, Q2 * Y2 * p2, Q2 * Y2 * v, 0.5 * Q3 * Y2 * Y2,
                Q1 * p0, Q1 * w0, Q2 * Y2]

    y0 = [st.z0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] + [0.0] * 13
    sol = solve_ivp(rhs, (0.0, 1.0), y0, method="DOP853", rtol=RTOL, atol=ATOL)
    if sol.status != 0:
        raise ConvergenceError(f"WNL initial-value integration failed: {sol.message}")
    (z1, w1, Y, Yp, Y1, Y1p, w0, w0p, p0, p0p, v, vp, p2, p2p,
     SYY, I1, Mrhs, Mw0, Mp0, JQp0, JQw0, JQp2, JQv, JQ3, KQp0, KQw0, KQYY) = sol.y[:, -1]
    H1d = crs.psi_derivatives(z1)
    H, Hp1, Hp2, Hp3 = float(crs.H(z1)), float(H1d["H_psi1"]), float(H1d["H_psi2"]), float(H1d["H_psi3"])
    lam = (w1 / L) / H                                   # lam = ∫Q dx / H(Z(1))
    beta = L * lam * Hp1                                 # Robin coefficient (F150); paper's a = -beta
    # phi_0 = p0 + c0 w0 with the mass condition (F260)
    c0 = (Mrhs - Mp0) / Mw0
    phi0_1 = p0 + c0 * w0
    # phi_2 = p2 + c2 v with the Robin condition (F250)
    c2 = (0.5 * L * lam * Hp2 * Y * Y + beta * p2 - p2p) / (vp - beta * v)
    phi2_1 = p2 + c2 * v
    mu2 = ((KQp0 + c0 * KQw0) + KQYY - lam * (Hp1 * phi0_1 + Hp2 * Y * Y)) / H       # (W9)
    # (F360): g = [Y_1'(1) - beta Y_1(1)] ∫ Y_0 f dx, f = (k^2 - k_c^2) Y + L(...)
    g = L * (lam * Hp2 * Y * (phi0_1 + phi2_1) + 0.5 * lam * Hp3 * Y**3 + mu2 * Hp1 * Y)
    Jf = L * (JQp0 + c0 * JQw0 + JQp2 + c2 * JQv + JQ3)
    W = Y1p - beta * Y1
    C = (Jf - g / W) / SYY
    robin = (Yp - beta * Y) / max(1.0, abs(Yp))
    return _finish(L, f, crs, "ivp", sigma, C, 2.0 * I1, lam, mu2, c0, c2, Y, SYY, robin, t0)


# ---------------------------------------------------------------------------
# Route (b): Chebyshev collocation, bordered systems, discrete Fredholm adjoint
# ---------------------------------------------------------------------------


def _wnl_chebyshev(L: float, f: float, crs: CRSet, n_x: int = N_X_DEFAULT,
                   sweep: Optional[StripSweep] = None) -> WNLResult:
    """Route (b): collocation of (W7)-(W14) as boundary-value problems.

    ``(phi_0, mu2)`` from one bordered system: (W8) at the interior nodes,
    ``phi_0'(0) = 0``, (W9) as the x = 1 row and the mass condition (W10) as
    the border row.  ``C`` from the discrete Fredholm alternative of (W13),
    (W14): ``l^T M = 0`` for the singular collocation matrix ``M`` at ``k_c``.
    """
    t0 = time.perf_counter()
    fg = sweep.collocation(f, n_x) if sweep is not None else FourierGalerkin(L, f, crs, n_modes=0, n_x=n_x, n_theta=1)
    strip = fg.solve_strip()
    x, D1, D2, wq = fg.x, fg.D1, fg.D2, fg.w
    n = x.size - 1
    Z = strip.z[:, 0]
    lam = strip.lam
    _, F, Q, H = crs.formulas(Z, np.sqrt)
    d = crs.psi_derivatives(Z)
    Q1, Q2, Q3, Fp = d["Q_psi1"], d["Q_psi2"], d["Q_psi3"], d["F_psi1"]
    H1, H2, H3, Hb = d["H_psi1"][-1], d["H_psi2"][-1], d["H_psi3"][-1], H[-1]
    V = L * Q1
    beta = L * lam * H1
    sigma, Y = chebyshev_eigen(D1, D2, V, beta)
    if sigma >= 0:
        raise _stable_error(L, f, crs, sigma)
    kc2 = -sigma
    I = np.eye(n + 1)
    zzF = 1.0 / (Z * Z * F)
    G2 = 1.0 / (Z**3 * F * F) + Fp / (2.0 * Z * Z * F * F)

    # (phi_0, mu_2): multiplier form of (F200), (F230), (F40) at O(A^2), mass row (F260)
    A0 = np.zeros((n + 2, n + 2))
    r0 = np.zeros(n + 2)
    A0[:n + 1, :n + 1] = D2 - np.diag(V)
    r0[:n + 1] = L * Q2 * Y * Y
    A0[0, :] = 0.0
    A0[0, :n + 1] = D1[0]
    r0[0] = 0.0
    A0[n, :] = 0.0
    A0[n, :n + 1] = D1[n]
    A0[n, n] -= beta
    A0[n, n + 1] = -L * Hb
    r0[n] = L * lam * H2 * Y[n] ** 2
    A0[n + 1, :n + 1] = wq * zzF
    r0[n + 1] = 2.0 * float(wq @ (G2 * Y * Y))
    s0 = np.linalg.solve(A0, r0)
    phi0, mu2 = s0[:n + 1], s0[n + 1]

    # phi_2: (F220), (F230), (F250)
    A2 = D2 - np.diag(V) - 4.0 * kc2 * I
    r2 = 0.5 * L * Q2 * Y * Y
    A2[0, :] = D1[0]
    r2[0] = 0.0
    A2[n, :] = D1[n]
    A2[n, n] -= beta
    r2[n] = 0.5 * L * lam * H2 * Y[n] ** 2
    phi2 = np.linalg.solve(A2, r2)

    # O(A^3), e^{iky}: M phi_13 = (k^2 - k_c^2) r1 + r3 (F210), (F240); Fredholm: l.r = 0
    M1 = D2 - np.diag(V) - kc2 * I
    M1[0, :] = D1[0]
    M1[n, :] = D1[n]
    M1[n, n] -= beta
    U, S, _ = np.linalg.svd(M1)
    ell = U[:, -1]
    r1 = Y.copy()
    r1[0] = r1[n] = 0.0
    r3 = L * (Q2 * Y * (phi0 + phi2) + 0.5 * Q3 * Y**3)
    r3[0] = 0.0
    r3[n] = L * (lam * H2 * Y[n] * (phi0[n] + phi2[n]) + 0.5 * lam * H3 * Y[n] ** 3 + mu2 * H1 * Y[n])
    C = float(ell @ r3) / float(ell @ r1)
    f1 = 2.0 * float(wq @ (Y * zzF))
    return _finish(L, f, crs, f"chebyshev(n_x={n_x})", sigma, C, f1, lam, float(mu2), float(phi0[0]),
                   float(phi2[0]), float(Y[n]), float(wq @ (Y * Y)), float(S[-1] / S[0]), t0)


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def wnl_coefficients(L: float, f: float, crs: Optional[CRSet] = None, method: str = "ivp",
                     n_x: int = N_X_DEFAULT, sweep: Optional[StripSweep] = None) -> WNLResult:
    """C, B, k_c, Delta_c, f_1 and the bifurcation type at (L, f) (``L`` is the set's own coefficient).

    ``method="ivp"`` (route a) or ``"chebyshev"`` (route b, ``n_x`` intervals).
    ``sweep``: a :class:`~fegran.strip.sweep.StripSweep` of this ``L``, to continue
    the strip state from the ones it holds (default: from scratch).
    Raises :class:`~fegran.base.errors.ParameterError` outside the instability interval.
    """
    crs = crs or get_crs()
    L = require_positive("L", L)
    f = check_f(L, f, crs)
    if sweep is not None:
        sweep.check(L, crs)
    if method == "ivp":
        return _wnl_ivp(L, f, crs, sweep)
    if method == "chebyshev":
        return _wnl_chebyshev(L, f, crs, n_x, sweep)
    raise ParameterError("method", method, "'ivp' or 'chebyshev'")


@dataclass
class WNLCurve:
    """B(f), C(f), Delta_c(f) across the instability interval at fixed L."""

    L: float
    crs: str
    method: str
    instability_interval: Tuple[float, float]
    f: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    kc: np.ndarray = field(repr=False)
    delta_c: np.ndarray = field(repr=False)
    zeros: List[float] = field(default_factory=list)          #: zeros of B(f), by root-finding
    supercritical: List[Tuple[float, float]] = field(default_factory=list)
    subcritical: List[Tuple[float, float]] = field(default_factory=list)
    seconds: float = 0.0

    def as_dict(self) -> dict:
        d = asdict(self)
        return d


def _B(L, f, crs, method, n_x, sweep=None) -> float:
    return wnl_coefficients(L, f, crs, method, n_x, sweep).B


def B_curve(L: float, crs: Optional[CRSet] = None, n: int = 41, method: str = "chebyshev",
            n_x: int = N_X_DEFAULT, interval: Optional[Tuple[float, float]] = None,
            margin: float = 1e-3, sweep: Optional[StripSweep] = None) -> WNLCurve:
    """B(f) on ``n`` points strictly inside the instability interval, its zeros and the sub/supercritical intervals.

    The samples cluster toward both ends (cosine spacing); the end points
    ``f_1, f_2`` themselves (k_c = 0) are excluded by a relative ``margin``.  Zeros of B are located by Brent's method between sign changes
    of the sampled curve (so an even number of zeros between two samples is
    missed; increase ``n`` to refine).  ``sweep``: as in :func:`wnl_coefficients`.
    """
    t0 = time.perf_counter()
    crs = crs or get_crs()
    f_lo, f_hi = interval or require_interval(L, crs, n_x=n_x)
    span = f_hi - f_lo
    # Chebyshev-like spacing: B and Delta_c vary fastest near the ends (k_c -> 0)
    s = np.linspace(0.0, 1.0, int(n))
    fs = f_lo + span * (margin + (1.0 - 2.0 * margin) * 0.5 * (1.0 - np.cos(np.pi * s)))
    res = [wnl_coefficients(L, fi, crs, method, n_x, sweep) for fi in fs]
    B = np.array([r.B for r in res])
    zeros = []
    for i in range(fs.size - 1):
        if np.sign(B[i]) != np.sign(B[i + 1]):
            zeros.append(float(brentq(lambda ff: _B(L, ff, crs, method, n_x, sweep), fs[i], fs[i + 1], xtol=1e-10)))
    edges = [f_lo] + zeros + [f_hi]
    sup, sub = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        sgn = np.sign(np.interp(mid, fs, B))
        (sup if sgn > 0 else sub).append((float(a), float(b)))
    return WNLCurve(L=L, crs=crs.name, method=method, instability_interval=(f_lo, f_hi), f=fs, B=B,
                    C=np.array([r.C for r in res]), kc=np.array([r.kc for r in res]),
                    delta_c=np.array([r.delta_c for r in res]), zeros=zeros, supercritical=sup,
                    subcritical=sub, seconds=time.perf_counter() - t0)


def sign_change_points(L: float, crs: Optional[CRSet] = None, n: int = 21, method: str = "chebyshev",
                       n_x: int = N_X_DEFAULT) -> List[float]:
    """Zeros of B(f) inside the instability interval (Brent between sampled sign changes)."""
    return B_curve(L, crs, n=n, method=method, n_x=n_x).zeros


def require_interval(L: float, crs: CRSet, n_x: int = N_X_DEFAULT) -> Tuple[float, float]:
    """The instability interval by collocation (:func:`fegran.strip.stability.instability_interval`);
    :class:`~fegran.base.errors.ParameterError` on ``L`` when there is none (no WNL curve exists)."""
    iv = instability_interval(L, crs, method="chebyshev", n_x=n_x)
    if iv is None:
        raise ParameterError("L", L, f"large enough for an instability interval ({crs.name} CRs; none found)")
    return iv


# ---------------------------------------------------------------------------
# Derivation-free check: the Fourier-Galerkin branch
# ---------------------------------------------------------------------------


@dataclass
class GalerkinCheck:
    """The truncated nonlinear branch near threshold and the fitted amplitude equation."""

    L: float
    f: float
    n_modes: int
    n_x: int
    kc2: float                #: intercept of the fit (the discretisation's own k_c^2)
    C: float                  #: fitted C in the paper's convention (a = phi_1(0) = 2A)
    amplitudes: np.ndarray = field(repr=False)
    kappa: np.ndarray = field(repr=False)          #: k^2 along the branch
    delta: np.ndarray = field(repr=False)
    yc: np.ndarray = field(repr=False)             #: Y_c (cmass) along the branch
    fold: Optional[float] = None                   #: Delta at a fold (turning point in k^2), if one was passed
    psi_consistency: float = 0.0
    seconds: float = 0.0


def galerkin_check(L: float, f: float, crs: Optional[CRSet] = None, a_max: Optional[float] = None,
                   n_points: int = 8, n_modes: int = 6, n_x: int = N_X_DEFAULT,
                   degree: int = 3) -> GalerkinCheck:
    """Trace the Fourier-Galerkin branch for ``a = phi_1(0) in (0, a_max]`` and fit k^2(a^2).

    ``a_max`` defaults to ``0.1 Psi(0)`` (small against the base state at the
    dense wall).  No WNL formula is used: the fit gives ``C`` independently.
    """
    t0 = time.perf_counter()
    crs = crs or get_crs()
    fg = FourierGalerkin(L, f, crs, n_modes=n_modes, n_x=n_x)
    strip = fg.solve_strip()
    if a_max is None:
        a_max = 0.1 * float(strip.Phi[0, 0])
    amps = a_max * np.arange(1, n_points + 1) / n_points
    br = fg.branch(amps)
    fit = fit_bifurcation(br, degree=min(degree, n_points - 1))
    kap = np.array([s.kappa for s in br])
    fold = None
    dk = np.diff(kap)
    turn = np.where(np.sign(dk[:-1]) != np.sign(dk[1:]))[0]
    if turn.size:
        fold = float(math.pi / math.sqrt(kap[turn[0] + 1]))
    return GalerkinCheck(L=L, f=f, n_modes=n_modes, n_x=n_x, kc2=fit["kc2"], C=fit["C"], amplitudes=amps,
                         kappa=kap, delta=np.array([s.delta for s in br]), yc=np.array([s.yc for s in br]),
                         fold=fold, psi_consistency=fg.psi_consistency(br[-1]),
                         seconds=time.perf_counter() - t0)
