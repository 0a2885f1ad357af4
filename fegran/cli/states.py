"""``fegran states``: every steady state found at one (L, f, Delta), by deflated Newton.

Examples::

    fegran states --L 12500 --f 0.030 --delta 2 --nx 16 --ny 16 --json
    fegran states --f 0.030 --delta 3 --nx 16 --ny 18 --out results/states3
    mpirun -n 2 fegran states --f 0.030 --delta 2 --nx 16 --ny 16 --json

Starting guesses: the strip, and the strip plus ``A cos(j pi eta) Y(x)/F(Z)``
for ``j = 1 .. --j-max`` (default: the modes unstable on the strip plus one),
both signs of each ``--amplitudes``.  From each guess, deflated Newton solves
(Farrell, Birkisson & Funke; :mod:`fegran.continuation.deflation`) until one
fails; every state found, and its mirror image ``y -> Delta - y``, is deflated,
so the list has no duplicates and asymmetric states come in mirror pairs
(``mirror_of``).  See :mod:`fegran.continuation.states`.

``--json`` prints one object: ``states``, a list with, for each state,
``Yc, islands, positions, z_min, close_packed_area, n_unstable, stable,
mirror_of, found_from``; ``corner_island_only_stable`` (whether the stable
states are exactly one mirror pair of single corner islands); ``attempts``.
``--out DIR``: ``states.json`` and, per state, ``state_<i>.xdmf`` (z, n, T,
psi on the physical box) and ``state_<i>.vtu`` (``--no-vtk``: none).
Exit code 3 (one JSON object, ``converged: false``) if no guess converged.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def register(subparsers) -> None:
    p = subparsers.add_parser("states", help="all steady states at one (L, f, Delta) by deflated Newton",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(p)
    p.add_argument("--delta", type=float, required=True, help="aspect ratio Delta = L_y/L_x (> 0)")
    p.add_argument("--nx", type=int, default=16, help="cells across the box (x, graded toward x = 0)")
    p.add_argument("--ny", type=int, default=16, help="cells along the box (y)")
    p.add_argument("--degree", type=int, choices=[1, 2], default=1, help="Lagrange degree of z")
    p.add_argument("--beta", type=float, default=3.0, help="mesh grading toward x = 0 (0 = uniform)")
    p.add_argument("--j-max", type=int, default=None, help="highest lateral mode cos(j pi y/Delta) of the guesses")
    p.add_argument("--amplitudes", default="0.1,0.3", metavar="A1,A2,...",
                   help="|A| of the lateral-mode guesses, comma-separated (psi units; both signs)")
    p.add_argument("--max-per-guess", type=int, default=4, help="deflated solves from one guess")
    p.add_argument("--stability", choices=["quasistatic", "none"], default="quasistatic",
                   help="growth rates of every state (default quasistatic)")
    p.add_argument("--solver", choices=["lu", "gmres-gamg", "gmres-hypre"], default="lu",
                   help="linear-solver preset of the bordered Newton system")
    p.add_argument("--petsc-options", default="", metavar="STR",
                   help="extra PETSc options (prefix fegran_; a -fegran_snes_linesearch_type overrides the three "
                        "line searches the deflated solve tries)")
    p.add_argument("--out", default=None, metavar="DIR", help="write states.json and every state's fields here")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="with --out, also write each state as VTK (default on)")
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
    require_delta("delta", require_positive("delta", args.delta))
    check_box_mesh(args)
    if args.j_max is not None and not 0 <= args.j_max <= 64:
        raise ParameterError("j-max", args.j_max, "in [0, 64]")
    try:
        amps = [float(a) for a in str(args.amplitudes).split(",")]
    except ValueError:
        raise ParameterError("amplitudes", args.amplitudes, "comma-separated numbers in (0, 100]") from None
    for a in amps:
        if not (math.isfinite(a) and 0 < a <= 100):
            raise ParameterError("amplitudes", a, "in (0, 100]")
    if not 1 <= args.max_per_guess <= 100:
        raise ParameterError("max-per-guess", args.max_per_guess, "in [1, 100]")
    check_memory("steady", args.nx, args.ny, args.degree, insist=args.no_memory_check)
    check_out_dir("out", args.out)
    check_petsc_options(args.petsc_options)
    args.amplitude_list = amps
    return crs, L


def selection_verdict(states, delta: float, tol: float) -> dict:
    """Which states are stable, and whether they are exactly the corner-island mirror pair (the paper's claim)."""
    stable = [s for s in states if s.stable]
    corner = [s.index for s in stable if s.corner_island(delta, tol)]
    return {"stable_states": [s.index for s in stable], "corner_island_states": corner,
            "corner_island_only_stable": bool(stable) and len(corner) == len(stable),
            "unknown_stability": [s.index for s in states if s.stable is None]}


def _remove_state_files(out: Path, comm) -> list:
    """An earlier run's states.json and state_* files (rank 0; collective)."""
    from fegran.base.io import remove_vtk

    gone = []
    if comm.rank == 0:
        for f in sorted(out.glob("state_*.xdmf")) + sorted(out.glob("state_*.h5")) + [out / "states.json"]:
            if f.is_file():
                f.unlink()
                gone.append(f.name)
    gone = comm.bcast(gone, root=0)
    stems = sorted({Path(g).stem for g in gone if g.startswith("state_")})
    for s in stems:
        remove_vtk(out / s, comm)
    return gone


def run(args) -> int:
    crs, L = _validate(args)
    from mpi4py import MPI

    from fegran.base.errors import ConvergenceError
    from fegran.base.io import state_functions, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.cli.guard import lock_out
    from fegran.continuation.states import StateSearch
    from fegran.steady.problem import SteadyProblem

    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    problem = SteadyProblem(L, args.f, args.delta, crs=crs, nx=args.nx, ny=args.ny, degree=args.degree,
                            beta=args.beta)
    lock_out(args.out)
    removed = _remove_state_files(Path(args.out), comm) if args.out is not None else []
    search = StateSearch(problem, preset=args.solver, j_max=args.j_max, amplitudes=args.amplitude_list,
                         max_per_guess=args.max_per_guess,
                         stability=None if args.stability == "none" else args.stability)
    common = {"L": L, "L_paper": args.L, "f": args.f, "delta": args.delta, "crs": crs.name, "nx": args.nx,
              "ny": args.ny, "degree": args.degree, "ndofs": problem.ndofs, "ranks": comm.size,
              "delta_c_1d": search.delta_c_1d, "j_max": search.j_max}
    try:
        res = search.run()
    except ConvergenceError as e:
        out = dict(common, converged=False, error=str(e), residual_history=e.history, states=[],
                   attempts=search.attempts, seconds=time.perf_counter() - t0)
        if args.out is not None:
            out["files"] = {"summary": str(Path(args.out) / "states.json")}
            write_json_atomic(Path(args.out) / "states.json", out, comm=comm)
        emit(args, out, human=lambda r: f"not converged: {r['error']}")
        return 3
    tol = args.delta / args.ny                     # a cluster within one cell of a wall is a corner cluster
    out = dict(common, converged=True, n_states=len(res.states), states=[s.as_dict() for s in res.states],
               **selection_verdict(res.states, args.delta, tol), attempts=res.attempts,
               search_seconds=res.seconds, removed_previous=removed)
    if args.out is not None:
        d = Path(args.out)
        files = {"summary": str(d / "states.json")}
        for s, rec in zip(res.states, out["states"]):
            search.set_state(s)
            name = f"state_{s.index:02d}"
            fields = state_functions(problem)
            rec["file"] = str(write_state(d / f"{name}.xdmf", problem, functions=fields))
            if args.vtk:
                rec["vtk"] = str(write_vtk(d / name, problem, functions=fields))
        out["files"] = files
    out["seconds"] = time.perf_counter() - t0
    if args.out is not None:
        write_json_atomic(Path(args.out) / "states.json", out, comm=comm)
    emit(args, out, human=_human)
    return 0


def _human(r: dict) -> str:
    lines = [f"L = {r['L_paper']:g}, f = {r['f']:g}, Delta = {r['delta']:g} (P{r['degree']} {r['nx']}x{r['ny']}): "
             f"{r['n_states']} states, {r['seconds']:.1f} s"]
    for s in r["states"]:
        pos = ", ".join(f"{y:.3g}" for y in s["positions"]) or "strip"
        mir = "" if s["mirror_of"] is None else f"  mirror of {s['mirror_of']}"
        lines.append(f"  {s['index']:2d}: Yc = {s['Yc']:+.4f}  {s['islands']} cluster(s) at y = {pos}  "
                     f"z_min = {s['z_min']:.4g}  n_unstable = {s['n_unstable']}{mir}")
    lines.append(f"  stable: {r['stable_states']}; only the corner island stable: {r['corner_island_only_stable']}")
    return "\n".join(lines)
