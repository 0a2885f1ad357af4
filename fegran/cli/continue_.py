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
because Newton failed down to the smallest step.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit

_BRANCHES = {"both": (+1, -1), "plus": (+1,), "minus": (-1,), "none": ()}

#: branch-table columns (CSV): the BranchPoint fields that are numbers or short strings
CSV_COLUMNS = ["branch", "sign", "delta", "Yc", "lam", "z_min", "z_max", "close_packed_area", "close_packed_dofs",
               "mass_error", "stable", "n_unstable", "sigma_min", "clusters", "y_peak", "s", "dDelta_ds",
               "fold", "snes_iterations", "mode"]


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
    p.add_argument("--branches", choices=sorted(_BRANCHES), default="both",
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


def _validate(args):
    """Every input check before anything is built or written (ParameterError: exit code 2)."""
    from fegran.base.errors import ParameterError, require_positive
    from fegran.cli.guard import check_box_mesh, check_memory, check_out_dir, check_petsc_options, require_delta
    from fegran.strip.shooting import check_f

    crs, L = crs_and_L(args)
    check_f(L, args.f, crs)
    a = require_positive("delta-start", args.delta_start)
    b = require_positive("delta-stop", args.delta_stop)
    require_delta("delta-start", a)
    require_delta("delta-stop", b)
    if not b > a:
        raise ParameterError("delta-stop", b, f"> delta-start = {a:g}")
    check_box_mesh(args)
    for name in ("ds", "ds_max", "max_delta_step", "yc_first"):
        require_positive(name.replace("_", "-"), getattr(args, name))
    if args.ds > args.ds_max:
        raise ParameterError("ds", args.ds, f"<= ds-max = {args.ds_max:g}")
    if not 0 < args.yc_first < 0.5:
        raise ParameterError("yc-first", args.yc_first, "in (0, 0.5) (|Yc| <= 1/2 for any density)")
    if args.max_steps < 1:
        raise ParameterError("max-steps", args.max_steps, ">= 1")
    if args.max_steps > 100000:
        raise ParameterError("max-steps", args.max_steps, "<= 100000")
    check_memory("continue", args.nx, args.ny, args.degree, insist=args.no_memory_check)
    check_out_dir("out", args.out)
    check_petsc_options(args.petsc_options)
    return crs, L


def _row(p: dict) -> dict:
    r = {k: p.get(k) for k in CSV_COLUMNS if k in p}
    r["sigma_min"] = p["sigma"][0] if p.get("sigma") else None
    return r


def _write_csv(path: Path, rows, comm) -> None:
    import csv

    from fegran.base.atomic import atomic_path
    from fegran.base.jsonutil import jsonable

    with atomic_path(path, comm) as tmp:
        if comm.rank == 0:
            with open(tmp, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
                w.writeheader()
                for r in rows:
                    w.writerow({k: ("" if v is None else v) for k, v in jsonable(r).items()})


def run(args) -> int:
    crs, L = _validate(args)
    from mpi4py import MPI

    from fegran.continuation.driver import DeltaContinuation
    from fegran.base.io import remove_vtk, state_functions, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.steady.problem import SteadyProblem
    from fegran.strip.stability import solve_stability

    comm = MPI.COMM_WORLD
    from fegran.cli.guard import lock_out, remove_previous

    t0 = time.perf_counter()
    lock_out(args.out)                                 # a second run on this --out is refused
    remove_previous(args.out, ["branch.csv", "branch.json", "branch.png", "end_plus.xdmf", "end_plus.h5",
                               "end_minus.xdmf", "end_minus.h5"])   # nothing of an earlier run stays beside
    one_d = solve_stability(L, args.f, crs)            # the independent 1D reference, pi/k_c
    problem = SteadyProblem(L, args.f, args.delta_start, crs=crs, nx=args.nx, ny=args.ny, degree=args.degree,
                            beta=args.beta)
    driver = DeltaContinuation(problem, preset=args.solver, ds=args.ds, ds_max=args.ds_max,
                               max_delta_step=args.max_delta_step, max_steps=args.max_steps,
                               stability=None if args.stability == "none" else args.stability,
                               yc_first=args.yc_first)
    res = driver.run(args.delta_start, args.delta_stop, branches=_BRANCHES[args.branches])
    points = [p.as_dict() for p in res.all_points()]
    dc = one_d.delta_c
    out = {
        "L": L, "L_paper": args.L, "f": args.f, "crs": crs.name, "nx": args.nx, "ny": args.ny,
        "degree": args.degree, "ndofs": problem.ndofs, "ranks": comm.size,
        "delta_start": args.delta_start, "delta_stop": args.delta_stop,
        "delta_bif": res.delta_bif, "delta_c_1d": dc,
        "delta_bif_rel_error": (None if (res.delta_bif is None or dc is None) else res.delta_bif / dc - 1.0),
        "sigma_min_1d": one_d.sigma_min,
        "pitchfork": None if res.pitchfork is None else res.pitchfork.as_dict(),
        "branches": [{k: v for k, v in b.as_dict().items() if k != "points"} | {"n_points": len(b.points)}
                     for b in [res.strip] + res.branches],
        "branch": points,
    }
    failed = any(b.status == "step-size underflow" for b in [res.strip] + res.branches)
    if args.out is not None:
        d = Path(args.out)
        files = {"csv": str(d / "branch.csv"), "json": str(d / "branch.json"), "png": str(d / "branch.png")}
        _write_csv(d / "branch.csv", [_row(p) for p in points], comm)
        vtk = {}
        for b in res.branches:
            if b.end_state is not None:
                driver.set_state(b.end_state)
                name = "end_plus" if b.sign > 0 else "end_minus"
                fields = state_functions(problem)        # one state for both files
                files[name] = str(write_state(d / f"{name}.xdmf", problem, functions=fields))
                if args.vtk:
                    vtk[name] = files[name + "_vtk"] = str(write_vtk(d / name, problem, functions=fields))
        for name in ("end_plus", "end_minus"):
            if name not in vtk:
                remove_vtk(d / name, comm)                  # no VTK file of an earlier run beside this one
        out["vtk"] = vtk if args.vtk else None
        if comm.rank == 0:
            from fegran.figures.branch import branch_png

            coef = None
            if args.wnl and dc is not None:
                from fegran.wnl.coefficients import wnl_coefficients

                coef = wnl_coefficients(L, args.f, crs).yc_coefficient
            title = f"L = {args.L:g} ({crs.name}), f = {args.f:g}, P{args.degree} {args.nx}x{args.ny}"
            branch_png(res, d / "branch.png", delta_c_1d=dc, wnl_coefficient=coef, title=title)
        out["files"] = files
    out["seconds"] = time.perf_counter() - t0
    if args.out is not None:
        write_json_atomic(Path(args.out) / "branch.json", out, comm=comm)
    emit(args, out, human=_human)
    return 3 if failed else 0


def _human(r: dict) -> str:
    lines = [f"L = {r['L_paper']:g}, f = {r['f']:g}: delta_bif = {r['delta_bif']} "
             f"(1D pi/k_c = {r['delta_c_1d']}), {len(r['branch'])} points, {r['seconds']:.1f} s"]
    for b in r["branches"]:
        lines.append(f"  branch {b['name']:>5s}: {b['n_points']} points, {b['status']}, folds {len(b['folds'])}")
    if "files" in r:
        lines.append("  wrote " + ", ".join(r["files"].values()))
    return "\n".join(lines)
