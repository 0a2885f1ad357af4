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
``--out``.  Parameters are validated before anything is written (exit 2).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from fegran.cli import add_common, crs_and_L, emit


def _config(args):
    """The validated :class:`fegran.evolve.config.EvolveConfig` of the arguments (raises ParameterError)."""
    from fegran.base.errors import ParameterError, require_positive
    from fegran.cli.guard import require_delta, require_finite
    from fegran.evolve import EvolveConfig

    crs, L = crs_and_L(args)
    delta = require_delta("delta", require_positive("delta", args.delta))
    # beyond these the run does not end in practice (dt is driven to dt_min): refused, not a silent hang
    require_finite("D", require_positive("D", args.D), 0.0, 1e6, "in (0, 1e6] (friction mobility)")
    require_finite("rtol", args.rtol, 1e-8, 1.0, "in [1e-8, 1] (local-error tolerance)")
    if args.model == "inertial":
        require_finite("tau", args.tau, 1e-6, 1e8, "in [1e-6, 1e8] (friction time, units of t_0)")
        require_finite("upwind", args.upwind, 0.0, 1.0, "in [0, 1] (1: upwind momentum flux, 0: central)")
    for name in ("nx", "ny"):
        v = getattr(args, name)
        if v is not None and v < 2:
            raise ParameterError(name, v, "an integer >= 2")
    cfg = EvolveConfig(L=L, f=args.f, delta=delta, crs=crs, nx=args.nx, ny=args.ny, beta=args.beta,
                       theta=args.theta, D=args.D, init=args.init, noise=args.noise, seed=args.seed,
                       dt0=args.dt0, dt_max=args.dt_max, rtol=args.rtol, adaptive=not args.fixed_dt,
                       init_mode=args.init_mode, init_amplitude=args.init_amplitude, model=args.model,
                       tau=args.tau, upwind=args.upwind)
    return cfg.validate()


def _check_run_options(args, cfg) -> None:
    from fegran.base.errors import ParameterError
    from fegran.cli.guard import check_memory, check_out_dir

    if args.t_end is not None and not (args.t_end > 0 and math.isfinite(args.t_end)):
        raise ParameterError("t-end", args.t_end, "> 0 (finite)")
    if not (args.steady_tol > 0 and math.isfinite(args.steady_tol)):
        raise ParameterError("steady-tol", args.steady_tol, "> 0 (finite)")
    if not (args.t_max > 0 and math.isfinite(args.t_max)):
        raise ParameterError("t-max", args.t_max, "> 0 (finite)")
    if not (0 <= args.seed < 2**32):
        raise ParameterError("seed", args.seed, "an integer in [0, 2^32 - 1]")
    for name in ("checkpoint_every", "snapshot_every"):
        if getattr(args, name) < 0:
            raise ParameterError(name.replace("_", "-"), getattr(args, name), ">= 0 (0: never)")
    check_memory("evolve", cfg.nx, cfg.ny, insist=args.no_memory_check)
    out = check_out_dir("out", args.out)
    if not args.resume and (out / "checkpoint" / "state.json").exists():
        raise ParameterError("out", str(out), "a directory without a previous run (or give --resume)")
    if args.resume and not (out / "checkpoint" / "state.json").exists():
        raise ParameterError("resume", str(out), f"given with an --out that holds a checkpoint "
                             f"({out / 'checkpoint' / 'state.json'} does not exist; "
                             "run without --resume to start afresh)")


def cmd_evolve(args) -> int:
    cfg = _config(args)
    _check_run_options(args, cfg)
    # everything is validated: only now may files be written
    from mpi4py import MPI

    from fegran.base.errors import ConvergenceError, Interrupted
    from fegran.evolve import Evolution, Runner, validate_checkpoint
    from fegran.cli.guard import lock_out, remove_previous

    out = Path(args.out)
    if args.resume:                  # the whole checkpoint is checked before anything is built
        validate_checkpoint(out / "checkpoint", cfg, MPI.COMM_WORLD.size)
    evo = Evolution(cfg, MPI.COMM_WORLD)
    on_snapshot = None
    if getattr(args, "png", True):      # (--no-png has no default in the namespace: see register)
        from fegran.figures.evolution import snapshot_title
        from fegran.figures.fields import density_png

        def on_snapshot(runner, rec):
            return density_png(runner.evo, out / "png" / f"density_{rec['index']:05d}.png",
                               snapshot_title(runner.evo, rec["t"], Yc=rec["Yc"], n_clusters=rec["n_clusters"]))

    runner = Runner(evo, out=out, checkpoint_every=args.checkpoint_every, snapshot_every=args.snapshot_every,
                    progress=not args.no_progress, on_snapshot=on_snapshot, vtk=args.vtk)
    lock_out(out)                    # a second run on this --out is refused
    if not args.resume:              # a fresh run: no file of an earlier run stays beside this one's
        old = [str(p.relative_to(out)) for pat in ("png/density_*.png", "snapshots/snap_*.npz")
               for p in sorted(out.glob(pat))]
        remove_previous(out, ["result.json", "series.csv", "series.json", "density.xdmf", "density.h5", "density.pvd",
                              "clusters.png", *old])
    try:
        res = runner.run(t_end=args.t_end if args.t_end is not None else args.t_max,
                         until_steady=args.until_steady, steady_tol=args.steady_tol, resume=args.resume)
    except ConvergenceError as e:
        # one JSON object with the failure (exit 3); the checkpoint holds the last accepted state
        d = _failure(runner, cfg, args, e)
        if MPI.COMM_WORLD.rank == 0:     # result.json describes this run: its failure
            from fegran.base.jsonutil import write_json_atomic
            write_json_atomic(out / "result.json", d)
        emit(args, d, human=lambda r: f"not converged: {r['error']}")
        return 3
    except KeyboardInterrupt:
        ck = out / "checkpoint" / "state.json"
        where = (f"last checkpoint {ck.parent} at t = {_ck_time(ck)}; continue with --resume" if ck.exists()
                 else "no checkpoint written yet")
        raise Interrupted(f"interrupted at t = {runner.t:.6g} (step {runner.step_no}); {where}") from None
    d = res.as_dict()
    if res.stopped_by == "t-max":
        import logging
        logging.getLogger("fegran").warning("--until-steady: reached --t-max = %g before a steady state "
                                            "(relative rate %.3g > --steady-tol = %g)", args.t_max,
                                            res.rate_final, args.steady_tol)
    if getattr(args, "png", True) and MPI.COMM_WORLD.rank == 0:
        from fegran.figures.evolution import series_png

        d["clusters_png"] = str(series_png(runner.series, out / "clusters.png",
                                           title=f"L={args.L:g}, f={args.f:g}, Delta={args.delta:g}"))
    d["series"] = d["series_csv"]
    d.update({"L": float(args.L), "L_crs": cfg.L, "f": cfg.f, "delta": cfg.delta, "crs": cfg.crs.name,
              "nx": cfg.nx, "ny": cfg.ny, "theta": cfg.theta, "seed": cfg.seed, "model": cfg.model,
              "tau": cfg.tau if cfg.model == "inertial" else None})
    if cfg.init_mode is not None:       # the mode's amplitude in the series: its fitted rate
        d["mode"] = _mode_fit(runner, evo, cfg)
    d.pop("snapshots")
    d["n_snapshots"] = len(res.snapshots)
    emit(args, d, human=lambda r: (f"t = {r['t_end']:.6g} after {r['steps']} steps ({r['rejected']} rejected), "
                                   f"steady: {r['steady']}\n"
                                   f"Yc = {r['Yc_final']:+.5f}, clusters = {r['n_clusters_final']}, "
                                   f"z_min = {r['z_min_final']:.5g}, mass drift = {r['mass_drift']:.2e}\n"
                                   f"{r['steps_per_second']:.2f} steps/s, wall {r['wall_time']:.1f} s; "
                                   f"series in {r['series']}"))
    return 0


def _mode_fit(runner, evo, cfg) -> dict:
    """``sigma`` of the started mode (dispersion relation, this x-mesh) and the rate fitted to the run."""
    import math

    from fegran.evolve.growth import fit_growth_rate

    t = [r["t"] for r in runner.series]
    a = [r["mode_amplitude"] for r in runner.series]
    out = {"m": cfg.init_mode, "k": cfg.init_mode * math.pi / cfg.delta, "sigma": evo.mode_sigma.real,
           "sigma_imag": evo.mode_sigma.imag, "sigma_fit": None, "fit": None}
    if len(t) >= 4:
        fit = fit_growth_rate(t, a, t_min=0.1 * t[-1])
        out.update({"sigma_fit": fit["rate"], "fit": fit, "rel_diff": (fit["rate"] - out["sigma"]) / abs(out["sigma"])})
    return out


def _ck_time(state_json: Path) -> str:
    import json

    try:
        return f"{float(json.loads(state_json.read_text())['t']):.6g}"
    except Exception:
        return "?"


def _failure(runner, cfg, args, e) -> dict:
    """The JSON of a run whose Newton failed: where, with what dt, the run so far (exit code 3)."""
    last = runner.series[-1] if runner.series else {}
    return {"converged": False, "error": str(e), "t_failed": runner.t, "steps": runner.step_no,
            "rejected": runner.rejected, "residual_history": e.history, "dt_history": getattr(e, "dt_history", []),
            "checkpoint": e.path, "series": str(Path(args.out) / "series.csv") if runner.series else None,
            "Yc_last": last.get("Yc"), "z_min_last": last.get("z_min"), "mass_drift": runner.max_drift,
            "L": float(args.L), "L_crs": cfg.L, "f": cfg.f, "delta": cfg.delta, "crs": cfg.crs.name,
            "nx": cfg.nx, "ny": cfg.ny, "theta": cfg.theta, "seed": cfg.seed, "model": cfg.model,
            "tau": cfg.tau if cfg.model == "inertial" else None, "config": cfg.to_dict()}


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
