r"""The strip state by dolfinx finite elements on a 1D mesh graded toward x = 0.

The y-independent solution of (energy2)/(F20) with (F30), (F40) and the mass
constraint (F60), written as in ``docs/model.md``: unknowns ``z`` (Lagrange P1 or P2
on :func:`fegran.base.mesh.graded_interval`) and the scalar multiplier ``lam`` of
(F40), with the weak form

.. math::

    R(z, \lambda; v) = \int_0^1 F(z) z' v' \,dx + \mathcal{L}\int_0^1 Q(z) v \,dx
                      - \mathcal{L}\,\lambda\, H(z(1))\, v(1) = 0 \quad \forall v,
    \qquad  g(z) = \int_0^1 z^{-1} dx - f = 0 .

(The weak forms in ``z`` and in ``psi`` coincide since ``psi' = F(z) z'``.)
Taking ``v = 1`` shows that the discrete solution satisfies (F40),
``lam = ∫Q dx / H(z(1))``, exactly, with the same quadrature.

The Newton system is bordered by the multiplier column ``dR/dlam`` and the
mass row ``dg/dz``.  The ``z``-block alone is the ``k = 0`` stability operator
(F130)-(F150) in disguise, hence singular exactly at the ends ``f1, f2`` of the
instability interval; the bordered matrix is not (the mass constraint fixes
the neutral direction), so it is factorised as one matrix by a pivoting
sparse LU (MUMPS), never by block elimination through the ``z``-block.

The 1D problem is small and lives on ``MPI.COMM_SELF``: under ``mpirun`` every
rank holds the same strip state, which is what the 2D solvers need as a start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import List, Optional, Union

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from scipy.integrate import trapezoid

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.mesh

from fegran.base.dolfinx_compat import eval_at_points, function_space, locate_dofs_geometrical
from fegran.constitutive.relations import CRSet, get_crs
from fegran.base.errors import ConvergenceError, require_positive
from fegran.base.mesh import DRIVING_WALL, driving_wall_tags, graded_interval
from fegran.strip.shooting import StripState, check_f, f_max, shoot

@dataclass
class FEStripState(StripState):
    """A :class:`~fegran.strip.shooting.StripState` computed by finite elements (``method="fe"``).

    ``x, Z`` are the dof coordinates and values (sorted in x); :meth:`Z_at`
    evaluates the finite-element function itself.
    """

    z_h: object = field(default=None, repr=False)       #: the dolfinx Function z_h
    mesh: object = field(default=None, repr=False)      #: the graded 1D mesh
    degree: int = 1                                      #: Lagrange degree
    lam_h: float = float("nan")                          #: the multiplier unknown of the Newton solve
    newton_steps: List[float] = field(default_factory=list)   #: relative Newton step norms

    def Z_at(self, x) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        pts = np.zeros((x.size, 3))
        pts[:, 0] = np.clip(x.ravel(), 0.0, 1.0)
        return eval_at_points(self.z_h, pts).reshape(x.shape)


def wall_measures(mesh, quadrature_degree: int):
    """``dx`` with a fixed quadrature degree and ``ds(DRIVING_WALL)`` at x = 1."""
    tags = driving_wall_tags(mesh)
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": quadrature_degree})
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags)
    return dx, ds(DRIVING_WALL)


def strip_discretisation(cells: int, degree: int, grading: float, quadrature_degree: Optional[int], comm):
    """The graded interval, its Lagrange space and the measures ``(dx, ds at x = 1)`` of the 1D solvers.

    The quadrature degree defaults to ``2 degree + 2``: F, Q, H are not polynomials.
    """
    mesh = graded_interval(int(cells), float(grading), comm)
    V = function_space(mesh, int(degree))
    dx, ds1 = wall_measures(mesh, quadrature_degree or 2 * int(degree) + 2)
    return mesh, V, dx, ds1


def dof_at(V, x0: float) -> int:
    """The single dof of V located at x = x0 (an end of the 1D mesh)."""
    dofs = locate_dofs_geometrical(V, lambda x: np.isclose(x[0], x0))
    if len(dofs) != 1:
        raise RuntimeError(f"expected one dof at x = {x0}, found {len(dofs)}")
    return int(dofs[0])


class StripFESolver:
    """Forms and bordered Newton on one graded mesh; reusable for many ``(L, f)``.

    Parameters: ``crs`` (CR set), ``cells`` (number of cells), Lagrange ``degree`` (1, 2, 3),
    mesh ``grading`` (see :func:`fegran.base.mesh.grade`), ``quadrature_degree``
    (default ``2 degree + 2``: F, Q, H are not polynomials).
    """

    def __init__(self, crs: CRSet, cells: int = 200, degree: int = 2, grading: float = 3.0,
                 quadrature_degree: Optional[int] = None, comm=MPI.COMM_SELF):
        self.crs, self.cells, self.degree, self.grading = crs, int(cells), int(degree), float(grading)
        self.mesh, self.V, dx, ds1 = strip_discretisation(cells, degree, grading, quadrature_degree, comm)
        V = self.V
        self.z = z = dolfinx.fem.Function(V, name="z")
        v, dz = ufl.TestFunction(V), ufl.TrialFunction(V)
        self.L = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(1.0))
        self.lam = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        _, F, Q, H = crs.ufl(z)
        L, lam = self.L, self.lam
        R = F * z.dx(0) * v.dx(0) * dx + L * Q * v * dx - L * lam * H * v * ds1
        form = dolfinx.fem.form
        self.R = form(R)
        self.J = form(ufl.derivative(R, z, dz))
        self.R_lam = form(-L * H * v * ds1)           # dR/dlam: the bordering column
        self.g_z = form(-v / z**2 * dx)               # dg/dz: the mass row
        self.mass = form(1.0 / z * dx)
        self.int_Q = form(Q * dx)
        self.i0, self.i1 = dof_at(V, 0.0), dof_at(V, 1.0)
        self._order = np.argsort(V.tabulate_dof_coordinates()[:, 0])
        self._A = dolfinx.fem.petsc.create_matrix(self.J)     # the z-block, reassembled per step
        self.ndofs = V.dofmap.index_map.size_local * V.dofmap.index_map_bs

    # -- initial guesses ------------------------------------------------------
    def _set_from_state(self, state: StripState) -> None:
        if isinstance(state, FEStripState) and state.z_h.function_space == self.V:
            self.z.x.array[:] = state.z_h.x.array
        else:
            self.z.interpolate(lambda x: state.Z_at(x[0]))
        self.lam.value = state.lam

    def _set_simple_guess(self, L: float, f: float) -> None:
        """``z = c (1 + s x^2)`` with ``∫ 1/z = f``: dense at x = 0, dilute at the driving wall.

        ``s = sqrt(L)`` mimics the growth of the layer with L; ``lam`` from (F40).
        """
        s = math.sqrt(L)
        c = max(math.atan(math.sqrt(s)) / (f * math.sqrt(s)), 1.0 + 1e-3)
        self.z.interpolate(lambda x: c * (1.0 + s * x[0] ** 2))
        zz = self.z.x.array
        xs = self.V.tabulate_dof_coordinates()[self._order, 0]
        self.lam.value = float(trapezoid(self.crs.Q(zz[self._order]), xs)) / float(self.crs.H(zz[self.i1]))

    # -- Newton -----------------------------------------------------------------
    def _bordered(self, b: np.ndarray, c: np.ndarray) -> PETSc.Mat:
        """``[[J, b], [c^T, 0]]`` as one AIJ matrix (J assembled into ``self._A``)."""
        A = self._A
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.J)
        A.assemble()
        ai, aj, av = A.getValuesCSR()
        n = self.ndofs
        nb = np.flatnonzero(b)
        # rows of J, each with the column n appended where b != 0
        counts = np.diff(ai) + np.isin(np.arange(n), nb)
        ci = np.zeros(n + 2, dtype=PETSc.IntType)
        ci[1:n + 1] = np.cumsum(counts)
        nc = np.flatnonzero(c)
        ci[n + 1] = ci[n] + len(nc)
        cj = np.empty(ci[-1], dtype=PETSc.IntType)
        cv = np.empty(ci[-1])
        for r in range(n):
            s0, s1 = ai[r], ai[r + 1]
            d0 = ci[r]
            k = s1 - s0
            cj[d0:d0 + k] = aj[s0:s1]
            cv[d0:d0 + k] = av[s0:s1]
            if ci[r + 1] - d0 > k:
                cj[d0 + k] = n
                cv[d0 + k] = b[r]
        cj[ci[n]:] = nc
        cv[ci[n]:] = c[nc]
        M = PETSc.Mat().createAIJ((n + 1, n + 1), csr=(ci, cj, cv), comm=PETSc.COMM_SELF)
        M.assemble()
        return M

    def _linear_solve(self, M: PETSc.Mat, rhs: np.ndarray) -> np.ndarray:
        ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        ksp.setOperators(M)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        # MUMPS pivots: the z-block can be singular (k = 0 mode at f1, f2)
        if PETSc.Sys.hasExternalPackage("mumps"):
            pc.setFactorSolverType("mumps")
        x, r = M.createVecs()
        r.array[:] = rhs
        ksp.solve(r, x)
        if ksp.getConvergedReason() < 0:
            raise ConvergenceError(f"bordered LU failed (reason {ksp.getConvergedReason()})")
        out = x.array.copy()
        ksp.destroy(); M.destroy(); x.destroy(); r.destroy()
        return out

    def _residual(self, L: float, f: float):
        Rv = dolfinx.fem.petsc.assemble_vector(self.R)
        R = Rv.array.copy()
        Rv.destroy()
        g = dolfinx.fem.assemble_scalar(self.mass) - f
        return R, g

    def solve(self, L: float, f: float, initial: Union[StripState, str, None] = "shooting",
              rtol: float = 1e-11, max_it: int = 40) -> FEStripState:
        """Newton for ``(z_h, lam)`` at ``(L, f)``.

        ``initial``: a :class:`~fegran.strip.shooting.StripState` (any method, any mesh), ``"shooting"``
        (default: :func:`fegran.strip.shooting.shoot` at the same ``(L, f)``) or
        ``"guess"`` (``_set_simple_guess``, damped Newton).  Converged when
        the relative Newton step in ``z`` and ``lam`` is below ``rtol``.
        Raises :class:`~fegran.base.errors.ConvergenceError` (never returns an unconverged state).
        """
        crs = self.crs
        L = require_positive("L", L)
        f = check_f(L, f, crs)
        self.L.value = L
        if isinstance(initial, StripState):
            self._set_from_state(initial)
        elif initial == "shooting":
            self._set_from_state(shoot(L, f, crs))
        elif initial == "guess":
            self._set_simple_guess(L, f)
        else:
            raise ValueError(f"initial must be a StripState, 'shooting' or 'guess'; got {initial!r}")
        # Grossman: F(1) = 0, z >= 1 by the physics; JR: the bound z >= 1 is imposed
        z_floor = 1.0
        z = self.z.x.array
        steps: List[float] = []
        for it in range(max_it):
            R, g = self._residual(L, f)
            bv = dolfinx.fem.petsc.assemble_vector(self.R_lam)
            cv = dolfinx.fem.petsc.assemble_vector(self.g_z)
            M = self._bordered(bv.array.copy(), cv.array.copy())
            bv.destroy(); cv.destroy()
            d = self._linear_solve(M, -np.concatenate([R, [g]]))
            dz, dlam = d[:-1], d[-1]
            if not np.all(np.isfinite(d)):
                raise ConvergenceError(f"strip FE Newton: non-finite step at L={L:g}, f={f:g}", steps)
            # fraction to the bound z >= 1, and at most a doubling/halving of z per step
            alpha = 1.0
            neg = dz < 0
            if np.any(neg):
                alpha = min(alpha, 0.9 * float(np.min((z[neg] - z_floor) / -dz[neg])))
            rel = float(np.max(np.abs(dz) / z))
            if rel > 1.0:
                alpha = min(alpha, 1.0 / rel)
            z += alpha * dz
            self.lam.value = float(self.lam.value) + alpha * dlam
            step = max(float(np.max(np.abs(dz)) / np.max(np.abs(z))),
                       abs(dlam) / max(abs(float(self.lam.value)), 1e-300))
            steps.append(step)
            if alpha == 1.0 and step < rtol:
                break
        else:
            raise ConvergenceError(f"strip FE Newton did not converge in {max_it} steps "
                                   f"(L={L:g}, f={f:g}, cells={self.cells}, P{self.degree})", steps)
        if np.min(z) <= z_floor:
            raise ConvergenceError(f"strip FE solution touches the bound z = 1 (L={L:g}, f={f:g})", steps)
        return self._state(L, f, steps)

    def _state(self, L: float, f: float, steps: List[float]) -> FEStripState:
        z = self.z.x.array
        zh = dolfinx.fem.Function(self.V, name="Z")
        zh.x.array[:] = z
        x = self.V.tabulate_dof_coordinates()[self._order, 0].copy()
        return FEStripState(L=L, f=f, crs=self.crs, z0=float(z[self.i0]), z1=float(z[self.i1]),
                            int_Q=float(dolfinx.fem.assemble_scalar(self.int_Q)),
                            f_max=f_max(L, self.crs), method="fe", x=x, Z=z[self._order].copy(),
                            z_h=zh, mesh=self.mesh, degree=self.degree,
                            lam_h=float(self.lam.value), newton_steps=list(steps))


def errors_against(fe: FEStripState, ref: StripState, extra_degree: int = 3) -> dict:
    """Errors of the FE strip state against a reference (normally :func:`~fegran.strip.shooting.shoot`).

    ``L2``: ``||z_h - Z||_{L2(0,1)}``, with ``Z`` interpolated into P(``degree +
    extra_degree``) on the same mesh (its own error is of higher order);
    ``max``: the largest nodal error; ``z0``, ``z1``, ``lam``: absolute errors.
    """
    V = fe.z_h.function_space
    Vr = function_space(V.mesh, fe.degree + extra_degree)
    Zr = dolfinx.fem.Function(Vr)
    Zr.interpolate(lambda x: ref.Z_at(x[0]))
    zr = dolfinx.fem.Function(Vr)
    zr.interpolate(fe.z_h)
    dx = ufl.Measure("dx", domain=V.mesh, metadata={"quadrature_degree": 2 * (fe.degree + extra_degree)})
    l2 = math.sqrt(abs(dolfinx.fem.assemble_scalar(dolfinx.fem.form((zr - Zr) ** 2 * dx))))
    nodal = np.max(np.abs(fe.Z - ref.Z_at(fe.x)))
    return {"L2": l2, "max": float(nodal), "z0": abs(fe.z0 - ref.z0), "z1": abs(fe.z1 - ref.z1),
            "lam": abs(fe.lam_h - ref.lam)}


@lru_cache(maxsize=16)
def _solver(crs: CRSet, cells: int, degree: int, grading: float) -> StripFESolver:
    return StripFESolver(crs, cells=cells, degree=degree, grading=grading)


def solve_strip_fe(L: float, f: float, crs: Optional[CRSet] = None, cells: int = 200, degree: int = 2,
                   grading: float = 3.0, initial: Union[StripState, str, None] = "shooting",
                   rtol: float = 1e-11) -> FEStripState:
    """The strip state of (F20)-(F60) by P``degree`` finite elements on ``cells`` graded cells.

    Solvers (forms, sparsity) are cached per ``(crs, n, degree, grading)``.
    See :meth:`StripFESolver.solve` for ``initial`` and ``rtol``.
    """
    crs = crs or get_crs()
    if degree not in (1, 2, 3):
        raise ValueError(f"degree must be 1, 2 or 3; got {degree}")
    return _solver(crs, int(cells), int(degree), float(grading)).solve(L, f, initial=initial, rtol=rtol)
