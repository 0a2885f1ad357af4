r"""Benchmark of the inertial model: steps per second and total time of Fig. 4's Delta = 5 run.

The case is ``fegran evolve``'s Delta = 5 run at L = 12500, f = 0.030 (Grossman CRs) on the default
mesh (nx = 24, ny = 120, graded), started from the strip plus 1 % noise (seed 0), with the inertial
model at ``--tau`` (default 1000, the model's default) and, as the plain anchor measured in the same
invocation, the friction model's same run.  Two timings per model and rank count:

* ``fixed dt``: ``--steps`` steps of constant ``dt = --dt`` (``adaptive=False``): the same time points
  for both models, so the steps per second (assembly, Newton, one LU per iteration) compare like for
  like;
* ``to t_end``: adaptive steps from t = 0 to ``--t-end`` (the default stepping of ``fegran evolve``):
  the total time each model needs for the same stretch of physics, and its number of steps.

Setup (mesh, forms, JIT) is timed separately and excluded from both; the forms are compiled once in a
warm-up first.  Each rank count runs in its own process (``ranks.py``; ``mpirun -n 2`` for 2).
Printed: seconds, steps, steps/s, Newton iterations per step, and the ratios inertial/friction and
1-rank/2-rank.  On a shared machine the absolute seconds include contention; the ratios are measured
in one invocation and are the figures to quote.

    python demos/benchmarks/bench_inertial.py                 # 10 fixed steps, t = 0 -> 500
    python demos/benchmarks/bench_inertial.py --ranks 1 --steps 3 --t-end 30
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from ranks import run_worker      # demos/benchmarks/ranks.py: the 1- and 2-rank driver

CASE = dict(L=12500.0, f=0.030, delta=5.0, nx=24, noise=0.01, seed=0)


def worker(tau: float, steps: int, dt: float, t_end: float) -> None:
    """Runs inside mpirun: one JSON line per (model, timing) on rank 0."""
    from mpi4py import MPI

    from fegran.constitutive.relations import get_crs
    from fegran.evolve import EvolveConfig, Evolution, Runner

    comm = MPI.COMM_WORLD
    crs = get_crs("grossman")
    L = crs.convert_L(CASE["L"])
    models = [("friction", {}), ("inertial", {"model": "inertial", "tau": tau})]
    for _, kw in models:              # warm-up: JIT of both models' forms, not timed
        Runner(Evolution(EvolveConfig(L=L, f=CASE["f"], delta=1.0, nx=4, crs=crs, **kw), comm), out=None,
               progress=False).run(t_end=1e-3)
    for name, kw in models:
        for timing in ("fixed dt", "to t_end"):
            fixed = timing == "fixed dt"
            cfg = EvolveConfig(L=L, f=CASE["f"], delta=CASE["delta"], nx=CASE["nx"], crs=crs, noise=CASE["noise"],
                               seed=CASE["seed"], **kw, **({"adaptive": False, "dt0": dt} if fixed else {}))
            comm.barrier()
            t0 = time.perf_counter()
            evo = Evolution(cfg, comm)
            setup = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            runner = Runner(evo, out=None, progress=False)
            comm.barrier()
            t0 = time.perf_counter()
            res = runner.run(t_end=10.0 * steps * dt, max_steps=steps) if fixed else runner.run(t_end=t_end)
            sec = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            its = sum(r["newton_its"] for r in runner.series[1:])
            if comm.rank == 0:
                print(json.dumps(dict(model=name, timing=timing, ranks=comm.size, ndofs=evo.W.dofmap.index_map.size_global
                                      * evo.W.dofmap.index_map_bs, setup=setup, seconds=sec, steps=res.steps,
                                      t=res.t_end, steps_per_second=res.steps / sec, newton_per_step=its / max(res.steps, 1),
                                      mass_drift=res.mass_drift)), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--tau", type=float, default=1000.0, help="friction time of the inertial model (units of t_0)")
    ap.add_argument("--steps", type=int, default=10, help="steps of the fixed-dt timing")
    ap.add_argument("--dt", type=float, default=10.0, help="the fixed dt")
    ap.add_argument("--t-end", type=float, default=500.0, help="end time of the adaptive timing")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.tau, a.steps, a.dt, a.t_end)
        return 0
    rows = []
    t_all = time.perf_counter()
    for n in a.ranks:
        print(f"# running {n} rank(s) ...", file=sys.stderr, flush=True)
        got = run_worker(__file__, ["--tau", str(a.tau), "--steps", str(a.steps), "--dt", str(a.dt),
                                    "--t-end", str(a.t_end)], n)
        if got is None:
            return 1
        rows += got
    print(f"\nDelta = {CASE['delta']:g}, L = {CASE['L']:g}, f = {CASE['f']}, Grossman CRs, mesh {CASE['nx']} x "
          f"{int(CASE['nx'] * CASE['delta'])} (graded, P1; inertial: + DG0 j), strip + {CASE['noise']:g} noise; "
          f"inertial tau = {a.tau:g}; fixed dt: {a.steps} steps of dt = {a.dt:g}; adaptive: t = 0 -> {a.t_end:g}\n")
    hdr = (f"{'model':>9s} {'timing':>9s} {'ranks':>5s} {'ndofs':>7s} {'setup s':>8s} {'seconds':>8s} {'steps':>6s} "
           f"{'steps/s':>8s} {'Newton/step':>11s} {'x friction':>10s} {'speed-up':>8s}")
    print(hdr)
    print("-" * len(hdr))
    key = {(r["model"], r["timing"], r["ranks"]): r for r in rows}
    for r in rows:
        anchor = key[("friction", r["timing"], r["ranks"])]
        serial = key.get((r["model"], r["timing"], 1))
        sp = f"{serial['seconds'] / r['seconds']:8.2f}" if serial and r["ranks"] > 1 else f"{'':>8s}"
        print(f"{r['model']:>9s} {r['timing']:>9s} {r['ranks']:5d} {r['ndofs']:7d} {r['setup']:8.2f} {r['seconds']:8.2f} "
              f"{r['steps']:6d} {r['steps_per_second']:8.3f} {r['newton_per_step']:11.2f} "
              f"{r['seconds'] / anchor['seconds']:10.2f} {sp}")
    print("\nx friction: seconds over the friction model's same timing on the same ranks (the anchor, same "
          "invocation); speed-up: 1-rank seconds over these.")
    print(f"# total {time.perf_counter() - t_all:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
