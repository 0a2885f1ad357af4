r"""Benchmark of the continuation through the pitchfork: delta_bif against pi/k_c, and Yc near threshold.

Measures, for L = 12500 and the given f (default 0.030, supercritical; 0.034 is subcritical):

1. ``delta_bif`` of :class:`fegran.continuation.driver.DeltaContinuation` (zero of the
   lowest odd eigenvalue along the strip branch) on P1 and P2 meshes against
   ``pi/k_c`` of the 1D problem (F130)-(F150) of :mod:`fegran.strip.stability`, with
   the observed order ``log2(e_h/e_{h/2})`` and the seconds per pitchfork;
2. (``--yc``) ``|Yc|/eps^{1/2}`` along the + branch for ``eps = Delta/Delta_bif - 1``
   up to 0.05 on a P2 mesh, against the weakly nonlinear (MT420) coefficient
   of :func:`fegran.wnl.coefficients.wnl_coefficients` (printed when that module exists).

    python demos/benchmarks/bench_continuation.py
    python demos/benchmarks/bench_continuation.py --f 0.034 --yc

Serial; nothing is hard-coded: every number printed is computed by the run.
"""
from __future__ import annotations

import argparse
import math
import time


L = 12500.0
MESHES = [(1, 24, 8), (1, 48, 16), (1, 96, 32), (2, 12, 4), (2, 24, 8), (2, 48, 16)]


def pitchfork(f: float, degree: int, nx: int, ny: int, delta_c: float):
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    t0 = time.perf_counter()
    p = SteadyProblem(L, f, 0.75 * delta_c, nx=nx, ny=ny, degree=degree)
    c = DeltaContinuation(p, stability=None)
    strip, x0 = c.strip_branch(0.75 * delta_c, 1.2 * delta_c)
    pf = c.locate_pitchfork(strip, x0)
    return pf.delta, p.ndofs, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--f", type=float, default=0.030)
    ap.add_argument("--yc", action="store_true", help="also |Yc| against eps on the + branch (P2 24x8)")
    args = ap.parse_args()
    from fegran.strip.stability import solve_stability

    dc = solve_stability(L, args.f).delta_c
    if dc is None:
        raise SystemExit(f"the strip is stable at f = {args.f}: no pitchfork")
    print(f"L = {L:g}, f = {args.f:g}: 1D pi/k_c = {dc:.8f} (P2, 200 cells)")
    print(f"{'mesh':>10s} {'ndofs':>7s} {'delta_bif':>12s} {'rel. error':>11s} {'order':>6s} {'s':>6s}")
    prev = {}
    for deg, nx, ny in MESHES:
        d, nd, sec = pitchfork(args.f, deg, nx, ny, dc)
        e = abs(d / dc - 1.0)
        order = math.log2(prev[deg] / e) if deg in prev else float("nan")
        prev[deg] = e
        print(f"{f'P{deg} {nx}x{ny}':>10s} {nd:7d} {d:12.8f} {d / dc - 1.0:+11.3e} {order:6.2f} {sec:6.1f}")
    if not args.yc:
        return
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, args.f, 0.9 * dc, nx=24, ny=8, degree=2)
    res = DeltaContinuation(p, stability=None, max_delta_step=0.004, yc_first=0.002, ds=0.01).run(
        0.9 * dc, 1.05 * dc, branches=(+1,))
    br = res.branches[0]
    coef = None
    try:
        from fegran.wnl.coefficients import wnl_coefficients

        coef = wnl_coefficients(L, args.f).yc_coefficient
    except ImportError:
        pass
    print(f"\n+ branch, P2 24x8, delta_bif = {res.delta_bif:.8f}; MT420 coefficient (fegran.wnl.coefficients): {coef}")
    print(f"{'eps':>9s} {'Delta':>10s} {'Yc':>10s} {'|Yc|/eps^1/2':>13s}")
    for pt in br.points:
        eps = pt.delta / res.delta_bif - 1.0
        ratio = abs(pt.Yc) / math.sqrt(eps) if eps > 0 else float("nan")
        print(f"{eps:9.5f} {pt.delta:10.6f} {pt.Yc:10.6f} {ratio:13.5f}")


if __name__ == "__main__":
    main()
