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
``selection.json`` and ``selection.png`` into ``--out``.  The step is
:func:`fegran.api.selection`.
"""
from __future__ import annotations

import argparse

from fegran.cli import add_common, emit, parameters


def cmd_selection(args) -> int:
    from fegran.api import selection
    from fegran.api.runs import evolve_config
    from fegran.cli.guard import check_memory, check_out_dir, lock_out

    p = parameters(args)

    def before_writing():                # the deltas are checked: the memory of the largest box, the lock
        for d in args.deltas:
            cfg = evolve_config(p.replace(delta=d), nx=args.nx)
            check_memory("evolve", cfg.nx, cfg.ny, insist=False)
        check_out_dir("out", args.out)
        lock_out(args.out)
    r = selection(p, deltas=args.deltas, seeds=args.seeds, nx=args.nx, D=args.D, noise=args.noise, t_end=args.t_end,
                  dt_max=args.dt_max, steady_tol=args.steady_tol, model=args.model, tau=args.tau, upwind=args.upwind,
                  predict=args.predict, out=args.out, before_writing=before_writing)
    emit(args, r.as_dict(), human=lambda r: "\n".join(
        f"Delta = {q['delta']:g}: nucleated {q['n_nucleated']} (mean {q['mean']:.2f}), single cluster from "
        f"t = {q['t_single']}, corners {q['corner']}" for q in r["per_delta"]))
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
