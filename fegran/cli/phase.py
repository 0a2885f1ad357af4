"""``fegran phase-diagram``: the (L, f) phase diagram of the strip state (``docs/phase.md``).

``fegran phase-diagram [--L-min 1e2 --L-max 1e6 --nL 30 --nf 24] [--crs grossman|jr] --out DIR --json``
prints, per L value of the log grid (both ends included; the paper's L),
``L``, ``f_max``, ``f1``, ``f2`` (null where the strip is stable at every f),
``supercritical`` and ``subcritical`` (lists of ``[f_lo, f_hi]``), and
``delta_c_contours`` ``{level: [[L, f_lo, f_hi], ...]}`` (``Delta_c < level``
between ``f_lo`` and ``f_hi``), the marked points (the paper's and the matched
f*) and the PNG.  Under ``mpirun -n N`` the L values are split over the ranks;
``DIR/cache/phase/`` holds one record per point and makes a rerun resume.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

from fegran.cli import add_common, emit

log = logging.getLogger("fegran.cli")


def _levels(text: str):
    from fegran.base.errors import ParameterError

    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ParameterError("delta-c", text, "comma-separated positive numbers, e.g. 1.28,2,3") from None


def register(sub) -> None:
    p = sub.add_parser("phase-diagram", help="regions infeasible/stable/super-/subcritical over (L, f) and Delta_c contours")
    add_common(p, L=False, f=False)
    p.add_argument("--L-min", type=float, default=1e2, help="smallest L (the paper's; default 1e2)")
    p.add_argument("--L-max", type=float, default=1e6, help="largest L (default 1e6)")
    p.add_argument("--nL", type=int, default=30, help="L values on a log grid, both ends included (default 30)")
    p.add_argument("--nf", type=int, default=24,
                   help="f samples per L: the scan of (0, f_max) and the B samples in (f1, f2) (default 24)")
    p.add_argument("--delta-c", default="1.28,2,3,5,8", help="Delta_c contour levels (default 1.28,2,3,5,8)")
    p.add_argument("--wnl-method", choices=["chebyshev", "ivp"], default="chebyshev",
                   help="route for B and the Delta_c roots (default chebyshev: the cheapest)")
    p.add_argument("--out", default="results", help="directory for the JSON, the PNG and the cache (default ./results)")
    p.add_argument("--no-png", action="store_true", help="skip the figure")
    p.set_defaults(func=run)


def run(args) -> int:
    from fegran.base.errors import ParameterError
    from fegran.base.jsonutil import write_json_atomic
    from fegran.cli.guard import check_out_dir, lock_out
    from fegran.constitutive.relations import A_GROSSMAN
    from fegran.wnl.phase import PhaseSettings, compute_diagram

    if args.crs != "grossman" and args.a is not None:
        raise ParameterError("a", args.a, "unset with --crs jr (a is the Grossman free-volume constant)")
    a = A_GROSSMAN if args.a is None else float(args.a)
    if not (0.0 <= a < 1.0):
        raise ParameterError("a", a, "in [0, 1)")
    s = PhaseSettings(crs=args.crs, a=a, L_min=args.L_min, L_max=args.L_max, nL=args.nL, nf=args.nf,
                      levels=_levels(args.delta_c), wnl_method=args.wnl_method)
    check_out_dir("out", args.out)          # everything is checked before the first computation
    lock_out(args.out)
    out = Path(args.out)
    d = compute_diagram(s, cache_dir=out / "cache" / "phase")
    if d is None:                           # ranks > 0: rank 0 writes and prints
        return 0
    res = d.as_dict()
    stem = f"phase_diagram_{s.crs}"
    res["png"] = None
    if not args.no_png:
        from fegran.figures.phase import phase_diagram_png

        res["png"] = str(phase_diagram_png(res, out / f"{stem}.png"))
    res["json"] = os.path.abspath(out / f"{stem}.json")
    write_json_atomic(out / f"{stem}.json", res)
    emit(args, res, human=lambda o: (
        f"phase diagram ({s.crs} CRs): {len(o['points'])} L values in [{s.L_min:g}, {s.L_max:g}], "
        f"{o['seconds']:.1f} s on {o['ranks']} rank(s), {o['cached']} point(s) from the cache\n"
        f"paper's point (L = {o['marked']['paper']['L']:g}, f = {o['marked']['paper']['f']}): "
        f"{o['marked']['paper']['region']}\n"
        + "".join(f"matched f* = {m['f']:.6g}: {m['region']}\n" for m in o["marked"]["f_star"])
        + f"JSON: {o['json']}\nfigure: {o['png']}"))
    return 0
