"""``fegran selection``: how many clusters nucleate, and which state is selected (``docs/selection.md``).

Runs :class:`fegran.evolve.selection.SelectionStudy`: one time-dependent run
from the strip plus seeded noise for every ``--deltas`` x ``--seeds``, until
steady (``--t-end`` caps each run), into ``--out/delta<D>_seed<s>/`` (each
run resumable from its checkpoint, a finished run read back).  Reports per
Delta the nucleated count per seed (the maximum of the cluster count), the
time to a single cluster, the final corner and Yc, and -- with
``--predict`` -- the fastest admissible mode ``m pi/Delta`` of the
dispersion relation and the counts it predicts, beside ``Delta/Delta_c``.
Under ``mpirun -n N`` the runs are dealt out over the ranks.  Writes
``selection.json`` and ``selection.png`` into ``--out``.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def _study(args):
    from fegran.base.errors import ParameterError
    from fegran.cli.guard import require_delta, require_finite
    from fegran.evolve.selection import SelectionStudy

    crs, L = crs_and_L(args)
    deltas = [require_delta("deltas", d) for d in args.deltas]
    if args.seeds < 1 or args.seeds > 1000:
        raise ParameterError("seeds", args.seeds, "an integer in [1, 1000] (runs use seeds 0 .. N-1)")
    if args.nx < 2:
        raise ParameterError("nx", args.nx, "an integer >= 2")
    require_finite("D", args.D, 1e-6, 1e6, "in [1e-6, 1e6] (friction mobility)")
    if not (args.t_end > 0 and math.isfinite(args.t_end)):
        raise ParameterError("t-end", args.t_end, "> 0 (finite)")
    if args.model == "inertial":
        require_finite("tau", args.tau, 1e-6, 1e8, "in [1e-6, 1e8] (friction time, units of t_0)")
        require_finite("upwind", args.upwind, 0.0, 1.0, "in [0, 1] (1: upwind momentum flux, 0: central)")
    return SelectionStudy(L=L, f=args.f, deltas=deltas, seeds=list(range(args.seeds)), crs=crs, nx=args.nx, D=args.D,
                          noise=args.noise, t_end=args.t_end, dt_max=args.dt_max,
                          steady_tol=args.steady_tol, model=args.model, tau=args.tau, upwind=args.upwind).validate()


def cmd_selection(args) -> int:
    from mpi4py import MPI

    from fegran.cli.guard import check_memory, check_out_dir, lock_out
    from fegran.strip.stability import solve_stability

    study = _study(args)
    for d in study.deltas:
        cfg = study.config(d, 0)
        check_memory("evolve", cfg.nx, cfg.ny, insist=False)
    out = check_out_dir("out", args.out)
    study.check_cache(out)
    lock_out(out)
    res = study.run(out, comm=MPI.COMM_WORLD, progress=False)
    st = solve_stability(study.L, study.f, study.crs)
    res["delta_c"] = st.delta_c
    if args.predict:
        from fegran.evolve.selection import predictions

        res["predictions"] = predictions(study, st.delta_c) if st.delta_c else None
    if MPI.COMM_WORLD.rank == 0:
        from fegran.base.jsonutil import write_json_atomic
        from fegran.figures.selection import selection_png

        if st.delta_c:
            res["png"] = selection_png([res], out / "selection.png", st.delta_c, res.get("predictions"),
                                       title=f"L = {args.L:g}, f = {study.f:g} ({study.crs.name} CRs), "
                                             f"nx = {study.nx}, D = {study.D:g}, noise {study.noise:g}"
                                             + (f", inertial tau = {study.tau:g}" if study.model == "inertial" else ""))
        write_json_atomic(out / "selection.json", res)
    res["L_paper"] = float(args.L)
    emit(args, res, human=lambda r: "\n".join(
        f"Delta = {p['delta']:g}: nucleated {p['n_nucleated']} (mean {p['mean']:.2f}), single cluster from "
        f"t = {p['t_single']}, corners {p['corner']}" for p in r["per_delta"]))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("selection", help="cluster selection: nucleated count and final state over (Delta, seed)",
                              description=__doc__.split("\n\n")[1].replace("\n", " "),
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common(p)
    p.set_defaults(f=0.030)
    p.add_argument("--deltas", type=float, nargs="+", required=True, help="aspect ratios Delta")
    p.add_argument("--seeds", type=int, default=6, help="number of noise seeds (0 .. N-1) per Delta")
    p.add_argument("--nx", type=int, default=12, help="cells in x (ny = ceil(nx*Delta))")
    p.add_argument("--D", type=float, default=1.0, help="friction mobility D")
    p.add_argument("--noise", type=float, default=1e-2, help="RMS relative amplitude of the initial noise")
    p.add_argument("--t-end", type=float, default=1e6, help="time cap of each run (runs stop when steady)")
    p.add_argument("--dt-max", type=float, default=1e4, help="largest time step")
    p.add_argument("--steady-tol", type=float, default=1e-9, help="steady-state tolerance on the relative rate")
    p.add_argument("--model", choices=["friction", "inertial"], default="friction",
                   help="time-dependent model of every run (fegran evolve --model)")
    p.add_argument("--tau", type=float, default=1000.0, help="--model inertial: friction time eps = tau/t_0")
    p.add_argument("--upwind", type=float, default=1.0,
                   help="--model inertial: upwind share of the momentum-advection flux (1 upwind, 0 central)")
    p.add_argument("--predict", action=argparse.BooleanOptionalAction, default=True,
                   help="the fastest admissible mode of the dispersion relation (fegran.evolve.dispersion)")
    p.add_argument("--out", default="results/selection", help="output directory (one subfolder per run)")
    p.set_defaults(func=cmd_selection)
