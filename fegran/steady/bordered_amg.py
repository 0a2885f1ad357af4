"""The Krylov presets' preconditioner: the border eliminated exactly around one AMG V-cycle (docs/steady.md)."""
from __future__ import annotations

from typing import Optional

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc


class BorderedAMG:
    """Preconditioner of the bordered matrix ``[[A, B], [C, D]]`` (``A = J_zz``, m scalar rows/columns).

    With ``Â^{-1}`` one AMG V-cycle on ``A``: ``W = Â^{-1} B`` and ``S = D - C W`` once per Jacobian,
    then per application ``u = Â^{-1} r_z``, ``dmu = S^{-1}(r_mu - C u)``, ``dz = u - W dmu``: one
    V-cycle and m dot products, the work of GMRES + AMG on the field equation alone.  Only
    ``PCApply`` is used, so it runs on every PETSc version (PETSc 3.22's Schur fieldsplit cannot form
    S with hypre).  The AMG is a PETSc PC under the prefix ``<prefix>border_``; under SNES-VI the
    operator is the reduced matrix and the scalars' rows are found from the inactive index set.
    ``solver`` (set by :func:`attach_border_pc`) gives the scalars' indices and the SNES.
    """

    def __init__(self) -> None:
        self.solver = None                  #: the SteadySolver (its system and SNES)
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


def attach_border_pc(ksp: PETSc.KSP, solver) -> None:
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


__all__ = ["BorderedAMG", "attach_border_pc"]
