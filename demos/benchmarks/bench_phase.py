r"""The (L, f) phase diagram (:mod:`fegran.wnl.phase`): serial wall time, and 1 vs 2 ranks against a plain anchor.

In one invocation, each rank count in its own process (``ranks.run_worker``):

1. the **anchor**: ``n_anchor`` independent :func:`fegran.strip.shooting.shoot`
   calls (one strip state at ``f = f_max/2`` per L of a log grid), taken by
   the ranks exactly as the diagram's points are (largest L first, the next
   free rank takes the next one).  Embarrassingly parallel
   with no gather worth the name: its speed-up is what the machine gives
   (on a shared machine it is below 2 because the other processes take cores);
2. the **diagram** ``compute_diagram(PhaseSettings(nL, nf))`` without a cache
   (every point computed), the default one unless ``--nL/--nf`` say otherwise;
3. on 1 rank, the **route from scratch** (``strip_start="scratch"``: every strip
   state a new shooting search) at ``--scratch-points`` of the diagram's L
   values, spread over the grid, beside the same points of the diagram.

Printed: seconds of each on 1 and 2 ranks, the speed-ups, the diagram's
speed-up relative to the anchor's (1.0: the diagram parallelises as well as
independent shooting calls do on this machine right now), the cost of the
points from scratch against the same points continued (the ratio, and the
serial diagram from scratch extrapolated by it) and the largest relative
difference of their boundaries.

    python demos/benchmarks/bench_phase.py                  # the default diagram (30 L values, nf = 24)
    python demos/benchmarks/bench_phase.py --nL 8 --nf 12   # a smaller one
    python demos/benchmarks/bench_phase.py --scratch-points 0   # without the route from scratch
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from ranks import run_worker      # demos/benchmarks/ranks.py: the 1- and 2-rank driver


def anchor(n: int, comm) -> dict:
    import numpy as np

    from fegran.constitutive.relations import get_crs
    from fegran.strip.shooting import f_max, shoot
    from fegran.wnl.phase import _Counter

    crs = get_crs("grossman")
    Ls = np.geomspace(1e2, 1e6, n)
    comm.barrier()
    t0 = time.perf_counter()
    counter = _Counter(comm)                 # the diagram's scheduling: the next free rank takes the next call
    i = counter.next()
    while i < n:
        shoot(Ls[n - 1 - i], 0.5 * f_max(Ls[n - 1 - i], crs), crs)
        i = counter.next()
    counter.free()
    return {"run": "anchor", "n": n, "seconds": time.perf_counter() - t0}


def diagram(nL: int, nf: int, crs: str, comm) -> dict:
    from fegran.wnl.phase import PhaseSettings, compute_diagram

    comm.barrier()
    t0 = time.perf_counter()
    d = compute_diagram(PhaseSettings(crs=crs, nL=nL, nf=nf), cache_dir=None, comm=comm)
    sec = time.perf_counter() - t0
    out = {"run": "diagram", "nL": nL, "nf": nf, "crs": crs, "seconds": sec}
    if d is not None:
        out["points"] = len(d.points) + (0 if any(abs(p["L"] - 1.25e4) < 1e-6 for p in d.points) else 1)
        out["point_seconds"] = [p["seconds"] for p in d.points]
        out["points_records"] = d.points
    return out


def scratch(nL: int, nf: int, crs: str, k: int, points: list) -> dict:
    """The route from scratch at k of the diagram's points (both grid ends included) against the diagram's records."""
    import numpy as np

    from fegran.wnl.phase import PhaseSettings, boundaries, phase_point

    idx = sorted(set(np.linspace(0, len(points) - 1, k).round().astype(int)))
    s = PhaseSettings(crs=crs, nL=nL, nf=nf, strip_start="scratch")
    rows, worst = [], (0.0, "", 0.0)
    for i in idx:
        new = points[i]
        old = phase_point(new["L"], s)
        a, b = boundaries(new), boundaries(old)
        if a.keys() != b.keys() or any((a[q] is None) != (b[q] is None) for q in a):
            raise SystemExit(f"the routes disagree on the boundaries present at L = {new['L']:g}")
        for q in a:
            if b[q] is not None and abs(a[q] - b[q]) / abs(b[q]) > worst[0]:
                worst = (abs(a[q] - b[q]) / abs(b[q]), q, new["L"])
        rows.append({"L": new["L"], "scratch": old["seconds"], "continued": new["seconds"]})
    return {"run": "scratch", "rows": rows, "worst": worst}


def worker(argv) -> None:
    from mpi4py import MPI

    ap = argparse.ArgumentParser()
    ap.add_argument("--nL", type=int)
    ap.add_argument("--nf", type=int)
    ap.add_argument("--crs")
    ap.add_argument("--n-anchor", type=int)
    ap.add_argument("--scratch-points", type=int)
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    from fegran.wnl.phase import PhaseSettings, phase_point

    phase_point(1e3, PhaseSettings(crs=a.crs, nf=8))        # warm-up: imports, FFCx JIT of the FE solver
    rows = [anchor(a.n_anchor, comm), diagram(a.nL, a.nf, a.crs, comm)]
    if comm.size == 1 and a.scratch_points > 0:
        rows.append(scratch(a.nL, a.nf, a.crs, a.scratch_points, rows[1]["points_records"]))
    for row in rows:
        row.pop("points_records", None)
        if comm.rank == 0:
            print(json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nL", type=int, default=30)
    ap.add_argument("--nf", type=int, default=24)
    ap.add_argument("--crs", default="grossman")
    ap.add_argument("--n-anchor", type=int, default=200)
    ap.add_argument("--scratch-points", type=int, default=5,
                    help="L values of the diagram also computed from scratch, on 1 rank (default 5; 0: none)")
    args = ap.parse_args()
    wargs = ["--nL", str(args.nL), "--nf", str(args.nf), "--crs", args.crs, "--n-anchor", str(args.n_anchor),
             "--scratch-points", str(args.scratch_points)]
    t = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        rows = run_worker(__file__, wargs, n)
        if rows is None:
            raise SystemExit(f"the {n}-rank run failed")
        t[n] = {r["run"]: r for r in rows}
        print(f"# {n} rank(s): {time.perf_counter() - t0:.1f} s including start-up", file=sys.stderr)
    d1, d2 = t[1]["diagram"]["seconds"], t[2]["diagram"]["seconds"]
    a1, a2 = t[1]["anchor"]["seconds"], t[2]["anchor"]["seconds"]
    ps = t[1]["diagram"]["point_seconds"]
    print(f"phase diagram ({args.crs} CRs), {args.nL} L values in [1e2, 1e6] (+ the paper's L), nf = {args.nf}")
    print(f"{'run':>28s} {'1 rank s':>9s} {'2 ranks s':>10s} {'speed-up':>9s}")
    print(f"{f'anchor: {args.n_anchor} x shoot':>28s} {a1:9.2f} {a2:10.2f} {a1 / a2:9.2f}")
    print(f"{'diagram':>28s} {d1:9.2f} {d2:10.2f} {d1 / d2:9.2f}")
    print(f"serial wall time of the diagram: {d1:.1f} s ({min(ps):.1f} to {max(ps):.1f} s per L value)")
    print(f"diagram speed-up / anchor speed-up: {(d1 / d2) / (a1 / a2):.2f}")
    print(f"2-rank speed-up >= 1.8: {'met' if d1 / d2 >= 1.8 else 'NOT met'} "
          f"(anchor: {a1 / a2:.2f}; the machine's own limit right now)")
    if "scratch" in t[1]:
        sc = t[1]["scratch"]
        xs, ys = sum(r["scratch"] for r in sc["rows"]), sum(r["continued"] for r in sc["rows"])
        print(f"route from scratch at {len(sc['rows'])} of the diagram's L values (1 rank):")
        print(f"{'L':>10s} {'scratch s':>10s} {'continued s':>12s} {'ratio':>6s}")
        for r in sc["rows"]:
            print(f"{r['L']:10.4g} {r['scratch']:10.2f} {r['continued']:12.2f} {r['scratch'] / r['continued']:6.1f}")
        print(f"{'sum':>10s} {xs:10.2f} {ys:12.2f} {xs / ys:6.1f}")
        print(f"serial diagram from scratch, extrapolated by that ratio: {d1 * xs / ys:.0f} s "
              f"(continued, measured: {d1:.0f} s)")
        w = sc["worst"]
        print(f"largest relative difference of a boundary, continued vs scratch: {w[0]:.1e} ({w[1]} at L = {w[2]:.4g})")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2:])
    else:
        main()
