"""``fegran wnl`` and ``fegran wnl-curve``: the weakly nonlinear coefficients C, B (``docs/wnl.md``).

``fegran wnl --L 12500 --f 0.03 --json`` prints C, B, kc, delta_c,
bifurcation and yc_coefficient (= 2/(pi^2 B^(1/2)) when B > 0, else null) of
:func:`fegran.wnl.coefficients.wnl_coefficients`; ``--check`` adds the other route and the
derivation-free Fourier-Galerkin fit of C.

``fegran wnl-curve --L 12500 --out DIR --json`` prints B(f), C(f), Delta_c(f)
across the instability interval, the zeros of B, the super/subcritical
f-intervals, the matched f* (Delta_c(f*) = --delta-match, both sides) and the
path of the PNG (the paper's Fig. 1).
"""
from __future__ import annotations

import math
import logging
import os

from fegran.cli import add_common, crs_and_L, emit

log = logging.getLogger("fegran")


def register(sub) -> None:
    p = sub.add_parser("wnl", help="weakly nonlinear coefficients C, B at one (L, f)")
    add_common(p)
    p.add_argument("--method", choices=["ivp", "chebyshev"], default="ivp",
                   help="route (a): initial-value problems + quadrature (default); "
                        "route (b): Chebyshev collocation + discrete Fredholm adjoint")
    p.add_argument("--n-x", type=int, default=None, help="Chebyshev intervals of route (b) and the Galerkin check")
    p.add_argument("--check", action="store_true",
                   help="also run the other route and the Fourier-Galerkin branch fit of C")
    p.set_defaults(func=run_wnl)

    q = sub.add_parser("wnl-curve", help="B(f) and Delta_c(f) across the instability interval (paper's Fig. 1)")
    add_common(q, f=False)
    q.add_argument("--n", type=int, default=41, help="number of f samples (default 41)")
    q.add_argument("--out", default="results", help="directory for the PNG (default ./results)")
    q.add_argument("--method", choices=["ivp", "chebyshev"], default="chebyshev",
                   help="route for the samples (default chebyshev, fast); zeros and f* use the same route")
    q.add_argument("--n-x", type=int, default=None, help="Chebyshev intervals")
    q.add_argument("--delta-match", type=float, default=1.28,
                   help="Delta_c of the matched f* (docs/model.md; default 1.28)")
    q.add_argument("--f-mark", type=float, default=0.0378, help="f marked by a dash-dot line (default 0.0378)")
    q.add_argument("--no-png", action="store_true", help="skip the figure")
    q.set_defaults(func=run_curve)


def _nx(args) -> int:
    from fegran.base.errors import ParameterError
    from fegran.wnl.coefficients import N_X_DEFAULT

    n = N_X_DEFAULT if args.n_x is None else int(args.n_x)
    if n < 8:
        raise ParameterError("n-x", n, ">= 8")
    if n > 4096:
        raise ParameterError("n-x", n, "<= 4096")
    return n


def run_wnl(args) -> int:
    from fegran.wnl.coefficients import galerkin_check, wnl_coefficients

    crs, L = crs_and_L(args)
    n_x = _nx(args)
    r = wnl_coefficients(L, args.f, crs, method=args.method, n_x=n_x)
    out = r.as_dict()
    out["L_paper"] = float(args.L)
    if args.check:
        other = "chebyshev" if args.method == "ivp" else "ivp"
        r2 = wnl_coefficients(L, args.f, crs, method=other, n_x=n_x)
        g = galerkin_check(L, args.f, crs, n_modes=4, n_x=n_x)
        out["check"] = {f"C_{other}": r2.C, f"rel_diff_{other}": (r2.C - r.C) / abs(r.C),
                        "C_galerkin": g.C, "rel_diff_galerkin": (g.C - r.C) / abs(r.C),
                        "kc2_galerkin": g.kc2, "galerkin_modes": g.n_modes, "galerkin_n_x": g.n_x}
    emit(args, out, human=lambda d: (
        f"L = {d['L']:g} ({d['crs']}), f = {d['f']:g}: k_c = {d['kc']:.8g}, Delta_c = {d['delta_c']:.8g}\n"
        f"C = {d['C']:.10g}, B = {d['B']:.10g} -> {d['bifurcation']}"
        + (f", |Y_c| = {d['yc_coefficient']:.6g} (Delta/Delta_c - 1)^(1/2)" if d['yc_coefficient'] else "")
        + ("".join(f"\n  {k} = {v:.6g}" for k, v in d["check"].items()) if "check" in d else "")))
    return 0


def run_curve(args) -> int:
    from fegran.base.errors import ParameterError, require_positive
    from fegran.strip.stability import delta_c_crossings, instability_interval
    from fegran.wnl.coefficients import B_curve, wnl_coefficients

    crs, L = crs_and_L(args)
    n_x = _nx(args)
    if args.n < 3:
        raise ParameterError("n", args.n, ">= 3")
    if args.n > 10000:
        raise ParameterError("n", args.n, "<= 10000")
    if not (math.isfinite(args.delta_match) and args.delta_match > 0):
        raise ParameterError("delta-match", args.delta_match, "> 0 (finite)")
    if not math.isfinite(args.f_mark):
        raise ParameterError("f-mark", args.f_mark, "finite")
    from fegran.cli.guard import check_out_dir, lock_out

    if not args.no_png:
        check_out_dir("out", args.out)      # before the work, not after it
        lock_out(args.out)
    iv = instability_interval(L, crs, method="chebyshev", n_x=n_x)
    if iv is None:
        raise ParameterError("L", args.L, "large enough for an instability interval (the strip is stable at every f)")
    cur = B_curve(L, crs, n=args.n, method=args.method, n_x=n_x, interval=iv)
    stars = []
    # the one f* finder (as in ``fegran reproduce``), here on the collocation sigma_min
    f_star = delta_c_crossings(L, args.delta_match, crs, method="chebyshev", interval=iv, n_x=n_x)
    if not f_star:
        log.info("no matched f*: min Delta_c > %g", args.delta_match)
    for fs in f_star:
        r = wnl_coefficients(L, fs, crs, method=args.method, n_x=n_x)
        stars.append({"f": fs, "delta_c": r.delta_c, "C": r.C, "B": r.B, "bifurcation": r.bifurcation,
                      "yc_coefficient": r.yc_coefficient})
    png = None
    if not args.no_png:
        from fegran.figures.base import plot_wnl_curve

        name = f"wnl_curve_{crs.name}_L{args.L:g}.png"
        png = plot_wnl_curve(cur, os.path.join(args.out, name), f_mark=args.f_mark,
                             f_star=[s["f"] for s in stars], delta_star=args.delta_match,
                             title=f"L = {args.L:g}, {crs.name} CRs (scaled L = {L:.6g}); green: B > 0")
    d = cur.as_dict()
    out = {"L_paper": float(args.L), "L": L, "crs": crs.name, "method": cur.method,
           "instability_interval": list(iv), "f": d["f"], "B": d["B"], "C": d["C"], "kc": d["kc"],
           "delta_c": d["delta_c"], "zeros": cur.zeros,
           "supercritical": [list(t) for t in cur.supercritical],
           "subcritical": [list(t) for t in cur.subcritical],
           "f_star": stars,
           "f_star_supercritical": [s["f"] for s in stars if s["B"] > 0],
           "png": png, "seconds": cur.seconds}
    emit(args, out, human=lambda o: (
        f"L = {o['L']:g} ({o['crs']}): instability interval ({iv[0]:.6g}, {iv[1]:.6g})\n"
        f"zeros of B: {', '.join(f'{z:.6g}' for z in o['zeros']) or 'none'}\n"
        f"supercritical: {o['supercritical']}\nsubcritical: {o['subcritical']}\n"
        + "".join(f"f* = {s['f']:.6g}: B = {s['B']:.6g} ({s['bifurcation']})\n" for s in o["f_star"])
        + f"figure: {o['png']}"))
    return 0
