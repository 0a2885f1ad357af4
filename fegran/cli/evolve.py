"""``fegran evolve``: time-dependent hydrodynamics (the paper's Figs. 2-4), friction-dominated or inertial.

Runs the theta scheme (``--model friction``, the default: momentum without inertia;
``--model inertial --tau EPS``: density, mass flux and temperature) of :mod:`fegran.evolve` from the strip (or uniform)
density plus seeded noise, to ``--t-end`` or until the density's relative
rate of change ``||nt^{k+1} - nt^k||_2/(dt ||nt^{k+1}||_2)`` stays below
``--steady-tol`` for three consecutive steps (``--until-steady``; the inertial
model also needs the same rate of ``p + q`` and the rate of the inertial force
``eps ||j^{k+1} - j^k||/(dt ||nt||)`` below it, docs/evolve.md section 9).  Writes into
``--out``: ``series.csv``/``series.json`` (t, dt, Yc, n_clusters, z_min, mass,
rate per step), ``density.xdmf`` (snapshots of n/n_c and T), ``density.pvd``
(the same snapshots as a VTK time series, pieces in ``vtk/``), PNGs of the
snapshots, ``clusters.png`` (cluster count, Yc, z_min against t),
``checkpoint/`` and ``result.json``.  ``--resume`` continues the run found in
``--out``.  Parameters are validated before anything is written (exit 2).  The step is
:func:`fegran.api.evolve`.
"""
from __future__ import annotations

import argparse

from fegran.cli import add_common, emit, parameters


def cmd_evolve(args) -> int:
    from fegran.api import evolve
    from fegran.api.runs import RUN_FILES, evolve_config
    from fegran.base.errors import ConvergenceError, ParameterError
    from fegran.cli.guard import check_memory, check_out_dir, lock_out, remove_previous

    p = parameters(args, delta="delta")
    opts = dict(nx=args.nx, ny=args.ny, beta=args.beta, theta=args.theta, D=args.D, model=args.model, tau=args.tau,
                upwind=args.upwind, init=args.init, noise=args.noise, seed=args.seed, init_mode=args.init_mode,
                init_amplitude=args.init_amplitude, dt0=args.dt0, dt_max=args.dt_max, rtol=args.rtol,
                fixed_dt=args.fixed_dt)
    cfg = evolve_config(p, **opts)
    check_memory("evolve", cfg.nx, cfg.ny, insist=args.no_memory_check)
    out = check_out_dir("out", args.out)
    if not args.resume and (out / "checkpoint" / "state.json").exists():
        raise ParameterError("out", str(out), "a directory without a previous run (or give --resume)")
    if args.resume and not (out / "checkpoint" / "state.json").exists():
        raise ParameterError("resume", str(out), f"given with an --out that holds a checkpoint "
                             f"({out / 'checkpoint' / 'state.json'} does not exist; "
                             "run without --resume to start afresh)")

    def before_writing():
        lock_out(out)                    # a second run on this --out is refused
        if not args.resume:              # a fresh run: no file of an earlier run stays beside this one's
            old = [str(q.relative_to(out)) for pat in ("png/density_*.png", "snapshots/snap_*.npz")
                   for q in sorted(out.glob(pat))]
            return remove_previous(out, [*RUN_FILES, *old])
    try:
        r = evolve(p, t_end=args.t_end, until_steady=args.until_steady, steady_tol=args.steady_tol, t_max=args.t_max,
                   out=out, resume=args.resume, checkpoint_every=args.checkpoint_every,
                   snapshot_every=args.snapshot_every, png=getattr(args, "png", True), vtk=args.vtk,
                   progress=not args.no_progress, before_writing=before_writing, **opts)
    except ConvergenceError as e:
        # one JSON object with the failure (exit 3); the checkpoint holds the last accepted state
        emit(args, e.result.as_dict(), human=lambda r: f"not converged: {r['error']}")
        return 3
    emit(args, r.as_dict(), human=lambda r: (f"t = {r['t_end']:.6g} after {r['steps']} steps ({r['rejected']} "
                                             f"rejected), steady: {r['steady']}\n"
                                             f"Yc = {r['Yc_final']:+.5f}, clusters = {r['n_clusters_final']}, "
                                             f"z_min = {r['z_min_final']:.5g}, mass drift = {r['mass_drift']:.2e}\n"
                                             f"{r['steps_per_second']:.2f} steps/s, wall {r['wall_time']:.1f} s; "
                                             f"series in {r['series']}"))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("evolve", help="time-dependent hydrodynamics: bifurcation and coarsening",
                              description=__doc__.split("\n\n")[1].replace("\n", " "),
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_common(p)
    p.add_argument("--delta", type=float, required=True, help="aspect ratio Delta = L_y/L_x")
    stop = p.add_mutually_exclusive_group(required=True)
    stop.add_argument("--t-end", type=float, default=None, help="final time (heat-diffusion units)")
    stop.add_argument("--until-steady", action="store_true",
                      help="stop when ||dnt||/(dt ||nt||) < --steady-tol for 3 consecutive steps")
    p.add_argument("--steady-tol", type=float, default=1e-7, help="steady-state tolerance on the relative rate")
    p.add_argument("--t-max", type=float, default=1e6, help="time cap for --until-steady")
    p.add_argument("--nx", type=int, default=24, help="cells in x (graded toward x = 0)")
    p.add_argument("--ny", type=int, default=None, help="cells in y (default ceil(nx*delta))")
    p.add_argument("--beta", type=float, default=3.0, help="x-grading of the mesh")
    p.add_argument("--theta", type=float, default=1.0, help="theta of the scheme: 1 backward Euler, 0.5 Crank-Nicolson")
    p.add_argument("--D", type=float, default=1.0, help="friction mobility D (steady states do not depend on it)")
    p.add_argument("--model", choices=["friction", "inertial"], default="friction",
                   help="friction: momentum without inertia, v = -D grad p/n; inertial: the paper's equations, "
                        "eps (dv/dt + v.grad v) = -D grad p/n - v with eps = --tau (docs/evolve.md)")
    p.add_argument("--tau", type=float, default=1000.0,
                   help="--model inertial: friction time eps = tau/t_0 (tau -> 0 at fixed D is the friction model)")
    p.add_argument("--upwind", type=float, default=1.0,
                   help="--model inertial: upwind share of the momentum-advection flux (1 upwind, 0 central)")
    p.add_argument("--init", choices=["strip", "uniform"], default="strip", help="initial density before noise")
    p.add_argument("--noise", type=float, default=1e-2, help="RMS relative amplitude of the initial noise")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--init-mode", type=int, default=None, metavar="M",
                   help="instead of noise: the strip plus its lateral eigenmode cos(M pi y/Delta) "
                        "(fegran dispersion on this x-mesh); the JSON gets the mode's fitted rate")
    p.add_argument("--init-amplitude", type=float, default=1e-3,
                   help="with --init-mode: the mode's largest relative density perturbation")
    p.add_argument("--dt0", type=float, default=1e-4, help="first time step")
    p.add_argument("--dt-max", type=float, default=1000.0, help="largest time step")
    p.add_argument("--rtol", type=float, default=1e-3, help="local-error tolerance of the step control")
    p.add_argument("--fixed-dt", action="store_true", help="constant dt = --dt0 (no step control)")
    p.add_argument("--out", default="results/evolve", help="output directory")
    p.add_argument("--resume", action="store_true", help="continue the run whose checkpoint is in --out")
    p.add_argument("--checkpoint-every", type=int, default=50, help="checkpoint every N accepted steps (0: end only)")
    p.add_argument("--snapshot-every", type=int, default=50, help="XDMF/PNG snapshot every N steps (0: first/last)")
    p.add_argument("--no-png", dest="png", action="store_false", default=argparse.SUPPRESS,
                   help="no PNG snapshots (default: PNGs are written)")
    p.add_argument("--no-memory-check", action="store_true",
                   help="run even when the mesh needs more memory than the machine has (estimate)")
    p.add_argument("--vtk", action=argparse.BooleanOptionalAction, default=True,
                   help="also write the snapshots as a VTK time series density.pvd (pieces in vtk/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_evolve)
