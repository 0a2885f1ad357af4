r"""Timing of the whole bifurcation diagram (every pitchfork and branch), serial and on 2 ranks.

At L = 12500, f = 0.030 (Grossman), Delta 0.5 -> 3 on the default mesh of
``fegran continue`` (P1 48x16): :func:`fegran.continuation.diagram.bifurcation_diagram`
(strip branch, the three pitchforks, branches m1+, m2+, m2-, m3+, quasi-static
stability at every point), and a deflation search at Delta = 2 (P1 16x16,
:class:`fegran.continuation.states.StateSearch`).  The anchor, measured in
the same process, is the unit of work the diagram repeats: one Newton solve of
the strip from the 1D profile plus one quasi-static spectrum on the same mesh.
Printed: seconds, anchor seconds, their ratio, and the 1-rank / 2-rank speed-up.

    python demos/benchmarks/bench_states.py            # 1 and 2 ranks
    python demos/benchmarks/bench_states.py --ranks 1

Nothing is hard-coded; timings on a shared machine vary (compare the ratios).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

L, F = 12500.0, 0.030


def worker(nx: int, ny: int, delta_stop: float) -> None:
    from mpi4py import MPI

    from fegran.continuation.diagram import bifurcation_diagram
    from fegran.continuation.states import StateSearch
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    comm = MPI.COMM_WORLD

    def row(d):
        if comm.rank == 0:
            print(json.dumps(dict(d, ranks=comm.size)), flush=True)

    p = SteadyProblem(L, F, 1.0, nx=nx, ny=ny)
    sv, st = SteadySolver(p), LinearStability(p)
    p.initial_guess()
    sv.solve()
    st.solve()                                   # JIT and first factorisation outside the timing
    t0 = time.perf_counter()
    p.initial_guess()
    sv.solve()
    st.solve()
    anchor = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    row({"case": "anchor", "seconds": anchor, "ndofs": p.ndofs})

    p = SteadyProblem(L, F, 0.5, nx=nx, ny=ny)
    t0 = time.perf_counter()
    d = bifurcation_diagram(p, 0.5, delta_stop)
    sec = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    row({"case": f"diagram 0.5 -> {delta_stop:g}", "seconds": sec, "anchor": anchor, "ratio": sec / anchor,
         "points": len(d.strip.points) + sum(len(b.points) for b in d.branches),
         "pitchforks": [round(pf.delta, 6) for pf in d.pitchforks], "timings": d.timings,
         "branches": {b.name: b.status for b in d.branches}})

    p = SteadyProblem(L, F, 2.0, nx=16, ny=16)
    t0 = time.perf_counter()
    res = StateSearch(p).run()
    sec = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    row({"case": "deflation at Delta = 2 (16x16)", "seconds": sec, "anchor": anchor, "ratio": sec / anchor,
         "states": len(res.states), "attempts": len(res.attempts)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--nx", type=int, default=48)
    ap.add_argument("--ny", type=int, default=16)
    ap.add_argument("--delta-stop", type=float, default=3.0)
    ap.add_argument("--ranks", type=int, nargs="*", default=[1, 2])
    args = ap.parse_args()
    if args.worker:
        worker(args.nx, args.ny, args.delta_stop)
        return
    from ranks import run_worker

    rows = {}
    for n in args.ranks:
        rows[n] = run_worker(__file__, ["--nx", str(args.nx), "--ny", str(args.ny),
                                        "--delta-stop", str(args.delta_stop)], n) or []
        for r in rows[n]:
            extra = f"  ratio to anchor {r['ratio']:.0f}" if "ratio" in r else ""
            print(f"{n} rank(s)  {r['case']:<34s} {r['seconds']:8.1f} s{extra}")
            if "timings" in r:
                print("           " + ", ".join(f"{k} {v:.1f} s" for k, v in r["timings"].items()))
    if 1 in rows and 2 in rows:
        for a, b in zip(rows[1], rows[2]):
            print(f"speed-up 1 -> 2 ranks, {a['case']}: {a['seconds'] / b['seconds']:.2f}")


if __name__ == "__main__":
    main()
