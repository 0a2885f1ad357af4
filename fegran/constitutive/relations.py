r"""Constitutive relations (CRs) and the scaled functions F, Q, H of (energy2).

Steady states obey ``p = const`` and ``div(kappa grad T) = I`` (energy1).  With
the scaled inverse density ``z = n_c/n`` (``z = 1`` is hexagonal close packing,
``n_c = 2/(sqrt(3) d^2)``) the constant pressure fixes ``T = T0 t(z)`` and,
lengths scaled by ``L_x``, the energy balance becomes

.. math::  \nabla\cdot(F(z)\nabla z) = \mathcal{L}\,Q(z)        \qquad (energy2)

with the driving wall flux ``F dz/dx = L lam H(z)`` at x = 1 (F40).  Each CR set
below is written once, as plain arithmetic on a generic ``z`` with a ``sqrt``
supplied by the caller; the same code is evaluated on numpy arrays, on UFL
expressions (for the dolfinx forms) and on truncated Taylor series
(:class:`Jet`), which gives the z-derivatives exactly (to round-off, no finite
differences) and from them the psi-derivatives ``(.)_Psi = F^{-1} d(.)/dz`` of
the weakly nonlinear theory.  The derivatives cannot drift from the functions.

Grossman, Zhou & Ben-Naim (1997) [the paper's CRs]
---------------------------------------------------
``p = n T (n_c + n)/(n_c - n)``, ``l = (n_c - n)/(sqrt(8) n d (n_c - a n))``,
``kappa = n l T^{1/2}``, ``I = (1 - r^2) n T^{3/2}/(gamma l)``, and the wall
flux ``q ∝ n T^{1/2}``.  With ``n = n_c/z``:

* ``T ∝ t(z) = z (z-1)/(z+1)``
* ``kappa grad T = T0^{3/2}/(sqrt(8) d) * (z-1)/(z-a) t^{1/2} t'(z) grad z``
* ``I = (1-r^2) sqrt(8) d n_c^2 T0^{3/2}/gamma * (z-a)/((z-1) z^2) t^{3/2}``

Dividing, with ``x -> x/L_x`` and ``n_c^2 d^4 = 4/3``, gives (energy2) with
``F = (z-1)/(z-a) t^{1/2} t'``, ``Q = (z-a)/((z-1) z^2) t^{3/2}``,
``H = t^{1/2}/z`` and the paper's ``L = (32/(3 gamma)) (L_x/d)^2 (1 - r^2)``.

Jenkins & Richman (1985), 2D Enskog forms (Khain & Meerson 2002)
----------------------------------------------------------------
``p = n T (1 + 2G)``, ``G = nu (1 - 7 nu/16)/(1 - nu)^2``, ``nu = nu_c/z`` with
``nu_c = pi/(2 sqrt 3)``; ``kappa = (2G/sqrt(pi)) n d T^{1/2}
[1 + (9 pi/16)(1 + 2/(3G))^2]``, ``I = (4/sqrt(pi)) (1-r^2) G n T^{3/2}/d``.

* ``t(z) = z/(1 + 2 G)``
* ``F = (4 nu_c/pi) (G/z) [1 + (9 pi/16)(1 + 2/(3G))^2] t^{1/2} t'``
* ``Q = G t^{3/2}/(nu_c z)``, ``H = t^{1/2}/z``
* ``L_JR = (8 nu_c^2/pi) (L_x/d)^2 (1 - r^2) = (pi gamma/16) L``

The prefactors are chosen so that F, Q, H of both sets have the same dilute
limits ``F -> z^{1/2}``, ``Q -> z^{-1/2}``, ``H -> z^{-1/2}``.  The dilute
limits of the JR set are the 2D Chapman-Enskog values (first Sonine
approximation, elastic disks, m = 1, energy per particle T):
``kappa_0 = 2 T^{1/2}/(sqrt(pi) d)`` and the collisional loss
``I_0 = sqrt(pi) (1 - r^2) n^2 d T^{3/2}``; tests check both.  The Grossman set
has the same dilute *forms* (``kappa ∝ T^{1/2}/d``, ``I ∝ n^2 d T^{3/2}``) with
fitted constants, ``gamma = 2.26`` instead of Chapman-Enskog's ``16/pi``; that
ratio is exactly the conversion ``L_JR/L = pi gamma/16``
(:func:`L_paper_to_jr`).

The JR equation of state has its pole at ``nu = 1``, beyond hexagonal close
packing, so ``F(1) > 0`` for that set: states with ``z < 1`` are not excluded by
the CRs and the solvers enforce ``z >= 1`` as a bound.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Tuple

import numpy as np

A_GROSSMAN = 1.0 - math.sqrt(3.0 / 8.0)   #: free-volume constant a of the mean free path
GAMMA_PAPER = 2.26                         #: the paper's gamma in L = 32/(3 gamma) (Lx/d)^2 (1-r^2)
NU_C = math.pi / (2.0 * math.sqrt(3.0))    #: area fraction of hexagonal close packing
#: ``z <= 1 + CLOSE_PACKED_TOL`` counts as close-packed (the bound z >= 1 active): the one tolerance of the
#: diagnostics (close-packed dofs and area), the active set of the 2D stability pencils and of the
#: continuation tangent.  The bound-constrained SNES puts active dofs at z = 1 to round-off, and the
#: inactive ones measured so far stay above 1 + 1e-3, so any value in between gives the same sets.
CLOSE_PACKED_TOL = 1e-6


def L_from_physical(Lx_over_d: float, one_minus_r2: float, gamma: float = GAMMA_PAPER) -> float:
    """The paper's coefficient ``L = (32/(3 gamma)) (L_x/d)^2 (1 - r^2)``."""
    return 32.0 / (3.0 * gamma) * Lx_over_d**2 * one_minus_r2


def L_paper_to_jr(L: float, gamma: float = GAMMA_PAPER) -> float:
    """JR coefficient of the *same physical box* as the paper's ``L``.

    ``(L_x/d)^2 (1-r^2) = 3 gamma L/32`` and ``L_JR = (8 nu_c^2/pi)(L_x/d)^2(1-r^2)``,
    so ``L_JR = (pi gamma/16) L`` (= 0.44375 L for gamma = 2.26).
    """
    return 8.0 * NU_C**2 / math.pi * 3.0 * gamma / 32.0 * L


# ---------------------------------------------------------------------------
# Truncated Taylor arithmetic: exact derivatives of the CR formulas
# ---------------------------------------------------------------------------
class Jet:
    """Truncated Taylor series ``sum_n c[n] eps^n`` with numpy-array coefficients.

    Evaluating a formula on ``Jet.variable(z, K)`` gives ``c[n] = f^(n)(z)/n!``
    for n <= K, to round-off.
    """

    __array_priority__ = 1000

    def __init__(self, c):
        self.c = [np.asarray(ci, dtype=float) for ci in c]

    @classmethod
    def variable(cls, z, order: int) -> "Jet":
        z = np.asarray(z, dtype=float)
        return cls([z, np.ones_like(z)] + [np.zeros_like(z)] * (order - 1))

    @property
    def K(self) -> int:
        return len(self.c) - 1

    def _lift(self, o) -> "Jet":
        if isinstance(o, Jet):
            return o
        o = np.asarray(o, dtype=float)
        return Jet([o + 0.0 * self.c[0]] + [0.0 * self.c[0]] * self.K)

    def __add__(self, o):
        o = self._lift(o)
        return Jet([a + b for a, b in zip(self.c, o.c)])

    __radd__ = __add__

    def __neg__(self):
        return Jet([-a for a in self.c])

    def __sub__(self, o):
        return self + (-self._lift(o))

    def __rsub__(self, o):
        return self._lift(o) - self

    def __mul__(self, o):
        o = self._lift(o)
        return Jet([sum(self.c[k] * o.c[n - k] for k in range(n + 1)) for n in range(self.K + 1)])

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = self._lift(o)
        q = []
        for n in range(self.K + 1):
            s = self.c[n] - sum(o.c[k] * q[n - k] for k in range(1, n + 1))
            q.append(s / o.c[0])
        return Jet(q)

    def __rtruediv__(self, o):
        return self._lift(o) / self

    def __pow__(self, p):
        p = float(p)
        a = self.c
        u = [a[0] ** p]
        for n in range(1, self.K + 1):
            u.append(sum((p * k - (n - k)) * a[k] * u[n - k] for k in range(1, n + 1)) / (n * a[0]))
        return Jet(u)

    def sqrt(self):
        return self ** 0.5


def _np_sqrt(x):
    return x.sqrt() if isinstance(x, Jet) else np.sqrt(x)


# ---------------------------------------------------------------------------
# CR sets
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CRSet:
    """One set of constitutive relations, reduced to the functions of (energy2).

    A subclass writes ``t, F, Q, H`` once, as formulas in ``z`` and a
    ``sqrt`` it is handed (:meth:`formulas`).  This class evaluates them on
    numpy arrays, on UFL expressions and on Taylor jets (derivatives).
    Solvers only ever see this interface, never which set they run.
    """

    name: str = field(init=False, default="base")

    def formulas(self, z, sqrt: Callable) -> Tuple:
        """Return ``(t, F, Q, H)`` at ``z``; ``sqrt`` is numpy's, UFL's or a jet's."""
        raise NotImplementedError

    def convert_L(self, L_paper: float) -> float:
        """This set's scaled coefficient for the physical box of the paper's ``L``."""
        raise NotImplementedError

    # -- values and derivatives ---------------------------------------------
    def _eval(self, z, which: int):
        return self.formulas(np.asarray(z, dtype=float), np.sqrt)[which]

    def t(self, z):
        return self._eval(z, 0)

    def F(self, z):
        return self._eval(z, 1)

    def Q(self, z):
        return self._eval(z, 2)

    def H(self, z):
        return self._eval(z, 3)

    def derivatives(self, z, order: int = 3) -> dict:
        """z-derivatives of t, F, Q, H up to ``order``: keys like ``"Q"``, ``"Q_z1"``, ``"F_z2"``."""
        jet = Jet.variable(z, order)
        out = {}
        for name, val in zip("tFQH", self.formulas(jet, _np_sqrt)):
            for n in range(order + 1):
                key = name if n == 0 else f"{name}_z{n}"
                out[key] = val.c[n] * math.factorial(n)
        return out

    def dF(self, z):
        return self.derivatives(z, 1)["F_z1"]

    def dQ(self, z):
        return self.derivatives(z, 1)["Q_z1"]

    def dH(self, z):
        return self.derivatives(z, 1)["H_z1"]

    def psi_derivatives(self, z) -> dict:
        """``(.)_Psi = F^{-1} d(.)/dz`` applied 1-3 times to Q and H, once and twice to F.

        Keys ``Q_psi1..3``, ``H_psi1..3``, ``F_psi1``, ``F_psi2`` (the
        coefficients of F130-F260).  Chain rule on exact z-derivatives.
        """
        d = self.derivatives(z, 3)
        F, F1, F2 = d["F"], d["F_z1"], d["F_z2"]
        out = {}
        for g in ("Q", "H", "F"):
            g1, g2, g3 = d[g + "_z1"], d[g + "_z2"], d[g + "_z3"]
            out[g + "_psi1"] = g1 / F
            out[g + "_psi2"] = (g2 / F - g1 * F1 / F**2) / F
            out[g + "_psi3"] = (g3 / F**2 - 3 * g2 * F1 / F**3 - g1 * F2 / F**3 + 3 * g1 * F1**2 / F**4) / F
        return out

    def Q_psi(self, z):
        """``Q_Psi = Q'(z)/F(z)``, the potential of the stability operator (F130)."""
        d = self.derivatives(z, 1)
        return d["Q_z1"] / d["F"]

    def H_psi(self, z):
        d = self.derivatives(z, 1)
        return d["H_z1"] / d["F"]

    @property
    def F_vanishes_at_close_packing(self) -> bool:
        """True when ``F(1) = Q(1) = 0``: z = 1 is then an exact local solution."""
        return abs(float(self.F(1.0))) < 1e-12

    # -- UFL versions (for the dolfinx forms) --------------------------------
    def ufl(self, z):
        """``(t, F, Q, H)`` as UFL expressions of the UFL ``z``."""
        import ufl

        return self.formulas(z, ufl.sqrt)

    # -- psi = int_1^z F and its inverse ------------------------------------
    def psi(self, z) -> np.ndarray:
        """``psi(z) = int_1^z F(s) ds`` (F20), ~1e-14 relative for 1 <= z <= 1e8.

        Gauss-Legendre panels in ``u = log(z - 1)``, which resolves the
        algebraic vanishing of F at close packing.
        """
        zz = np.asarray(z, dtype=float)
        if np.any(zz < 1.0):
            raise ValueError("psi(z) needs z >= 1")
        z1 = np.atleast_1d(zz).ravel()
        out = np.zeros_like(z1)
        pos = z1 > 1.0
        umax = np.log(z1[pos] - 1.0)
        umin = np.minimum(-80.0, umax - 1.0)
        x, w = _GL
        edges = np.linspace(0.0, 1.0, 25)
        total = np.zeros_like(umax)
        for e0, e1 in zip(edges[:-1], edges[1:]):
            a_ = umin + (umax - umin) * e0
            b_ = umin + (umax - umin) * e1
            u = 0.5 * (b_ - a_)[:, None] * x[None, :] + 0.5 * (b_ + a_)[:, None]
            s = np.exp(u)
            total += 0.5 * (b_ - a_) * np.sum(w[None, :] * self.F(1.0 + s) * s, axis=1)
        out[pos] = total
        return out.reshape(zz.shape)

    def z_of_psi(self, psi, zmax: float = 1e8) -> np.ndarray:
        """Inverse of :meth:`psi`: safeguarded Newton in ``log(z - 1)`` (psi' = F > 0)."""
        pp = np.asarray(psi, dtype=float)
        if np.any(pp < 0.0):
            raise ValueError("psi must be >= 0")
        p1 = np.atleast_1d(pp).ravel()
        out = np.ones_like(p1)
        pos = p1 > 0
        target = np.log(p1[pos])
        lo = np.full(target.shape, -80.0)
        hi = np.full(target.shape, np.log(zmax - 1.0))
        u = np.clip((2.0 / 3.0) * np.log(1.5 * p1[pos]), lo + 1.0, hi - 1.0)  # large-z guess
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(200):
                zz = 1.0 + np.exp(u)
                ps = self.psi(zz)
                g = np.log(ps) - target
                lo = np.where(g < 0, u, lo)
                hi = np.where(g > 0, u, hi)
                dg = self.F(zz) * np.exp(u) / ps          # d log(psi) / du
                un = u - g / dg
                bad = ~np.isfinite(un) | (un <= lo) | (un >= hi)
                un = np.where(bad, 0.5 * (lo + hi), un)
                done = np.all(np.abs(un - u) < 1e-13 * np.maximum(1.0, np.abs(u)))
                u = un
                if done:
                    break
        out[pos] = 1.0 + np.exp(u)
        return out.reshape(pp.shape)


_GL = np.polynomial.legendre.leggauss(20)


@dataclass(frozen=True)
class Grossman(CRSet):
    """Grossman-Zhou-Ben-Naim CRs (the paper's), free-volume constant ``a``."""

    a: float = A_GROSSMAN
    name: str = field(init=False, default="grossman")

    def __post_init__(self):
        if not (0.0 <= self.a < 1.0):
            raise ValueError(f"a must be in [0, 1), got a = {self.a}")

    def formulas(self, z, sqrt):
        a = self.a
        t = z * (z - 1) / (z + 1)
        dt = (z * z + 2 * z - 1) / ((z + 1) * (z + 1))      # t'(z)
        st = sqrt(t)
        F = (z - 1) / (z - a) * st * dt
        # Q = (z-a)/((z-1) z^2) t^{3/2}, with t/(z-1) = z/(z+1) cancelled: finite at z = 1
        Q = (z - a) / (z * (z + 1)) * st
        H = st / z
        return t, F, Q, H

    def convert_L(self, L_paper: float) -> float:
        return float(L_paper)


@dataclass(frozen=True)
class JenkinsRichman(CRSet):
    """Jenkins-Richman 2D Enskog CRs, normalised to the dilute limits of :class:`Grossman`."""

    name: str = field(init=False, default="jr")

    def formulas(self, z, sqrt):
        nu = NU_C / z
        G = nu * (1 - 7 * nu / 16) / ((1 - nu) * (1 - nu))
        # t = z/(1+2G); t' by the quotient rule with dG/dz = dG/dnu * (-nu/z)
        dG_dnu = ((1 - 7 * nu / 8) * (1 - nu) + 2 * nu * (1 - 7 * nu / 16)) / ((1 - nu) * (1 - nu) * (1 - nu))
        dG = -dG_dnu * nu / z
        t = z / (1 + 2 * G)
        dt = (1 + 2 * G - 2 * z * dG) / ((1 + 2 * G) * (1 + 2 * G))
        st = sqrt(t)
        c = 1 + 2 / (3 * G)
        F = 4 * NU_C / math.pi * G / z * (1 + 9 * math.pi / 16 * c * c) * st * dt
        Q = G * t * st / (NU_C * z)
        H = st / z
        return t, F, Q, H

    def convert_L(self, L_paper: float) -> float:
        return L_paper_to_jr(L_paper)


def get_crs(name: str = "grossman", a: float = A_GROSSMAN) -> CRSet:
    """The CR set by name: ``"grossman"`` (default, constant ``a``) or ``"jr"``."""
    if name == "grossman":
        return Grossman(a=a)
    if name == "jr":
        return JenkinsRichman()
    raise ValueError(f"crs must be one of 'grossman', 'jr'; got {name!r}")
