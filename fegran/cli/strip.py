"""``fegran strip``, ``fegran stability``, ``fegran stability-curve``: the 1D half of the study.

* ``strip``: the strip state Z(x) of (F20)-(F60) at ``(L, f)``, by shooting
  (default) or by finite elements (``--method fe``).
* ``stability``: the smallest eigenvalue of (F130)-(F150); ``k_c``,
  ``Delta_c = pi/k_c`` (null when the strip is stable).
* ``stability-curve``: the instability interval ``(f1, f2)`` and ``Delta_c(f)``
  at fixed L, with a PNG (the left curve of the paper's Fig. 1).

``--L`` is always the paper's L; with ``--crs jr`` it is converted to the JR
coefficient of the same physical box (reported as ``L_crs``).  All parameters
are validated before anything is computed or written.  The steps are
:func:`fegran.api.strip`, :func:`fegran.api.stability`, :func:`fegran.api.stability_curve`.
"""
from __future__ import annotations

import argparse

from fegran.cli import add_common, emit, parameters


def _mesh_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cells", type=int, default=200, help="cells of the graded 1D mesh (default 200)")
    p.add_argument("--degree", type=int, default=2, choices=[1, 2], help="Lagrange degree (default 2)")


def cmd_strip(args) -> int:
    from fegran.api import strip

    emit(args, strip(parameters(args), method=args.method, cells=args.cells, degree=args.degree).as_dict())
    return 0


def cmd_stability(args) -> int:
    from fegran.api import stability

    emit(args, stability(parameters(args), cells=args.cells, degree=args.degree).as_dict())
    return 0


def cmd_stability_curve(args) -> int:
    from fegran.api import stability_curve
    from fegran.cli.guard import check_out_dir, lock_out

    p = parameters(args, f=False)
    check_out_dir("out", args.out)
    r = stability_curve(p, n=args.n, cells=args.cells, degree=args.degree, out=args.out,
                        before_writing=lambda: lock_out(args.out))
    emit(args, r.as_dict(), human=lambda d: (f"f1 = {d['f1']}, f2 = {d['f2']}  (L = {d['L']:g}, {d['crs']})\n"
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
