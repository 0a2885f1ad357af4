"""Linear stability of 2D steady states: the smallest eigenvalues of the linearised problem (SLEPc).

Two pencils ``A x = sigma B x`` about the problem's current state, both singular exactly where the
bordered Newton matrix is: ``metric="psi"``, the paper's (F130) in 2D (for the 1D/2D comparison and for
locating crossings), and ``metric="quasistatic"`` (default), the growth rates of the friction model in
the limit D -> inf, (Q1)-(Q5).  The derivations, the close-packing rows and the eigensolver's passes are
in docs/steady.md, section 4.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from slepc4py import SLEPc

import dolfinx.fem
import dolfinx.fem.petsc

from fegran.constitutive.relations import CLOSE_PACKED_TOL
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.base.mesh import physical_grad
from fegran.base.petsc_options import Options

log = logging.getLogger("fegran")

#: PETSc/SLEPc options prefix of the eigensolvers (``-fegran_stability_eps_nev`` ...).
OPTIONS_PREFIX = "fegran_stability_"
METRICS = ("quasistatic", "psi")


# --------------------------------------------------------------------------- helpers
def strip_lateral_sigma(sigma_1d: float, delta: float, j: int = 1) -> float:
    r"""``sigma_1D + (j pi/Delta)^2``: the psi-metric eigenvalue of the lateral mode ``cos(j pi y/Delta)`` on the strip."""
    return float(sigma_1d + (j * math.pi / delta) ** 2)


class Reflection:
    """The mirror ``eta -> 1 - eta`` as a permutation of the global dofs of ``V`` (mesh must be symmetric).

    Built once by gathering the owned dof coordinates (a few 1e5 numbers at
    most); :meth:`parity` of a vector ``w`` is ``<w, Rw>/<w, w>``: +1 even, -1 odd.
    """

    def __init__(self, V, comm: MPI.Comm):
        im = V.dofmap.index_map
        n = im.size_local
        self.comm = comm
        self.n = n
        self.start = im.local_range[0]
        xy = V.tabulate_dof_coordinates()[:n, :2]
        all_xy = np.concatenate(comm.allgather(xy))          # global dolfinx order (ranks own contiguous ranges)
        scale = 1e9
        key = np.round(all_xy * scale).astype(np.int64)
        mirror = key.copy()
        mirror[:, 1] = np.round((1.0 - all_xy[:, 1]) * scale).astype(np.int64)
        index = {(a, b): i for i, (a, b) in enumerate(map(tuple, key))}
        try:
            self.perm = np.array([index[(a, b)] for a, b in map(tuple, mirror)], dtype=np.int64)
        except KeyError as e:
            raise ParameterError("mesh", "not mirror-symmetric", "symmetric about eta = 1/2 (graded_box)") from e

    def gather(self, w_owned: np.ndarray) -> np.ndarray:
        return np.concatenate(self.comm.allgather(np.asarray(w_owned, dtype=float)))

    def apply(self, w_owned: np.ndarray) -> np.ndarray:
        """``(R w)`` on the owned dofs."""
        g = self.gather(w_owned)
        return g[self.perm[self.start:self.start + self.n]]

    def parity(self, w_owned: np.ndarray) -> float:
        g = self.gather(w_owned)
        nn = float(g @ g)
        return float(g @ g[self.perm]) / nn if nn > 0 else float("nan")


def physical_calculus(problem):
    """``(grad, dx, Delta)`` on the reference square, ``y = Delta eta`` (see :mod:`fegran.steady.problem`).

    Physical integrals are ``integrand * Delta * dx`` (``dxdy = Delta dx deta``).
    """
    D = problem.var["delta"]

    def grad(u):
        return physical_grad(u, D)

    return grad, ufl.dx(domain=problem.mesh), D


def _owned(vec: PETSc.Vec, n: int) -> np.ndarray:
    vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return vec.array_r[:n].copy()


class _Pencil:
    """Assemble ``[[field blocks, scalar columns], [scalar rows, corner]]`` as one MPIAIJ via MatNest.

    ``k`` fields of the same space (N dofs each) and ``m`` global scalars on
    the last rank.  Field blocks are dolfinx-assembled matrices (or None),
    scalar columns/rows owned numpy vectors (or None).
    """

    def __init__(self, comm: MPI.Comm, n: int, N: int, k: int, m: int):
        self.comm, self.n, self.N, self.k, self.m = comm, n, N, k, m
        self.owner = comm.size - 1
        self.m_loc = m if comm.rank == self.owner else 0
        self.r0 = comm.exscan(n) or 0          # first owned global z index (dolfinx order)

    def _cols(self, cols: Sequence[Optional[np.ndarray]]) -> Optional[PETSc.Mat]:
        if all(c is None for c in cols):
            return None
        M = PETSc.Mat().createAIJ(((self.n, self.N), (self.m_loc, self.m)), comm=self.comm)
        M.setPreallocationNNZ((self.m if self.m_loc else 0, 0 if self.m_loc else self.m))
        M.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        rows = np.arange(self.r0, self.r0 + self.n, dtype=PETSc.IntType)
        for j, c in enumerate(cols):
            if c is not None:
                M.setValues(rows, [j], np.asarray(c, dtype=float).reshape(-1, 1))
        M.assemble()
        return M

    def _rows(self, rws: Sequence[Optional[np.ndarray]]) -> Optional[PETSc.Mat]:
        if all(r is None for r in rws):
            return None
        full = [None if r is None else np.concatenate(self.comm.allgather(np.asarray(r, dtype=float)))
                for r in rws]
        M = PETSc.Mat().createAIJ(((self.m_loc, self.m), (self.n, self.N)), comm=self.comm)
        M.setPreallocationNNZ((self.n, self.N - self.n))
        M.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        if self.m_loc:
            cols = np.arange(self.N, dtype=PETSc.IntType)
            for i, r in enumerate(full):
                if r is not None:
                    M.setValues([i], cols, r.reshape(1, -1))
        M.assemble()
        return M

    def _empty(self) -> PETSc.Mat:
        M = PETSc.Mat().createAIJ(((self.n, self.N), (self.n, self.N)), nnz=(0, 0), comm=self.comm)
        M.assemble()
        return M

    def _corner(self, C: Optional[np.ndarray]) -> PETSc.Mat:
        # always present (explicit zeros): keeps the nest square with a diagonal for every scalar
        M = PETSc.Mat().createAIJ(((self.m_loc, self.m), (self.m_loc, self.m)), comm=self.comm)
        M.setPreallocationNNZ((self.m, 0))
        if self.m_loc:
            C = np.zeros((self.m, self.m)) if C is None else np.asarray(C, dtype=float)
            idx = np.arange(self.m, dtype=PETSc.IntType)
            M.setValues(idx, idx, C)
        M.assemble()
        return M

    def build(self, fields: Dict[Tuple[int, int], PETSc.Mat], cols: Dict[int, list], rows: Dict[int, list],
              corner: Optional[np.ndarray] = None) -> Tuple[PETSc.Mat, List[PETSc.IS]]:
        """The pencil matrix (MPIAIJ) and the index set of each field in its numbering."""
        k = self.k
        grid = [[fields.get((i, j)) for j in range(k)] + [self._cols(cols.get(i, [None] * self.m))]
                for i in range(k)]
        for i in range(k):          # MatNest infers the layout from the blocks: give every field a diagonal
            if grid[i][i] is None:
                grid[i][i] = self._empty()
        grid.append([self._rows(rows.get(j, [None] * self.m)) for j in range(k)] + [self._corner(corner)])
        nest = PETSc.Mat().createNest(grid, comm=self.comm)
        isrows, _ = nest.getNestISs()
        A = nest.convert("aij", out=PETSc.Mat())
        nest.destroy()
        return A, list(isrows)


# --------------------------------------------------------------------------- result
@dataclass
class Spectrum:
    """Smallest eigenvalues of the linearised problem at one state (ascending real part)."""

    metric: str
    delta: float
    sigma: np.ndarray                       #: complex eigenvalues, ascending real part
    parity: np.ndarray                      #: mirror parity of each eigenvector's z-part (+1 even, -1 odd)
    n_active: int = 0                       #: z dofs at the bound z = 1 (removed, see module docstring)
    nconv: int = 0
    vectors: Optional[List[np.ndarray]] = field(default=None, repr=False)   #: owned z-parts (if requested)

    @property
    def sigma_min(self) -> float:
        """Smallest real part found."""
        return float(self.sigma[0].real) if len(self.sigma) else float("nan")

    @property
    def n_unstable(self) -> int:
        """Eigenvalues found with ``Re sigma < 0`` (all of them if fewer than ``nev``)."""
        return int(np.sum(self.sigma.real < 0.0))

    @property
    def stable(self) -> bool:
        return bool(len(self.sigma) and self.sigma_min > 0.0)

    def lowest(self, parity: int) -> Tuple[float, Optional[np.ndarray]]:
        """The real eigenvalue with the smallest real part among those of the given parity (+1/-1)."""
        sel = [i for i in range(len(self.sigma)) if np.sign(self.parity[i]) == parity
               and abs(abs(self.parity[i]) - 1.0) < 1e-6]
        if not sel:
            return float("nan"), None
        i = sel[0]
        return float(self.sigma[i].real), (self.vectors[i] if self.vectors else None)

    def as_dict(self) -> dict:
        return {"metric": self.metric, "delta": self.delta, "sigma_real": self.sigma.real.tolist(),
                "sigma_imag": self.sigma.imag.tolist(), "parity": self.parity.tolist(),
                "sigma_min": self.sigma_min, "n_unstable": self.n_unstable, "stable": self.stable,
                "n_active": self.n_active}


# --------------------------------------------------------------------------- solver
class LinearStability:
    """Eigenvalues of the linearised 2D problem about ``problem``'s current state (see module docstring).

    Parameters
    ----------
    problem
        A :class:`~fegran.steady.problem.SteadyProblem` (or any object with its
        interface: ``V, z, mesh, comm, crs, var, lam, delta, L, z_guard`` and
        the compiled ``J_zz_form, J_zlam_form, J_lamz_form``).  Forms are
        built once; each :meth:`solve` reassembles at the current state.
    metric
        ``"quasistatic"`` (growth rates; stability) or ``"psi"`` (the
        operator of F130; the 1D comparison).
    nev
        Eigenvalues wanted per pass.
    target
        Centre of the first shift-and-invert pass (slightly below 0 so that
        the shifted matrix stays regular exactly at a crossing).
    active_tol
        ``z <= 1 + active_tol`` counts as close-packed (bound active).
    """

    def __init__(self, problem, metric: str = "quasistatic", nev: int = 6, tol: float = 1e-10,
                 target: float = -1e-3, active_tol: float = CLOSE_PACKED_TOL, max_it: int = 400):
        if metric not in METRICS:
            raise ParameterError("metric", metric, f"one of {METRICS}")
        if nev < 1:
            raise ParameterError("nev", nev, ">= 1")
        self.problem = problem
        self.metric, self.nev, self.tol, self.target = metric, int(nev), float(tol), float(target)
        self.active_tol, self.max_it = float(active_tol), int(max_it)
        self.comm: MPI.Comm = problem.comm
        # shift-and-invert with MUMPS LU: the pencil is bordered and indefinite (needs pivoting)
        self.petsc = Options(OPTIONS_PREFIX, {"st_type": "sinvert", "st_ksp_type": "preonly", "st_pc_type": "lu",
                                              "st_pc_factor_mat_solver_type": "mumps"})
        im = problem.V.dofmap.index_map
        self.n, self.N = im.size_local, im.size_global
        self._reflection: Optional[Reflection] = None
        self._build_forms()

    # -- forms ------------------------------------------------------------------
    def _build_forms(self) -> None:
        p = self.problem
        V = p.V
        grad, dx, D = physical_calculus(p)
        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        zv = ufl.variable(ufl.max_value(p.z, 1.0 + p.z_guard))   # the guard of the steady forms
        t, F, _, _ = p.crs.ufl(zv)
        dt = ufl.diff(t, zv)
        form = dolfinx.fem.form
        if self.metric == "psi":
            self._M_F = form(F * u * v * D * dx)
        else:
            # Z(phi; w) = int z grad(phi) . grad((1 + t') w): the work of the potential flow (Q3)
            self._Z = form(ufl.inner(p.z * grad(u), grad((1.0 + dt) * v)) * D * dx)
            self._N = form(ufl.inner(grad(u), grad(v)) * D * dx)
            self._m = form(-u * v / zv**2 * D * dx)                  # d(1/z) = -dz/z^2 (Q4)
            self._Tz = form(t / zv * v * D * dx)                     # int (t/z) w: the dP/dt term of (Q2)
            self._one = form(v * D * dx)

    def _mat(self, f) -> PETSc.Mat:
        A = dolfinx.fem.petsc.assemble_matrix(f)
        A.assemble()
        return A

    def _vec(self, f) -> np.ndarray:
        return _owned(dolfinx.fem.petsc.assemble_vector(f), self.n)

    @property
    def reflection(self) -> Reflection:
        if self._reflection is None:
            self._reflection = Reflection(self.problem.V, self.comm)
        return self._reflection

    def pencil(self) -> Tuple[PETSc.Mat, PETSc.Mat, PETSc.IS]:
        """``(A, B, IS of dz)`` at the current state (full space, before removing active dofs)."""
        p = self.problem
        J = self._mat(p.J_zz_form)
        b = self._vec(p.J_zlam_form)
        c = self._vec(p.J_lamz_form)
        if self.metric == "psi":
            pen = _Pencil(self.comm, self.n, self.N, k=1, m=1)
            A, iss = pen.build({(0, 0): J}, cols={0: [b]}, rows={0: [c]})
            B, _ = pen.build({(0, 0): self._mat(self._M_F)}, cols={}, rows={})
            return A, B, iss[0]
        # quasistatic: unknowns (dz, phi, dlam, mu); rows (Q3), (Q4), mass, gauge
        P = 1.0 / (p.L * p.lam)                       # uniform pressure of the steady state, lam = 1/(L P)
        one = self._vec(self._one)
        Z = self._mat(self._Z)
        Z.scale(-1.0)
        pen = _Pencil(self.comm, self.n, self.N, k=2, m=2)
        A, iss = pen.build({(0, 0): J, (0, 1): Z, (1, 1): self._mat(self._N)},
                           cols={0: [b, None], 1: [None, one]}, rows={0: [c, None], 1: [None, one]})
        # A x = s_hat Bs x with s = P^{1/2} s_hat; sigma = -s  =>  B_sigma = -Bs / P^{1/2}
        scale = -1.0 / math.sqrt(P)
        m = self._mat(self._m)
        m.scale(scale)
        Tz = self._vec(self._Tz) * (scale / p.lam)
        B, _ = pen.build({(1, 0): m}, cols={0: [Tz, None]}, rows={})
        return A, B, iss[0]

    # -- solve --------------------------------------------------------------------
    def _active(self) -> np.ndarray:
        return np.flatnonzero(self.problem.z.x.array[: self.n] <= 1.0 + self.active_tol)

    def _eps(self, A: PETSc.Mat, B: PETSc.Mat, target: float, nev: int) -> SLEPc.EPS:
        eps = SLEPc.EPS().create(self.comm)
        eps.setOperators(A, B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GNHEP)
        eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
        eps.setDimensions(nev, max(2 * nev + 10, 24))
        eps.setTarget(target)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(self.tol, self.max_it)
        self.petsc.configure(eps)
        return eps

    def solve(self, nev: Optional[int] = None, vectors: bool = False) -> Spectrum:
        """The eigenvalues nearest the target (and below it, see module docstring) at the current state."""
        nev = int(nev or self.nev)
        A, B, is_z = self.pencil()
        active = self._active()
        n_active = int(self.comm.allreduce(active.size, op=MPI.SUM))
        z_glob = is_z.getIndices()
        r0, r1 = A.getOwnershipRange()
        keep = np.setdiff1d(np.arange(r0, r1, dtype=PETSc.IntType), z_glob[active])
        is_keep = PETSc.IS().createGeneral(keep.astype(PETSc.IntType), comm=self.comm)
        if n_active:
            Ar, Br = A.createSubMatrix(is_keep, is_keep), B.createSubMatrix(is_keep, is_keep)
        else:
            Ar, Br = A, B
        found: List[Tuple[complex, Optional[np.ndarray], float]] = []
        target = self.target
        for _ in range(2):
            eps = self._eps(Ar, Br, target, nev)
            with self.petsc.active():
                eps.solve()
            nconv = eps.getConverged()
            vr = Ar.createVecRight()
            full = A.createVecRight()
            for i in range(nconv):
                lam_i = complex(eps.getEigenpair(i, vr))
                if any(abs(lam_i - f[0]) <= 1e-7 * max(1.0, abs(lam_i)) for f in found):
                    continue
                full.set(0.0)
                sub = full.getSubVector(is_keep)
                vr.copy(sub)
                full.restoreSubVector(is_keep, sub)
                zs = full.getSubVector(is_z)
                wz = zs.array_r.copy()
                full.restoreSubVector(is_z, zs)
                par = self.reflection.parity(wz) if abs(lam_i.imag) < 1e-9 * max(1.0, abs(lam_i)) else float("nan")
                found.append((lam_i, wz if vectors else None, par))
            eps.destroy()
            below = [f[0].real for f in found if f[0].real < target]
            if not below or len(below) >= nev:
                break
            target = 2.0 * min(below)            # second pass centred on the unstable part of the spectrum
        if not found:
            raise ConvergenceError(f"SLEPc found no eigenvalue ({self.metric}, Delta = {self.problem.delta:g})")
        found.sort(key=lambda f: (f[0].real, f[0].imag))
        sig = np.array([f[0] for f in found])
        par = np.array([f[2] for f in found])
        vecs = [f[1] for f in found] if vectors else None
        return Spectrum(metric=self.metric, delta=self.problem.delta, sigma=sig, parity=par,
                        n_active=n_active, nconv=len(found), vectors=vecs)


def spectrum(problem, metric: str = "quasistatic", nev: int = 6, vectors: bool = False) -> Spectrum:
    """One-shot :class:`LinearStability` solve at the problem's current state."""
    return LinearStability(problem, metric=metric, nev=nev).solve(vectors=vectors)
