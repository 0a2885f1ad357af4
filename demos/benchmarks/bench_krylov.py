r"""fegran's Krylov presets against a plain anchor, in one invocation: seconds, iterations, ratios.

The anchor is the simplest problem of the same kind: a 2D nonlinear
diffusion equation solved by Newton with GMRES + BoomerAMG,

.. math::

    \int (1 + u^2)\,\nabla u\cdot\nabla v + c\,u\,v - s\,v \,dx = 0 \quad \forall v,
    \qquad s = 10\cos(\pi x)\cos(\pi y),

on *the same mesh* as fegran's steady problem (graded box, P1, the same
number of dofs), with the same SNES (newtonls, bt line search), the same
Krylov tolerance and the same timing (one ``SNES.solve``, JIT and set-up
excluded).  ``c = 1`` makes it well posed with natural walls; the source is
chosen so that Newton from ``u = 0`` needs 4 steps, as fegran's case does
(L = 12500, f = 0.030, Delta = 0.7, strip + 3 x mode).

Printed: per solver and rank count, Newton steps, Krylov iterations per
Newton step, seconds; then the ratios that matter, measured in this run:
fegran / anchor seconds on 1 and 2 ranks, and 1-rank / 2-rank speed-up of
each.

    python demos/benchmarks/bench_krylov.py                 # ~1e5 dofs (nx = 316), 1 and 2 ranks
    python demos/benchmarks/bench_krylov.py --nx 128 256    # other meshes
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from ranks import run_worker      # demos/benchmarks/ranks.py: the 1- and 2-rank driver

CASE = dict(L=12500.0, f=0.030, delta=0.7, perturb=3.0)
KSP_RTOL = "1e-10"      # fegran's Krylov presets solve each Newton system to this; so does the anchor


def anchor(nx: int, comm) -> dict:
    """Newton (PETSc SNES) + GMRES/BoomerAMG for the nonlinear diffusion anchor on fegran's mesh."""
    import numpy as np
    import ufl
    from petsc4py import PETSc

    import dolfinx.fem
    import dolfinx.fem.petsc

    from fegran.base.dolfinx_compat import function_space, petsc_vec
    from fegran.base.mesh import graded_box

    mesh = graded_box(nx, nx // 2, comm=comm)
    V = function_space(mesh, 1)
    u = dolfinx.fem.Function(V)
    v, du = ufl.TestFunction(V), ufl.TrialFunction(V)
    x = ufl.SpatialCoordinate(mesh)
    s = 10.0 * ufl.cos(ufl.pi * x[0]) * ufl.cos(ufl.pi * x[1])
    md = {"quadrature_degree": 4}              # fegran's P1 forms use 2p + 2 = 4 as well
    Fu = ((1 + u**2) * ufl.inner(ufl.grad(u), ufl.grad(v)) + u * v - s * v) * ufl.dx(metadata=md)
    F = dolfinx.fem.form(Fu)
    J = dolfinx.fem.form(ufl.derivative(Fu, u, du))
    A = dolfinx.fem.petsc.create_matrix(J)
    b = dolfinx.fem.petsc.create_vector(F)
    uvec = petsc_vec(u)

    def residual(snes, xv, Fv):
        xv.copy(uvec)
        uvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, F)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        b.copy(Fv)

    def jacobian(snes, xv, Jm, Pm):
        xv.copy(uvec)
        uvec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        Pm.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(Pm, J)
        Pm.assemble()

    opts = PETSc.Options()
    for k, val in {"snes_type": "newtonls", "snes_linesearch_type": "bt", "snes_rtol": "1e-11",
                   "snes_atol": "1e-10", "ksp_type": "gmres", "ksp_rtol": KSP_RTOL, "ksp_atol": "1e-14",
                   "ksp_gmres_restart": "100", "pc_type": "hypre", "pc_hypre_type": "boomeramg"}.items():
        opts["anchor_" + k] = val
    snes = PETSc.SNES().create(comm)
    snes.setOptionsPrefix("anchor_")
    xsol = b.duplicate()
    fvec = b.duplicate()
    snes.setFunction(residual, fvec)
    snes.setJacobian(jacobian, A)
    snes.setFromOptions()
    xsol.set(0.0)
    comm.barrier()
    t0 = time.perf_counter()
    snes.solve(None, xsol)
    sec = comm.allreduce(time.perf_counter() - t0, op=_mpi_max())
    ndofs = V.dofmap.index_map.size_global
    out = dict(solver="anchor", ndofs=int(ndofs), converged=snes.getConvergedReason() > 0,
               snes_its=snes.getIterationNumber(), ksp_its=snes.getLinearSolveIterations(), seconds=sec,
               u_max=float(comm.allreduce(np.max(np.abs(xsol.array_r)) if xsol.getLocalSize() else 0.0,
                                          op=_mpi_max())))
    snes.destroy()
    return out


def _mpi_max():
    from mpi4py import MPI
    return MPI.MAX


def fegran_solve(nx: int, preset: str, comm) -> dict:
    from mpi4py import MPI

    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    p = SteadyProblem(CASE["L"], CASE["f"], CASE["delta"], nx=nx, ny=nx // 2, comm=comm)
    p.initial_guess(perturb=CASE["perturb"])
    s = SteadySolver(p, preset=preset)
    comm.barrier()
    t0 = time.perf_counter()
    r = s.solve()
    sec = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    out = dict(solver=preset, ndofs=p.ndofs, converged=r.converged, snes_its=r.iterations,
               ksp_its=r.linear_iterations, seconds=sec, lam_rel_err=abs(p.lam / p.strip.lam - 1.0))
    s.destroy()
    return out


def worker(nx_list, presets):
    """Inside mpirun: warm up (JIT, AMG libraries), then one JSON line per run on rank 0."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    anchor(8, comm)
    for pr in presets:
        fegran_solve(8, pr, comm)
    for nx in nx_list:
        for run in [lambda: anchor(nx, comm)] + [lambda pr=pr: fegran_solve(nx, pr, comm) for pr in presets]:
            r = run()
            r.update(nx=nx, ranks=comm.size)
            if comm.rank == 0:
                print(json.dumps(r), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[316], help="cells across (ny = nx/2); 316: ~1e5 dofs")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--presets", nargs="+", default=["gmres-hypre", "gmres-gamg", "lu"])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.nx, a.presets)
        return 0
    rows = []
    for n in a.ranks:
        print(f"# {n} rank(s) ...", flush=True)
        got = run_worker(__file__, ["--presets", *a.presets, "--nx", *map(str, a.nx)], n)
        if got is None:
            return 1
        rows += got

    print(f"\nL = {CASE['L']:g}, f = {CASE['f']}, Delta = {CASE['delta']}, P1; anchor: Newton + GMRES/BoomerAMG "
          f"on nonlinear diffusion, same mesh; KSP rtol {KSP_RTOL}; seconds per SNES solve\n")
    hdr = f"{'solver':>12s} {'ranks':>5s} {'ndofs':>8s} {'Newton':>6s} {'KSP/Newton':>10s} {'seconds':>8s} {'conv':>5s}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['solver']:>12s} {r['ranks']:5d} {r['ndofs']:8d} {r['snes_its']:6d} "
              f"{r['ksp_its'] / max(r['snes_its'], 1):10.1f} {r['seconds']:8.3f} {str(r['converged']):>5s}")
    print("\nratios measured in this run")
    by = {(r["solver"], r["ranks"], r["nx"]): r for r in rows}
    for nx in a.nx:
        for n in a.ranks:
            anc = by.get(("anchor", n, nx))
            for pre in a.presets:
                r = by.get((pre, n, nx))
                if anc and r:
                    print(f"  nx = {nx}, {n} rank(s): {pre:>12s} / anchor = {r['seconds'] / anc['seconds']:5.2f}")
        if 1 in a.ranks and 2 in a.ranks:
            for name in ["anchor", *a.presets]:
                r1, r2 = by.get((name, 1, nx)), by.get((name, 2, nx))
                if r1 and r2:
                    print(f"  nx = {nx}: {name:>12s} speed-up 1 -> 2 ranks = {r1['seconds'] / r2['seconds']:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
