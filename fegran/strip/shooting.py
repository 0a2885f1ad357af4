r"""The 1D strip state Z(x): the y-independent solution of (F20)-(F60).

.. math::  (F(Z) Z')' = \mathcal{L} Q(Z),\quad Z'(0) = 0,\quad \int_0^1 Z^{-1} dx = f

The wall condition (F40) holds automatically in 1D: integrating the equation,
``F Z'(1) = L ∫Q dx = L lam H(Z(1))`` with ``lam = ∫Q dx/H(Z(1))``.

Two independent methods:

* :func:`shoot` -- initial-value integration from x = 0 (DOP853, rtol 1e-12)
  with the mass integral carried as a third unknown, and a Brent root search on
  ``log(z0 - 1)`` so that ``∫ 1/Z = f``.
* :func:`~fegran.strip.fe.solve_strip_fe` -- dolfinx finite elements on an interval graded
  toward x = 0, unknowns ``z`` and the multiplier ``lam`` (docs/model.md), Newton
  (module :mod:`fegran.strip.fe`).

Feasible area fractions: ``0 < f < f_max(L)``, where ``f_max`` is the limit
``z(0) -> 1`` (the cluster touches close packing at the wall x = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Optional, Tuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ParameterError, require_positive

RTOL = 1e-12
ATOL = 1e-14
_U_MIN = math.log(1e-12)     # z0 - 1 >= 1e-12 (Grossman: F(1) = 0)
_U_MAX = math.log(1e8)


@dataclass
class StripState:
    """A strip state and its diagnostics (all in the scaled variables)."""

    L: float
    f: float
    crs: CRSet
    z0: float                   #: Z(0), the densest point (elastic wall)
    z1: float                   #: Z(1), at the driving wall
    int_Q: float                #: ∫_0^1 Q(Z) dx
    f_max: float                #: sup of feasible f at this L
    method: str = "shooting"
    x: np.ndarray = field(default=None, repr=False)
    Z: np.ndarray = field(default=None, repr=False)
    _sol: object = field(default=None, repr=False)

    @property
    def lam(self) -> float:
        """The multiplier of (F40) in 1D: ``∫Q dx / H(Z(1))``."""
        return float(self.int_Q / self.crs.H(self.z1))

    def Z_at(self, x) -> np.ndarray:
        """Z at arbitrary x in [0, 1] (dense output of the integrator, or FE interpolation)."""
        x = np.asarray(x, dtype=float)
        if self._sol is not None:
            return self._sol(x)[0]
        return np.interp(x, self.x, self.Z)

    def Psi_at(self, x) -> np.ndarray:
        return self.crs.psi(self.Z_at(x))

    def as_dict(self) -> dict:
        return {"L": self.L, "f": self.f, "crs": self.crs.name, "z0": self.z0, "z1": self.z1,
                "int_Q": self.int_Q, "lam": self.lam, "f_max": self.f_max, "method": self.method}


def _sqrt(t: float) -> float:
    """``math.sqrt`` with numpy's NaN below zero (trial steps of the integrator below z = 1)."""
    return math.sqrt(t) if t >= 0.0 else math.nan


def _integrate(crs: CRSet, L: float, z0: float, dense: bool = False):
    """Integrate ``z' = w/F(z), w' = L Q(z), m' = 1/z`` from x = 0 (w = F z' = psi')."""

    def rhs(x, y):
        # Python floats: the same IEEE arithmetic as numpy scalars at a quarter of the cost
        z, w = float(y[0]), float(y[1])
        try:
            _, F, Q, _ = crs.formulas(z, _sqrt)
            return [w / F, L * Q, 1.0 / z]
        except ZeroDivisionError:             # numpy's inf: a trial step the integrator rejects
            return [math.nan] * 3

    # trial steps below z = 1 give NaN and are rejected
    with np.errstate(invalid="ignore"):
        sol = solve_ivp(rhs, (0.0, 1.0), [z0, 0.0, 0.0], method="DOP853", rtol=RTOL, atol=ATOL,
                        dense_output=dense)
    if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
        raise RuntimeError(f"strip integration failed at z0 = {z0!r}: {sol.message}")
    return sol


def _z0_min(crs: CRSet) -> float:
    return 1.0 + math.exp(_U_MIN) if crs.F_vanishes_at_close_packing else 1.0


def _mass(crs: CRSet, L: float, z0: float) -> float:
    return float(_integrate(crs, L, z0).y[2, -1])


@lru_cache(maxsize=256)
def _f_max_cached(crs: CRSet, L: float) -> float:
    return _mass(crs, L, _z0_min(crs))


def f_max(L: float, crs: Optional[CRSet] = None) -> float:
    """Largest feasible area fraction at this L: the strip with ``Z(0) -> 1``."""
    L = require_positive("L", L)
    return _f_max_cached(crs or get_crs(), L)


def check_f(L: float, f: float, crs: CRSet) -> float:
    """Validate ``0 < f < f_max(L)``; raises :class:`~fegran.base.errors.ParameterError` naming the range."""
    fm = f_max(L, crs)
    f = float(f)
    if not (0.0 < f < fm):
        raise ParameterError("f", f, f"in (0, f_max(L)) = (0, {fm:.6g}) at the {crs.name} coefficient L = {L:g}")
    return f


class MassTable:
    """The masses ``∫ 1/Z dx`` already integrated at one ``L``: ``u = log(z0 - 1) -> mass``.

    Continuation in ``f`` for :func:`shoot`: a root search given a table starts
    from the masses integrated before at this ``L`` (inverse interpolation through
    the nearest ones, :meth:`root`) and adds its own, so a sweep over ``f`` at
    fixed ``L`` costs 2 to 4 integrations per state instead of ~16.  The root is
    the one the search from scratch finds (the same integrations), to the
    round-off of the masses: ``z0 - 1`` agrees to ~1e-12 relative.
    """

    #: a mass within this relative distance of f is at the round-off of the integrations (measured:
    #: a few 1e-15 where the mass is flat in u, near f_max, where Brent's xtol in u is below it); its u is a root
    MASS_RTOL = 1e-14

    def __init__(self, L: float, crs: Optional[CRSet] = None):
        self.crs = crs or get_crs()
        self.L = require_positive("L", L)
        self.zmin = _z0_min(self.crs)
        self.masses: dict = {}
        self.integrations = 0                 #: integrations done (the cost)

    def mass(self, u: float) -> float:
        m = self.masses.get(u)
        if m is None:
            m = self.masses[u] = _mass(self.crs, self.L, max(1.0 + math.exp(u), self.zmin))
            self.integrations += 1
        return m

    def _bracket(self, f: float, lo: float, hi: float) -> Tuple[float, float]:
        """The tightest tabulated ``(u_a, u_b)`` with ``mass(u_a) > f > mass(u_b)`` (the mass decreases with u)."""
        above = [u for u, m in self.masses.items() if m > f]
        below = [u for u, m in self.masses.items() if m < f]
        return max(above, default=lo), min(below, default=hi)

    def _predict(self, f: float) -> Optional[Tuple[float, float]]:
        """``(u1, du)``: the tabulated ``u1`` whose mass is nearest to ``f`` and the correction to the root.

        Inverse interpolation of ``u(s)``, ``s = log(mass/(f_max - mass))``
        (nearly linear both where the strip is dilute, ``Z ~ 1/f``, and where
        ``Z(0) -> 1``, ``f_max - f ~ (z0 - 1)^p``) through ``u1`` and the next nearest masses, each one
        at least ``1e-9`` apart in ``u`` so that round-off in the masses does not
        spoil the slope: quadratic through three points, linear through two.
        """
        fm = f_max(self.L, self.crs)
        lf = math.log(f / (fm - f))
        near = sorted((abs(math.log(m / (fm - m)) - lf), u, math.log(m / (fm - m)))
                      for u, m in self.masses.items() if 0.0 < m < fm)
        if not near:
            return None
        pts = [near[0][1:]]
        # the other nodes spread on the scale of the step to take (a tight cluster of masses
        # gives a good slope but no curvature), else merely distinct
        for spread in (0.25 * near[0][0], 0.0):
            for _, u, lm in near[1:]:
                if all(abs(u - v) > 1e-9 * max(1.0, abs(v)) and abs(lm - w) > spread for v, w in pts):
                    pts.append((u, lm))
                    if len(pts) == 3:
                        break
            if len(pts) == 3:
                break
        if len(pts) < 2:
            return None
        (u1, l1), (u2, l2) = pts[:2]
        d12 = (u2 - u1) / (l2 - l1)
        du = (lf - l1) * d12
        if len(pts) == 3:                      # Newton form of the quadratic through the three
            u3, l3 = pts[2]
            d123 = ((u3 - u2) / (l3 - l2) - d12) / (l3 - l1)
            du += (lf - l1) * (lf - l2) * d123
        return u1, du

    def root(self, f: float, lo: float, hi: float, xtol: float = 1e-14, rtol: float = 4 * np.finfo(float).eps,
             steps: int = 6) -> float:
        """``u`` with ``mass(u) = f`` in ``(lo, hi)`` (``mass(lo) > f > mass(hi)``), to ``xtol + rtol |u|``.

        Up to ``steps`` interpolation steps from the tabulated masses
        (``_predict``); a tabulated ``u`` whose correction is below the
        tolerance, or whose mass is ``f`` to :attr:`MASS_RTOL`, is the root.
        Then (rarely) Brent's method on the tightest bracket.
        """
        g = lambda u: self.mass(u) - f  # noqa: E731
        for _ in range(steps):
            p = self._predict(f)
            if p is None:
                break
            u1, du = p
            if abs(du) <= xtol + rtol * abs(u1) or abs(self.masses[u1] - f) <= self.MASS_RTOL * f:
                return u1
            a, b = self._bracket(f, lo, hi)
            if not a < u1 + du < b:
                break
            if abs(g(u1 + du)) <= self.MASS_RTOL * f:
                return u1 + du
        a, b = self._bracket(f, lo, hi)
        return brentq(g, a, b, xtol=xtol, rtol=rtol, maxiter=200)


def shoot(L: float, f: float, crs: Optional[CRSet] = None, n_out: int = 401,
          table: Optional[MassTable] = None) -> StripState:
    """The strip state by shooting on ``z0 = Z(0)`` (see module docstring); ``L``: the set's own coefficient.

    ``table``: a :class:`MassTable` of this ``L`` and CR set, to start the root
    search from the masses integrated before at this ``L`` (continuation in
    ``f``; default: from scratch, Brent's method on the whole bracket of ``z0``).
    """
    crs = crs or get_crs()
    L = require_positive("L", L)
    f = check_f(L, f, crs)
    if table is None:
        table = MassTable(L, crs)
    elif table.L != L or table.crs != crs:
        raise ValueError(f"the mass table is for L = {table.L:g} ({table.crs.name}), not L = {L:g} ({crs.name})")
    zmin = table.zmin
    fm = f_max(L, crs)
    # Grossman: F(1) = 0, so the bracket starts at z0 - 1 = 1e-12; JR: F(1) > 0, z0 = 1 is admissible
    u_lo = math.log(zmin - 1.0) if zmin > 1.0 else -40.0
    u_hi = _U_MAX
    if not any(m < f for m in table.masses.values()) and table.mass(u_hi) > f:
        raise ParameterError("f", f, f"> {table.mass(u_hi):.3e} (Z(0) would exceed 1e8)")
    u = table.root(f, u_lo, u_hi)
    z0 = 1.0 + math.exp(u)
    sol = _integrate(crs, L, z0, dense=True)
    x = np.linspace(0.0, 1.0, n_out)
    Z = sol.sol(x)[0]
    w1 = sol.y[1, -1]
    return StripState(L=L, f=f, crs=crs, z0=z0, z1=float(sol.y[0, -1]), int_Q=float(w1 / L),
                      f_max=fm, method="shooting", x=x, Z=Z, _sol=sol.sol)
