r"""The weak form of the friction model, written once for any gradient operator.

The equations are those of :mod:`fegran.evolve.model` (its docstring and
``docs/evolve.md`` derive them).  Written as

.. math::  \int_h \partial_t S(u)\cdot \chi + G(u; \chi) + \int_h A(u)\cdot\chi = 0,

with the storage ``S = (nt, E)`` (lumped, vertex rule), the operators
``G = G_n + G_E`` and the algebraic row ``A`` of the jamming field
``q - p_j(nt)``, each a function of the fields *and their gradients*.  A field
is passed as a pair ``(value, gradient)``: the 2D run (:class:`fegran.evolve.model.Evolution`)
passes ``(c, grad c)``; the linearisation about the y-independent strip
(:mod:`fegran.evolve.dispersion`) passes, on a 1D mesh, ``(c0 + dc, [c0', 0] + [dc', k dc])``
for a lateral mode ``dc(x) cos(k y)``, so that every bilinear term is the
y-average of the 2D one (up to the common factor 1/2).  Nothing here knows
which of the two it is.

A time-dependent model that plugs into :class:`fegran.evolve.dispersion.Dispersion`
provides the same four members: ``n_fields``, ``storage``, ``operators``, ``algebraic``
(and ``base_state`` for the strip it is linearised about).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, Tuple

import ufl

from fegran.base.mesh import DRIVING_WALL
from fegran.constitutive.relations import CRSet

#: a field as (value, gradient), both UFL expressions
Field = Tuple[Any, Any]


@dataclass
class FrictionForms:
    """The friction model's residual terms; the coefficients are UFL constants (or floats).

    ``D`` the mobility, ``L`` the CR set's loss coefficient, ``nt_jam``, ``P_jam``
    (``1/(L lam_strip)``) and ``p_floor`` (absolute) of the close-packing
    safeguard.  Fields ``u = (nt, pi = log p, q)``; tests ``(phi, w, r)``.
    """

    crs: CRSet
    D: Any
    L: Any
    nt_jam: Any
    P_jam: Any
    p_floor: Any

    n_fields = 3
    names = ("nt", "pi", "q")

    def jamming_pressure(self, nt):
        """``p_j(nt) = P_j s^2``, ``s = (nt - nt_jam)_+/(1 - nt)`` (UFL)."""
        s = ufl.max_value(nt - self.nt_jam, 0.0) / (1.0 - nt)
        return self.P_jam * s * s

    def fields(self, u: Sequence[Field]) -> dict:
        """Derived fields of ``u = ((nt, grad nt), (pi, grad pi), (q, grad q))``."""
        (nt, g_nt), (pi, g_pi), (q, g_q) = u
        p = ufl.exp(pi)
        zv = ufl.variable(1.0 / nt)
        t, F, Q, H = self.crs.ufl(zv)
        t_z = ufl.diff(t, zv)                      # exact t'(z) from the CR set's formula
        grad_p = p * g_pi
        grad_z = -g_nt / nt**2
        # q is the P1 interpolant of the jamming pressure (vertex rule), so its gradient
        # feels a node approaching close packing; a quadrature-point p_j would not.
        # Thermal floor of a jammed core: the loss p^{3/2} Q becomes (p^{3/2} - chi p_f^{3/2}) Q,
        # chi = q/(p + q) the contact share of the pressure (0 wherever nt <= nt_jam); the
        # source chi p_f^{3/2} Q stays finite as p -> 0, so p returns to p_f from below
        chi = q / (p + q)
        loss = (p ** 1.5 - chi * self.p_floor ** 1.5) * Q
        return dict(nt=nt, p=p, z=zv, t=t, F=F, Q=Q, H=H, t_z=t_z, grad_p=grad_p, grad_z=grad_z,
                    T=p * t, E=p * t / zv, q=q, grad_ptot=grad_p + g_q, loss=loss)

    def storage(self, u: Sequence[Field], tests: Sequence[Field]):
        """``S(u) . chi = nt phi + E w`` (integrate with the vertex rule)."""
        c = self.fields(u)
        (phi, _), (w, _), _ = tests
        return c["nt"] * phi + c["E"] * w

    def algebraic(self, u: Sequence[Field], tests: Sequence[Field]):
        """``(q - p_j(nt)) r`` (vertex rule: ``q_i = p_j(nt_i)`` at every node)."""
        (nt, _), _, (q, _) = u
        _, _, (r, _) = tests
        return (q - self.jamming_pressure(nt)) * r

    def operators(self, u: Sequence[Field], tests: Sequence[Field], dx, dxL, ds):
        """``G_n(u; phi) + G_E(u; w)`` of :mod:`fegran.evolve.model` (``ds`` the whole boundary measure)."""
        c = self.fields(u)
        (_, g_phi), (w, g_w), _ = tests
        D, L = self.D, self.L
        p, z = c["p"], c["z"]
        J = ufl.sqrt(p) * (c["F"] * c["t"] / c["t_z"]) * c["grad_p"] + p ** 1.5 * c["F"] * c["grad_z"]
        gpt = c["grad_ptot"]          # v = -D grad(p + q)/nt
        Gn = D * ufl.inner(gpt, g_phi) * dx
        # the source terms (pressure work v.grad p and the loss) are lumped (vertex rule):
        # each node's energy balance then sees its own p, not that of a neighbour -- at the
        # edge of a jammed core p drops by 1e3 across one cell, and a quadrature-point
        # p^{3/2} or grad-p work from the gas side would swamp the core node's tiny E
        GE = ufl.inner(D * (c["T"] + z * p) * gpt + J, g_w) * dx \
            + (D * z * ufl.inner(gpt, c["grad_p"]) + L * c["loss"]) * w * dxL \
            - ufl.sqrt(p) * c["H"] * w * ds(DRIVING_WALL)
        return Gn + GE


def with_grad(u) -> list:
    """``[(c, grad c)]`` of the components of a mixed function or of test functions (2D and 1D)."""
    comps = ufl.split(u) if not isinstance(u, (tuple, list)) else u
    return [(c, ufl.grad(c)) for c in comps]


__all__ = ["FrictionForms", "Field", "with_grad"]
