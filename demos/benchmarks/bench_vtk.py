r"""Benchmark of fegran's VTK output against the solve and the XDMF output it sits beside.

Measures, for the steady state of ``fegran steady`` (L = 12500, f = 0.030,
Delta = 1, start strip + 8 x mode) on several meshes: the seconds of the
Newton solve, of the output fields (:func:`fegran.base.io.state_functions`, computed
once for both files), of :func:`fegran.base.io.write_state` (XDMF + HDF5) and of
:func:`fegran.base.io.write_vtk` (``.vtu``, or ``.pvtu`` + pieces under MPI) given
those fields, each the best of ``--repeat`` writes, and the VTK file size.  Then, for a short
``fegran evolve`` run, the seconds per accepted step against the seconds of
one VTK snapshot (:class:`fegran.base.io.VTKSeries`).

    python demos/benchmarks/bench_vtk.py
    mpirun -n 2 python demos/benchmarks/bench_vtk.py

Nothing is hard-coded: every number printed is measured by the run.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mpi4py import MPI

comm = MPI.COMM_WORLD
MESHES = [(1, 64, 32), (1, 128, 64), (2, 64, 32)]


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


def best(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        comm.barrier()
        t0 = time.perf_counter()
        fn()
        comm.barrier()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def steady(out: Path, repeat: int) -> None:
    from fegran.base.io import state_functions, write_state, write_vtk
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    say(f"steady state, {comm.size} rank(s): seconds (best of {repeat} writes)")
    say(f"{'mesh':>12s} {'dofs':>7s} {'solve':>8s} {'fields':>8s} {'xdmf':>8s} {'vtk':>8s} {'vtk/solve':>10s} "
        f"{'vtk MB':>8s}")
    for degree, nx, ny in MESHES:
        p = SteadyProblem(12500.0, 0.030, 1.0, nx=nx, ny=ny, degree=degree, comm=comm)
        p.initial_guess(perturb=8.0)
        s = SteadySolver(p)
        comm.barrier()
        t0 = time.perf_counter()
        s.solve()
        comm.barrier()
        t_solve = time.perf_counter() - t0
        fields = state_functions(p)
        t_f = best(lambda: state_functions(p), repeat)
        t_x = best(lambda: write_state(out / "s.xdmf", p, functions=fields), repeat)
        t_v = best(lambda: write_vtk(out / "s", p, functions=fields), repeat)
        size = sum(q.stat().st_size for q in out.glob("s*vtu")) / 1e6 if comm.rank == 0 else 0.0
        say(f"{f'P{degree} {nx}x{ny}':>12s} {p.ndofs:7d} {t_solve:8.3f} {t_f:8.4f} {t_x:8.4f} {t_v:8.4f} "
            f"{t_v / t_solve:10.3%} {size:8.2f}")


def evolve(out: Path) -> None:
    from fegran.evolve import EvolveConfig, Evolution, Runner

    for vtk in (False, True):
        cfg = EvolveConfig(L=12500.0, f=0.03, delta=1.2, nx=24, seed=1, noise=0.05)
        runner = Runner(Evolution(cfg, comm), out=out / f"e{int(vtk)}", checkpoint_every=0, snapshot_every=1,
                        progress=False, vtk=vtk)
        t0 = time.perf_counter()
        res = runner.run(t_end=100.0)
        wall = time.perf_counter() - t0
        say(f"evolve 24x{cfg.ny}, snapshot every step, vtk={vtk}: {res.steps} steps, {len(res.snapshots)} "
            f"snapshots, {wall:.2f} s ({wall / res.steps * 1e3:.1f} ms per step)")
    from fegran.base.io import VTKSeries

    series = VTKSeries(out / "bench.pvd", comm)
    fs = [runner._nt_out, runner._T_out]                 # the snapshot functions of the last run
    t = best(lambda: series.write(fs, 0.0), 5)
    say(f"one VTK snapshot of the evolve run: {t * 1e3:.2f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-evolve", action="store_true")
    args = ap.parse_args()
    d = tempfile.mkdtemp(prefix="bench_vtk_") if comm.rank == 0 else None
    out = Path(comm.bcast(d, root=0))
    steady(out, args.repeat)
    if not args.no_evolve:
        evolve(out)


if __name__ == "__main__":
    main()
