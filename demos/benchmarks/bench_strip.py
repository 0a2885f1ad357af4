"""Benchmark of the 1D half: strip state + marginal stability, and the marginal curve.

Targets: strip + stability at one (L, f) well under 1 s after
start-up; the marginal curve for one L (40 points of f plus f1, f2) under a
minute on one core.  Prints the measured seconds; run with the venv's python:

    .venv/bin/python demos/benchmarks/bench_strip.py [--L 12500] [--f 0.034] [--crs grossman|jr]
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")          # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--L", type=float, default=12500.0, help="the paper's L (converted for --crs jr)")
    p.add_argument("--f", type=float, default=0.034)
    p.add_argument("--crs", choices=["grossman", "jr"], default="grossman")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--points", type=int, default=40)
    args = p.parse_args()

    t0 = time.perf_counter()
    from fegran.constitutive.relations import get_crs
    from fegran.strip.stability import instability_interval, marginal_curve, solve_stability
    from fegran.strip.shooting import shoot
    from fegran.strip.fe import solve_strip_fe

    crs = get_crs(args.crs)
    L = crs.convert_L(args.L)
    t_import = time.perf_counter() - t0

    # start-up: the first calls compile (or load from the JIT cache) the forms
    t0 = time.perf_counter()
    solve_stability(L, args.f, crs)
    solve_strip_fe(L, args.f, crs)
    t_start = time.perf_counter() - t0

    def timed(fn):
        ts = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t)
        return out, min(ts), statistics.median(ts)

    st, s_min, s_med = timed(lambda: shoot(L, args.f, crs))
    r, e_min, e_med = timed(lambda: solve_stability(L, args.f, crs, state=st))
    _, b_min, b_med = timed(lambda: solve_stability(L, args.f, crs))
    fe, fe_min, fe_med = timed(lambda: solve_strip_fe(L, args.f, crs, initial=st))

    print(f"fegran 1D benchmark: L = {args.L:g} (L_crs = {L:.6g}), f = {args.f:g}, {crs.name} CRs, "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    print(f"  import                          {t_import:8.3f} s")
    print(f"  start-up (forms, first solves)  {t_start:8.3f} s")
    print(f"  strip state, shooting           {s_min:8.4f} s  (median {s_med:.4f})")
    print(f"  strip state, FE P2/200 Newton   {fe_min:8.4f} s  (median {fe_med:.4f}, from shooting)")
    print(f"  stability, SLEPc P2/200         {e_min:8.4f} s  (median {e_med:.4f})")
    print(f"  strip + stability               {b_min:8.4f} s  (median {b_med:.4f})  target < 1 s")
    print(f"    sigma_min = {r.sigma_min:.6g}, Delta_c = {r.delta_c}")

    t0 = time.perf_counter()
    iv = instability_interval(L, crs)
    t_iv = time.perf_counter() - t0
    t0 = time.perf_counter()
    mc = marginal_curve(L, crs, n=args.points, interval=iv)
    t_mc = time.perf_counter() - t0
    print(f"  instability interval (f1, f2)   {t_iv:8.3f} s  f1 = {iv[0]:.6g}, f2 = {iv[1]:.6g}")
    print(f"  Delta_c at {args.points} points             {t_mc:8.3f} s")
    print(f"  marginal curve total            {t_iv + t_mc:8.3f} s  target < 60 s")


if __name__ == "__main__":
    main()
