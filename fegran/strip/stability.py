r"""Marginal stability of the strip state: the eigenproblem (F130)-(F150).

Perturbing ``psi = Psi(x) + phi(x) exp(iky)`` (F120) and linearising (F20)-(F40)
gives, for ``k != 0`` (the y-averages of the perturbation vanish, so the
multiplier ``lam`` of (F40) and the mass (F60) are unperturbed),

.. math::

    -\varphi'' + \mathcal{L} Q_\Psi \varphi = \sigma \varphi,\qquad
    \varphi'(0) = 0 \ (F140),\qquad
    \varphi'(1) = \beta\,\varphi(1),\quad
    \beta = \mathcal{L}\,\frac{\int_0^1 Q\,dx}{H(Z(1))}\,H_\Psi(Z(1)) \ (F150),

with ``sigma = -k^2`` in (F130).  A nontrivial mode with real ``k`` exists
where ``sigma_min < 0``: then ``k_c^2 = -sigma_min``, ``Delta_c = pi/k_c``
(the smallest box for which the mode ``k = pi/Delta`` fits), and the strip is
unstable for ``Delta > Delta_c``.  ``(.)_Psi = F^{-1} d(.)/dz`` at ``z = Z(x)``.

Finite elements: the symmetric generalised eigenproblem (GHEP)

.. math::  \int\varphi' v' + \mathcal{L}\int Q_\Psi \varphi v - \beta\varphi(1)v(1)
           = \sigma \int \varphi v

on the graded 1D mesh, solved by SLEPc with shift-and-invert at a target
``tau`` that is a *proven lower bound* of the spectrum (see
``_spectrum_lower_bound``), so the eigenvalues nearest the target are the
smallest ones.

One API, three independent methods: :func:`sigma_min` (and
:func:`instability_interval`, :func:`marginal_curve`, :func:`delta_c_crossings`)
take ``method="fe"`` (the default, above), ``"chebyshev"`` (collocation,
:mod:`fegran.strip.fourier`; fast, used for the WNL curves) or ``"shooting"``
(Pruefer angle of the initial-value problem, root in ``sigma``; the WNL
route (a)).  They agree to 1e-8 or better at L = 1.25e4 (``tests/test_stability.py``).

Error contract (every function here): bad input (``L``, ``f`` outside
``(0, f_max(L))``, ``method``) raises :class:`~fegran.base.errors.ParameterError`;
a solver that fails raises :class:`~fegran.base.errors.ConvergenceError`.  Numbers
are never NaN: ``sigma_min`` is a finite float, ``instability_interval`` is
``(f1, f2)`` or ``None`` (the strip is stable at every f), and
``delta_c_crossings`` is a (possibly empty) list.

The marginal curve at fixed ``L`` (Fig. 1 of the paper): the instability
interval ``(f1, f2)`` where ``sigma_min(f) < 0`` (:func:`instability_interval`)
and ``Delta_c(f)`` inside it (:func:`marginal_curve`).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import List, Optional, Tuple

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from scipy.integrate import solve_ivp
from scipy.interpolate import make_interp_spline
from scipy.optimize import brentq, minimize_scalar
from slepc4py import SLEPc

import dolfinx.fem
import dolfinx.fem.petsc

from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.strip.fourier import N_X_DEFAULT, FourierGalerkin
from fegran.strip.shooting import StripState, check_f, f_max, shoot
from fegran.strip.fe import FEStripState, dof_at, strip_discretisation
from fegran.strip.sweep import StripSweep

log = logging.getLogger("fegran")


@dataclass
class StabilityResult:
    """Smallest eigenvalues of (F130)-(F150) at one ``(L, f)`` and the critical mode."""

    L: float
    f: float
    crs: CRSet
    sigma: np.ndarray                   #: the smallest eigenvalues, ascending
    beta: float                         #: Robin coefficient of (F150)
    state: StripState = field(repr=False)
    Y: object = field(default=None, repr=False)   #: dolfinx Function, lowest mode with Y(0) = 1
    cells: int = 0
    degree: int = 0
    #: round-off floor of sigma: ``|sigma| < sigma_noise`` has no reliable sign.  Empirical:
    #: ``0.01 eps max diag(A)/min diag(B)``, ~10x the error seen against shooting at f -> 0
    sigma_noise: float = 0.0

    @property
    def sigma_min(self) -> float:
        return float(self.sigma[0])

    @property
    def unstable(self) -> bool:
        """Unstable for large enough Delta (a mode with real ``k_c`` exists)."""
        return self.sigma_min < 0.0

    @property
    def kc(self) -> Optional[float]:
        """``k_c = sqrt(-sigma_min)`` (F130); ``None`` when stable."""
        return math.sqrt(-self.sigma_min) if self.unstable else None

    @property
    def delta_c(self) -> Optional[float]:
        """Critical aspect ratio ``Delta_c = pi/k_c``; ``None`` when stable."""
        return math.pi / self.kc if self.unstable else None

    def Y_at(self, x) -> np.ndarray:
        """The normalised eigenfunction ``Y(x)`` (``Y(0) = 1``, F140) at points in [0, 1]."""
        from fegran.base.dolfinx_compat import eval_at_points

        x = np.atleast_1d(np.asarray(x, dtype=float))
        pts = np.zeros((x.size, 3))
        pts[:, 0] = np.clip(x.ravel(), 0.0, 1.0)
        return eval_at_points(self.Y, pts).reshape(x.shape)

    def as_dict(self) -> dict:
        return {"L": self.L, "f": self.f, "crs": self.crs.name, "sigma_min": self.sigma_min,
                "sigma": list(map(float, self.sigma)), "kc": self.kc, "delta_c": self.delta_c,
                "unstable": bool(self.unstable), "beta": self.beta, "z0": self.state.z0,
                "z1": self.state.z1, "cells": self.cells, "degree": self.degree}


def robin_beta(state: StripState) -> float:
    """``beta = L lam H_Psi(Z(1))`` of (F150), with ``lam = ∫Q dx/H(Z(1))``."""
    return float(state.L * state.lam * state.crs.H_psi(state.z1))


def _spectrum_lower_bound(crs: CRSet, L: float, zlo: float, zhi: float, beta: float) -> float:
    """A lower bound of the spectrum of (F130)-(F150) for any profile with ``zlo <= Z <= zhi``.

    The Rayleigh quotient is ``(∫phi'^2 + L∫Q_Psi phi^2 - beta phi(1)^2)/∫phi^2``.
    With the trace inequality ``phi(1)^2 <= (1 + 1/eps)∫phi^2 + eps∫phi'^2``
    (eps = 1/beta) the Robin term costs at most ``beta + beta^2`` when beta > 0,
    so ``sigma >= min L Q_Psi - beta+(1 + beta+)``; a margin keeps the shift
    strictly below (the FE potential is sampled at quadrature points only).
    """
    z = np.geomspace(max(zlo, 1.0 + 1e-14) - 1.0, zhi - 1.0, 4000) + 1.0
    m = float(np.min(L * crs.Q_psi(z)))
    bp = max(beta, 0.0)
    m -= bp * (1.0 + bp)
    return m - 0.05 * abs(m) - 1.0


class StabilitySolver:
    """The FE eigenproblem (F130)-(F150) on one graded mesh; reusable for many states.

    Forms are compiled once; each :meth:`solve` only updates ``Z``, ``L`` and
    ``beta`` and reassembles (a few ms for a few hundred cells).
    """

    def __init__(self, crs: CRSet, cells: int = 200, degree: int = 2, grading: float = 3.0,
                 quadrature_degree: Optional[int] = None, comm=MPI.COMM_SELF):
        self.crs, self.cells, self.degree, self.grading = crs, int(cells), int(degree), float(grading)
        self.mesh, self.V, dx, ds1 = strip_discretisation(cells, degree, grading, quadrature_degree, comm)
        V = self.V
        self.Z = dolfinx.fem.Function(V, name="Z")
        self.Lc = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(1.0))
        self.beta = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        zv = ufl.variable(self.Z)
        _, F, Q, _ = crs.ufl(zv)
        Q_Psi = ufl.diff(Q, zv) / F                   # (.)_Psi = F^{-1} d(.)/dz
        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        a = (u.dx(0) * v.dx(0) + self.Lc * Q_Psi * u * v) * dx - self.beta * u * v * ds1
        self.a = dolfinx.fem.form(a)
        self.B = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(u * v * ufl.dx))
        self.B.assemble()
        self._min_diag_B = float(np.min(self.B.getDiagonal().array))
        self.A = dolfinx.fem.petsc.create_matrix(self.a)
        self.i0 = dof_at(V, 0.0)
        self._x_dofs = V.tabulate_dof_coordinates()[:, 0].copy()

    def _set_state(self, state: StripState) -> None:
        if isinstance(state, FEStripState) and state.z_h.function_space == self.V:
            self.Z.x.array[:] = state.z_h.x.array
        else:                           # Lagrange interpolation: the values at the dof coordinates
            self.Z.x.array[:] = state.Z_at(self._x_dofs)

    def solve(self, state: StripState, nev: int = 3, tol: float = 1e-12) -> StabilityResult:
        """The ``nev`` smallest eigenvalues and the lowest mode (normalised ``Y(0) = 1``)."""
        crs = self.crs
        self._set_state(state)
        beta = robin_beta(state)
        self.Lc.value = state.L
        self.beta.value = beta
        A = self.A
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.a)
        A.assemble()
        zz = self.Z.x.array
        tau = _spectrum_lower_bound(crs, state.L, float(np.min(zz)), float(np.max(zz)), beta)

        eps = SLEPc.EPS().create(PETSc.COMM_SELF)
        eps.setOperators(A, self.B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
        eps.setDimensions(nev, PETSc.DECIDE)
        eps.setTarget(tau)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_REAL)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(tau)
        ksp = st.getKSP()
        ksp.setType("preonly")
        ksp.getPC().setType("lu")      # A - tau B is SPD (tau below the spectrum)
        eps.setTolerances(tol, 500)
        eps.solve()
        nconv = eps.getConverged()
        if nconv < 1:
            eps.destroy()
            raise ConvergenceError(f"SLEPc found no eigenpair (L={state.L:g}, f={state.f:g})")
        vr = A.createVecRight()
        pairs = []
        for i in range(nconv):
            lam_i = eps.getEigenpair(i, vr).real
            pairs.append((lam_i, vr.array.copy()))
        eps.destroy()
        pairs.sort(key=lambda p: p[0])
        if pairs[0][0] <= tau:
            raise ConvergenceError(f"eigenvalue {pairs[0][0]:.6g} below the spectral bound {tau:.6g}")
        sigma = np.array([p[0] for p in pairs[:nev]])
        Y = dolfinx.fem.Function(self.V, name="Y")
        Y.x.array[:] = pairs[0][1]
        Y.x.array[:] /= Y.x.array[self.i0]      # the lowest mode has no zero: Y(0) != 0
        noise = 0.01 * np.finfo(float).eps * float(np.max(np.abs(A.getDiagonal().array))) / self._min_diag_B
        return StabilityResult(L=state.L, f=state.f, crs=crs, sigma=sigma, beta=beta, state=state,
                               Y=Y, cells=self.cells, degree=self.degree, sigma_noise=noise)


@lru_cache(maxsize=16)
def _solver(crs: CRSet, cells: int, degree: int, grading: float) -> StabilitySolver:
    return StabilitySolver(crs, cells=cells, degree=degree, grading=grading)


def solve_stability(L: float, f: float, crs: Optional[CRSet] = None, state: Optional[StripState] = None,
                    cells: int = 200, degree: int = 2, grading: float = 3.0, nev: int = 3) -> StabilityResult:
    """Marginal stability (F130)-(F150) of the strip state at ``(L, f)`` by FE + SLEPc.

    ``state``: the strip state to linearise about (default: :func:`~fegran.strip.shooting.shoot`,
    interpolated into the FE space; an :class:`~fegran.strip.fe.FEStripState` on
    the same space is used as it is).  P``degree`` on ``cells`` cells graded toward x = 0.
    """
    crs = crs or get_crs()
    L = require_positive("L", L)
    f = check_f(L, f, crs)
    if state is None:
        state = shoot(L, f, crs)
    return _solver(crs, int(cells), int(degree), float(grading)).solve(state, nev=nev)


# ---------------------------------------------------------------------------
# Independent check: shooting in sigma on the Pruefer angle
# ---------------------------------------------------------------------------
def _sigma_shooting(L: float, f: float, crs: CRSet, state: Optional[StripState] = None,
                    rtol: float = 1e-10) -> Tuple[float, float]:
    r"""Smallest eigenvalue of (F130)-(F150) by shooting, independent of the FE code; ``(sigma, noise)``.

    The initial-value problem ``phi'' = (L Q_Psi - sigma) phi``, ``phi(0) = 1``,
    ``phi'(0) = 0`` (F140) is integrated as the Pruefer angle ``theta`` with
    ``tan(theta) = phi'/phi``:

        ``theta' = (L Q_Psi(Z(x)) - sigma) cos^2(theta) - sin^2(theta)``, ``theta(0) = 0``,

    which never blows up and decreases strictly with sigma.  The n-th
    eigenvalue solves ``theta(1) = arctan(beta) - (n-1) pi`` (F150), so the
    lowest one is the unique root of ``g(sigma) = theta(1) - arctan(beta)``:
    bracketed below by the spectral bound and above by the Rayleigh quotient
    of ``phi = 1``, then refined by Brent's method.
    """
    state = state or shoot(L, f, crs)
    beta = robin_beta(state)
    L = state.L
    # q(x) = L Q_Psi(Z(x)) sampled once (vectorised) and interpolated by a quintic spline on
    # a grid refined toward x = 0: per-step jet evaluations would cost 100x more, and the
    # spline error (~1e-12 relative here) is far below the FE error being checked
    xs = np.unique(np.concatenate([np.linspace(0.0, 1.0, 4001), np.geomspace(1e-7, 1e-3, 200), [0.0]]))
    q = make_interp_spline(xs, L * crs.Q_psi(state.Z_at(xs)), k=5)

    def theta1(sigma: float) -> float:
        def rhs(x, y):
            c, s = math.cos(y[0]), math.sin(y[0])
            return [(float(q(x)) - sigma) * c * c - s * s]

        sol = solve_ivp(rhs, (0.0, 1.0), [0.0], method="DOP853", rtol=rtol, atol=rtol)
        if sol.status != 0:
            raise ConvergenceError(f"Pruefer integration failed at sigma = {sigma}: {sol.message}")
        return float(sol.y[0, -1])

    target = math.atan(beta)

    def g(sigma: float) -> float:
        return theta1(sigma) - target

    lo = _spectrum_lower_bound(crs, L, state.z0, state.z1, beta)
    hi = float(q.integrate(0.0, 1.0)) - beta + 1.0     # Rayleigh quotient of phi = 1, plus a margin
    while g(hi) >= 0.0:
        hi += max(1.0, abs(hi))
    if g(lo) <= 0.0:
        raise ConvergenceError(f"spectral lower bound {lo} is not below the lowest eigenvalue")
    sigma = float(brentq(g, lo, hi, xtol=1e-14, rtol=1e-12))
    # integration error of theta(1) (rtol) over the slope -d theta/d sigma ~ 1/3 of the lowest mode
    return sigma, 3.0 * rtol * max(1.0, abs(sigma))


def _sigma_chebyshev(L: float, f: float, crs: CRSet, n_x: int = N_X_DEFAULT,
                     fg: Optional[FourierGalerkin] = None) -> Tuple[float, float]:
    """Smallest eigenvalue of (F130)-(F150) by Chebyshev collocation (:mod:`fegran.strip.fourier`); ``(sigma, noise)``.

    ``fg``: the one-mode collocation at ``(L, f)`` (default: a new one, its strip
    solved from the shooting state).  The round-off floor is estimated as for
    the FE solver: ``0.01 eps max|D2|``.
    """
    if fg is None:
        fg = FourierGalerkin(L, f, crs, n_modes=0, n_x=int(n_x), n_theta=1)
    sigma = float(fg.linear_mode(vector=False)[0])
    return sigma, 0.01 * np.finfo(float).eps * float(np.max(np.abs(fg.D2)))


# ---------------------------------------------------------------------------
# The marginal curve
# ---------------------------------------------------------------------------
#: the independent methods for sigma_min of (F130)-(F150), with their options
METHODS = {"fe": ("cells", "degree", "grading"), "chebyshev": ("n_x",), "shooting": ("rtol",)}


def _check_method(method: str, opts: dict) -> None:
    if method not in METHODS:
        raise ParameterError("method", method, " | ".join(repr(m) for m in METHODS))
    bad = sorted(set(opts) - set(METHODS[method]))
    if bad:
        raise TypeError(f"options {bad} do not apply to method {method!r} (allowed: {METHODS[method]})")


def sigma_with_noise(L: float, f: float, crs: Optional[CRSet] = None, method: str = "fe",
                     state: Optional[StripState] = None, sweep: Optional[StripSweep] = None,
                     **opts) -> Tuple[float, float]:
    """``(sigma_min, noise)``: the smallest eigenvalue and its round-off floor (``|sigma| < noise``: no sign).

    The one entry point of the three independent methods (see the module
    docstring for the error contract):

    * ``"fe"``: dolfinx FE + SLEPc (:func:`solve_stability`; options ``cells``, ``degree``, ``grading``);
    * ``"chebyshev"``: Chebyshev collocation with the boundary values eliminated (option ``n_x``);
    * ``"shooting"``: Pruefer angle of the initial-value problem, root in sigma (option ``rtol``).

    ``sweep``: a :class:`~fegran.strip.sweep.StripSweep` of this ``L``: the strip
    state is continued from the ones it holds (instead of solved from scratch)
    and the result is remembered there.
    """
    crs = crs or get_crs()
    _check_method(method, opts)
    L = require_positive("L", L)
    f = check_f(L, f, crs)
    if method == "chebyshev" and state is not None:
        raise TypeError("method 'chebyshev' computes its own strip state (state must be None)")
    if sweep is not None and state is None:
        sweep.check(L, crs)
        return sweep.sigma(f, method, opts, lambda: _sigma_of(L, f, crs, method, None, sweep, opts))
    return _sigma_of(L, f, crs, method, state, None, opts)


def _sigma_of(L: float, f: float, crs: CRSet, method: str, state: Optional[StripState],
              sweep: Optional[StripSweep], opts: dict) -> Tuple[float, float]:
    if sweep is not None and method != "chebyshev":
        state = sweep.shoot(f)
    if method == "fe":
        r = solve_stability(L, f, crs, state=state, nev=1, **opts)
        sigma, noise = r.sigma_min, r.sigma_noise
    elif method == "chebyshev":
        fg = sweep.collocation(f, opts.get("n_x", N_X_DEFAULT)) if sweep is not None else None
        sigma, noise = _sigma_chebyshev(L, f, crs, fg=fg, **opts)
    else:
        sigma, noise = _sigma_shooting(L, f, crs, state=state, **opts)
    if not math.isfinite(sigma):
        raise ConvergenceError(f"sigma_min by {method} is not finite at L = {L:g}, f = {f:g} ({crs.name})")
    return sigma, noise


def sigma_min(L: float, f: float, crs: Optional[CRSet] = None, method: str = "fe",
              state: Optional[StripState] = None, sweep: Optional[StripSweep] = None, **opts) -> float:
    """``sigma_min(f)`` of (F130)-(F150) by ``method`` = ``"fe"`` (default), ``"chebyshev"`` or ``"shooting"``.

    ``state``: the strip state to linearise about (``fe`` and ``shooting``;
    default :func:`~fegran.strip.shooting.shoot`); ``sweep``: as in
    :func:`sigma_with_noise`.  Always a finite float; raises
    :class:`~fegran.base.errors.ParameterError` for bad input and :class:`~fegran.base.errors.ConvergenceError` when
    the method fails.
    """
    return sigma_with_noise(L, f, crs, method=method, state=state, sweep=sweep, **opts)[0]


@dataclass
class MarginalCurve:
    """``Delta_c(f)`` on the instability interval ``(f1, f2)`` at fixed ``L`` (Fig. 1)."""

    L: float
    crs: CRSet
    f1: Optional[float]
    f2: Optional[float]
    f: np.ndarray                 #: interior points of (f1, f2)
    delta_c: np.ndarray           #: pi/k_c(f)
    sigma_min: np.ndarray
    f_max: float

    def as_dict(self) -> dict:
        return {"L": self.L, "crs": self.crs.name, "f1": self.f1, "f2": self.f2, "f_max": self.f_max,
                "f": self.f.tolist(), "delta_c": self.delta_c.tolist(), "sigma_min": self.sigma_min.tolist()}


def _scan_grid(fm: float, n: int) -> np.ndarray:
    """Scan points in (0, f_max): geometric toward f -> 0, Chebyshev-clustered toward f_max."""
    s = 0.5 * (1.0 - np.cos(np.pi * (np.arange(n) + 0.5) / n))
    low = np.geomspace(1e-4, s[0], 6, endpoint=False)
    return fm * np.concatenate([low, s])


def instability_interval(L: float, crs: Optional[CRSet] = None, n_scan: int = 24, xtol: float = 1e-12,
                         method: str = "fe", sweep: Optional[StripSweep] = None,
                         **opts) -> Optional[Tuple[float, float]]:
    """The interval ``(f1, f2)`` of area fractions where ``sigma_min(f) < 0`` at this ``L``.

    Where the signs change: ``sigma_min -> 2`` or so as ``f -> f_max`` (the
    cluster at close packing is stable), but ``sigma_min -> 0`` as ``f -> 0``:
    the strip becomes uniform and, with the dilute limits ``F ~ z^{1/2}``,
    ``Q, H ~ z^{-1/2}``, the potential ``L∫Q_Psi`` and the Robin term ``beta``
    cancel to leading order.  So ``f1`` is a sign change of a *small* number
    (about 1e-8 at L = 1.25e4, 1e-12 at L = 1e6), which the search must not
    confuse with round-off.  Strategy:

    1. sample ``sigma_min`` on a grid of ``(0, f_max(L))``, geometric toward
       ``f -> 0`` and clustered toward ``f_max``;
    2. samples with ``|sigma_min|`` below the solver's round-off floor
       (the ``noise`` of :func:`sigma_with_noise`) have no reliable sign and are not
       used to detect unstable intervals; if no sample is clearly negative,
       ``sigma_min(f)`` is minimised around the smallest sample (an interval
       narrower than the grid, e.g. near the critical L); still ``>= 0``:
       stable for every f, return ``None``;
    3. from the most negative sample walk out to the first samples with
       ``sigma_min >= 0``; Brent's method refines ``f1`` and ``f2`` there.

    Raises :class:`~fegran.base.errors.ConvergenceError` if the walk reaches the end of the scan
    (``f1`` below ``1e-4 f_max``, where ``sigma_min`` is at round-off level)
    or if a second, separate unstable interval is found.  ``sweep``: continue
    the strip states (:func:`sigma_with_noise`).
    """
    crs = crs or get_crs()
    _check_method(method, opts)
    L = require_positive("L", L)
    fm = f_max(L, crs)
    fs = _scan_grid(fm, n_scan)
    res = np.array([sigma_with_noise(L, fi, crs, method, sweep=sweep, **opts) for fi in fs])
    sm, noise = res[:, 0], res[:, 1]
    if not np.any(sm < -noise):
        i = int(np.argmin(sm))
        a_, b_ = fs[max(i - 1, 0)], fs[min(i + 1, len(fs) - 1)]
        opt = minimize_scalar(lambda x: sigma_min(L, x, crs, method, sweep=sweep, **opts), bounds=(a_, b_),
                              method="bounded", options={"xatol": 1e-6 * fm})
        f_opt = float(opt.x)
        s_opt, n_opt = sigma_with_noise(L, f_opt, crs, method, sweep=sweep, **opts)
        if not s_opt < -n_opt:
            return None
        order = np.argsort(np.append(fs, f_opt))
        fs = np.append(fs, f_opt)[order]
        sm = np.append(sm, s_opt)[order]
        noise = np.append(noise, n_opt)[order]
    i = int(np.argmin(sm))
    lo, hi = i, i
    while lo > 0 and sm[lo - 1] < 0:
        lo -= 1
    while hi < len(fs) - 1 and sm[hi + 1] < 0:
        hi += 1
    if lo == 0 or hi == len(fs) - 1:
        end = "f1 < %.3g" % fs[0] if lo == 0 else "f2 > %.6g" % fs[-1]
        raise ConvergenceError(f"instability interval not bracketed at L = {L:g} ({crs.name}): {end}, "
                               f"where sigma_min is at round-off level")
    others = np.flatnonzero(sm < -noise)
    if np.any((others < lo) | (others > hi)):
        raise ConvergenceError(f"more than one instability interval in (0, f_max) at L = {L:g}: "
                               f"sigma_min < 0 also at f = {fs[others[(others < lo) | (others > hi)]]}")
    if sm[lo - 1] < noise[lo - 1]:
        log.warning("f1 at L = %g (%s): sigma_min = %.2e at the lower bracket f = %.3g is at the "
                    "round-off floor %.1e; f1 is resolved only roughly", L, crs.name, sm[lo - 1],
                    fs[lo - 1], noise[lo - 1])
    g = lambda x: sigma_min(L, x, crs, method, sweep=sweep, **opts)  # noqa: E731
    f1 = brentq(g, fs[lo - 1], fs[lo], xtol=xtol, rtol=1e-12)
    f2 = brentq(g, fs[hi], fs[hi + 1], xtol=xtol, rtol=1e-12)
    return float(f1), float(f2)


def marginal_curve(L: float, crs: Optional[CRSet] = None, n: int = 40,
                   interval: Optional[Tuple[float, float]] = None, n_scan: int = 24, method: str = "fe",
                   sweep: Optional[StripSweep] = None, **opts) -> MarginalCurve:
    """``Delta_c(f) = pi/k_c(f)`` at ``n`` points inside the instability interval (Fig. 1).

    The points are Chebyshev-clustered toward ``f1`` and ``f2``, where
    ``Delta_c`` diverges like ``|f - f_{1,2}|^{-1/2}``.  ``interval`` skips the
    search of :func:`instability_interval` (``n_scan``: its grid); ``method``
    and ``opts``: as in :func:`sigma_min` (FE mesh options ``cells``, ``degree``, ``grading``), ``sweep`` too.  An empty curve (``f1 = f2 = None``)
    means the strip state is stable for every f at this L.
    """
    crs = crs or get_crs()
    L = require_positive("L", L)
    fm = f_max(L, crs)
    iv = interval if interval is not None else instability_interval(L, crs, n_scan=n_scan, method=method,
                                                                     sweep=sweep, **opts)
    if iv is None:
        e = np.array([])
        return MarginalCurve(L=L, crs=crs, f1=None, f2=None, f=e, delta_c=e, sigma_min=e, f_max=fm)
    f1, f2 = iv
    s = 0.5 * (1.0 - np.cos(np.pi * (np.arange(n) + 0.5) / n))
    fs = f1 + (f2 - f1) * s
    sm = np.array([sigma_min(L, fi, crs, method, sweep=sweep, **opts) for fi in fs])
    with np.errstate(invalid="ignore", divide="ignore"):
        dc = np.where(sm < 0, np.pi / np.sqrt(np.abs(sm)), np.nan)
    return MarginalCurve(L=L, crs=crs, f1=f1, f2=f2, f=fs, delta_c=dc, sigma_min=sm, f_max=fm)


def delta_c_crossings(L: float, target: float, crs: Optional[CRSet] = None,
                      curve: Optional[MarginalCurve] = None, method: str = "fe",
                      interval: Optional[Tuple[float, float]] = None, sweep: Optional[StripSweep] = None,
                      **opts) -> List[float]:
    """The matched ``f*``: area fractions where ``Delta_c(f) = target``, one on each side of the curve's minimum.

    fegran's one f* finder (``fegran wnl-curve`` with ``method="chebyshev"``,
    ``fegran reproduce`` with ``"fe"``).  ``curve``: a :func:`marginal_curve`
    computed with the same ``method`` and ``opts`` (default: computed here, on
    ``interval`` if given); ``sweep``: as in :func:`sigma_min`.

    ``Delta_c = target`` is ``sigma_min(f) = -(pi/target)^2``; Brent's method on
    each monotone side of the sampled curve.  Used for the matched point ``f*``
    of docs/model.md (``Delta_c(f*) = 1.28``, the paper's value at its showcase
    point).  Returns ``[]`` when ``target`` is below the curve's minimum.
    """
    crs = crs or get_crs()
    _check_method(method, opts)
    target = require_positive("target", target)
    curve = curve if curve is not None else marginal_curve(L, crs, interval=interval, method=method, sweep=sweep,
                                                           **opts)
    if not len(curve.f):
        return []
    s_t = -(math.pi / float(target)) ** 2
    g = lambda x: sigma_min(L, x, crs, method, sweep=sweep, **opts) - s_t  # noqa: E731
    i = int(np.nanargmin(curve.delta_c))
    if curve.delta_c[i] > target:
        return []
    roots = []
    left = np.flatnonzero(curve.delta_c[:i] > target)
    if len(left):
        j = left[-1]
        roots.append(brentq(g, curve.f[j], curve.f[j + 1], xtol=1e-13, rtol=1e-12))
    right = np.flatnonzero(curve.delta_c[i:] > target)
    if len(right):
        j = i + right[0]
        roots.append(brentq(g, curve.f[j - 1], curve.f[j], xtol=1e-13, rtol=1e-12))
    return [float(r) for r in roots]
