"""``fegran continue``: continuation in Delta through the symmetry-breaking pitchfork.

Examples::

    fegran continue --L 12500 --f 0.030 --delta-start 0.7 --delta-stop 1.0 --json
    fegran continue --f 0.030 --delta-start 0.7 --delta-stop 3 --nx 48 --ny 32 --out results/cont
    mpirun -n 2 fegran continue --f 0.034 --delta-start 0.9 --delta-stop 1.3 --json

Steps: the strip state at ``--delta-start`` (Newton from the 1D shooting
profile); pseudo-arclength along the strip branch to ``--delta-stop`` with
the stability of every point; the pitchfork ``delta_bif`` (zero of the
lowest odd eigenvalue, Brent); from it the two mirror branches (``+Yc`` and
``-Yc``): amplitude steps (``Yc`` fixed, Delta solved for), then
pseudo-arclength to ``--delta-stop``, folds passed.  See
:mod:`fegran.continuation.driver` and :mod:`fegran.steady.stability`.

Output (``--out DIR``): ``branch.csv`` and ``branch.json`` (every point),
``branch.png`` (``Yc`` against Delta, ``z_min`` and the close-packed area),
``end_plus.xdmf`` / ``end_minus.xdmf`` (the last state of each branch) and the
same states as VTK, ``end_plus.vtu`` / ``end_minus.vtu`` (``.pvtu`` + one piece
per rank under MPI; ``--no-vtk``: none).
``--json`` prints one object: ``delta_bif`` (null if no pitchfork in the
window), ``delta_c_1d`` (``pi/k_c`` of the 1D stability problem) and
``branch``, a list of points with ``delta, Yc, z_min, stable, lam,
close_packed_area, branch, sign, ...``.  Exit code 3 if a branch stopped
because Newton failed down to the smallest step.  The step is :func:`fegran.api.continuation`.
"""
from __future__ import annotations

import argparse

from fegran.cli import add_common, emit, parameters

def register(subparsers) -> None:
    p = subparsers.add_parser("continue", help="continuation in Delta through the pitchfork (both mirror branches)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(p)
    p.add_argument("--delta-start", type=float, required=True, help="first Delta (strip state)")
    p.add_argument("--delta-stop", type=float, required=True, help="last Delta (> delta-start)")
    p.add_argument("--nx", type=int, default=48, help="cells across the box (x, graded toward x = 0)")
    p.add_argument("--ny", type=int, default=16, help="cells along the box (y)")
    p.add_argument("--degree", type=int, choices=[1, 2], default=1, help="Lagrange degree of z")
    p.add_argument("--beta", type=float, default=3.0, help="mesh grading toward x = 0 (0 = uniform)")
    p.add_argument("--branches", choices=["both", "minus", "none", "plus"], default="both",
                   help="broken branches to trace from the pitchfork (default both: +Yc and -Yc)")
    p.add_argument("--ds", type=float, default=0.05, help="first arclength step (relative state change)")
    p.add_argument("--ds-max", type=float, default=0.5, help="largest arclength step")
    p.add_argument("--max-delta-step", type=float, default=0.1, help="largest change of Delta per step")
    p.add_argument("--max-steps", type=int, default=500, help="steps per branch")
    p.add_argument("--yc-first", type=float, default=0.004, help="|Yc| of the first amplitude step")
    p.add_argument("--stability", choices=["quasistatic", "none"], default="quasistatic",
                   help="growth rates recorded at every point (default quasistatic)")
    p.add_argument("--wnl", action="store_true",
                   help="draw the weakly nonlinear curve (MT420) of fegran.wnl.coefficients in the PNG (supercritical only)")
    p.add_argument("--solver", choices=["lu", "gmres-gamg", "gmres-hypre"], default="lu",
                   help="linear-solver preset of the bordered Newton system")
    p.add_argument("--petsc-options", default="", metavar="STR", help="extra PETSc options")
    p.add_argument("--out", default=None, metavar="DIR", help="write the branch table, PNG and end states here")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="with --out, also write the end states as VTK (end_plus.vtu, ...; default on)")
    p.add_argument("--no-memory-check", action="store_true",
                   help="run even when the mesh needs more memory than the machine has (estimate)")
    p.set_defaults(func=run)


def run(args) -> int:
    from fegran.api import continuation
    from fegran.cli.guard import (check_box_mesh, check_memory, check_out_dir, check_petsc_options, lock_out,
                                  remove_previous)

    p = parameters(args, delta="delta_start")
    check_box_mesh(args)
    check_memory("continue", args.nx, args.ny, args.degree, insist=args.no_memory_check)
    check_out_dir("out", args.out)
    check_petsc_options(args.petsc_options)

    def before_writing():
        lock_out(args.out)                                 # a second run on this --out is refused
        return remove_previous(args.out, ["branch.csv", "branch.json", "branch.png", "end_plus.xdmf", "end_plus.h5",
                                          "end_minus.xdmf", "end_minus.h5"])   # nothing of an earlier run stays
    r = continuation(p, args.delta_stop, nx=args.nx, ny=args.ny, degree=args.degree, beta=args.beta,
                     branches=args.branches, ds=args.ds, ds_max=args.ds_max, max_delta_step=args.max_delta_step,
                     max_steps=args.max_steps, yc_first=args.yc_first, stability=args.stability, wnl=args.wnl,
                     solver=args.solver, out=args.out, vtk=args.vtk, before_writing=before_writing)
    emit(args, r.as_dict(), human=_human)
    return 3 if r.failed else 0


def _human(r: dict) -> str:
    lines = [f"L = {r['L_paper']:g}, f = {r['f']:g}: delta_bif = {r['delta_bif']} "
             f"(1D pi/k_c = {r['delta_c_1d']}), {len(r['branch'])} points, {r['seconds']:.1f} s"]
    for b in r["branches"]:
        lines.append(f"  branch {b['name']:>5s}: {b['n_points']} points, {b['status']}, folds {len(b['folds'])}")
    if "files" in r:
        lines.append("  wrote " + ", ".join(r["files"].values()))
    return "\n".join(lines)
