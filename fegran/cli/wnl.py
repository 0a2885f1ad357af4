"""``fegran wnl`` and ``fegran wnl-curve``: the weakly nonlinear coefficients C, B (``docs/wnl.md``).

``fegran wnl --L 12500 --f 0.03 --json`` prints C, B, kc, delta_c,
bifurcation and yc_coefficient (= 2/(pi^2 B^(1/2)) when B > 0, else null) of
:func:`fegran.wnl.coefficients.wnl_coefficients`; ``--check`` adds the other route and the
derivation-free Fourier-Galerkin fit of C.

``fegran wnl-curve --L 12500 --out DIR --json`` prints B(f), C(f), Delta_c(f)
across the instability interval, the zeros of B, the super/subcritical
f-intervals, the matched f* (Delta_c(f*) = --delta-match, both sides) and the
path of the PNG (the paper's Fig. 1).  The steps are :func:`fegran.api.wnl` and
:func:`fegran.api.wnl_curve`.
"""
from __future__ import annotations

from fegran.cli import add_common, emit, parameters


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


def run_wnl(args) -> int:
    from fegran.api import wnl

    out = wnl(parameters(args), method=args.method, n_x=args.n_x, check=args.check).as_dict()
    emit(args, out, human=lambda d: (
        f"L = {d['L']:g} ({d['crs']}), f = {d['f']:g}: k_c = {d['kc']:.8g}, Delta_c = {d['delta_c']:.8g}\n"
        f"C = {d['C']:.10g}, B = {d['B']:.10g} -> {d['bifurcation']}"
        + (f", |Y_c| = {d['yc_coefficient']:.6g} (Delta/Delta_c - 1)^(1/2)" if d['yc_coefficient'] else "")
        + ("".join(f"\n  {k} = {v:.6g}" for k, v in d["check"].items()) if "check" in d else "")))
    return 0


def run_curve(args) -> int:
    from fegran.api import wnl_curve
    from fegran.cli.guard import check_out_dir, lock_out

    p = parameters(args, f=False)
    if not args.no_png:
        check_out_dir("out", args.out)      # before the work, not after it
    r = wnl_curve(p, n=args.n, method=args.method, n_x=args.n_x, delta_match=args.delta_match, f_mark=args.f_mark,
                  out=args.out, png=not args.no_png, before_writing=lambda: lock_out(args.out))
    iv = r["instability_interval"]
    emit(args, r.as_dict(), human=lambda o: (
        f"L = {o['L']:g} ({o['crs']}): instability interval ({iv[0]:.6g}, {iv[1]:.6g})\n"
        f"zeros of B: {', '.join(f'{z:.6g}' for z in o['zeros']) or 'none'}\n"
        f"supercritical: {o['supercritical']}\nsubcritical: {o['subcritical']}\n"
        + "".join(f"f* = {s['f']:.6g}: B = {s['B']:.6g} ({s['bifurcation']})\n" for s in o["f_star"])
        + f"figure: {o['png']}"))
    return 0
