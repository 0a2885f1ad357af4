r"""Benchmark of the bordered SNES for the 2D steady problem: iterations and seconds vs dofs.

What is timed: one ``SteadySolver.solve()`` (residual and Jacobian assembly,
border, linear solves, line search), *not* mesh/form setup or JIT.  The case
is below threshold (L = 12500, f = 0.030, Delta = 0.7) started from the strip
state plus the critical mode with amplitude A = 3, so Newton has a genuine 2D
transient to remove (4-5 iterations) on every mesh; the answer is the strip
state, so every run is also checked (``lam`` against shooting).

Linear solvers (presets of :mod:`fegran.steady.presets`, all switchable by PETSc
options): MUMPS LU of the full bordered matrix, and GMRES preconditioned by
the border eliminated around one AMG V-cycle (hypre BoomerAMG, PETSc GAMG).
Each configuration runs with 1 and 2 MPI ranks (``mpirun -n``); the growth
exponent ``b`` of ``seconds ~ dofs^b`` is fitted over the meshes.

    python demos/benchmarks/bench_steady.py            # ~1e3 .. 6.6e4 dofs, a few minutes
    python demos/benchmarks/bench_steady.py --full     # up to ~2e5 dofs
    python demos/benchmarks/bench_steady.py --ranks 1 --presets lu

On a shared 2-core machine the 2-rank timings include contention with
anything else running; the table says what was measured, not a best case.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ranks import run_worker      # demos/benchmarks/ranks.py: the 1- and 2-rank driver

CASE = dict(L=12500.0, f=0.030, delta=0.7, perturb=3.0)
DEFAULT_NX = [32, 64, 128, 256]          # dofs ~ 1.1e3, 4.2e3, 1.7e4, 6.6e4 (P1, ny = nx/2)
FULL_NX = [32, 64, 128, 256, 362, 448]   # ... 1.3e5, 2.0e5


def worker(nx_list, presets, degree, multipliers):
    """Runs inside mpirun: one JSON line per (nx, preset, multiplier) on rank 0."""
    from mpi4py import MPI

    from fegran.base.dolfinx_compat import has_real_space
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    if not has_real_space():
        multipliers = [m for m in multipliers if m != "real"]

    comm = MPI.COMM_WORLD
    # warm-up: JIT of the forms and of the AMG/MUMPS libraries, not timed
    w = SteadyProblem(CASE["L"], CASE["f"], CASE["delta"], nx=8, ny=4, degree=degree)
    w.initial_guess()
    for pr in presets:
        for mu in multipliers:
            w.initial_guess()
            SteadySolver(w, preset=pr, multiplier=mu).solve()
    for nx in nx_list:
        p = SteadyProblem(CASE["L"], CASE["f"], CASE["delta"], nx=nx, ny=nx // 2, degree=degree)
        for pr, mu in [(pr, mu) for pr in presets for mu in multipliers]:
            p.initial_guess(perturb=CASE["perturb"])
            s = SteadySolver(p, preset=pr, multiplier=mu)
            comm.barrier()
            t0 = time.perf_counter()
            try:
                r = s.solve()
                ok, its, lits = True, r.iterations, r.linear_iterations
            except Exception as e:                  # report, do not stop the table
                ok, its, lits = False, s.snes.getIterationNumber(), s.snes.getLinearSolveIterations()
                if comm.rank == 0:
                    print(f"# {pr} nx={nx}: {e}", file=sys.stderr)
            sec = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            lam_err = abs(p.lam / p.strip.lam - 1.0)
            if comm.rank == 0:
                print(json.dumps(dict(nx=nx, ndofs=p.ndofs, preset=pr if mu == "border" else f"{pr}/real",
                                      ranks=comm.size, converged=ok,
                                      snes_its=its, ksp_its=lits, seconds=sec, lam_rel_err=lam_err)), flush=True)


def fit_exponent(dofs, seconds):
    """Least-squares slope of log(seconds) against log(dofs) over the converged runs."""
    d, s = np.asarray(dofs, float), np.asarray(seconds, float)
    if len(d) < 2:
        return float("nan")
    return float(np.polyfit(np.log(d), np.log(s), 1)[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="meshes up to ~2e5 dofs")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--presets", nargs="+", default=["lu", "gmres-hypre", "gmres-gamg"])
    ap.add_argument("--nx", type=int, nargs="+", default=None, help="override the mesh list")
    ap.add_argument("--degree", type=int, default=1)
    ap.add_argument("--multipliers", nargs="+", default=["border", "real"],
                    help="lam hand-bordered and/or in a real space (the latter where the stack has one)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    nx_list = a.nx or (FULL_NX if a.full else DEFAULT_NX)
    if a.worker:
        worker(nx_list, a.presets, a.degree, a.multipliers)
        return 0

    rows = []
    for n in a.ranks:
        print(f"# running {n} rank(s): {len(nx_list)} meshes x {len(a.presets)} solvers ...", flush=True)
        got = run_worker(__file__, ["--degree", str(a.degree), "--presets", *a.presets, "--multipliers",
                                    *a.multipliers, "--nx", *map(str, nx_list)], n)
        if got is None:
            return 1
        rows += got

    print(f"\nSteady 2D, P{a.degree}, L={CASE['L']:g} f={CASE['f']} Delta={CASE['delta']}, start strip + "
          f"{CASE['perturb']:g} * mode; seconds per SNES solve (setup and JIT excluded)\n")
    hdr = f"{'solver':>16s} {'ranks':>5s} {'ndofs':>8s} {'SNES':>5s} {'KSP':>6s} {'KSP/SNES':>8s} " \
          f"{'seconds':>9s} {'s/SNES it':>9s} {'lam err':>9s}"
    print(hdr)
    print("-" * len(hdr))
    fits = []
    names = list(dict.fromkeys(r["preset"] for r in rows))
    for pre in names:
        for n in a.ranks:
            sel = [r for r in rows if r["preset"] == pre and r["ranks"] == n]
            for r in sel:
                flag = "" if r["converged"] else "  NOT CONVERGED"
                print(f"{pre:>16s} {n:5d} {r['ndofs']:8d} {r['snes_its']:5d} {r['ksp_its']:6d} "
                      f"{r['ksp_its'] / max(r['snes_its'], 1):8.1f} {r['seconds']:9.3f} "
                      f"{r['seconds'] / max(r['snes_its'], 1):9.4f} {r['lam_rel_err']:9.2e}{flag}")
            ok = [r for r in sel if r["converged"]]
            # fit over meshes >= 4e3 dofs: below that, fixed per-call overhead dominates
            big = [r for r in ok if r["ndofs"] >= 4000] or ok
            fits.append((pre, n, fit_exponent([r["ndofs"] for r in big], [r["seconds"] for r in big]),
                         min(r["ndofs"] for r in big) if big else 0, max(r["ndofs"] for r in big) if big else 0))
    print("\nfitted growth exponent b in seconds ~ ndofs^b")
    for pre, n, b, lo, hi in fits:
        print(f"{pre:>16s} {n:5d} ranks: b = {b:5.2f}   (ndofs {lo} .. {hi})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
