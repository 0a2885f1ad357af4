r"""Bordered Newton solver (PETSc SNES) for a field plus a few global scalars.

The steady problem (:mod:`fegran.steady.problem`) has the field ``z`` and one
scalar, the multiplier ``lam`` of (F40) whose equation is the mass
constraint (F60).  Newton's system is *bordered*:

.. math::

    \begin{pmatrix} J_{zz} & \partial_\lambda R \\ \partial_z G & 0 \end{pmatrix}
    \begin{pmatrix} \delta z \\ \delta\lambda \end{pmatrix}
    = -\begin{pmatrix} R \\ G \end{pmatrix}

Design (why this one):

* **One MPIAIJ matrix of size N+1.**  dolfinx 0.5.2 has no Real element, so
  the scalar cannot live in a mixed space.  The scalar rows/columns are
  appended after the last global z dof and owned by the last rank, so the
  PETSc layout is contiguous and MUMPS, SNES line searches and the
  bound-constrained SNES all see one ordinary Vec/Mat.  The z block is
  assembled by dolfinx straight into the big matrix: dolfinx inserts with
  ``MatSetValuesLocal``, so giving the matrix the z dofmap's
  local-to-global map (owned + ghost dofs) is all it takes; ghost rows go
  through PETSc's stash to their owners.  The border (a sparse column
  ``dR/dlam`` on the driving wall, a dense row ``dG/dz``) is added with
  global indices; preallocation is exact (dolfinx sparsity + border).
* **Why not eliminate lam (Keller bordering around a z-block solve)?**  The
  z block alone (lam frozen) is singular where the bordered matrix is not: in
  the y-independent sector exactly where ``lam`` is extremal along the strip
  family, i.e. where (F130)-(F150) has ``k_c = 0`` -- the ends f1, f2 of the
  instability interval (at L = 12500, lam(f) of the strip peaks at
  f ~ 0.037, docs/model.md's f2).  The mass row regularises it.  At the pitchfork
  itself *both* are singular, with null vector ``(phi, 0)``,
  ``phi ~ Y(x) cos(pi eta)`` (its mass row entry ``-int phi/z^2`` vanishes
  by antisymmetry): a bifurcation point is a singular point of the full
  system, and a continuation driver must handle it by an extended system or
  by parametrising by ``Yc`` (:func:`amplitude_scalar`).
* **Everything else is a PETSc option** under a prefix (default
  ``fegran_``): ``-fegran_ksp_type``, ``-fegran_pc_type``,
  ``-fegran_snes_linesearch_type`` ... switch MUMPS LU and GMRES with AMG
  without code changes.  For a Krylov method the bordered matrix has a zero
  diagonal entry (the mass row), which AMG smoothers cannot handle; the
  presets ``gmres-hypre``/``gmres-gamg`` precondition with
  :class:`BorderedAMG`, which eliminates the border exactly around one AMG
  V-cycle of ``J_zz`` (also on the *reduced* matrices of the
  bound-constrained SNES, whose index sets change).
* **The multiplier as a real space** (``multiplier="real"``).  Where the
  stack has a real function space (dolfinx >= 0.9 with scifem), ``lam`` can
  instead be a Function on it and dolfinx assembles the whole block system
  (:class:`RealSpaceSystem`, :meth:`~fegran.steady.problem.SteadyProblem.real_space_forms`).  Same
  layout per rank, same SNES, same presets; a test shows both give the same
  state to 1e-10.  The bordered system stays the default: it exists on every
  stack and carries continuation's extra scalars (README: measured costs).
* **The bound z >= 1** (close packing) is an inequality constraint: the
  default SNES is ``vinewtonrsls`` (reduced-space active set) with lower
  bound 1 on the z entries and (-inf, inf) on the scalars; no clipping.  With
  the Grossman CRs ``F(1) = Q(1) = 0``, so ``z = 1`` is a local solution and a
  close-packed dead core can appear; the problem reports its area.

Failure: when SNES does not converge, the last *finite* iterate is written to
XDMF and :class:`fegran.base.errors.ConvergenceError` is raised with the residual
history.  The problem's fields are reset to that finite iterate; no NaN
field is ever returned or written.

Extension for continuation: :class:`BorderedSystem` takes a list of
:class:`~fegran.steady.solver.BorderScalar` s; a pseudo-arclength driver appends the continuation
parameter (column ``dR/dDelta`` from :func:`fegran.steady.problem.diff_form`, row
the tangent) without touching the assembly code.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem
import dolfinx.fem.petsc

from fegran.base.dolfinx_compat import (assemble_block_matrix, assemble_block_vector, block_matrix, block_vector,
                                        has_real_space, sparsity_graph)
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.base.petsc_options import Options
from fegran.base.io import write_state          # a leaf module (dolfinx/meshio only), used for the failure dump
from fegran.steady.problem import diff_form

log = logging.getLogger("fegran")

class BorderedAMG:
    r"""Preconditioner of the bordered matrix: the border eliminated exactly around one AMG V-cycle.

    The Newton matrix is ``M = [[A, B], [C, D]]`` with ``A = J_zz`` (N x N)
    and m scalar rows/columns (the multiplier; continuation adds one more).
    With ``Â^{-1}`` one V-cycle of algebraic multigrid on ``A`` (a fixed
    linear operator), the block factorisation of ``[[Â, B], [C, D]]`` is
    applied *exactly*:

    .. math::

        W = Â^{-1} B \quad (m 	ext{ V-cycles, once per Jacobian}), \qquad
        S = D - C W \quad (m 	imes m),

        u = Â^{-1} r_z, \qquad \delta\mu = S^{-1}(r_\mu - C u), \qquad \delta z = u - W\,\delta\mu,

    so every application costs one V-cycle and m dot products: the same
    work per Krylov iteration as GMRES + AMG on the plain field equation,
    and the iteration count of that anchor (``demos/benchmarks/bench_krylov.py``).
    PETSc's Schur fieldsplit does the same algebra with two inner solves
    per application ("full" factorisation) and, on PETSc 3.22, fails to form
    S explicitly with hypre (``PCMatApply_HYPRE_BoomerAMG``); this class
    uses only ``PCApply``, on every PETSc version.

    Selected by ``-<prefix>pc_type python`` (the presets ``gmres-hypre``,
    ``gmres-gamg``); the AMG is an ordinary PETSc PC under the options prefix
    ``<prefix>border_`` (``-fegran_border_pc_type hypre|gamg``).  Under the
    bound-constrained SNES the operator is the reduced matrix of the
    inactive set; the scalars are never bounded, and their rows are found
    in it from SNES's inactive index set.  ``solver`` (set by
    :class:`~fegran.steady.solver.SteadySolver`) gives the scalars' global indices and the SNES.
    """

    def __init__(self) -> None:
        self.solver: Optional["SteadySolver"] = None
        self.pc0: Optional[PETSc.PC] = None

    def _scalar_rows(self, P: PETSc.Mat) -> np.ndarray:
        """Global rows of the scalars in ``P`` (the full matrix, or SNES-VI's reduced one)."""
        full = self.solver.system.scalar_indices()
        if P.getSize()[0] == self.solver.system.size_global:
            return full
        inactive = self.solver.snes.getVIInactiveSet()
        idx = inactive.getIndices()
        start = P.getComm().tompi4py().exscan(len(idx)) or 0
        local = np.where(np.isin(full, idx), start + np.searchsorted(idx, full), -1)
        return np.asarray(P.getComm().tompi4py().allreduce(local, op=MPI.MAX), dtype=PETSc.IntType)

    def setUp(self, pc: PETSc.PC) -> None:
        _, P = pc.getOperators()
        comm = P.getComm()
        rows = self._scalar_rows(P)
        r0, r1 = P.getOwnershipRange()
        own = np.arange(r0, r1, dtype=PETSc.IntType)
        is_s = np.isin(own, rows)
        self.isz = PETSc.IS().createGeneral(own[~is_s], comm=comm)
        self.iss = PETSc.IS().createGeneral(own[is_s], comm=comm)
        self.local_s = np.flatnonzero(is_s)                  # local positions of this rank's scalars
        self.order = np.searchsorted(rows, own[is_s])        # ... and which scalar each one is
        m = len(rows)
        A = P.createSubMatrix(self.isz, self.isz)
        B = P.createSubMatrix(self.isz, self.iss)
        C = P.createSubMatrix(self.iss, self.isz)
        # a new AMG for every matrix: the active set may change the size, and GAMG keeps
        # coarse levels of the old size through PCReset
        if self.pc0 is not None:
            self.pc0.destroy()
        self.pc0 = PETSc.PC().create(comm)
        self.pc0.setOptionsPrefix((pc.getOptionsPrefix() or "") + "border_")
        self.pc0.setOperators(A)
        self.pc0.setFromOptions()
        self.pc0.setUp()
        self.A = A
        # W = Â^{-1} B and the rows of C, as vectors on the z layout
        self.W, self.Crows = [], []
        e = C.createVecLeft()
        for j in range(m):
            b = A.createVecLeft()
            B.getColumnVector(j, b)
            w = b.duplicate()
            self.pc0.apply(b, w)
            self.W.append(w)
            e.set(0.0)
            with e as a:
                a[self.order == j] = 1.0
            c = A.createVecRight()
            C.multTranspose(e, c)
            self.Crows.append(c)
        D = np.zeros((m, m))
        vals = P.getValues(own[is_s], rows) if is_s.any() else np.zeros((0, m))
        D[self.order] = np.asarray(vals).reshape(-1, m)
        D = comm.tompi4py().allreduce(D, op=MPI.SUM)
        self.S = D - np.array([[c.dot(w) for w in self.W] for c in self.Crows])
        self.m = m
        B.destroy()
        C.destroy()

    def _scalars(self, x: PETSc.Vec) -> np.ndarray:
        out = np.zeros(self.m)
        out[self.order] = x.array_r[self.local_s]
        return x.getComm().tompi4py().allreduce(out, op=MPI.SUM)

    def apply(self, pc: PETSc.PC, x: PETSc.Vec, y: PETSc.Vec) -> None:
        rs = self._scalars(x)
        xz = x.getSubVector(self.isz)
        yz = y.getSubVector(self.isz)
        self.pc0.apply(xz, yz)                                # u = Â^{-1} r_z
        rhs = rs - np.array([c.dot(yz) for c in self.Crows])
        dmu = np.linalg.solve(self.S, rhs)
        for j, w in enumerate(self.W):
            yz.axpy(-dmu[j], w)                               # dz = u - W dmu
        x.restoreSubVector(self.isz, xz)
        y.restoreSubVector(self.isz, yz)
        with y as a:
            a[self.local_s] = dmu[self.order]


def attach_border_pc(ksp: PETSc.KSP, solver: "SteadySolver") -> None:
    """Give a KSP whose PC type is ``python`` its :class:`BorderedAMG`, bound to ``solver``'s system.

    ``-<prefix>pc_type python`` is the border preconditioner.  It is attached here rather
    than named by ``-pc_python_type``: every KSPSetFromOptions (SNES-VI calls it on its
    reduced systems) would make a new context from that name, without the solver.
    """
    pc = ksp.getPC()
    if pc.getType() == "python":
        if not isinstance(pc.getPythonContext(), BorderedAMG):
            pc.setPythonContext(BorderedAMG())
        pc.getPythonContext().solver = solver         # the scalars' indices and the VI inactive set


def _krylov(amg: Dict[str, Optional[str]]) -> Dict[str, Optional[str]]:
    """GMRES on the bordered matrix, preconditioned by :class:`BorderedAMG` with the AMG ``amg``."""
    opts: Dict[str, Optional[str]] = {
        "ksp_type": "gmres", "ksp_rtol": "1e-10", "ksp_atol": "1e-14", "ksp_max_it": "500",
        "ksp_gmres_restart": "100", "pc_type": "python",      # python: BorderedAMG (SteadySolver attaches it)
    }
    opts.update({"border_" + k: v for k, v in amg.items()})
    return opts


#: Option sets for the bordered system.  Keys without prefix; values ``None`` are flags.
PRESETS: Dict[str, Dict[str, Optional[str]]] = {
    # Direct solve of the full bordered matrix (robust; the default).  MUMPS ordering QAMD
    # (ICNTL(7) = 6) detects the dense mass row (F60); the default ordering does not, and
    # its analysis phase then costs ~100x the numerical factorisation (measured: 0.96 s vs
    # 0.007 s at 16k dofs).
    "lu": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
           "mat_mumps_icntl_7": "6"},
    "gmres-hypre": _krylov({"pc_type": "hypre", "pc_hypre_type": "boomeramg"}),
    "gmres-gamg": _krylov({"pc_type": "gamg"}),
}

#: SNES defaults.  rtol is tight because the mass constraint (F60) must hold to ~1e-10
#: while the z residual is O(L); Newton converges quadratically, so this costs ~1 step.
SNES_DEFAULTS: Dict[str, Optional[str]] = {
    "snes_type": "vinewtonrsls",
    "snes_linesearch_type": "bt",
    "snes_rtol": "1e-11",
    "snes_atol": "1e-10",
    "snes_stol": "1e-14",
    "snes_max_it": "50",
}

def _reason_name(reason: int) -> str:
    for name in dir(PETSc.SNES.ConvergedReason):
        if not name.startswith("_") and getattr(PETSc.SNES.ConvergedReason, name) == reason:
            return name
    return str(reason)


@dataclass
class BorderScalar:
    """One global scalar unknown appended to the field (lam now; Delta in arclength continuation).

    ``column(system)``: owned entries of ``dR/dmu`` (R the field residual);
    ``row(system)``: owned entries of ``dg/dz`` for this scalar's equation ``g = 0``
    (``system`` is the :class:`BorderedSystem`, whose work vector assembles forms);
    ``corner(system)``: ``dg/dmu_k`` for all scalars k of the system (length m,
    identical on all ranks); ``residual()``: ``g``; ``var``: the
    ``ufl.variable`` of the scalar if the forms depend on it (so that other
    equations can differentiate with respect to it).  All collective.
    """

    name: str
    get: Callable[[], float]
    set: Callable[[float], None]
    column: Callable[["BorderedSystem"], np.ndarray]
    row: Callable[["BorderedSystem"], np.ndarray]
    corner: Callable[["BorderedSystem"], np.ndarray]
    residual: Callable[[], float]
    var: object = None


class BorderedSystem:
    """PETSc layout of ``[z; mu_1..mu_m]``: z dofs in dolfinx order, then the m scalars on the last rank.

    Owns the Vec/Mat, the maps between them and the problem's ``z``/scalars,
    and assembles residual and Jacobian.  ``problem`` needs ``V``, ``z``,
    ``comm``, ``residual_form`` and ``J_zz_form``.
    """

    def __init__(self, problem, scalars: Sequence[BorderScalar]):
        self.problem = problem
        self.scalars = list(scalars)
        self.comm: MPI.Comm = problem.comm
        V = problem.V
        if V.dofmap.index_map_bs != 1:
            raise NotImplementedError("BorderedSystem handles scalar fields (block size 1)")
        im = V.dofmap.index_map
        self.n = im.size_local                     # owned z dofs on this rank
        self.N = im.size_global                    # global z dofs
        self.m = len(self.scalars)
        self.owner = self.comm.size - 1            # rank owning the scalars
        self.is_owner = self.comm.rank == self.owner
        self.n_own = self.n + (self.m if self.is_owner else 0)
        self.z_start = im.local_range[0]
        self.scalar_rows = np.arange(self.N, self.N + self.m, dtype=PETSc.IntType)
        self.z_global = np.arange(self.z_start, self.z_start + self.n, dtype=PETSc.IntType)

        self._b = dolfinx.fem.petsc.create_vector(problem.residual_form)   # ghosted work vector
        self.A = self._create_matrix(im)
        self.x = PETSc.Vec().createMPI((self.n_own, self.N + self.m), comm=self.comm)
        self.F = self.x.duplicate()

    @property
    def size_global(self) -> int:
        return self.N + self.m

    def scalar_indices(self) -> np.ndarray:
        """Global indices of the scalar unknowns (the last m rows)."""
        return self.scalar_rows

    # -- matrix ---------------------------------------------------------------
    def _create_matrix(self, im) -> PETSc.Mat:
        """MPIAIJ of size N+m, exactly preallocated, with the z dofmap's local-to-global map."""
        offs, cols = sparsity_graph(self.problem.J_zz_form)
        n, m = self.n, self.m
        # per owned row: columns < n (local numbering) are owned (diagonal block), others ghosts
        rows_of = np.repeat(np.arange(len(offs) - 1), np.diff(offs))
        owned_entry = rows_of < n
        d_nnz = np.bincount(rows_of[owned_entry & (cols < n)], minlength=n)[:n]
        o_nnz = np.bincount(rows_of[owned_entry & (cols >= n)], minlength=n)[:n]
        # border column: the scalar columns live on the last rank
        if self.is_owner:
            d_nnz = d_nnz + m
        else:
            o_nnz = o_nnz + m
        if self.is_owner:      # scalar rows: dense over z (the mass row) plus the m x m corner
            d_nnz = np.concatenate([d_nnz, np.full(m, n + m)])
            o_nnz = np.concatenate([o_nnz, np.full(m, self.N - n)])
        size = (self.n_own, self.N + m)
        A = PETSc.Mat().createAIJ((size, size), nnz=(d_nnz.astype(PETSc.IntType), o_nnz.astype(PETSc.IntType)),
                                  comm=self.comm)
        l2g = im.local_to_global(np.arange(im.size_local + im.num_ghosts, dtype=np.int32))
        lg = PETSc.LGMap().create(np.asarray(l2g, dtype=PETSc.IntType), comm=self.comm)
        A.setLGMap(lg, lg)
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        A.setUp()
        return A

    # -- state <-> PETSc vector -------------------------------------------------
    def state_to_vec(self, x: PETSc.Vec) -> None:
        """Copy the problem's current z and scalars into ``x``."""
        vals = np.array([s.get() for s in self.scalars])
        with x as a:
            a[: self.n] = self.problem.z.x.array[: self.n]
            if self.is_owner:
                a[self.n:] = vals

    def vec_to_state(self, x: PETSc.Vec) -> None:
        """Set z (with ghosts) and the scalars from ``x`` (collective: scalars broadcast from their owner)."""
        a = x.array_r
        z = self.problem.z
        z.x.array[: self.n] = a[: self.n]
        z.x.scatter_forward()
        vals = self.comm.bcast(a[self.n:].copy() if self.is_owner else None, root=self.owner)
        for s, v in zip(self.scalars, vals):
            s.set(float(v))

    def owned_vector(self, form) -> np.ndarray:
        """Assemble a linear form; owned entries (ghost contributions accumulated)."""
        b = self._b
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b.array_r[: self.n].copy()

    # -- SNES callbacks ---------------------------------------------------------
    def residual(self, snes, x: PETSc.Vec, F: PETSc.Vec) -> None:
        self.vec_to_state(x)
        rz = self.owned_vector(self.problem.residual_form)
        g = np.array([s.residual() for s in self.scalars])
        with F as a:
            a[: self.n] = rz
            if self.is_owner:
                a[self.n:] = g

    def jacobian(self, snes, x: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        self.vec_to_state(x)
        P.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(P, self.problem.J_zz_form)     # MatSetValuesLocal, ADD
        add = PETSc.InsertMode.ADD_VALUES
        for j, s in enumerate(self.scalars):
            col = s.column(self)
            row = s.row(self)
            corner = np.asarray(s.corner(self), dtype=float)
            gj = self.scalar_rows[j: j + 1]
            P.setValues(self.z_global, gj, col.reshape(-1, 1), addv=add)
            P.setValues(gj, self.z_global, row.reshape(1, -1), addv=add)     # off-rank: stashed
            if self.is_owner:
                # insert the corner explicitly (also zeros) so the diagonal entry exists
                P.setValues(gj, self.scalar_rows, corner.reshape(1, -1), addv=add)
        P.assemble()
        if J.handle != P.handle:
            J.assemble()


class RealSpaceSystem:
    """PETSc layout of ``[z; lam]`` with ``lam`` in a real function space: dolfinx assembles every block.

    The same interface as :class:`BorderedSystem` (``x``, ``F``, ``A``, ``n``,
    ``state_to_vec``, ``vec_to_state``, ``residual``, ``jacobian``), built on
    :meth:`~fegran.steady.problem.SteadyProblem.real_space_forms`: one block vector whose owned part
    on each rank is ``[z owned, lam owned]`` (the single lam dof lives on one
    rank), exactly the layout the bordered system has, so the bounds, the
    presets and the failure handling of :class:`~fegran.steady.solver.SteadySolver` are shared.
    Only the multiplier is supported (continuation's extra scalars need the
    bordered system).
    """

    def __init__(self, problem):
        check_multiplier("real")
        forms = problem.real_space_forms()
        self.problem = problem
        self.comm: MPI.Comm = problem.comm
        self.lam_fn, self.L, self.a = forms
        self.n = problem.V.dofmap.index_map.size_local
        im_lam = self.lam_fn.function_space.dofmap.index_map
        self.n_lam = im_lam.size_local                     # 1 on the rank that owns lam, else 0
        self.is_owner = self.n_lam > 0
        self.m = 1
        self.A = block_matrix(self.a)
        self.x = block_vector(self.L)
        self.F = block_vector(self.L)
        # lam sits after the z dofs of the rank that owns it (not last): its global index
        start = self.x.getOwnershipRange()[0]
        self._lam_index = self.comm.allreduce(start + self.n if self.is_owner else -1, op=MPI.MAX)
        self.size_global = self.x.getSize()

    def scalar_indices(self) -> np.ndarray:
        return np.array([self._lam_index], dtype=PETSc.IntType)

    def state_to_vec(self, x: PETSc.Vec) -> None:
        self.lam_fn.x.array[:] = self.problem.lam
        with x as a:
            a[: self.n] = self.problem.z.x.array[: self.n]
            a[self.n:] = self.lam_fn.x.array[: self.n_lam]

    def vec_to_state(self, x: PETSc.Vec) -> None:
        a = x.array_r
        z = self.problem.z
        z.x.array[: self.n] = a[: self.n]
        z.x.scatter_forward()
        self.lam_fn.x.array[: self.n_lam] = a[self.n: self.n + self.n_lam]
        self.lam_fn.x.scatter_forward()                    # every rank holds lam as a ghost
        self.problem.lam = float(self.lam_fn.x.array[0])

    def residual(self, snes, x: PETSc.Vec, F: PETSc.Vec) -> None:
        self.vec_to_state(x)
        with F.localForm() as f:
            f.set(0.0)
        assemble_block_vector(F, self.L, self.a)

    def jacobian(self, snes, x: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        self.vec_to_state(x)
        P.zeroEntries()
        assemble_block_matrix(P, self.a)
        P.assemble()
        if J.handle != P.handle:
            J.assemble()


#: How the multiplier lam enters Newton's system (``SteadySolver(multiplier=...)``).
MULTIPLIERS = ("border", "real")


def check_multiplier(multiplier: str) -> str:
    """``multiplier`` itself, or ParameterError unless it is one of :data:`MULTIPLIERS` and this stack has it."""
    if multiplier not in MULTIPLIERS:
        raise ParameterError("multiplier", multiplier, " or ".join(MULTIPLIERS))
    if multiplier == "real" and not has_real_space():
        raise ParameterError("multiplier", "real", "'border' on this stack (a real function space needs "
                             "dolfinx >= 0.9 with scifem)")
    return multiplier


def multiplier_scalar(problem) -> BorderScalar:
    """The scalar ``lam`` of (F40) with its equation, the mass constraint (F60)."""
    comm = problem.comm
    dG: Dict[int, object] = {}        # compiled dG/dmu per scalar variable

    def residual() -> float:
        return comm.allreduce(dolfinx.fem.assemble_scalar(problem.constraint_form), op=MPI.SUM)

    def corner(system: BorderedSystem) -> np.ndarray:
        """``dG/dmu_k``: 0 for lam and Delta (y = Delta eta cancels in F60), -1 for f."""
        out = np.zeros(system.m)
        for k, s in enumerate(system.scalars):
            if s.var is None:
                continue
            if id(s.var) not in dG:
                d = diff_form(problem.constraint_ufl, s.var)
                dG[id(s.var)] = None if d is None else dolfinx.fem.form(d)
            if dG[id(s.var)] is not None:
                out[k] = comm.allreduce(dolfinx.fem.assemble_scalar(dG[id(s.var)]), op=MPI.SUM)
        return out

    return BorderScalar(
        name="lam",
        get=lambda: problem.lam,
        set=lambda v: setattr(problem, "lam", v),
        column=lambda system: system.owned_vector(problem.J_zlam_form),
        row=lambda system: system.owned_vector(problem.J_lamz_form),
        corner=corner,
        residual=residual,
        var=problem.var["lam"],
    )


def amplitude_scalar(problem, Yc_target: float) -> BorderScalar:
    """Delta as an extra unknown, fixed by the amplitude equation ``Yc(z) = Yc_target`` (cmass).

    Near a pitchfork, Delta is a bad parameter (the branch is vertical in
    ``Yc``) while ``Yc`` is a good one; solving for Delta at fixed ``Yc``
    lands on the broken branch where "strip + small mode at fixed Delta"
    falls back to the strip.  With ``y`` scaled by Delta, ``Yc`` does not
    depend on Delta explicitly, so the corner entries are zero.
    """
    comm = problem.comm
    target = float(Yc_target)

    def row(system: BorderedSystem) -> np.ndarray:
        num = comm.allreduce(dolfinx.fem.assemble_scalar(problem._func_forms["Yc_num"]), op=MPI.SUM)
        den = comm.allreduce(dolfinx.fem.assemble_scalar(problem._func_forms["Yc_den"]), op=MPI.SUM)
        dnum = system.owned_vector(problem.lazy_form("dYc_num"))
        dden = system.owned_vector(problem.lazy_form("dYc_den"))
        return (dnum - (num / den) * dden) / den

    def set_delta(v: float) -> None:
        problem.parameters["delta"].value = v      # no positivity check inside Newton

    return BorderScalar(
        name="delta",
        get=lambda: problem.delta,
        set=set_delta,
        column=lambda system: system.owned_vector(problem.lazy_form("dR_ddelta")),
        row=row,
        corner=lambda system: np.zeros(system.m),     # Yc depends on neither lam nor Delta
        residual=lambda: problem.Yc() - target,
        var=problem.var["delta"],
    )


@dataclass
class SolveResult:
    """What a solve did (the state itself is in the problem)."""

    converged: bool
    reason: str
    iterations: int
    linear_iterations: int
    history: List[float] = field(default_factory=list)
    seconds: float = 0.0

    def as_dict(self) -> dict:
        return {"converged": self.converged, "snes_reason": self.reason, "snes_iterations": self.iterations,
                "ksp_iterations": self.linear_iterations, "residual_history": self.history,
                "seconds": self.seconds}


class SteadySolver:
    """PETSc SNES on the bordered system of a :class:`~fegran.steady.problem.SteadyProblem`.

    Parameters
    ----------
    problem
        The declarative problem (forms, ``z``, ``lam``).
    preset
        Key of :data:`PRESETS` (``"lu"``, ``"gmres-gamg"``, ``"gmres-hypre"``).
    options
        Extra PETSc options (without prefix), e.g. ``{"snes_max_it": 1}``;
        they override the preset.  Options the *user* put into the PETSc
        database under ``prefix`` (command line, ``PETSC_OPTIONS``,
        ``fegran --petsc-options``) override both.
    prefix
        PETSc options prefix.
    bounds
        Enforce ``z >= 1`` (needs a ``vi*`` SNES type).
    failure_dir
        Where the last iterate of a failed solve is written (default None:
        not saved, so no stray temporary directories).
    extra_scalars
        More scalar unknowns with their equations (continuation: Delta).
    multiplier
        ``"border"`` (default): ``lam`` as a hand-bordered scalar
        (:class:`BorderedSystem`); ``"real"``: ``lam`` in a real function
        space, blocks assembled by dolfinx (:class:`RealSpaceSystem`; needs
        dolfinx >= 0.9 with scifem).
    """

    def __init__(self, problem, preset: str = "lu", options: Optional[Dict[str, object]] = None,
                 prefix: str = "fegran_", bounds: bool = True, failure_dir: Optional[str] = None,
                 extra_scalars: Sequence[BorderScalar] = (), multiplier: str = "border"):
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}; got {preset!r}")
        check_multiplier(multiplier)
        self.problem = problem
        self.prefix = prefix
        self.failure_dir = failure_dir
        self.multiplier = multiplier
        if multiplier == "real":
            if extra_scalars:
                raise ParameterError("multiplier", multiplier, "'border' when extra scalars are unknowns "
                                     "(continuation)")
            self.system = RealSpaceSystem(problem)
        else:
            self.system = BorderedSystem(problem, [multiplier_scalar(problem), *extra_scalars])
        self.extra_scalars = list(extra_scalars)

        opts = dict(SNES_DEFAULTS)
        opts.update(PRESETS[preset])
        opts.update({k: (None if v is None else str(v)) for k, v in (options or {}).items()})
        self.petsc = Options(prefix, opts)         # fegran's defaults; the user's database entries win
        self.options = self.petsc.effective

        comm = problem.comm
        snes = PETSc.SNES().create(comm)
        snes.setFunction(self.system.residual, self.system.F)
        snes.setJacobian(self.system.jacobian, self.system.A)
        self.petsc.configure(snes)
        attach_border_pc(snes.getKSP(), self)
        self.bounded = bounds and snes.getType().startswith("vi")
        if bounds and not self.bounded:
            log.warning("SNES type %s ignores the bound z >= 1 (use vinewtonrsls)", snes.getType())
        if self.bounded:
            self._xl = self.system.x.duplicate()
            self._xu = self.system.x.duplicate()
            n = self.system.n
            with self._xl as a:
                a[:n] = 1.0                       # close packing, z = n_c/n >= 1
                a[n:] = PETSc.NINFINITY
            self._xu.set(PETSc.INFINITY)
            snes.setVariableBounds(self._xl, self._xu)
        snes.setConvergenceHistory(reset=True)
        snes.setMonitor(self._monitor)
        self.snes = snes
        self._last_good = self.system.x.duplicate()

    def _monitor(self, snes, its: int, fnorm: float) -> None:
        """Keep a copy of the last iterate with finite residual and values (saved on failure)."""
        x = snes.getSolution()
        finite = math.isfinite(fnorm) and self.problem.comm.allreduce(bool(np.all(np.isfinite(x.array_r))),
                                                                      op=MPI.LAND)
        if finite:
            x.copy(self._last_good)
        log.debug("SNES %3d  |F| = %.6e", its, fnorm)

    def solve(self, failure_name: str = "failed_iterate") -> SolveResult:
        """Newton from the problem's current state; on success the problem holds the solution.

        Raises :class:`~fegran.base.errors.ConvergenceError` (with residual history and the path of
        the saved last finite iterate) when SNES does not converge.
        """
        sysm = self.system
        sysm.state_to_vec(sysm.x)
        sysm.x.copy(self._last_good)
        t0 = time.perf_counter()
        with self.petsc.active():                  # MUMPS and the border AMG read options during the solve
            self.snes.solve(None, sysm.x)
        seconds = time.perf_counter() - t0
        reason = self.snes.getConvergedReason()
        hist = [float(r) for r in self.snes.getConvergenceHistory()[0]]
        its = self.snes.getIterationNumber()
        lits = self.snes.getLinearSolveIterations()
        finite = self.problem.comm.allreduce(bool(np.all(np.isfinite(sysm.x.array_r))), op=MPI.LAND)
        if reason > 0 and finite:
            sysm.vec_to_state(sysm.x)
            return SolveResult(True, _reason_name(reason), its, lits, hist, seconds)
        # failure: back to the last finite iterate, save it, raise
        sysm.vec_to_state(self._last_good)
        path = self._save_failure(failure_name)
        raise ConvergenceError(f"SNES did not converge ({_reason_name(reason)}, {its} iterations)",
                               history=hist, path=path)

    def _save_failure(self, name: str) -> Optional[str]:
        d = self.failure_dir
        if d is None:                   # no output directory: nothing is left behind (the error says so)
            return None
        try:
            return str(write_state(Path(d) / f"{name}.xdmf", self.problem))
        except Exception as e:          # never mask the convergence failure by an I/O error
            log.warning("could not save the last iterate: %s", e)
            return None

    def destroy(self) -> None:
        """Free the PETSc objects now (the monitor closure otherwise keeps them alive until GC)."""
        self.snes.cancelMonitor()
        self.snes.destroy()
        self.system.A.destroy()

    @property
    def ksp_type(self) -> str:
        return self.snes.getKSP().getType()

    @property
    def pc_type(self) -> str:
        return self.snes.getKSP().getPC().getType()


def solve(problem, **kwargs) -> SolveResult:
    """One-shot convenience: ``SteadySolver(problem, **kwargs).solve()``."""
    return SteadySolver(problem, **kwargs).solve()
