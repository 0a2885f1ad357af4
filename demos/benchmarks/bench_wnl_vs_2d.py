r"""Benchmark: the weakly nonlinear bifurcation curve (MT420) against the 2D branch, and the subcritical fold.

For L = 12500 (the paper's), P2 finite elements on a small graded mesh:

1. the + branch of :class:`fegran.continuation.driver.DeltaContinuation` from the
   discrete pitchfork ``Delta_bif`` (amplitude steps at fixed ``Y_c``, then
   pseudo-arclength) at the supercritical points f = 0.030 (Grossman CRs),
   the matched ``f*`` of docs/model.md (``Delta_c(f*) = 1.28``, the supercritical
   side, computed by :func:`fegran.strip.stability.delta_c_crossings`) and f = 0.0378 with the
   Jenkins-Richman CRs of the same box; table of ``eps = Delta/Delta_bif - 1``,
   ``|Y_c|_2D``, ``|Y_c|_MT420 = 2/(pi^2 B^{1/2}) eps^{1/2}`` (``B`` from
   :func:`fegran.wnl.coefficients.wnl_coefficients`, initial-value route) and their ratio;
   the column ``ratio(1D)`` measures ``eps`` from the 1D ``pi/k_c`` instead,
   to show why the discrete pitchfork is the right origin;
2. where the ratio leaves 1 % and 3 % (Brent in ``Y_c`` on fixed-``Y_c``
   solves, amplitude equation (A3));
3. the subcritical f = 0.034: fold of the continuation against the minimum of
   ``Delta(Y_c)`` at fixed ``Y_c``, and the initial bending against MT420 with
   ``B < 0`` (``eps = pi^4 B Y_c^2/4 < 0``);
4. a PNG of the paper's Fig. 3: left, the MT420 lines with the 2D points at
   f = 0.030 and ``f*``; right, ``|Y_c|_2D/|Y_c|_MT420`` against ``eps``.

    .venv/bin/python demos/benchmarks/bench_wnl_vs_2d.py [--nx 24 --ny 8] [--eps-max 0.1] [--out DIR]

Serial, OMP_NUM_THREADS=1; every number printed is computed by the run.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

L_PAPER = 12500.0


@dataclass
class Run:
    label: str
    crs: str
    f: float
    wnl: object
    res: object
    cont: object
    eps: np.ndarray
    delta: np.ndarray
    yc: np.ndarray
    mt: np.ndarray
    ratio: np.ndarray
    ratio_1d: np.ndarray
    modes: List[str]
    seconds: float
    leave: dict = field(default_factory=dict)
    fold_fixed_yc: Optional[tuple] = None


def mt420_coef(B: float) -> float:
    """``2/(pi^2 |B|^{1/2})``: the MT420 coefficient (``eps`` has the sign of ``B``)."""
    return 2.0 / (math.pi**2 * math.sqrt(abs(B)))


def mt420(B: float, eps: np.ndarray) -> np.ndarray:
    eps = np.asarray(eps, dtype=float)
    return np.where(np.sign(eps) == np.sign(B), mt420_coef(B) * np.sqrt(np.abs(eps)), np.nan)


def run_point(label, crs_name, f, nx, ny, eps_stop, max_delta_step, eps_start=-0.005,
              amplitude_steps=6) -> Run:
    """Strip, pitchfork and + branch: amplitude steps Y_c = 0.0005 * 2^j, then arclength to eps_stop."""
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem
    from fegran.wnl.coefficients import wnl_coefficients

    crs = get_crs(crs_name)
    L = crs.convert_L(L_PAPER)
    t0 = time.perf_counter()
    w = wnl_coefficients(L, f, crs)                   # initial-value route (the paper's)
    d0, d1 = (1.0 + eps_start) * w.delta_c, (1.0 + eps_stop) * w.delta_c
    p = SteadyProblem(L, f, d0, crs=crs, nx=nx, ny=ny, degree=2)
    c = DeltaContinuation(p, stability=None, yc_first=0.0005, amplitude_steps=amplitude_steps,
                          max_delta_step=max_delta_step)
    res = c.run(d0, d1, branches=(+1,))
    if res.pitchfork is None:
        raise SystemExit(f"{label}: no pitchfork between {d0:g} and {d1:g}")
    br = res.branches[0]
    delta, yc = br.column("delta"), br.column("Yc")
    eps = delta / res.delta_bif - 1.0
    mt = mt420(w.B, eps)
    eps1d = delta / w.delta_c - 1.0
    return Run(label, crs_name, f, w, res, c, eps, delta, yc, mt, np.abs(yc) / mt,
               np.abs(yc) / mt420(w.B, eps1d), [q.mode for q in br.points], time.perf_counter() - t0)


# --------------------------------------------------------------------------- fixed-Yc solves (A3)
class FixedYc:
    """Delta(Y_c) on the + branch by the amplitude equation, each Newton from the nearest solved state."""

    def __init__(self, run: Run):
        from fegran.continuation.records import State

        self.run = run
        pf = run.res.pitchfork
        self.c, self.p = run.cont, run.cont.problem
        self.states = {0.0: pf.state}
        self._State = State
        self.mode = pf.mode

    def delta(self, yc: float) -> float:
        from fegran.steady.scalars import amplitude_scalar
        from fegran.steady.solver import SteadySolver

        near = min(self.states, key=lambda y: abs(y - yc))
        x = self.states[near]
        if near == 0.0:
            guess = x + self._State(yc * self.mode, 0.0, 0.0)
        else:
            guess = x.copy()
        guess.z = np.maximum(guess.z, 1.0)
        self.c.set_state(guess)
        SteadySolver(self.p, extra_scalars=[amplitude_scalar(self.p, yc)]).solve("failed_bench_fixed_yc")
        self.states[yc] = self.c.get_state()
        return self.p.delta

    def march(self, ycs) -> List[float]:
        return [self.delta(y) for y in ycs]

    def ratio(self, yc: float) -> float:
        eps = self.delta(yc) / self.run.res.delta_bif - 1.0
        return float(abs(yc) / mt420(self.run.wnl.B, eps))


def leave_points(run: Run, tols=(0.01, 0.03)) -> dict:
    """eps (and Y_c, Delta) where |ratio - 1| first exceeds each tol: Brent in Y_c on fixed-Y_c solves."""
    from scipy.optimize import brentq

    out = {}
    fy = FixedYc(run)
    dev = np.abs(run.ratio - 1.0)
    for tol in tols:
        k = np.flatnonzero(dev > tol)
        if k.size == 0 or k[0] == 0:
            out[tol] = "inside" if k.size == 0 else "outside"
            continue
        lo, hi = abs(run.yc[k[0] - 1]), abs(run.yc[k[0]])
        fy.march(np.linspace(run.yc[0], lo, 6))                   # a path of states up to the bracket
        y = brentq(lambda v: abs(fy.ratio(v) - 1.0) - tol, lo, hi, xtol=1e-9)
        d = fy.delta(y)
        out[tol] = (d / run.res.delta_bif - 1.0, y, d)
    return out


def fold_by_fixed_yc(run: Run) -> tuple:
    """min_Yc Delta(Y_c) inside the continuation's fold bracket (bounded Brent)."""
    from scipy.optimize import minimize_scalar

    lo, hi = sorted(run.res.branches[0].folds[0]["Yc_bracket"])
    fy = FixedYc(run)
    fy.march(np.linspace(run.yc[0], lo, 12))
    r = minimize_scalar(fy.delta, bounds=(lo, hi), method="bounded", options={"xatol": 1e-8})
    return float(r.x), float(r.fun)


# --------------------------------------------------------------------------- output
def print_table(run: Run) -> None:
    w = run.wnl
    print(f"\n== {run.label}: {run.crs} CRs, L = {w.L:.6g}, f = {run.f:.6g}; B = {w.B:.6g} ({w.bifurcation}), "
          f"MT420 coefficient 2/(pi^2 |B|^1/2) = {mt420_coef(w.B):.6f}")
    print(f"   1D Delta_c = pi/k_c = {w.delta_c:.8f}; 2D Delta_bif = {run.res.delta_bif:.8f} "
          f"({run.res.delta_bif / w.delta_c - 1.0:+.2e}); {len(run.eps)} branch points, {run.seconds:.1f} s")
    print(f"   {'mode':>9s} {'eps':>11s} {'Delta':>11s} {'|Yc|_2D':>10s} {'|Yc|_MT420':>10s} {'ratio':>8s} "
          f"{'ratio(1D)':>9s} {'z_min':>7s}")
    zmin = run.res.branches[0].column("z_min")
    for i in range(len(run.eps)):
        print(f"   {run.modes[i]:>9s} {run.eps[i]:+11.4e} {run.delta[i]:11.7f} {abs(run.yc[i]):10.6f} "
              f"{run.mt[i]:10.6f} {run.ratio[i]:8.5f} {run.ratio_1d[i]:9.5f} {zmin[i]:7.3f}")
    for tol, v in run.leave.items():
        if isinstance(v, str):
            where = "on the whole traced branch" if v == "inside" else "nowhere (outside at the first point)"
            print(f"   ratio within {tol:.0%} {where}")
        else:
            e, y, d = v
            print(f"   ratio leaves {tol:.0%} at eps = {e:.4e} (Delta = {d:.6f}, |Yc| = {y:.5f})")


def figure(runs: List[Run], path: str, mesh: str = "") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fegran.figures.base import crs_label

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    for i, r in enumerate(runs):
        col = f"C{i}"
        lab = f"{crs_label(r.crs)}, f = {r.f:.5g} (B = {r.wnl.B:.3g})"
        sup = r.wnl.B > 0
        if r.label in ("f030", "fstar"):
            dd = np.linspace(r.res.delta_bif, max(r.delta.max(), r.res.delta_bif * 1.001), 300)
            ax.plot(dd, mt420_coef(r.wnl.B) * np.sqrt(dd / r.res.delta_bif - 1.0), "-", color=col, lw=1.2,
                    label=f"MT420, {lab}")
            ax.plot(r.delta, np.abs(r.yc), "s", mfc="none", ms=4, color=col, label="2D branch (P2 FE)")
            ax.plot([r.res.delta_bif], [0.0], "*", color=col, ms=9, clip_on=False)
        ok = np.isfinite(r.ratio) & (np.abs(r.eps) > 0)
        folds = [i for i, q in enumerate(r.res.branches[0].points) if q.fold]
        if folds:
            ok[folds[0]:] = False                 # the part before the first fold (where MT420 applies)
        bx.plot(np.abs(r.eps[ok]), r.ratio[ok], "o-" if sup else "v--", ms=3, lw=0.8, color=col,
                label=lab + ("" if sup else r", $\varepsilon<0$ (subcritical)"))
    ax.set_xlabel(r"aspect ratio $\Delta = L_y/L_x$")
    ax.set_ylabel(r"$|Y_c|$ (cmass), units of $L_y$")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(r"Fig. 3: $|Y_c| = \frac{2}{\pi^2 B^{1/2}}(\Delta/\Delta_{bif}-1)^{1/2}$ (MT420) and the 2D branch"
                 f"\nL = 12500, P2 {mesh}; star: discrete pitchfork $\\Delta_{{bif}}$", fontsize=9)
    bx.set_xscale("log")
    for tol, a in ((0.01, 0.25), (0.03, 0.12)):
        bx.axhspan(1.0 - tol, 1.0 + tol, color="0.5", alpha=a, lw=0)
    bx.axhline(1.0, color="k", lw=0.7)
    bx.set_xlabel(r"$|\varepsilon| = |\Delta/\Delta_{bif} - 1|$")
    bx.set_ylabel(r"$|Y_c|_{2D} / |Y_c|_{MT420}$")
    bx.set_ylim(0.8, 1.2)
    bx.grid(alpha=0.3, which="both")
    bx.legend(fontsize=7, loc="lower left")
    bx.set_title("ratio to MT420; bands: 1 % and 3 %", fontsize=9)
    fig.tight_layout()
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=24)
    ap.add_argument("--ny", type=int, default=8)
    ap.add_argument("--eps-max", type=float, default=0.1, help="trace the supercritical branches to this eps")
    ap.add_argument("--out", default="results/bench_wnl_vs_2d")
    args = ap.parse_args()
    from fegran.strip.stability import delta_c_crossings
    from fegran.wnl.coefficients import wnl_coefficients

    t0 = time.perf_counter()
    f_star = delta_c_crossings(L_PAPER, 1.28, method="chebyshev")[0]
    w_star = wnl_coefficients(L_PAPER, f_star)
    print(f"matched f* (Delta_c = 1.28, lower side) = {f_star:.7f}: B = {w_star.B:.5g} ({w_star.bifurcation}), "
          f"Delta_c = {w_star.delta_c:.6f}  [{time.perf_counter() - t0:.1f} s]")
    print(f"mesh: P2 {args.nx}x{args.ny}")
    step = 0.002 if args.eps_max > 0.03 else 6e-4
    runs = [run_point("f030", "grossman", 0.030, args.nx, args.ny, args.eps_max, step),
            run_point("fstar", "grossman", f_star, args.nx, args.ny, args.eps_max, step),
            run_point("jr0378", "jr", 0.0378, args.nx, args.ny, args.eps_max, step),
            # subcritical: amplitude steps only to Y_c = 0.004, so that arclength steps resolve the fold
            run_point("f034", "grossman", 0.034, args.nx, args.ny, 0.02, 0.002, eps_start=-0.01,
                      amplitude_steps=4)]
    for r in runs[:3]:
        r.leave = leave_points(r)
    sub = runs[3]
    for r in runs:
        print_table(r)
    br = sub.res.branches[0]
    print(f"\n== subcritical fold, f = 0.034 (B = {sub.wnl.B:.5g}): continuation status '{br.status}', "
          f"{len(br.folds)} fold(s)")
    for fo in br.folds:
        y_f, d_f = fold_by_fixed_yc(sub)
        db = sub.res.delta_bif
        print(f"   continuation (vertex of Delta(s)): Delta_fold = {fo['delta']:.7f} ({fo['kind']}), "
              f"Yc in [{fo['Yc_bracket'][0]:.5f}, {fo['Yc_bracket'][1]:.5f}]")
        print(f"   fixed Yc, min Delta(Yc):           Delta_fold = {d_f:.7f} at |Yc| = {y_f:.5f}")
        print(f"   Delta_bif = {db:.7f}, 1D Delta_c = {sub.wnl.delta_c:.7f}; fold depth Delta_bif - Delta_fold = "
              f"{db - d_f:.3e} (eps_fold = {d_f / db - 1.0:+.4e}); continuation - fixed-Yc = "
              f"{fo['delta'] - d_f:+.2e} ({(fo['delta'] - d_f) / (db - d_f):+.2%} of the depth)")
    png = figure(runs, os.path.join(args.out, f"wnl_vs_2d_P2_{args.nx}x{args.ny}.png"), f"{args.nx}x{args.ny}")
    print(f"\nPNG: {png}\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
