"""``fegran steady``: one 2D steady state (F20)-(F60) by bordered Newton (PETSc SNES).

Examples::

    fegran steady --L 12500 --f 0.030 --delta 0.7 --json
    fegran steady --f 0.030 --delta 1.0 --perturb 8 --out results/steady --json
    mpirun -n 2 fegran steady --f 0.030 --delta 1.2 --nx 128 --ny 64 --solver gmres-hypre --json
    fegran steady --delta 1.2 --petsc-options "-fegran_ksp_type gmres -fegran_pc_type fieldsplit ..."

Without ``--perturb`` Newton starts from the strip state Z(x) (shooting);
``--perturb A`` adds ``A cos(pi eta) Y(x)/F(Z)``, the critical lateral mode
in the paper's normalisation ``psi = Psi + A Y cos(k y)``, ``Y(0) = 1``.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def register(subparsers) -> None:
    p = subparsers.add_parser("steady", help="2D steady state in the box [0,1] x [0,Delta]",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common(p)
    p.add_argument("--delta", type=float, required=True, help="aspect ratio Delta = L_y/L_x (> 0)")
    p.add_argument("--nx", type=int, default=64, help="cells across the box (x, graded toward x = 0)")
    p.add_argument("--ny", type=int, default=32, help="cells along the box (y)")
    p.add_argument("--degree", type=int, choices=[1, 2], default=1, help="Lagrange degree of z")
    p.add_argument("--beta", type=float, default=3.0, help="mesh grading toward x = 0 (0 = uniform)")
    p.add_argument("--mesh", default=None, metavar="FILE.xdmf",
                   help="mesh of the reference square (meshes/msh2xdmf.py output) instead of --nx/--ny/--beta")
    p.add_argument("--perturb", type=float, default=0.0,
                   help="amplitude A of the critical mode added to the strip start (default 0: strip)")
    p.add_argument("--solver", choices=["lu", "gmres-gamg", "gmres-hypre"], default="lu",
                   help="linear-solver preset for the bordered Newton system (PETSc options win)")
    p.add_argument("--multiplier", choices=["border", "real"], default="border",
                   help="lam as a hand-bordered scalar (default; every stack) or as a real-space unknown "
                        "assembled by dolfinx (dolfinx >= 0.9 with scifem)")
    p.add_argument("--petsc-options", default="", metavar="STR",
                   help='extra PETSc options, e.g. "-fegran_snes_monitor -fegran_ksp_type gmres"')
    p.add_argument("--max-it", type=int, default=None, help="SNES iteration limit (default 50)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write steady.xdmf (z, n, T, psi on the physical box), steady.vtu and steady.json here")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="with --out, also write the fields as VTK for pyvista/ParaView: steady.vtu, or steady.pvtu "
                        "+ one piece per rank under MPI (default on; --no-vtk: XDMF only)")
    p.add_argument("--no-memory-check", action="store_true",
                   help="run even when the mesh needs more memory than the machine has (estimate)")
    p.set_defaults(func=run)


def _validate(args):
    """All input checks, before anything is built or written (exit code 2 via ParameterError)."""
    from fegran.base.errors import ParameterError, require_positive
    from fegran.cli.guard import (check_box_mesh, check_memory, check_mesh_file, check_out_dir, check_petsc_options,
                                  require_delta)
    from fegran.steady.systems import check_multiplier
    from fegran.strip.shooting import check_f

    crs, L = crs_and_L(args)
    check_f(L, args.f, crs)
    require_positive("delta", args.delta)
    require_delta("delta", args.delta)
    check_box_mesh(args)
    if not math.isfinite(args.perturb):
        raise ParameterError("perturb", args.perturb, "finite")
    check_multiplier(args.multiplier)
    if args.max_it is not None and args.max_it < 1:
        raise ParameterError("max-it", args.max_it, ">= 1")
    if args.max_it is not None and args.max_it > 100000:
        raise ParameterError("max-it", args.max_it, "<= 100000")
    if args.mesh is not None:
        check_mesh_file(args.mesh)
    else:
        check_memory("steady", args.nx, args.ny, args.degree, insist=args.no_memory_check)
    check_out_dir("out", args.out)
    check_petsc_options(args.petsc_options)
    return crs, L


def run(args) -> int:
    crs, L = _validate(args)
    from mpi4py import MPI

    from fegran.base.errors import ConvergenceError
    from fegran.cli.guard import lock_out, read_mesh_checked, remove_previous
    from fegran.base.io import remove_vtk, state_functions, vtk_path, write_state, write_vtk
    from fegran.base.jsonutil import write_json_atomic
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver

    t0 = time.perf_counter()
    mesh = read_mesh_checked(args.mesh, MPI.COMM_WORLD) if args.mesh else None
    problem = SteadyProblem(L, args.f, args.delta, crs=crs, nx=args.nx, ny=args.ny, degree=args.degree,
                            beta=args.beta, mesh=mesh)
    problem.initial_guess(perturb=args.perturb)     # may raise ParameterError (A too large): nothing written yet
    lock_out(args.out)                              # a second run on this --out is refused
    stale = remove_previous(args.out, _RESULT_FILES)     # no file of an earlier run may sit beside this run's
    if args.out is not None:
        remove_vtk(Path(args.out) / "steady", MPI.COMM_WORLD)    # ... nor its VTK files (.vtu, .pvtu, pieces)
    options = {} if args.max_it is None else {"snes_max_it": args.max_it}
    solver = SteadySolver(problem, preset=args.solver, options=options, failure_dir=args.out,
                          multiplier=args.multiplier)
    common = dict(crs=crs.name, L_paper=args.L, perturb=args.perturb, solver=args.solver, multiplier=args.multiplier,
                  ksp_type=solver.ksp_type, pc_type=solver.pc_type, snes_type=solver.snes.getType(),
                  ranks=MPI.COMM_WORLD.size)
    try:
        res = solver.solve()
    except ConvergenceError as e:
        # The contract: one JSON object even on failure, flagged converged = false; the
        # diagnostics are those of the last finite iterate (saved to e.path), exit code 3.
        out = problem.diagnostics()
        out.update(common, converged=False, error=str(e), residual_history=e.history, failed_iterate=e.path,
                   snes_iterations=solver.snes.getIterationNumber(), seconds_total=time.perf_counter() - t0)
        if args.out is not None:           # the directory describes this (failed) run, nothing else
            out["files"] = {"failed_iterate": e.path, "summary": str(Path(args.out) / "steady.json")}
            out["removed_previous"] = stale
            write_json_atomic(Path(args.out) / "steady.json", out, comm=MPI.COMM_WORLD)
        emit(args, out, human=lambda r: f"not converged: {r['error']}")
        return 3
    out = problem.diagnostics()
    out.update(res.as_dict())
    out.update(common, seconds_total=time.perf_counter() - t0,
               strip={"lam": problem.strip.lam, "z0": problem.strip.z0, "z1": problem.strip.z1})
    if args.out is not None:
        d = Path(args.out)
        out["files"] = {"fields": str(d / "steady.xdmf"), "summary": str(d / "steady.json")}
        out["vtk"] = str(vtk_path(d / "steady", MPI.COMM_WORLD)) if args.vtk else None
        if args.vtk:
            out["files"]["vtk"] = out["vtk"]
        fields = state_functions(problem)                # one state for both files
        write_state(d / "steady.xdmf", problem, functions=fields)
        if args.vtk:
            write_vtk(d / "steady", problem, functions=fields)
        write_json_atomic(d / "steady.json", out, comm=MPI.COMM_WORLD)
    emit(args, out, human=_human)
    return 0


#: files a previous ``steady`` run may have left in --out
_RESULT_FILES = ("steady.json", "steady.xdmf", "steady.h5", "failed_iterate.xdmf", "failed_iterate.h5")


def _human(r: dict) -> str:
    return (f"Delta = {r['delta']:g}, L = {r['L']:g}, f = {r['f']:g} ({r['ndofs']} dofs, P{r['degree']}): "
            f"Yc = {r['Yc']:.6g}, lam = {r['lam']:.10g}, z in [{r['z_min']:.6g}, {r['z_max']:.6g}], "
            f"close-packed area {r['close_packed_area']:.3g}, mass error {r['mass_error']:.1e}, "
            f"{r['snes_iterations']} SNES iterations, {r['seconds']:.2f} s")
