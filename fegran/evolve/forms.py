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
provides the same members: ``n_fields``, ``storage``, ``operators``, ``algebraic``
and ``strip_guess`` (the start of the solve for the strip it is linearised about).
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
    #: factor of the driving-wall flux (None: 1); 0 with ``L = 0`` is a closed elastic gas
    drive: Any = None

    n_fields = 3
    names = ("nt", "pi", "q")

    def jamming_pressure(self, nt):
        """``p_j(nt) = P_j s^2``, ``s = (nt - nt_jam)_+/(1 - nt)`` (UFL)."""
        s = ufl.max_value(nt - self.nt_jam, 0.0) / (1.0 - nt)
        return self.P_jam * s * s

    def strip_guess(self, strip, x) -> list:
        """Nodal values of ``(nt, pi, q)`` of the strip ``strip`` (a StripState) at points ``x``:
        ``1/Z(x)``, ``log(1/(L lam))``, 0 (the start of the discrete-strip solve)."""
        import math

        import numpy as np

        n = x.shape[1]
        return [1.0 / strip.Z_at(x[0]), np.full(n, math.log(1.0 / (strip.L * strip.lam))), np.zeros(n)]

    def fields(self, u: Sequence[Field]) -> dict:
        """Derived fields of ``u = ((nt, grad nt), (pi, grad pi), (q, grad q))``."""
        (nt, g_nt), (pi, g_pi), (q, g_q) = u[:3]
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
                    T=p * t, E=p * t / zv, q=q, grad_ptot=grad_p + g_q, loss=loss,
                    # the heat flux K T^(1/2) grad T in the unknowns (p, z)
                    heat_flux=ufl.sqrt(p) * (F * t / t_z) * grad_p + p ** 1.5 * F * grad_z)

    def storage(self, u: Sequence[Field], tests: Sequence[Field]):
        """``S(u) . chi = nt phi + E w`` (integrate with the vertex rule)."""
        c = self.fields(u)
        (phi, _), (w, _) = tests[:2]
        return c["nt"] * phi + c["E"] * w

    def algebraic(self, u: Sequence[Field], tests: Sequence[Field]):
        """``(q - p_j(nt)) r`` (vertex rule: ``q_i = p_j(nt_i)`` at every node)."""
        (nt, _), _, (q, _) = u[:3]
        _, _, (r, _) = tests[:3]
        return (q - self.jamming_pressure(nt)) * r

    def operators(self, u: Sequence[Field], tests: Sequence[Field], dx, dxL, ds):
        """``G_n(u; phi) + G_E(u; w)`` of :mod:`fegran.evolve.model` (``ds`` the whole boundary measure)."""
        c = self.fields(u)
        (_, g_phi), (w, g_w) = tests[:2]
        D, L = self.D, self.L
        p, z = c["p"], c["z"]
        gpt = c["grad_ptot"]          # v = -D grad(p + q)/nt
        Gn = D * ufl.inner(gpt, g_phi) * dx
        # the source terms (pressure work v.grad p and the loss) are lumped (vertex rule):
        # each node's energy balance then sees its own p, not that of a neighbour -- at the
        # edge of a jammed core p drops by 1e3 across one cell, and a quadrature-point
        # p^{3/2} or grad-p work from the gas side would swamp the core node's tiny E
        GE = ufl.inner(D * (c["T"] + z * p) * gpt + c["heat_flux"], g_w) * dx \
            + (D * z * ufl.inner(gpt, c["grad_p"]) + L * c["loss"]) * w * dxL - self.wall_flux(c, w, ds)
        return Gn + GE

    def wall_flux(self, c: dict, w, ds):
        """``∫_{x=1} p^{1/2} H(z) w ds`` (times ``drive`` if set): the heat the driving wall puts in."""
        wall = ufl.sqrt(c["p"]) * c["H"] * w * ds(DRIVING_WALL)
        return wall if self.drive is None else self.drive * wall


@dataclass
class InertialForms(FrictionForms):
    r"""The inertial model: the friction model's fields plus the mass flux ``j = nt v`` (docs/evolve.md).

    Momentum with inertia and the model friction ``-n v/tau`` (scaled, ``eps = tau/t_0``):

    .. math::  \epsilon\,(\partial_t j + \nabla\cdot(j\otimes j/nt)) = -D\,\nabla(p + q) - j,

    continuity ``d(nt)/dt + div j = 0`` and the same energy equation, in which
    the friction model's ``-D grad(p + q)`` is replaced by ``j`` wherever it stands
    for the mass flux.  ``eps -> 0`` gives ``j = -D grad(p + q)``: the friction
    model.  ``j`` is piecewise constant (DG0), the gradient of a P1 field is, and the
    force is the gradient of the nodal ``P`` below, so a steady state (``j = 0``) has
    ``grad P = 0`` exactly; the friction limit agrees with the friction model's rows
    to O(h^2) (its flux is the pointwise ``p grad(log p) + grad q``).
    The walls are impermeable weakly, as in the friction model: no boundary
    term in the continuity row.  Fields ``u = (nt, pi, q, P, j)``; tests ``(phi, w, r, r_P, s)``;
    ``j`` is passed as ``(value, None)``.

    The driving pressure is a nodal (P1) field ``P``, ``P_i = p_i + q_i`` at every node (an
    algebraic row, vertex rule, like ``q``), so that the force ``-D grad P`` is a discrete
    gradient.  With ``-D grad(exp(pi) + q)`` instead, its cell mean is not one where ``log p``
    varies by orders of magnitude across a cell (the edge of a jammed core: ``p`` falls from
    the gas's to the thermal floor's), and its non-gradient part drives a steady circulation
    of ``j`` (divergence-free in the discrete sense, so the continuity row never sees it) whose
    enthalpy flux drains the dead core nodes' tiny energy (measured: ``|j| ~ 13 D P_strip`` at
    rest, ``p/P_strip ~ 1e-26`` at a core node, and Newton stalling there).
    """

    eps: Any = 1.0
    upwind: Any = 1.0

    n_fields = 5
    names = ("nt", "pi", "q", "P")      #: the scalar (P1) fields; j is the vector (DG0) field J
    #: index of the nodal driving pressure and of the mass flux among the fields
    P_FIELD, J = 3, 4

    @staticmethod
    def elements() -> list:
        """``(family, degree, shape)`` of the fields, for :func:`fegran.base.dolfinx_compat.mixed_space`."""
        return [("Lagrange", 1, None)] * 4 + [("DG", 0, (2,))]

    def strip_guess(self, strip, x) -> list:
        """The friction model's guess, ``P = p`` and ``j = 0``."""
        import numpy as np

        g = super().strip_guess(strip, x)
        return g + [np.exp(g[1]) + g[2], np.zeros((2, x.shape[1]))]

    def storage(self, u: Sequence[Field], tests: Sequence[Field]):
        """``nt phi + E w + eps j.s`` (vertex rule; exact for the DG0 ``j``)."""
        (j, _), (s, _) = u[self.J], tests[self.J]
        return super().storage(u, tests) + self.eps * ufl.inner(j, s)

    def algebraic(self, u: Sequence[Field], tests: Sequence[Field]):
        """``(q - p_j(nt)) r + (P - exp(pi) - q) r_P`` (vertex rule: nodal ``q`` and ``P``)."""
        (pi, _), (q, _), (P, _) = u[1], u[2], u[self.P_FIELD]
        r_P = tests[self.P_FIELD][0]
        return super().algebraic(u, tests) + (P - ufl.exp(pi) - q) * r_P

    def operators(self, u: Sequence[Field], tests: Sequence[Field], dx, dxL, ds):
        """Continuity ``-∫ j.grad phi``, energy, momentum ``∫ (D grad(p + q) + j).s`` (no advection:
        :meth:`advection`, a facet term of the 2D run only)."""
        c = self.fields(u)
        (_, g_phi), (w, g_w) = tests[:2]
        (j, _), (s, _) = u[self.J], tests[self.J]
        grad_P = u[self.P_FIELD][1]
        L = self.L
        p, z = c["p"], c["z"]
        Gn = -ufl.inner(j, g_phi) * dx
        # (E + p) v = (T + z p) j and v.grad p = z j.grad p; the source terms lumped as in the friction model
        GE = ufl.inner(-(c["T"] + z * p) * j + c["heat_flux"], g_w) * dx \
            + (-z * ufl.inner(j, c["grad_p"]) + L * c["loss"]) * w * dxL - self.wall_flux(c, w, ds)
        Gj = ufl.inner(self.D * grad_P + j, s) * dx
        return Gn + GE + Gj

    def advection(self, u: Sequence[Field], tests: Sequence[Field], n, dS):
        r"""``eps ∫_F (j ⊗ v).n . [s]`` over the interior facets, ``v = j/nt``: the DG0 form of
        ``eps div(j ⊗ v)``, with the flux ``{j}(v.n) + (upwind/2)|v.n| [j]`` (``upwind = 1``:
        the upwind flux, the standard stabilisation of a DG advection term; its numerical
        diffusion is ``O(h |v|)``; 0: the central flux).  Quadratic in ``j``, so it does not enter the
        linearisation about a state at rest (the dispersion relation)."""
        (nt, _), (j, _), (s, _) = u[0], u[self.J], tests[self.J]
        vn = ufl.inner(ufl.avg(j), n("+")) / ufl.avg(nt)       # nt is continuous: avg(v).n
        flux = ufl.avg(j) * vn + 0.5 * self.upwind * abs(vn) * (j("+") - j("-"))
        return self.eps * ufl.inner(flux, s("+") - s("-")) * dS


def with_grad(u) -> list:
    """``[(c, grad c)]`` of the components of a mixed function or of test functions (2D and 1D);
    a vector component (the inertial model's ``j``) as ``(c, None)``."""
    comps = ufl.split(u) if not isinstance(u, (tuple, list)) else u
    return [(c, ufl.grad(c)) if len(c.ufl_shape) == 0 else (c, None) for c in comps]


__all__ = ["FrictionForms", "InertialForms", "Field", "with_grad"]
