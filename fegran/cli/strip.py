"""``fegran strip``, ``fegran stability``, ``fegran stability-curve``: the 1D half of the study.

* ``strip``: the strip state Z(x) of (F20)-(F60) at ``(L, f)``, by shooting
  (default) or by finite elements (``--method fe``).
* ``stability``: the smallest eigenvalue of (F130)-(F150); ``k_c``,
  ``Delta_c = pi/k_c`` (null when the strip is stable).
* ``stability-curve``: the instability interval ``(f1, f2)`` and ``Delta_c(f)``
  at fixed L, with a PNG (the left curve of the paper's Fig. 1).

``--L`` is always the paper's L; with ``--crs jr`` it is converted to the JR
coefficient of the same physical box (reported as ``L_crs``).  All parameters
are validated before anything is computed or written.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def _mesh_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cells", type=int, default=200, help="cells of the graded 1D mesh (default 200)")
    p.add_argument("--degree", type=int, default=2, choices=[1, 2], help="Lagrange degree (default 2)")


def _check_cells(args) -> None:
    from fegran.base.errors import ParameterError

    if args.cells < 4:
        raise ParameterError("cells", args.cells, "an integer >= 4 (cells of the 1D mesh)")
    if args.cells > 200000:
        raise ParameterError("cells", args.cells, "<= 200000 (cells of the 1D mesh)")


def _head(args, crs, L) -> dict:
    return {"L": float(args.L), "L_crs": L, "crs": crs.name, "a": getattr(crs, "a", None)}


def cmd_strip(args) -> int:
    from fegran.strip.shooting import check_f, shoot

    crs, L = crs_and_L(args)
    check_f(L, args.f, crs)
    _check_cells(args)
    if args.method == "fe":
        from fegran.strip.fe import solve_strip_fe

        st = solve_strip_fe(L, args.f, crs, cells=args.cells, degree=args.degree)
        extra = {"cells": args.cells, "degree": args.degree, "newton_steps": st.newton_steps}
    else:
        st = shoot(L, args.f, crs)
        extra = {}
    out = _head(args, crs, L)
    out.update({k: v for k, v in st.as_dict().items() if k not in ("L", "crs")})
    out.update(extra)
    emit(args, out)
    return 0


def cmd_stability(args) -> int:
    from fegran.strip.stability import solve_stability
    from fegran.strip.shooting import check_f

    crs, L = crs_and_L(args)
    check_f(L, args.f, crs)
    _check_cells(args)
    r = solve_stability(L, args.f, crs, cells=args.cells, degree=args.degree)
    out = _head(args, crs, L)
    out.update({k: v for k, v in r.as_dict().items() if k not in ("L", "crs")})
    emit(args, out)
    return 0


def cmd_stability_curve(args) -> int:
    from fegran.base.errors import ParameterError

    crs, L = crs_and_L(args)
    _check_cells(args)
    if args.n < 2:
        raise ParameterError("n", args.n, "an integer >= 2 (points of f)")
    if args.n > 10000:
        raise ParameterError("n", args.n, "<= 10000 (points of f)")
    from fegran.cli.guard import check_out_dir, lock_out
    from fegran.base.jsonutil import write_json_atomic

    check_out_dir("out", args.out)
    # everything is validated: only now may the output directory be created
    lock_out(args.out)
    from fegran.figures.base import marginal_curve_png
    from fegran.base.jsonutil import write_json_atomic
    from fegran.strip.stability import marginal_curve

    mc = marginal_curve(L, crs, n=args.n, cells=args.cells, degree=args.degree)
    out_dir = Path(args.out)
    stem = f"marginal_curve_{crs.name}_L{args.L:g}"
    png = marginal_curve_png(mc, out_dir / f"{stem}.png", L_paper=float(args.L))
    out = _head(args, crs, L)
    out.update({k: v for k, v in mc.as_dict().items() if k not in ("L", "crs")})
    out["png"] = str(png)
    write_json_atomic(out_dir / f"{stem}.json", out)            # strict JSON, atomic
    emit(args, out, human=lambda d: (f"f1 = {d['f1']}, f2 = {d['f2']}  (L = {d['L']:g}, {d['crs']})\n"
                                     f"wrote {d['png']}"))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("strip", help="the 1D strip state Z(x) (F20)-(F60)",
                              description="The strip state at (L, f): z0 = Z(0), z1 = Z(1), int_Q = ∫Q dx, "
                                          "f_max(L).")
    add_common(p)
    p.add_argument("--method", choices=["shooting", "fe"], default="shooting",
                   help="shooting on z(0) (default) or dolfinx finite elements with Newton")
    _mesh_options(p)
    p.set_defaults(func=cmd_strip)

    p = subparsers.add_parser("stability", help="marginal stability (F130)-(F150) of the strip state",
                              description="Smallest eigenvalue sigma_min of -phi'' + L Q_Psi phi with the Robin "
                                          "condition (F150); k_c^2 = -sigma_min, Delta_c = pi/k_c.")
    add_common(p)
    _mesh_options(p)
    p.set_defaults(func=cmd_stability)

    p = subparsers.add_parser("stability-curve", help="instability interval (f1, f2) and Delta_c(f) with a PNG",
                              description="Marginal curve Delta_c(f) at fixed L (the paper's Fig. 1, left).")
    add_common(p, f=False)
    p.add_argument("--out", default="results", help="output directory for the PNG and JSON (default results)")
    p.add_argument("--n", type=int, default=40, help="points of f inside (f1, f2) (default 40)")
    _mesh_options(p)
    p.set_defaults(func=cmd_stability_curve)
