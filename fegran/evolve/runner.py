r"""Time-dependent, friction-dominated hydrodynamics of the driven granular gas.

The paper checks its steady theory with time-dependent simulations (its Figs.
2-4) in which shear viscosity is replaced by a small friction force
``-n v/tau``.  This module solves the friction-dominated limit of those
equations (docs/model.md, "Time-dependent model"); the full derivation and the
scaling constants are in ``docs/evolve.md``.  Summary:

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
terms of ``G_E`` are lumped, see :meth:`Evolution._operators`);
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

import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io
import dolfinx.mesh

from fegran.base import dolfinx_compat as compat
from fegran.base.atomic import atomic_path
from fegran.base.clusters import PROMINENCE, count_clusters
from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.base.jsonutil import dumps, write_text_atomic
from fegran.base.mesh import DRIVING_WALL, driving_wall_tags, graded_box
from fegran.base.petsc_options import Options
from fegran.strip.shooting import StripState, check_f, shoot

log = logging.getLogger("fegran.evolve")

PathLike = Union[str, Path]
SCHEMA = 1                     #: version of the checkpoint layout


# ---------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------
@dataclass
class EvolveConfig:
    """Everything that defines a run's result (checked again on ``--resume``).

    ``L`` is the CR set's own scaled coefficient (``crs.convert_L(L_paper)``,
    which :func:`fegran.cli.crs_and_L` returns).
    """

    L: float
    f: float
    delta: float
    crs: CRSet = field(default_factory=get_crs)
    nx: int = 24                 #: cells in x (graded toward x = 0)
    ny: Optional[int] = None     #: cells in y; default ``ceil(nx * delta)``
    beta: float = 3.0            #: grading of the x-cells (mesh.grade)
    theta: float = 1.0           #: 1 = backward Euler, 0.5 = Crank-Nicolson
    D: float = 1.0               #: friction mobility (steady states do not depend on it)
    init: str = "strip"          #: "strip" (1/Z(x) of fegran.strip.shooting.shoot) or "uniform" (nt = f)
    noise: float = 1e-2          #: RMS relative amplitude of the initial noise (noise_field)
    seed: int = 0                #: noise seed
    dt0: float = 1e-4            #: first time step
    dt_min: float = 1e-10
    dt_max: float = 1000.0
    rtol: float = 1e-3           #: local-error tolerance of the step control
    adaptive: bool = True        #: False: constant dt = dt0 (convergence studies)
    quad_degree: int = 4         #: quadrature degree of the flux terms
    newton_rtol: float = 1e-10    #: Newton: residual decrease, or
    newton_stol: float = 1e-9     #: ... a full Newton step below this (relative nt, p-share of log p)
    newton_loose_nt: float = 1e-6  #: after 6 iterations: accept a relative nt update below this ...
    newton_loose_p: float = 1e-4   #: ... and a p-share-weighted log p update below this
    nt_jam: float = 0.995        #: onset of the jamming pressure (close-packing safeguard)
    p_floor: float = 1e-3        #: thermal pressure floor of jammed cores, in units of 1/(L lam_strip)
    newton_max_it: int = 15

    def __post_init__(self):
        if self.ny is None:
            self.ny = max(2, int(math.ceil(self.nx * self.delta)))

    def validate(self) -> "EvolveConfig":
        """Raise :class:`ParameterError` for any parameter outside its range."""
        require_positive("L", self.L)
        require_positive("delta", self.delta)
        check_f(self.L, self.f, self.crs)
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 2):
                raise ParameterError(name, v, "an integer >= 2")
        if not (0.5 <= self.theta <= 1.0):
            raise ParameterError("theta", self.theta, "in [0.5, 1] (0.5: Crank-Nicolson, 1: backward Euler)")
        if self.init not in ("strip", "uniform"):
            raise ParameterError("init", self.init, "'strip' or 'uniform'")
        if not (0.0 <= self.noise < 0.5):
            raise ParameterError("noise", self.noise, "in [0, 0.5)")
        for name in ("D", "dt0", "dt_min", "dt_max", "rtol"):
            require_positive(name, getattr(self, name))
        if not (self.dt_min <= self.dt0 <= self.dt_max):
            raise ParameterError("dt0", self.dt0, f"in [dt_min, dt_max] = [{self.dt_min}, {self.dt_max}]")
        if not (0.0 <= self.p_floor < 0.1):
            raise ParameterError("p_floor", self.p_floor, "in [0, 0.1)")
        if not (0.9 <= self.nt_jam < 1.0):
            raise ParameterError("nt_jam", self.nt_jam, "in [0.9, 1)")
        if not (0.0 <= self.beta <= 10.0):
            raise ParameterError("beta", self.beta, "in [0, 10]")
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["crs"] = {"name": self.crs.name, "a": getattr(self.crs, "a", None)}
        return d


# ---------------------------------------------------------------------------
# Pure-numpy diagnostics (tested on their own)
# ---------------------------------------------------------------------------
def _divided_difference(ts: List[float], us: List[np.ndarray]) -> np.ndarray:
    """Highest divided difference ``u[t_0, ..., t_m]`` (Newton's table)."""
    table = [np.asarray(u, dtype=float) for u in us]
    ts = list(ts)
    m = len(ts) - 1
    for level in range(1, m + 1):
        table = [(table[i + 1] - table[i]) / (ts[i + level] - ts[i]) for i in range(m - level + 1)]
    return table[0]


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
    """Mesh, space, forms and Newton solver of the theta scheme; state ``u = (nt, pi)``.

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
        # fields: density nt, log-pressure pi, nodal jamming pressure q
        self.W = compat.mixed_lagrange_space(self.msh, 3, 1)
        self.V0, self.map_n = self.W.sub(0).collapse()
        self.map_n = np.asarray(self.map_n, dtype=np.int32)
        self.map_p = np.asarray(self.W.sub(1).collapse()[1], dtype=np.int32)
        self.map_q = np.asarray(self.W.sub(2).collapse()[1], dtype=np.int32)
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        self.own_n = self.map_n[self.map_n < n_owned]       # owned dofs (PETSc-local numbering)
        self.own_p = self.map_p[self.map_p < n_owned]
        self.own_q = self.map_q[self.map_q < n_owned]
        self.u = dolfinx.fem.Function(self.W)
        self.u_n = dolfinx.fem.Function(self.W)
        self.strip: StripState = shoot(cfg.L, cfg.f, cfg.crs)
        #: pressure of the strip state, 1/(L lam), the scale of the initial pressure
        self.P_strip = 1.0 / (cfg.L * self.strip.lam)
        self._build_forms()
        self._build_solver()
        self._build_diagnostics()

    # -- forms ---------------------------------------------------------------
    def jamming_pressure(self, nt):
        """``p_j(nt) = P_j s^2``, ``s = (nt - nt_jam)_+/(1 - nt)`` (numpy or UFL ``nt``)."""
        if isinstance(nt, np.ndarray):
            s = np.maximum(nt - self.cfg.nt_jam, 0.0) / (1.0 - nt)
            return self.P_strip * s * s
        s = ufl.max_value(nt - self.nt_jam, 0.0) / (1.0 - nt)
        return self.P_jam * s * s

    def _fields(self, u):
        """Derived UFL fields of ``u = (nt, pi, q)``: dict with p, z, T, E and the CR functions."""
        nt, pi, q = ufl.split(u)
        p = ufl.exp(pi)
        zv = ufl.variable(1.0 / nt)
        t, F, Q, H = self.crs.ufl(zv)
        t_z = ufl.diff(t, zv)                      # exact t'(z) from the CR set's formula
        grad_p = p * ufl.grad(pi)
        grad_z = -ufl.grad(nt) / nt**2
        # q is the P1 interpolant of the jamming pressure (see _build_forms), so its
        # gradient feels a node approaching close packing; a quadrature-point p_j would not
        # thermal floor of a jammed core: the loss p^{3/2} Q becomes (p^{3/2} - chi p_f^{3/2}) Q,
        # chi = q/(p + q) the contact share of the pressure (0 wherever nt <= nt_jam); the
        # source chi p_f^{3/2} Q stays finite as p -> 0, so p returns to p_f from below
        chi = q / (p + q)
        loss = (p ** 1.5 - chi * self.p_floor ** 1.5) * Q
        return dict(nt=nt, p=p, z=zv, t=t, F=F, Q=Q, H=H, t_z=t_z, grad_p=grad_p, grad_z=grad_z,
                    T=p * t, E=p * t / zv, q=q, grad_ptot=grad_p + ufl.grad(q), loss=loss)

    def _operators(self, u, phi, w):
        """``G_n(u; phi) + G_E(u; w)`` of the module docstring."""
        c = self._fields(u)
        D, L = self.D, self.Lc
        p, z = c["p"], c["z"]
        J = ufl.sqrt(p) * (c["F"] * c["t"] / c["t_z"]) * c["grad_p"] + p ** 1.5 * c["F"] * c["grad_z"]
        gpt = c["grad_ptot"]          # v = -D grad(p + q)/nt
        Gn = D * ufl.inner(gpt, ufl.grad(phi)) * self.dx
        # the source terms (pressure work v.grad p and the loss) are lumped (vertex rule):
        # each node's energy balance then sees its own p, not that of a neighbour -- at the
        # edge of a jammed core p drops by 1e3 across one cell, and a quadrature-point
        # p^{3/2} or grad-p work from the gas side would swamp the core node's tiny E
        GE = ufl.inner(D * (c["T"] + z * p) * gpt + J, ufl.grad(w)) * self.dx \
            + (D * z * ufl.inner(gpt, c["grad_p"]) + L * c["loss"]) * w * self.dxL \
            - ufl.sqrt(p) * c["H"] * w * self.ds(DRIVING_WALL)
        return Gn + GE

    def _build_forms(self):
        cfg, msh = self.cfg, self.msh
        md = {"quadrature_degree": cfg.quad_degree}
        self.dx = ufl.Measure("dx", domain=msh, metadata=md)
        # vertex rule: mass lumping of the time derivatives (exact for the P1 mass)
        self.dxL = ufl.Measure("dx", domain=msh, metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})
        self.ds = ufl.Measure("ds", domain=msh, subdomain_data=driving_wall_tags(msh), metadata=md)

        sc = PETSc.ScalarType
        self.dt = dolfinx.fem.Constant(msh, sc(cfg.dt0))
        self.th = dolfinx.fem.Constant(msh, sc(cfg.theta))
        self.D = dolfinx.fem.Constant(msh, sc(cfg.D))
        self.Lc = dolfinx.fem.Constant(msh, sc(cfg.L))
        self.nt_jam = dolfinx.fem.Constant(msh, sc(cfg.nt_jam))
        self.P_jam = dolfinx.fem.Constant(msh, sc(self.P_strip))
        self.p_floor = dolfinx.fem.Constant(msh, sc(cfg.p_floor * self.P_strip))

        phi, w, r = ufl.TestFunctions(self.W)
        nt1, _, q1 = ufl.split(self.u)
        nt0, _, _ = ufl.split(self.u_n)
        E1 = self._fields(self.u)["E"]
        E0 = self._fields(self.u_n)["E"]
        # vertex rule: q_i = p_j(nt_i) at every node (an algebraic equation, no time derivative)
        R = ((nt1 - nt0) * phi + (E1 - E0) * w + (q1 - self.jamming_pressure(nt1)) * r) * self.dxL \
            + self.dt * (self.th * self._operators(self.u, phi, w)
                         + (1.0 - self.th) * self._operators(self.u_n, phi, w))
        self.R_form = dolfinx.fem.form(R)
        # size of the lumped terms of R, for the round-off floor of the residual (step())
        self._scale_form = dolfinx.fem.form((abs(nt1) * phi + abs(E1) * w + abs(q1) * r) * self.dxL)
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
        nt, _, _ = ufl.split(self.u)
        X = ufl.SpatialCoordinate(self.msh)
        dx2 = ufl.Measure("dx", domain=self.msh, metadata={"quadrature_degree": 2})
        self._mass_form = dolfinx.fem.form(nt * dx2)                       # exact for P1
        self._ymom_form = dolfinx.fem.form((X[1] - 0.5 * cfg.delta) * nt * dx2)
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

    # -- initial state -------------------------------------------------------
    def set_initial_state(self) -> None:
        """Density ``nt0 (1 + noise xi)`` scaled to the discrete mass ``f Delta``, uniform ``p``.

        ``nt0 = 1/Z(x)`` of :func:`fegran.strip.shooting.shoot` (``init="strip"``) or ``f``
        (``"uniform"``, the paper's "zero mode"); the pressure starts at the
        strip's ``1/(L lam)``, so a strip start is the continuous steady state
        plus the noise.
        """
        cfg = self.cfg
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
        a[self.map_q] = self.jamming_pressure(a[self.map_n])
        self.u.x.scatter_forward()
        self.u_n.x.array[:] = self.u.x.array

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


# ---------------------------------------------------------------------------
# The run: step control, diagnostics, checkpoints, output
# ---------------------------------------------------------------------------
SERIES_KEYS = ["step", "t", "dt", "Yc", "n_clusters", "z_min", "mass", "rate", "newton_its"]


@dataclass
class EvolveResult:
    """Summary of a run (the CLI's JSON)."""

    t_end: float
    steps: int
    rejected: int
    mass0: float
    mass_final: float
    mass_drift: float            #: max over the run of |M(t) - M(0)|/M(0)
    Yc_final: float
    n_clusters_final: int
    z_min_final: float
    rate_final: float
    steady: bool
    wall_time: float             #: seconds, summed over resumed segments
    steps_per_second: float
    series_csv: Optional[str] = None
    series_json: Optional[str] = None
    xdmf: Optional[str] = None
    vtk: Optional[str] = None    #: the .pvd time series of the snapshots (same fields as the XDMF)
    snapshots: List[dict] = field(default_factory=list)
    config: dict = field(default_factory=dict)
    stopped_by: str = "t-end"    #: "t-end", "steady", or "t-max" (--until-steady capped by the time limit)

    def as_dict(self) -> dict:
        return asdict(self)


class _Progress:
    """tqdm on stderr (rank 0), or nothing."""

    def __init__(self, enabled: bool, total: Optional[float], t0: float):
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=t0, unit="t", file=sys.stderr, mininterval=1.0,
                                bar_format="{l_bar}{bar}| t={n:.4g}/{total_fmt} [{elapsed}<{remaining}]{postfix}"
                                if total else "t={n:.4g} [{elapsed}]{postfix}")
            except ImportError:            # tqdm is optional ([viz] extra)
                self.bar = None
        self._t = t0

    def update(self, t: float, **post):
        if self.bar is None:
            return
        self.bar.update(t - self._t)
        self._t = t
        self.bar.set_postfix({k: (f"{v:.3g}" if isinstance(v, float) else v) for k, v in post.items()}, refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _csv_field(v) -> str:
    """A CSV field: empty where a value does not exist (None, NaN, inf), never ``nan``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return repr(v)


def _write_series(out: Path, series: List[dict]) -> Tuple[Path, Path]:
    csv = out / "series.csv"
    lines = [",".join(SERIES_KEYS)] + [",".join(_csv_field(r[k]) for k in SERIES_KEYS) for r in series]
    write_text_atomic(csv, "\n".join(lines) + "\n")
    js = out / "series.json"
    write_text_atomic(js, dumps({k: [r[k] for r in series] for k in SERIES_KEYS}))
    return csv, js


class Runner:
    """Drives an :class:`Evolution`: adaptive theta steps to ``t_end`` or to a steady state.

    Output directory layout (``out``): ``series.csv``/``series.json`` (one row
    per accepted step), ``density.xdmf`` (snapshots of ``nt`` and ``T``),
    ``density.pvd`` + ``vtk/`` (the same snapshots as a VTK series, unless ``vtk=False``),
    ``snapshots/`` (the snapshot dofs, from which the XDMF is rebuilt on
    resume), ``checkpoint/`` (``state.json`` + ``rank<r>.npz``; resuming needs
    the same number of MPI ranks), ``result.json``.
    """

    # step control (factors of the step size dt; ``err`` is the local-error estimate in units of the tolerance)
    #: factor while the history is too short for an error estimate
    DT_FACTOR_STARTUP = 1.25
    #: largest and smallest factor of the local-error controller
    DT_FACTOR_MAX = 2.0
    DT_FACTOR_MIN = 0.2
    #: safety factor of the controller ``dt_new = DT_SAFETY err^(-1/(p+1)) dt``
    DT_SAFETY = 0.9
    #: a step whose error estimate exceeds this is rejected and redone with the controller's dt
    ERR_REJECT = 2.0
    #: factor after a Newton failure
    DT_FACTOR_NEWTON_FAILED = 0.25
    #: a step that took this many Newton iterations or more does not grow dt
    NEWTON_ITS_COSTLY = 7

    def __init__(self, evo: Evolution, out: Optional[PathLike] = None, checkpoint_every: int = 50,
                 snapshot_every: int = 50, progress: bool = True,
                 on_snapshot: Optional[Callable[["Runner", dict], None]] = None, prominence: float = PROMINENCE,
                 vtk: bool = True):
        self.evo = evo
        self.vtk = bool(vtk)
        self.cfg = evo.cfg
        self.comm = evo.comm
        self.out = Path(out) if out is not None else None
        self.checkpoint_every = int(checkpoint_every)
        self.snapshot_every = int(snapshot_every)
        self.progress = progress and self.comm.rank == 0
        self.on_snapshot = on_snapshot
        self.prominence = prominence
        # state of the run (all of it goes into the checkpoint)
        self.t = 0.0
        self.dt = self.cfg.dt0
        self.step_no = 0
        self.rejected = 0
        self.hist_t: List[float] = []
        self.hist_u: List[np.ndarray] = []
        self.series: List[dict] = []
        self.snapshots: List[dict] = []
        self.mass0 = float("nan")
        self.max_drift = 0.0
        self.steady_count = 0
        self.wall_before = 0.0
        self.steps_before = 0
        self._xdmf = None
        self._vtk = None

    # -- step-size control ---------------------------------------------------
    @property
    def order(self) -> int:
        return 2 if abs(self.cfg.theta - 0.5) < 1e-12 else 1

    def _error_norm(self, t_new: float, dt: float) -> Optional[float]:
        """Weighted RMS of the local-error estimate, or None while the history is short.

        Controlled quantities: the density (relative) and the pressure that drives
        the mass flux, ``P = p + q`` (relative, ``dP = p dpi + dq``).  Not ``log p``
        itself: in a freshly jammed core ``T -> 0`` and ``log p`` drops on times
        ~1e-3 while ``q >> p`` carries the pressure, a transient of a frozen
        region that has no effect on the density.
        """
        p = self.order
        if len(self.hist_t) < p + 1:
            return None
        ts = [t_new] + self.hist_t[::-1][: p + 1]
        us = [self.evo.u.x.array] + self.hist_u[::-1][: p + 1]
        dd = _divided_difference(ts, us) * math.factorial(p + 1)     # ~ u^{(p+1)}
        C = 1.0 / 12.0 if p == 2 else abs(self.cfg.theta - 0.5)
        lte = C * dt ** (p + 1) * dd
        e = self.evo
        nt = np.abs(e.u.x.array[e.own_n])
        w_n = lte[e.own_n] / (self.cfg.rtol * nt)
        u = e.u.x.array
        p_th = np.exp(u[e.own_p])
        q = u[e.own_q]
        w_p = (p_th * lte[e.own_p] + lte[e.own_q]) / (self.cfg.rtol * (p_th + np.maximum(q, 0.0)))
        ss = self.comm.allreduce(float(np.sum(w_n**2) + np.sum(w_p**2)), op=MPI.SUM)
        nn = self.comm.allreduce(int(w_n.size + w_p.size), op=MPI.SUM)
        return math.sqrt(ss / max(nn, 1))

    def _push_history(self):
        self.hist_t.append(self.t)
        self.hist_u.append(self.evo.u_n.x.array.copy())
        keep = self.order + 1
        self.hist_t, self.hist_u = self.hist_t[-keep:], self.hist_u[-keep:]

    # -- checkpoints -----------------------------------------------------------
    def _state(self) -> dict:
        return {"schema": SCHEMA, "config": self.cfg.to_dict(), "n_ranks": self.comm.size,
                "t": self.t, "dt": self.dt, "step": self.step_no, "rejected": self.rejected,
                "hist_t": self.hist_t, "series": self.series, "snapshots": self.snapshots,
                "mass0": self.mass0, "max_drift": self.max_drift, "steady_count": self.steady_count,
                "wall_time": self.wall_before + (time.perf_counter() - self._t_start),
                "steps_done": self.steps_before + (self.step_no - self._step_start)}

    def _subdir(self, name: str) -> Path:
        """``out/name``, made by rank 0 before any rank writes into it (collective)."""
        d = self.out / name
        if self.comm.rank == 0:
            d.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        return d

    def checkpoint(self) -> None:
        if self.out is None:
            return
        d = self._subdir("checkpoint")
        arrays = {"u_n": self.evo.u_n.x.array}
        for i, h in enumerate(self.hist_u):
            arrays[f"hist_{i}"] = h
        with atomic_path(d / f"rank{self.comm.rank}.npz") as tmp:     # one file per rank
            np.savez(tmp, **arrays)
        self.comm.barrier()
        if self.comm.rank == 0:
            write_text_atomic(d / "state.json", dumps(self._state()))      # strict JSON (NaN -> null)
            _write_series(self.out, self.series)

    def _restore(self) -> bool:
        d = self.out / "checkpoint" if self.out is not None else None
        if d is None or not (d / "state.json").exists():
            if d is not None:
                log.info("no checkpoint in %s: starting afresh", d)
            return False
        st = validate_checkpoint(d, self.cfg, self.comm.size)
        z = self._load_rank_arrays(d, st)
        self.evo.u_n.x.array[:] = z["u_n"]
        self.evo.u.x.array[:] = z["u_n"]
        self.hist_u = [z[f"hist_{i}"] for i in range(len(st["hist_t"]))]
        self.hist_t = list(st["hist_t"])
        self.t, self.dt, self.step_no, self.rejected = st["t"], st["dt"], st["step"], st["rejected"]
        self.series, self.snapshots = st["series"], st["snapshots"]
        self.mass0, self.max_drift, self.steady_count = st["mass0"], st["max_drift"], st["steady_count"]
        self.wall_before, self.steps_before = st["wall_time"], st["steps_done"]
        return True

    def _load_rank_arrays(self, d: Path, st: dict):
        """This rank's arrays of the checkpoint, checked (sizes, finite) on every rank before any is used."""
        n = self.evo.u_n.x.array.size
        need = ["u_n"] + [f"hist_{i}" for i in range(len(st["hist_t"]))]
        err, z = None, None
        f = d / f"rank{self.comm.rank}.npz"
        try:
            with np.load(f) as npz:
                z = {k: np.array(npz[k]) for k in need}
            for k, a in z.items():
                if a.shape != (n,) or not np.all(np.isfinite(a)):
                    err = f"{f.name}: {k} has shape {a.shape} (expected ({n},)) or non-finite values"
                    break
        except KeyError as e:
            err = f"{f.name}: array {e} missing"
        except Exception as e:            # missing, truncated, not an npz
            err = f"{f.name}: {type(e).__name__}: {e}"
        if err is None:
            for s in st["snapshots"]:
                snap = self.out / "snapshots" / f"snap_{s['index']:05d}_r{self.comm.rank}.npz"
                if not snap.is_file():
                    err = f"snapshot file {snap} is missing"
                    break
        errs = [e for e in self.comm.allgather(err) if e]
        if errs:
            raise ParameterError("resume", str(d), f"a complete checkpoint ({'; '.join(errs)})")
        return z

    # -- output --------------------------------------------------------------
    def _open_xdmf(self, rebuild: bool):
        if self.out is None:
            return
        self._nt_out = dolfinx.fem.Function(self.evo.V0, name="density")
        self._T_out = dolfinx.fem.Function(self.evo.V0, name="temperature")
        self._xdmf = dolfinx.io.XDMFFile(self.comm, str(self.out / "density.xdmf"), "w")
        self._xdmf.write_mesh(self.evo.msh)
        if self.vtk:            # the same snapshots as a .pvd series (fegran.base.io.VTKSeries), rebuilt like the XDMF
            from fegran.base.io import VTKSeries
            self._vtk = VTKSeries(self.out / "density.pvd", self.comm, pieces_dir=self.out / "vtk")
        else:
            from fegran.base.io import remove_vtk_series
            remove_vtk_series(self.out / "density.pvd", self.comm, pieces_dir=self.out / "vtk")
        if rebuild:             # resume: rewrite the time series from the saved snapshot dofs
            for s in self.snapshots:
                z = np.load(self.out / "snapshots" / f"snap_{s['index']:05d}_r{self.comm.rank}.npz")
                self._write_xdmf(z["u"], s["t"])

    def _write_xdmf(self, u_arr: np.ndarray, t: float):
        e = self.evo
        nt = u_arr[e.map_n]
        self._nt_out.x.array[:] = nt
        self._T_out.x.array[:] = np.exp(u_arr[e.map_p]) * e.crs.t(1.0 / nt)
        compat.xdmf_write_function(self._xdmf, self._nt_out, t)
        compat.xdmf_write_function(self._xdmf, self._T_out, t)
        if self._vtk is not None:
            self._vtk.write([self._nt_out, self._T_out], t)

    def snapshot(self, diag: dict) -> None:
        if self.out is None:
            return
        d = self._subdir("snapshots")
        idx = len(self.snapshots)
        with atomic_path(d / f"snap_{idx:05d}_r{self.comm.rank}.npz") as tmp:
            np.savez(tmp, u=self.evo.u_n.x.array)
        rec = {"index": idx, "step": self.step_no, "t": self.t, "Yc": diag["Yc"],
               "n_clusters": diag["n_clusters"], "z_min": diag["z_min"]}
        self._write_xdmf(self.evo.u_n.x.array, self.t)
        if self.on_snapshot is not None:
            png = self.on_snapshot(self, rec)
            if png:
                rec["png"] = str(png)
        self.snapshots.append(rec)

    def _record(self, dt: float, its: int, rate: float) -> dict:
        dg = self.evo.diagnostics(self.prominence)
        drift = abs(dg["mass"] - self.mass0) / self.mass0
        self.max_drift = max(self.max_drift, drift)
        row = {"step": self.step_no, "t": self.t, "dt": dt, "Yc": dg["Yc"], "n_clusters": dg["n_clusters"],
               "z_min": dg["z_min"], "mass": dg["mass"], "rate": rate, "newton_its": its}
        self.series.append(row)
        return dg

    # -- the loop ------------------------------------------------------------
    def run(self, t_end: Optional[float] = None, until_steady: bool = False, steady_tol: float = 1e-7,
            steady_steps: int = 3, resume: bool = False, max_steps: Optional[int] = None) -> EvolveResult:
        """Step until ``t >= t_end`` or, with ``until_steady``, until the density's relative rate
        of change ``||nt^{k+1} - nt^k||_2 / (dt ||nt^{k+1}||_2)`` stays below ``steady_tol`` for
        ``steady_steps`` consecutive steps (``t_end`` then caps the time).

        ``max_steps`` stops after that many accepted steps *of this call*
        without a final checkpoint, as an interrupted run would (tests).
        """
        if t_end is None and not until_steady:
            raise ParameterError("t_end", None, "given, or until_steady set")
        if t_end is not None:
            require_positive("t_end", t_end)
        t_cap = float("inf") if t_end is None else float(t_end)
        self._t_start = time.perf_counter()
        self._until_steady = until_steady
        evo, cfg = self.evo, self.cfg
        resumed = resume and self._restore()
        self._step_start = self.step_no
        if self.out is not None and self.comm.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        self._open_xdmf(rebuild=resumed)
        if not resumed and not self.series:          # a fresh run (a second call continues)
            evo.set_initial_state()
            self.mass0 = evo.mass()
            dg = self._record(0.0, 0, float("nan"))
            self.snapshot(dg)
            self._push_history()
        bar = _Progress(self.progress, None if (t_end is None or until_steady) else t_cap, self.t)
        steady = False
        stopped_early = False
        done_here = 0
        dt_tried: List[float] = []
        try:
            while self.t < t_cap * (1 - 1e-12):
                if max_steps is not None and done_here >= max_steps:
                    stopped_early = True
                    break
                dt = min(self.dt, cfg.dt_max, t_cap - self.t)
                res = evo.step(dt)
                err = None
                if res.converged and cfg.adaptive:
                    err = self._error_norm(self.t + dt, dt)
                    if err is not None and err > self.ERR_REJECT and dt > cfg.dt_min:
                        # too inaccurate: redo with the controller's smaller step
                        evo.u.x.array[:] = evo.u_n.x.array
                        self.rejected += 1
                        self.dt = max(cfg.dt_min, dt * max(self.DT_FACTOR_MIN,
                                                           self.DT_SAFETY * err ** (-1.0 / (self.order + 1))))
                        continue
                if not res.converged:
                    self.rejected += 1
                    if not cfg.adaptive or dt <= cfg.dt_min * (1 + 1e-12):
                        path = None
                        self.checkpoint()
                        if self.out is not None:
                            path = str(self.out / "checkpoint")
                        err = ConvergenceError(f"Newton failed at t = {self.t:.6g} with dt = {dt:.3g} "
                                               f"(SNES reason {snes_reason_name(res.reason)}, {res.newton_its} its)",
                                               path=path)
                        err.dt_history = dt_tried + [dt]
                        raise err
                    dt_tried.append(dt)
                    self.dt = max(cfg.dt_min, self.DT_FACTOR_NEWTON_FAILED * dt)
                    continue
                # accepted
                dt_tried = []                # the step sizes that failed since the last accepted step
                nt_new = evo.nt_owned(evo.u)
                nt_old = evo.nt_owned(evo.u_n)
                num = self.comm.allreduce(float(np.sum((nt_new - nt_old) ** 2)), op=MPI.SUM)
                den = self.comm.allreduce(float(np.sum(nt_new**2)), op=MPI.SUM)
                rate = math.sqrt(num / den) / dt
                evo.accept()
                self.t += dt
                self.step_no += 1
                done_here += 1
                self._push_history()
                dg = self._record(dt, res.newton_its, rate)
                # next step size: the local-error controller (x1.25 while the history is too
                # short for an estimate), limited by the Newton effort: the cost of a step is
                # its iteration count, so longer steps pay off up to ~10 iterations
                if cfg.adaptive:
                    if err is None:
                        grow = self.DT_FACTOR_STARTUP
                    elif err == 0.0:
                        grow = self.DT_FACTOR_MAX
                    else:
                        grow = min(self.DT_FACTOR_MAX, max(self.DT_FACTOR_MIN,
                                                           self.DT_SAFETY * err ** (-1.0 / (self.order + 1))))
                    if res.newton_its >= self.NEWTON_ITS_COSTLY:
                        # costly Newton: do not grow.  (Never shrink for it: Newton effort
                        # that does not fall with dt would spiral dt down to nothing.)
                        grow = min(grow, 1.0)
                    last = dt < self.dt * (1 - 1e-12) and self.t >= t_cap * (1 - 1e-12)
                    if not last:        # a last step shortened to hit t_end keeps the controller's dt
                        self.dt = min(cfg.dt_max, max(cfg.dt_min, dt * grow))
                bar.update(self.t, dt=dt, Yc=dg["Yc"], clusters=dg["n_clusters"], zmin=dg["z_min"])
                if self.snapshot_every and self.step_no % self.snapshot_every == 0:
                    self.snapshot(dg)
                if self.checkpoint_every and self.step_no % self.checkpoint_every == 0:
                    self.checkpoint()
                if until_steady:
                    self.steady_count = self.steady_count + 1 if rate < steady_tol else 0
                    if self.steady_count >= steady_steps:
                        steady = True
                        break
        finally:
            bar.close()
        if not stopped_early:
            if not self.snapshots or self.snapshots[-1]["step"] != self.step_no:
                self.snapshot(self.evo.diagnostics(self.prominence))
            self.checkpoint()
        if self._xdmf is not None:
            self._xdmf.close()
        return self._result(steady)

    def _result(self, steady: bool) -> EvolveResult:
        last = self.series[-1]
        wall = self.wall_before + (time.perf_counter() - self._t_start)
        steps_all = self.steps_before + (self.step_no - self._step_start)
        csv = js = xd = vt = None
        if self.out is not None:
            if self.comm.rank == 0:
                csv, js = _write_series(self.out, self.series)
            csv, js = self.comm.bcast((csv, js), root=0)
            xd = self.out / "density.xdmf"
            vt = self.out / "density.pvd" if self.vtk else None
        res = EvolveResult(t_end=self.t, steps=self.step_no, rejected=self.rejected, mass0=self.mass0,
                           mass_final=last["mass"], mass_drift=self.max_drift, Yc_final=last["Yc"],
                           n_clusters_final=int(last["n_clusters"]), z_min_final=last["z_min"],
                           rate_final=last["rate"], steady=steady, wall_time=wall,
                           steps_per_second=steps_all / wall if wall > 0 else float("nan"),
                           series_csv=str(csv) if csv else None, series_json=str(js) if js else None,
                           xdmf=str(xd) if xd else None, vtk=str(vt) if vt else None, snapshots=list(self.snapshots),
                           config=self.cfg.to_dict(),
                           stopped_by="steady" if steady else ("t-max" if getattr(self, "_until_steady", False)
                                                               else "t-end"))
        if self.out is not None and self.comm.rank == 0:
            write_text_atomic(self.out / "result.json", dumps(res.as_dict(), indent=1))
        return res


#: keys of a checkpoint's state.json and a check of each value
_CK_KEYS = {
    "schema": lambda v: v == SCHEMA,
    "config": lambda v: isinstance(v, dict),
    "n_ranks": lambda v: isinstance(v, int) and v >= 1,
    "t": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "dt": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
    "step": lambda v: isinstance(v, int) and v >= 0,
    "rejected": lambda v: isinstance(v, int) and v >= 0,
    "hist_t": lambda v: isinstance(v, list) and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v),
    "series": lambda v: isinstance(v, list) and len(v) >= 1 and all(isinstance(r, dict) and set(SERIES_KEYS) <= set(r)
                                                                  for r in v),
    "snapshots": lambda v: isinstance(v, list) and all(isinstance(r, dict) and "index" in r and "t" in r for r in v),
    "mass0": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
    "max_drift": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "steady_count": lambda v: isinstance(v, int) and v >= 0,
    "wall_time": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "steps_done": lambda v: isinstance(v, int) and v >= 0,
}


def validate_checkpoint(d: PathLike, cfg: EvolveConfig, n_ranks: int) -> dict:
    """The checked ``state.json`` of the checkpoint directory ``d`` (ParameterError naming what is wrong).

    Checked: the file exists and is strict JSON, every field is present with a
    finite value in its range (time, step size, counts, history), the
    parameters match ``cfg``, the number of MPI ranks matches and each rank's
    array file exists.  The arrays themselves are checked when they are loaded.
    """
    d = Path(d)
    f = d / "state.json"

    def bad(what: str):
        return ParameterError("resume", str(d), f"a complete, valid checkpoint ({what})")

    if not f.is_file():
        raise bad(f"{f} does not exist")
    try:
        text = f.read_text()
        st = json.loads(text)       # (NaN of older versions is read; the fields are checked below)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise bad(f"{f.name} is not valid JSON: {e}") from None
    if not isinstance(st, dict):
        raise bad(f"{f.name} holds no JSON object")
    missing = [k for k in _CK_KEYS if k not in st]
    if missing:
        raise bad(f"{f.name} lacks {missing}")
    wrong = [f"{k} = {st[k]!r}"[:80] for k, ok in _CK_KEYS.items() if not ok(st[k])]
    if wrong:
        raise bad(f"{f.name} has invalid values: {', '.join(wrong)}")
    if len(st["hist_t"]) > 3:
        raise bad(f"{f.name} has {len(st['hist_t'])} history times (at most 3)")
    mine = cfg.to_dict()
    theirs = st["config"]
    # everything that changes the trajectory must agree (the stop criterion may differ)
    diff = {k: (theirs.get(k), v) for k, v in mine.items() if theirs.get(k) != v}
    if diff:
        raise ParameterError("resume", str(d.parent), f"a run with the same parameters; differing: {diff}")
    if st["n_ranks"] != n_ranks:
        raise ParameterError("resume", st["n_ranks"], f"the checkpoint's number of MPI ranks ({n_ranks} now)")
    absent = [f"rank{r}.npz" for r in range(n_ranks) if not (d / f"rank{r}.npz").is_file()]
    if absent:
        raise bad(f"missing {absent}")
    return st


def evolve(cfg: EvolveConfig, t_end: Optional[float] = None, until_steady: bool = False,
           out: Optional[PathLike] = None, resume: bool = False, comm: MPI.Comm = MPI.COMM_WORLD,
           **runner_kw) -> Tuple[EvolveResult, Evolution]:
    """Build the problem and run it (convenience wrapper; see :class:`Runner`)."""
    run_kw = {k: runner_kw.pop(k) for k in ("steady_tol", "steady_steps", "max_steps") if k in runner_kw}
    evo = Evolution(cfg, comm)
    runner = Runner(evo, out=out, **runner_kw)
    res = runner.run(t_end=t_end, until_steady=until_steady, resume=resume, **run_kw)
    return res, evo
