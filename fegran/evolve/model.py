r"""Time-dependent hydrodynamics of the driven granular gas: the friction-dominated model and the inertial one.

The paper checks its steady theory with time-dependent simulations (its Figs.
2-4) in which shear viscosity is replaced by a small friction force
``-n v/tau``.  This module solves those equations (``EvolveConfig(model="inertial")``:
density, mass flux ``j = nt v`` in DG0 and temperature, momentum
``eps (dj/dt + div(j v)) = -D grad P - j`` (``P = p + q``, a nodal field) with ``eps = tau/t_0``,
:class:`fegran.evolve.forms.InertialForms`, ``docs/evolve.md`` section 9) and their
friction-dominated limit ``eps -> 0`` at fixed ``D`` (``model="friction"``, the default;
docs/model.md, "Time-dependent model"), which the summary below derives; the full
derivation and the scaling constants are in ``docs/evolve.md``.  Summary of the friction model:

Model (scaled)
--------------
Lengths by ``L_x`` (box ``[0,1] x [0,Delta]``), ``n = n_c nt`` (``nt = 1/z``),
pressure by ``n_c T_*`` and temperature by
``T_* = 4 d L_x n_c A^2 w^2/sqrt(pi)`` (so that the wall coefficient is 1),
time by the heat-diffusion time ``t_0 = sqrt(8) n_c d L_x^2/T_*^{1/2}``.
Momentum without inertia gives ``v = -D grad(p)/nt`` with the mobility
``D = tau T_* t_0/L_x^2``, and

.. math::

    \partial_t nt + \nabla\cdot(nt\,v) = 0
        \;\Leftrightarrow\; \partial_t nt = D\,\nabla^2 p                 \qquad (1)

    nt(\partial_t T + v\cdot\nabla T) = -p\nabla\cdot v + \nabla\cdot J - \mathcal{L}\,q(z)\,T^{3/2}  \qquad (2)

with the CRs written through the CR set's ``t, F, Q, H`` only:
``p = T/t(z)`` (Grossman: ``nt T (1+nt)/(1-nt)``), heat flux
``J = K(z) T^{1/2} grad T``, ``K = F/(t^{1/2} t')``, loss ``q = Q/t^{3/2}``,
wall flux ``J.n = h(z) T^{1/2}``, ``h = H/t^{1/2}`` at x = 1 and zero flux
elsewhere; no mass flux through any wall (``grad p . n = 0``).

Unknowns ``(nt, pi = log p)``
-----------------------------
We change variables from ``(nt, T)`` to the density and the log-pressure,
``T = p t(z)``.  Then every term of (2) is a CR-set function times gradients
of ``p`` and ``z``:

.. math::

    J = p^{1/2}\,\frac{F t}{t'}\,\nabla p + p^{3/2} F(z)\,\nabla z,\qquad
    \mathcal{L} q T^{3/2} = \mathcal{L} p^{3/2} Q(z),\qquad
    h T^{1/2} = p^{1/2} H(z).

Why these unknowns: (i) ``nt`` enters (1) linearly, so every (unclipped)
Newton iterate conserves the discrete mass to round-off (below); (ii) ``p = exp(pi) > 0`` and
``T = p t(z) > 0`` for any iterate with ``0 < nt < 1``; (iii) at a discrete
steady state (1) forces ``grad p = 0`` *exactly* (Neumann Laplacian; with the
close-packing term below, ``grad(p + q) = 0``, the same wherever
``nt <= nt_jam``), and (2) becomes, with ``P = p``,

.. math::  P^{3/2}\Big[\int F(z)\nabla z\cdot\nabla w + \mathcal{L}\int Q(z) w\Big]
           = P^{1/2}\int_{x=1} H(z) w\,ds,

i.e. exactly the weak form of (energy2) with (F40), ``lam = 1/(L P)``, and the
mass (F60) fixed by the initial state: the steady states are those of the
steady solver at the same ``(L, f, Delta)``, with ``z = 1/nt`` and
``T = t(z)/(L lam)``.

Close packing
-------------
With these CRs nothing in (1)-(2) stops a cooling cluster: at fixed ``p``,
``T = p t(z) -> 0`` as ``z -> 1`` and the loss ``Q ~ (z-1)^{1/2}`` empties the
internal energy ``E ~ (z-1)`` in *finite* time, so a node reaches ``nt = 1``
(the steady problem has close-packed dead cores ``z = 1`` there, see
:mod:`fegran.steady.solver`).  The safeguard is a jamming (contact) pressure added to
the driving pressure, ``v = -D grad(p + q)/nt``,

.. math::  q = P_j\,s^2,\quad s = \frac{(nt - nt_{jam})_+}{1 - nt},\qquad P_j = 1/(\mathcal{L}\lambda_{strip}),

zero for ``nt <= nt_jam`` (default 0.995, ``z >= 1.005``) and infinite at
``nt = 1``.  It is stored as a third P1 field whose nodal values are
``p_j(nt_i)`` (vertex rule), because only a nodal ``q`` feels a node
approaching 1 (at interior quadrature points ``p_j`` stays finite).  It does
no thermal work (an elastic contact force).  Steady states: ``p + q = const``;
wherever ``nt <= nt_jam`` this is ``p = const``, i.e. exactly the steady
problem above; a jammed core has ``nt`` in ``(nt_jam, 1)`` instead of the dead
core's ``nt = 1`` (so ``z_min`` reports ``1/nt <= 1.005`` there).
A jammed core would go on cooling (``p ~ 1/t^2``, ``log p -> -inf``, its
Newton rows then lose all sensitivity); the loss ``L p^{3/2} Q`` becomes
``L (p^{3/2} - chi p_floor^{3/2}) Q``, ``chi = q/(p + q)`` (zero wherever
``nt <= nt_jam``), which holds a jammed core at ``p ~ p_floor`` (default
``1e-3/(L lam_strip)``) and restores it from below at a finite rate.
In addition each Newton update is clipped dof by dof so that no density dof
moves more than 90 % of its distance to 0 or to 1 (and no ``log p`` by more
than 5); convergence is declared only after an unclipped update (mass below).

Weak form and theta scheme
--------------------------
Energy in conservative form, ``E = nt T = p t(z)/z``; using ``v . n = 0`` on
all walls and ``grad P = grad(p + q)``,

.. math::

    G_n(u;\phi) = \int D\,\nabla P\cdot\nabla\phi,\qquad
    G_E(u;w) = \int \big[D (T + z p)\nabla P + J\big]\cdot\nabla w
               + \int \big[D z \nabla P\cdot\nabla p + \mathcal{L} p^{3/2} Q\big] w
               - \int_{x=1} p^{1/2} H\, w\,ds ,

    \int_h (nt^{k+1}-nt^k)\phi + \Delta t\,[\theta G_n(u^{k+1}) + (1-\theta) G_n(u^k)] = 0,

    \int_h (E^{k+1}-E^k) w + \Delta t\,[\theta G_E(u^{k+1}) + (1-\theta) G_E(u^k)] = 0,

    \int_h (q^{k+1} - p_j(nt^{k+1})) r = 0,

(the loss carries the floor factor of the section above; the two source
terms of ``G_E`` are lumped, see :meth:`fegran.evolve.forms.FrictionForms.operators`);
``theta = 1`` (backward Euler, L-stable, default) or ``1/2`` (Crank-Nicolson),
P1 x P1 x P1 on the physical box, graded toward x = 0; ``∫_h`` is the vertex
(mass-lumped) rule, exact for P1.  Mass: with ``phi = 1`` (the sum of all P1
test functions) the flux term vanishes identically, so
``∫ nt^{k+1} = ∫ nt^k``; since ``nt`` enters that row sum linearly, the
density rows of ``J y = R`` sum to the mass defect of the current iterate,
so every unclipped Newton update lands on the exact mass, whatever the
Newton tolerance (and whatever defect a clipped update left).  Steps whose
Newton solve fails are redone with a smaller ``dt``.

Time-step control: local truncation error estimated from divided differences
of the accepted levels (``(theta-1/2) dt^2 u''`` for ``theta != 1/2``,
``dt^3 u'''/12`` for ``theta = 1/2``), weighted RMS norm of ``nt`` and of the
driving pressure ``p + q`` (both relative), elementary controller ``dt *= 0.9 err^{-1/(p+1)}``,
limited by the Newton iteration count.

Diagnostics: ``Yc`` (paper's eq. cmass, ``y`` from the box middle), the
number of clusters (peaks of the column density ``rho(y) = ∫ n dx``,
:func:`fegran.base.clusters.count_clusters`), ``z_min``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable, Dict, Optional

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io
import dolfinx.mesh

from fegran.base import dolfinx_compat as compat
from fegran.base.clusters import PROMINENCE, count_clusters
from fegran.base.mesh import driving_wall_tags, graded_box
from fegran.base.petsc_options import Options
from fegran.strip.shooting import StripState, shoot
from fegran.evolve.config import EvolveConfig
from fegran.evolve.forms import FrictionForms, InertialForms, with_grad

log = logging.getLogger("fegran.evolve")


def noise_field(delta: float, seed: int, n_x: int = 4, n_y: Optional[int] = None) -> Callable:
    """Smooth random field ``xi(x, y)`` of unit RMS, compatible with the no-flux walls.

    ``xi = sum a_jk cos(j pi x) cos(k pi y/Delta)`` over ``0 <= j <= n_x``,
    ``0 <= k <= n_y`` (default ``n_y = ceil(6 Delta) + 2``, wavelengths down to
    about 1/3), ``(j, k) != (0, 0)``, Gaussian ``a_jk`` from the seed,
    normalised to unit mean square over the box
    (``sum a_jk^2 c_j c_k = 1``, ``c_0 = 1``, ``c_j = 1/2`` else), so the
    ``noise`` amplitude is the RMS relative perturbation.  It is a function of position, not
    of the mesh: the same seed gives the same initial state on every mesh and
    every number of MPI ranks.
    """
    n_y = int(math.ceil(6 * delta)) + 2 if n_y is None else n_y
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n_x + 1, n_y + 1))
    a[0, 0] = 0.0
    c = lambda m: np.where(np.arange(m + 1) == 0, 1.0, 0.5)          # mean of cos^2
    a /= math.sqrt(float(np.sum(a**2 * np.outer(c(n_x), c(n_y)))))

    def xi(x):
        cx = np.cos(np.pi * np.outer(np.arange(n_x + 1), x[0]))            # (n_x+1, N)
        cy = np.cos(np.pi / delta * np.outer(np.arange(n_y + 1), x[1]))    # (n_y+1, N)
        return np.einsum("jk,jn,kn->n", a, cx, cy)

    return xi



# ---------------------------------------------------------------------------
# The discrete problem
# ---------------------------------------------------------------------------
class _SNESProblem:
    """Residual/Jacobian callbacks for PETSc SNES (the pattern of dolfinx's SNES tests)."""

    def __init__(self, F, J, u: dolfinx.fem.Function):
        self.F_form, self.J_form, self.u = F, J, u

    def F(self, snes, x, b):
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(compat.petsc_vec(self.u))
        self.u.x.scatter_forward()
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.F_form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def J(self, snes, x, A, P):
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.J_form)
        A.assemble()


_R = PETSc.SNES.ConvergedReason
#: not a PETSc reason: ``SNESSolve`` raised a ``PETSc.Error`` (e.g. an LU failure on a bad iterate)
SNES_RAISED = -100


def snes_reason_name(reason: int) -> str:
    """``PETSc.SNES.ConvergedReason`` name of ``reason`` (e.g. ``"DIVERGED_MAX_IT"``)."""
    if reason == SNES_RAISED:
        return "SNES_RAISED"
    for name in dir(_R):
        if not name.startswith("_") and name != "ITERATING" and getattr(_R, name) == reason:
            return name
    return str(reason)


@dataclass
class StepResult:
    converged: bool
    newton_its: int
    reason: int
    damped: int = 0            #: Newton steps shortened by the close-packing safeguard


class Evolution:
    """Mesh, space, forms and Newton solver of the theta scheme; state ``u = (nt, pi, q)`` (inertial: ``+ j``).

    ``u_n`` holds the last accepted level; :meth:`step` tries one step of size
    ``dt`` from it and leaves ``u`` at the new level (or restores ``u = u_n``
    when Newton fails).  :meth:`accept` makes ``u`` the new ``u_n``.
    """

    #: Newton never moves a density dof more than this fraction of its distance to 0 or to 1
    SAFEGUARD = 0.9
    #: nor a log-pressure dof by more than this (a factor e^5 ~ 150 in p per Newton step)
    LOG_PRESSURE_STEP_MAX = 5.0

    def __init__(self, cfg: EvolveConfig, comm: MPI.Comm = MPI.COMM_WORLD):
        self.cfg = cfg.validate()
        self.comm = comm
        self.crs = cfg.crs
        self.msh = graded_box(cfg.nx, cfg.ny, cfg.beta, height=cfg.delta, comm=comm)
        self.inertial = cfg.model == "inertial"
        # fields: density nt, log-pressure pi, nodal jamming pressure q (P1); inertial: mass flux j (DG0)
        self.W = compat.mixed_space(self.msh, InertialForms.elements() if self.inertial
                                    else [("Lagrange", 1, None)] * 3)
        self.V0, self.map_n = self.W.sub(0).collapse()
        self.map_n = np.asarray(self.map_n, dtype=np.int32)
        self.map_p = np.asarray(self.W.sub(1).collapse()[1], dtype=np.int32)
        self.map_q = np.asarray(self.W.sub(2).collapse()[1], dtype=np.int32)
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        self.own_n = self.map_n[self.map_n < n_owned]       # owned dofs (PETSc-local numbering)
        self.own_p = self.map_p[self.map_p < n_owned]
        self.own_q = self.map_q[self.map_q < n_owned]
        if self.inertial:
            self.map_P = np.asarray(self.W.sub(InertialForms.P_FIELD).collapse()[1], dtype=np.int32)
            self.Vj, mj = self.W.sub(InertialForms.J).collapse()
            self.map_j = np.asarray(mj, dtype=np.int32)
            self.own_j = self.map_j[self.map_j < n_owned]
        self.u = dolfinx.fem.Function(self.W)
        self.u_n = dolfinx.fem.Function(self.W)
        self.strip: StripState = shoot(cfg.L, cfg.f, cfg.crs)
        #: pressure of the strip state, 1/(L lam), the scale of the initial pressure
        self.P_strip = 1.0 / (cfg.L * self.strip.lam)
        #: scale of the mass flux j (inertial model): the friction model's D grad p with grad p ~ P_strip
        self.j_scale = cfg.D * self.P_strip
        self._build_forms()
        self._build_solver()
        self._build_diagnostics()

    # -- forms ---------------------------------------------------------------
    def jamming_pressure(self, nt):
        """``p_j(nt) = P_j s^2``, ``s = (nt - nt_jam)_+/(1 - nt)`` (numpy or UFL ``nt``)."""
        if isinstance(nt, np.ndarray):
            s = np.maximum(nt - self.cfg.nt_jam, 0.0) / (1.0 - nt)
            return self.P_strip * s * s
        return self.forms.jamming_pressure(nt)

    def _fields(self, u):
        """Derived UFL fields of ``u = (nt, pi, q)`` (:meth:`fegran.evolve.forms.FrictionForms.fields`)."""
        return self.forms.fields(with_grad(u))

    def _build_forms(self):
        cfg, msh = self.cfg, self.msh
        md = {"quadrature_degree": cfg.quad_degree}
        self.dx = ufl.Measure("dx", domain=msh, metadata=md)
        # vertex rule: mass lumping of the time derivatives (exact for the P1 mass)
        self.dxL = compat.vertex_measure(msh)
        self.ds = ufl.Measure("ds", domain=msh, subdomain_data=driving_wall_tags(msh), metadata=md)

        sc = PETSc.ScalarType
        self.dt = dolfinx.fem.Constant(msh, sc(cfg.dt0))
        self.th = dolfinx.fem.Constant(msh, sc(cfg.theta))
        self.D = dolfinx.fem.Constant(msh, sc(cfg.D))
        self.Lc = dolfinx.fem.Constant(msh, sc(cfg.L))
        self.nt_jam = dolfinx.fem.Constant(msh, sc(cfg.nt_jam))
        self.P_jam = dolfinx.fem.Constant(msh, sc(self.P_strip))
        self.p_floor = dolfinx.fem.Constant(msh, sc(cfg.p_floor * self.P_strip))

        # the weak form is written once (fegran.evolve.forms), for the 2D gradient here
        if cfg.closed:                    # a closed elastic gas: no loss, no heat through the driving wall
            self.Lc.value = 0.0
        drive = dolfinx.fem.Constant(msh, sc(0.0)) if cfg.closed else None
        common = dict(D=self.D, L=self.Lc, nt_jam=self.nt_jam, P_jam=self.P_jam, p_floor=self.p_floor, drive=drive)
        if self.inertial:
            self.eps = dolfinx.fem.Constant(msh, sc(cfg.tau))
            self.upwind = dolfinx.fem.Constant(msh, sc(cfg.upwind))
            self.forms = InertialForms(self.crs, eps=self.eps, upwind=self.upwind, **common)
        else:
            self.forms = FrictionForms(self.crs, **common)
        fm = self.forms
        test_fns = ufl.TestFunctions(self.W)
        tests = with_grad(test_fns)
        phi, w, r = test_fns[:3]
        u1, u0 = with_grad(self.u), with_grad(self.u_n)
        nt1, _, q1 = ufl.split(self.u)[:3]
        E1 = self._fields(self.u)["E"]

        def G(u):
            g = fm.operators(u, tests, self.dx, self.dxL, self.ds)
            if self.inertial:             # the momentum advection: interior facets of the 2D mesh
                g = g + fm.advection(u, tests, ufl.FacetNormal(msh), ufl.Measure("dS", domain=msh, metadata=md))
            return g

        # vertex rule: q_i = p_j(nt_i) at every node (an algebraic equation, no time derivative)
        R = (fm.storage(u1, tests) - fm.storage(u0, tests) + fm.algebraic(u1, tests)) * self.dxL \
            + self.dt * (self.th * G(u1) + (1.0 - self.th) * G(u0))
        self.R_form = dolfinx.fem.form(R)
        # size of the lumped terms of R, for the round-off floor of the residual (step())
        scale = abs(nt1) * phi + abs(E1) * w + abs(q1) * r
        if self.inertial:
            j1, s1 = ufl.split(self.u)[InertialForms.J], test_fns[InertialForms.J]
            P1, rP = ufl.split(self.u)[InertialForms.P_FIELD], test_fns[InertialForms.P_FIELD]
            scale = scale + self.eps * (abs(j1[0]) * s1[0] + abs(j1[1]) * s1[1]) + abs(P1) * rP
        self._scale_form = dolfinx.fem.form(scale * self.dxL)
        self.J_form = dolfinx.fem.form(ufl.derivative(R, self.u, ufl.TrialFunction(self.W)))

    def _build_solver(self):
        cfg = self.cfg
        self._problem = _SNESProblem(self.R_form, self.J_form, self.u)
        self._b = dolfinx.fem.petsc.create_vector(self.R_form)
        self._A = dolfinx.fem.petsc.create_matrix(self.J_form)
        snes = PETSc.SNES().create(self.comm)
        snes.setFunction(self._problem.F, self._b)
        snes.setJacobian(self._problem.J, self._A)
        # fegran's one options convention (fegran.base.petsc_options) under the prefix fegran_evolve_;
        # the line search is "basic" because the step length is set by the safeguard below.
        lu = "mumps" if PETSc.Sys.hasExternalPackage("mumps") else "petsc"
        self.petsc = Options("fegran_evolve_", {"snes_type": "newtonls", "snes_linesearch_type": "basic",
                                                "ksp_type": "preonly", "pc_type": "lu",
                                                "pc_factor_mat_solver_type": lu})
        self.petsc.configure(snes)
        snes.setTolerances(max_it=cfg.newton_max_it)
        snes.setConvergenceTest(self._converged)
        snes.setLineSearchPreCheck(self._precheck)
        self._n_damped = 0
        self._alpha = 1.0
        self.snes = snes

    def _precheck(self, x, y):
        """Close-packing safeguard: clip the Newton update ``x - y`` dof by dof.

        Each density dof may move at most ``SAFEGUARD`` of its distance to 0
        (dilution) and to 1 (close packing), each log-pressure dof at most ``LOG_PRESSURE_STEP_MAX``.
        A clipped iterate may carry a mass defect, but the *next* unclipped
        Newton step removes it exactly (the density rows of ``J y = R`` sum to
        the defect, see the module docstring), and convergence is only
        declared after an unclipped step (:meth:`_converged`).  Clipping dof by
        dof (rather than shortening the whole step) keeps one node near close
        packing from stalling Newton everywhere else.
        """
        ya = y.getArray()
        xa = x.getArray(readonly=True)
        nt = xa[self.own_n]
        dn = -ya[self.own_n]                              # change of nt for the full step
        s = self.SAFEGUARD
        lo = -s * nt                                      # nt_new >= (1 - s) nt
        hi = s * (1.0 - nt)                               # 1 - nt_new >= (1 - s)(1 - nt)
        dn_c = np.clip(dn, lo, hi)
        dpi = ya[self.own_p]
        dpi_c = np.clip(dpi, -self.LOG_PRESSURE_STEP_MAX, self.LOG_PRESSURE_STEP_MAX)
        clipped = bool(np.any(dn_c != dn) or np.any(dpi_c != dpi))
        if clipped:
            ya[self.own_n] = -dn_c
            ya[self.own_p] = dpi_c
        del ya                                            # hand the array back to PETSc
        clipped = self.comm.allreduce(clipped, op=MPI.LOR)
        self._alpha = 0.0 if clipped else 1.0
        if clipped:
            self._n_damped += 1
        return clipped

    def _converged(self, snes, it: int, norms, *args) -> int:
        """Newton convergence test: residual decrease, or a negligible *full* Newton step.

        The residual is a difference of lumped terms, and its round-off floor
        grows with ``dt`` (the flux terms cancel); a residual test alone then
        never ends.  So a step also converges when the last Newton correction
        ``y`` is below ``newton_stol`` (``|y_nt|/nt`` and ``|y_pi|`` weighted by
        ``p/(p+q)``, max norm): quadratic convergence puts the error at
        ``~newton_stol^2``.  Neither test may end on a clipped update (the
        safeguard's), so the converged iterate always carries the exact mass.
        Returns a PETSc ``SNES.ConvergedReason`` (``CONVERGED_ITERATING``: go on).
        """
        fnorm = norms[2]
        if not math.isfinite(fnorm):
            return _R.DIVERGED_FNORM_NAN
        if it == 0:
            self._f0 = fnorm
            return _R.CONVERGED_FNORM_ABS if fnorm == 0.0 else _R.CONVERGED_ITERATING
        if self._alpha != 1.0:                            # last update was clipped: go on
            return _R.DIVERGED_MAX_IT if it >= self.cfg.newton_max_it else _R.CONVERGED_ITERATING
        if fnorm <= self.cfg.newton_rtol * self._f0:
            return _R.CONVERGED_FNORM_RELATIVE
        if fnorm <= self._atol:
            return _R.CONVERGED_FNORM_ABS                 # the round-off floor
        y = snes.getSolutionUpdate().getArray(readonly=True)
        x = snes.getSolution().getArray(readonly=True)
        # the log-pressure counts by its share of the driving pressure p + q: in a
        # jammed core (q >> p) it is ill-determined and irrelevant to the mass flux
        p_th = np.exp(x[self.own_p])
        share = p_th / (p_th + np.maximum(x[self.own_q], 0.0))
        loc_n = float(np.max(np.abs(y[self.own_n]) / x[self.own_n], initial=0.0))
        loc_p = float(np.max(share * np.abs(y[self.own_p]), initial=0.0))
        if self.inertial:            # the mass flux relative to the friction model's scale D P_strip
            loc_n = max(loc_n, float(np.max(np.abs(y[self.own_j]), initial=0.0)) / self.j_scale)
        step_n = self.comm.allreduce(loc_n, op=MPI.MAX)
        step_p = self.comm.allreduce(loc_p, op=MPI.MAX)
        if max(step_n, step_p) < self.cfg.newton_stol:
            return _R.CONVERGED_SNORM_RELATIVE
        # The energy rows of thermally dead jammed nodes (E = p t(z)/z ~ 1e-12) are so
        # badly scaled that their log p wanders by O(0.1) per iteration at the level of
        # the LU's accuracy; after a few iterations accept when the density and the
        # driving pressure have settled (their updates are the accuracy of the step).
        if it >= 6 and step_n < self.cfg.newton_loose_nt and step_p < self.cfg.newton_loose_p:
            return _R.CONVERGED_SNORM_RELATIVE
        if it >= self.cfg.newton_max_it:
            return _R.DIVERGED_MAX_IT
        return _R.CONVERGED_ITERATING

    # -- diagnostics forms ---------------------------------------------------
    def _build_diagnostics(self):
        cfg = self.cfg
        nt = ufl.split(self.u)[0]
        X = ufl.SpatialCoordinate(self.msh)
        dx2 = ufl.Measure("dx", domain=self.msh, metadata={"quadrature_degree": 2})
        self._mass_form = dolfinx.fem.form(nt * dx2)                       # exact for P1
        self._ymom_form = dolfinx.fem.form((X[1] - 0.5 * cfg.delta) * nt * dx2)
        if self.inertial:
            # the steady test: the rate of change of the inertial force eps j between the levels, over ||nt||
            dj = ufl.split(self.u)[InertialForms.J] - ufl.split(self.u_n)[InertialForms.J]
            self._dj2_form = dolfinx.fem.form(ufl.inner(dj, dj) * dx2)
            self._nt2_form = dolfinx.fem.form(nt * nt * dx2)
        # lateral profile rho(y_j) = int_0^1 nt(x, y_j) dx on the horizontal grid lines:
        # those lines are unions of mesh edges, so the trapezoid rule on vertex values is exact
        coords = self.V0.tabulate_dof_coordinates()[: self.V0.dofmap.index_map.size_local, :2]
        allc = self.comm.gather(coords, root=0)
        self._lines = None
        if self.comm.rank == 0:
            c = np.concatenate(allc)
            h = cfg.delta / cfg.ny
            j = np.rint(c[:, 1] / h)
            on = np.abs(c[:, 1] / h - j) < 1e-8
            lines = []
            for jj in range(cfg.ny + 1):
                idx = np.nonzero(on & (j == jj))[0]
                idx = idx[np.argsort(c[idx, 0])]
                lines.append((idx, c[idx, 0]))
            self._lines = lines
            self.y_lines = np.arange(cfg.ny + 1) * h

    def _gather_owned(self, values: np.ndarray) -> Optional[np.ndarray]:
        parts = self.comm.gather(values, root=0)
        return np.concatenate(parts) if self.comm.rank == 0 else None

    def nt_owned(self, u: Optional[dolfinx.fem.Function] = None) -> np.ndarray:
        """Owned density dofs (V0 order)."""
        u = self.u if u is None else u
        return u.x.array[self.map_n[: self.V0.dofmap.index_map.size_local]]

    def mass(self) -> float:
        """Discrete mass ``∫ nt dx`` (= f Delta initially)."""
        return self.comm.allreduce(dolfinx.fem.assemble_scalar(self._mass_form), op=MPI.SUM)

    def flux_rate(self, dt: float) -> float:
        """Inertial model: ``eps ||j^{k+1} - j^k|| / (dt ||nt^{k+1}||)`` between ``u_n`` and ``u`` (L2 norms; a
        rate, lengths in units of L_x): the change of the inertial force, which the steady test adds to the
        density's and the pressure's rates.

        Not ``||j||`` itself: in a jammed core a discretely divergence-free ``j`` balanced by a non-uniform
        ``p + q`` is steady (no mass moves, nothing changes); the friction model has the same flux there."""
        dj2 = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._dj2_form), op=MPI.SUM)
        n2 = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._nt2_form), op=MPI.SUM)
        return float(self.eps.value) * math.sqrt(max(dj2, 0.0) / n2) / dt

    def diagnostics(self, prominence: float = PROMINENCE) -> dict:
        """``mass, Yc, z_min, n_clusters`` (and the peak positions) of the current state."""
        M = self.mass()
        ym = self.comm.allreduce(dolfinx.fem.assemble_scalar(self._ymom_form), op=MPI.SUM)
        nt = self.nt_owned()
        nmax = self.comm.allreduce(float(np.max(nt)) if nt.size else 0.0, op=MPI.MAX)
        allnt = self._gather_owned(nt)
        out = {"mass": M, "Yc": ym / (self.cfg.delta * M), "z_min": 1.0 / nmax}
        if self.comm.rank == 0:
            rho = self.lateral_profile(allnt)
            n, peaks = count_clusters(rho, prominence)
            out["n_clusters"] = n
            out["cluster_y"] = [float(self.y_lines[i]) for i in peaks]
            if self.cfg.init_mode is not None:
                out["mode_amplitude"] = self.mode_amplitude(self.cfg.init_mode, allnt)
        out = self.comm.bcast(out, root=0)
        return out

    def lateral_profile(self, all_nt: np.ndarray) -> np.ndarray:
        """``rho(y_j) = ∫_0^1 nt(x, y_j) dx`` from the gathered owned density dofs (rank 0)."""
        return np.array([float(np.sum(0.5 * (all_nt[idx][1:] + all_nt[idx][:-1]) * np.diff(xs)))
                         for idx, xs in self._lines])

    def nodal_fields(self, u: Optional[dolfinx.fem.Function] = None) -> Dict[str, np.ndarray]:
        """Owned nodal values ``x, y, nt, z, p, T`` (``T = p t(z)`` nodewise)."""
        u = self.u if u is None else u
        n0 = self.V0.dofmap.index_map.size_local
        c = self.V0.tabulate_dof_coordinates()[:n0]
        nt = u.x.array[self.map_n[:n0]]
        p = np.exp(u.x.array[self.map_p[:n0]])
        z = 1.0 / nt
        q = u.x.array[self.map_q[:n0]]
        return {"x": c[:, 0], "y": c[:, 1], "nt": nt, "z": z, "p": p, "T": p * self.crs.t(z), "q": q}

    def mass_flux(self, u: Optional[dolfinx.fem.Function] = None) -> Optional[Dict[str, np.ndarray]]:
        """Owned cell values ``x, y`` (cell midpoints), ``jx, jy`` of the inertial model's mass flux (None: friction)."""
        if not self.inertial:
            return None
        u = self.u if u is None else u
        n0 = self.Vj.dofmap.index_map.size_local
        c = self.Vj.tabulate_dof_coordinates()[:n0]
        jj = u.x.array[self.map_j[: 2 * n0]].reshape(-1, 2)
        return {"x": c[:, 0], "y": c[:, 1], "jx": jj[:, 0], "jy": jj[:, 1]}

    # -- initial state -------------------------------------------------------
    def set_initial_state(self) -> None:
        """Density ``nt0 (1 + noise xi)`` scaled to the discrete mass ``f Delta``, uniform ``p``.

        ``nt0 = 1/Z(x)`` of :func:`fegran.strip.shooting.shoot` (``init="strip"``) or ``f``
        (``"uniform"``, the paper's "zero mode"); the pressure starts at the
        strip's ``1/(L lam)``, so a strip start is the continuous steady state
        plus the noise.
        """
        cfg = self.cfg
        if cfg.init_mode is not None:
            return self._set_mode_state()
        xi = noise_field(cfg.delta, cfg.seed)
        strip = self.strip

        def nt_init(x):
            base = 1.0 / strip.Z_at(x[0]) if cfg.init == "strip" else np.full(x.shape[1], cfg.f)
            return base * (1.0 + cfg.noise * xi(x))

        g = dolfinx.fem.Function(self.V0)
        g.interpolate(nt_init)
        a = self.u.x.array
        a[self.map_n] = g.x.array
        a[self.map_p] = math.log(self.P_strip)
        self.u.x.scatter_forward()
        scale = cfg.f * cfg.delta / self.mass()
        a[self.map_n] *= scale
        self._algebraic_fields(a)
        self.u.x.scatter_forward()
        self.u_n.x.array[:] = self.u.x.array

    def _set_mode_state(self) -> None:
        """The discrete strip of this x-mesh plus ``a cos(m pi y/Delta)`` times its leading eigenvector.

        Both come from :class:`fegran.evolve.dispersion.Dispersion` on the run's own x-mesh
        (``nx``, ``beta``, P1, the same lumping), so the run starts on one eigenmode of its own
        linearisation: no transient of the other x-modes, a clean exponential from t = 0.  The
        mode is scaled so that ``max |dnt/nt| = init_amplitude``; ``nt`` and ``log p`` are
        perturbed, ``q`` follows ``nt``.  No noise is added.
        """
        from fegran.evolve.dispersion import Dispersion

        cfg = self.cfg
        k = cfg.init_mode * math.pi / cfg.delta
        extra = {"tau": cfg.tau} if self.inertial else {}
        disp = Dispersion(cfg.L, cfg.f, cfg.crs, D=cfg.D, cells=cfg.nx, beta=cfg.beta, model=cfg.model,
                          nt_jam=cfg.nt_jam, p_floor=cfg.p_floor, quad_degree=cfg.quad_degree, **extra)
        nd = disp.nodal(k)
        #: the dispersion relation's rate of the started mode, on this x-mesh
        self.mode_sigma = nd["sigma"]
        a = self.u.x.array
        for name, mp in (("nt", self.map_n), ("pi", self.map_p)):
            V, _ = self.W.sub(0 if name == "nt" else 1).collapse()
            c = V.tabulate_dof_coordinates()
            cy = np.cos(k * c[:, 1])
            a[mp] = np.interp(c[:, 0], nd["x"], nd["base"][name]) \
                + cfg.init_amplitude * np.interp(c[:, 0], nd["x"], nd["mode"][name]) * cy
        if self.inertial:
            # j = (jx(x) cos(k y), -jy(x) sin(k y)): the lateral-mode convention of the dispersion forms;
            # each triangle lies in one x-interval of the 1D mesh (same nx, beta), so its DG0 value is that cell's
            c = self.Vj.tabulate_dof_coordinates()
            cell = np.clip(np.searchsorted(nd["x"], c[:, 0]) - 1, 0, len(nd["x"]) - 2)
            jx, jy = nd["mode"]["jx"][cell], nd["mode"]["jy"][cell]
            comp = np.arange(self.map_j.size) % 2            # blocked: (jx, jy) of node i at 2i, 2i + 1
            node = np.arange(self.map_j.size) // 2
            val = np.where(comp == 0, jx[node] * np.cos(k * c[node, 1]), -jy[node] * np.sin(k * c[node, 1]))
            a[self.map_j] = cfg.init_amplitude * val
        self._algebraic_fields(a)
        self.u.x.scatter_forward()
        self.u_n.x.array[:] = self.u.x.array

    def _algebraic_fields(self, a: np.ndarray) -> None:
        """The nodal fields fixed by the others: ``q = p_j(nt)`` and (inertial model) ``P = p + q``."""
        a[self.map_q] = self.jamming_pressure(a[self.map_n])
        if self.inertial:
            a[self.map_P] = np.exp(a[self.map_p]) + a[self.map_q]

    def set_state(self, nt: Callable, T: Callable, j: Optional[Callable] = None) -> None:
        """Start from given fields: ``nt(x)``, ``T(x)`` and (inertial model) the mass flux ``j(x)``
        (shape (2, N)), each a function of the points ``x`` (shape (3, N)); ``q`` follows ``nt``.

        The Python API for runs that start neither from the strip nor from noise (the sound-wave check).
        """
        a = self.u.x.array
        g = dolfinx.fem.Function(self.V0)
        g.interpolate(nt)
        a[self.map_n] = g.x.array
        gT = dolfinx.fem.Function(self.V0)
        gT.interpolate(T)
        a[self.map_p] = np.log(gT.x.array / self.crs.t(1.0 / g.x.array))      # p = T/t(z)
        if self.inertial:
            gj = dolfinx.fem.Function(self.Vj)
            if j is not None:
                gj.interpolate(j)
            a[self.map_j] = gj.x.array
        self._algebraic_fields(a)
        self.u.x.scatter_forward()
        self.u_n.x.array[:] = self.u.x.array

    def mode_amplitude(self, m: int, all_nt: Optional[np.ndarray] = None) -> Optional[float]:
        """``A_m = (2/Delta) ∫ rho(y) cos(m pi y/Delta) dy``, ``rho = ∫ nt dx`` (rank 0; trapezoid in y).

        On the uniform y-lines the trapezoid sum of ``cos(m pi y/Delta)`` vanishes exactly, so the
        y-independent strip contributes nothing: ``A_m`` is the projection of ``nt - strip``.
        """
        all_nt = self._gather_owned(self.nt_owned()) if all_nt is None else all_nt
        if self.comm.rank != 0:
            return None
        rho = self.lateral_profile(all_nt)
        g = rho * np.cos(m * math.pi * self.y_lines / self.cfg.delta)
        h = self.cfg.delta / self.cfg.ny
        return float(2.0 / self.cfg.delta * h * (np.sum(g) - 0.5 * (g[0] + g[-1])))

    # -- stepping ------------------------------------------------------------
    def step(self, dt: float) -> StepResult:
        """One theta step of size ``dt`` from ``u_n`` (Newton from ``u_n``)."""
        self.dt.value = dt
        self.u.x.array[:] = self.u_n.x.array
        self._n_damped = 0
        self._alpha = 1.0
        # round-off floor of the residual: ~eps times the size of its lumped terms
        sc = dolfinx.fem.petsc.assemble_vector(self._scale_form)
        sc.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._atol = 100.0 * np.finfo(float).eps * sc.norm()
        sc.destroy()
        vec = compat.petsc_vec(self.u)
        try:
            with self.petsc.active():
                self.snes.solve(None, vec)
        except PETSc.Error:                               # e.g. a LU failure on a bad iterate
            reason, its = SNES_RAISED, self.snes.getIterationNumber()
        else:
            reason, its = self.snes.getConvergedReason(), self.snes.getIterationNumber()
        self.u.x.scatter_forward()
        nt = self.nt_owned()
        ok_local = bool(np.all(np.isfinite(self.u.x.array)) and np.all(nt > 0) and np.all(nt < 1))
        ok = self.comm.allreduce(ok_local and reason > 0, op=MPI.LAND)
        if not ok:
            self.u.x.array[:] = self.u_n.x.array
        return StepResult(ok, int(its), int(reason), self._n_damped)

    def accept(self) -> None:
        self.u_n.x.array[:] = self.u.x.array

