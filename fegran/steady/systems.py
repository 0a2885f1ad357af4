"""The assembled Newton systems of the steady solve: ``[z; scalars]`` as one PETSc Vec/Mat (docs/steady.md).

:class:`BorderedSystem` borders the z block with any :class:`BorderScalar` s (lam, and continuation's
Delta); :class:`RealSpaceSystem` lets dolfinx assemble the block system with lam in a real space.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem
import dolfinx.fem.petsc

from fegran.base.dolfinx_compat import (assemble_block_matrix, assemble_block_vector, block_matrix, block_vector,
                                        has_real_space, sparsity_graph)
from fegran.base.errors import ParameterError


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


__all__ = ["BorderScalar", "BorderedSystem", "RealSpaceSystem", "MULTIPLIERS", "check_multiplier"]
