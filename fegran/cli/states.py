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
The step is :func:`fegran.api.states`.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from fegran.cli import add_common, emit, parameters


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


def _amplitudes(text: str) -> list:
    from fegran.base.errors import ParameterError

    try:
        return [float(a) for a in str(text).split(",")]
    except ValueError:
        raise ParameterError("amplitudes", text, "comma-separated numbers in (0, 100]") from None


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
    from mpi4py import MPI

    from fegran.api import states
    from fegran.base.errors import ConvergenceError
    from fegran.cli.guard import check_box_mesh, check_memory, check_out_dir, check_petsc_options, lock_out

    p = parameters(args, delta="delta")
    check_box_mesh(args)
    amps = _amplitudes(args.amplitudes)
    check_memory("steady", args.nx, args.ny, args.degree, insist=args.no_memory_check)
    check_out_dir("out", args.out)
    check_petsc_options(args.petsc_options)

    def before_writing():
        lock_out(args.out)
        return _remove_state_files(Path(args.out), MPI.COMM_WORLD) if args.out is not None else []
    try:
        r = states(p, nx=args.nx, ny=args.ny, degree=args.degree, beta=args.beta, j_max=args.j_max, amplitudes=amps,
                   max_per_guess=args.max_per_guess, stability=args.stability, solver=args.solver, out=args.out,
                   vtk=args.vtk, before_writing=before_writing)
    except ConvergenceError as e:
        emit(args, e.result.as_dict(), human=lambda r: f"not converged: {r['error']}")
        return 3
    emit(args, r.as_dict(), human=_human)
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
