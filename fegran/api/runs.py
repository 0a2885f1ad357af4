"""The time-dependent steps of the study: one run (:func:`~fegran.api.evolve`) and the cluster selection over runs.

As in :mod:`fegran.api.onedim`: :class:`~fegran.api.parameters.Parameters` in the paper's ``L``,
every argument checked before anything is built, a result whose ``as_dict()`` is the command's
``--json`` answer.  Collective under MPI.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Optional, Sequence

from mpi4py import MPI

from fegran.api.output import BeforeWriting, PathLike, claim
from fegran.api.parameters import Parameters
from fegran.api.results import EvolveRun, Result
from fegran.base.errors import ConvergenceError, Interrupted, ParameterError, require_delta, require_finite, \
    require_positive

log = logging.getLogger("fegran")


def _check_model(model: str, tau: float, upwind: float) -> None:
    if model not in ("friction", "inertial"):
        raise ParameterError("model", model, "friction or inertial")
    if model == "inertial":
        require_finite("tau", tau, 1e-6, 1e8, "in [1e-6, 1e8] (friction time, units of t_0)")
        require_finite("upwind", upwind, 0.0, 1.0, "in [0, 1] (1: upwind momentum flux, 0: central)")


def evolve_config(p: Parameters, nx: int = 24, ny: Optional[int] = None, beta: float = 3.0, theta: float = 1.0,
                  D: float = 1.0, model: str = "friction", tau: float = 1000.0, upwind: float = 1.0,
                  init: str = "strip", noise: float = 1e-2, seed: int = 0, init_mode: Optional[int] = None,
                  init_amplitude: float = 1e-3, dt0: float = 1e-4, dt_max: float = 1000.0, rtol: float = 1e-3,
                  fixed_dt: bool = False):
    """The validated :class:`~fegran.evolve.config.EvolveConfig` of a run (``L``: the set's own ``L_crs``)."""
    from fegran.evolve import EvolveConfig

    delta = p.need_delta()
    # beyond these the run does not end in practice (dt is driven to dt_min): refused, not a silent hang
    require_finite("D", require_positive("D", D), 0.0, 1e6, "in (0, 1e6] (friction mobility)")
    require_finite("rtol", rtol, 1e-8, 1.0, "in [1e-8, 1] (local-error tolerance)")
    _check_model(model, tau, upwind)
    for name, v in (("nx", nx), ("ny", ny)):
        if v is not None and v < 2:
            raise ParameterError(name, v, "an integer >= 2")
    if not (0 <= seed < 2**32):
        raise ParameterError("seed", seed, "an integer in [0, 2^32 - 1]")
    cfg = EvolveConfig(L=p.L_crs, f=p.need_f(), delta=delta, crs=p.relations, nx=nx, ny=ny, beta=beta, theta=theta,
                       D=D, init=init, noise=noise, seed=seed, dt0=dt0, dt_max=dt_max, rtol=rtol,
                       adaptive=not fixed_dt, init_mode=init_mode, init_amplitude=init_amplitude, model=model,
                       tau=tau, upwind=upwind)
    return cfg.validate()


#: the result files of a run (beside ``png/``, ``snapshots/``, ``vtk/`` and ``checkpoint/``)
RUN_FILES = ("result.json", "series.csv", "series.json", "density.xdmf", "density.h5", "density.pvd", "clusters.png")


def evolve(p: Parameters, t_end: Optional[float] = None, until_steady: bool = False, steady_tol: float = 1e-7,
           t_max: float = 1e6, nx: int = 24, ny: Optional[int] = None, beta: float = 3.0, theta: float = 1.0,
           D: float = 1.0, model: str = "friction", tau: float = 1000.0, upwind: float = 1.0, init: str = "strip",
           noise: float = 1e-2, seed: int = 0, init_mode: Optional[int] = None, init_amplitude: float = 1e-3,
           dt0: float = 1e-4, dt_max: float = 1000.0, rtol: float = 1e-3, fixed_dt: bool = False,
           out: Optional[PathLike] = None, resume: bool = False, checkpoint_every: int = 50,
           snapshot_every: int = 50, png: bool = True, vtk: bool = True, progress: bool = False,
           before_writing: BeforeWriting = None) -> EvolveRun:
    """A time-dependent run from the strip (or uniform) density plus seeded noise, to ``t_end`` or to steady state.

    ``model``: ``"friction"`` (momentum without inertia) or ``"inertial"`` (friction time ``tau``);
    ``until_steady``: stop when the density's relative rate of change stays below ``steady_tol`` for
    three steps (``t_max`` caps the time).  ``init_mode=M``: the strip plus its lateral eigenmode
    ``cos(M pi y/Delta)`` instead of noise; the answer gets the mode's fitted rate.  The time series
    stays in memory (:attr:`~fegran.api.EvolveRun.series`); with ``out``: ``series.csv``/``.json``,
    ``density.xdmf`` and ``density.pvd`` (``vtk``) of the snapshots, their PNGs (``png``),
    ``clusters.png``, ``checkpoint/`` (``resume`` continues from it) and ``result.json``.  A Newton
    failure raises :class:`~fegran.base.errors.ConvergenceError` (its ``result``: the failure's
    answer, also in ``result.json``).  ``fegran evolve``.
    """
    from fegran.evolve import Evolution, Runner, validate_checkpoint

    cfg = evolve_config(p, nx=nx, ny=ny, beta=beta, theta=theta, D=D, model=model, tau=tau, upwind=upwind, init=init,
                        noise=noise, seed=seed, init_mode=init_mode, init_amplitude=init_amplitude, dt0=dt0,
                        dt_max=dt_max, rtol=rtol, fixed_dt=fixed_dt)
    if t_end is None and not until_steady:
        raise ParameterError("t-end", None, "given, or until_steady set")
    if t_end is not None and not (t_end > 0 and math.isfinite(t_end)):
        raise ParameterError("t-end", t_end, "> 0 (finite)")
    if not (steady_tol > 0 and math.isfinite(steady_tol)):
        raise ParameterError("steady-tol", steady_tol, "> 0 (finite)")
    if not (t_max > 0 and math.isfinite(t_max)):
        raise ParameterError("t-max", t_max, "> 0 (finite)")
    for name, v in (("checkpoint-every", checkpoint_every), ("snapshot-every", snapshot_every)):
        if v < 0:
            raise ParameterError(name, v, ">= 0 (0: never)")
    if resume and out is None:
        raise ParameterError("resume", True, "given with an output directory that holds a checkpoint")
    comm = MPI.COMM_WORLD
    o = None if out is None else Path(out)
    if resume:                       # the whole checkpoint is checked before anything is built
        validate_checkpoint(o / "checkpoint", cfg, comm.size)
    evo = Evolution(cfg, comm)
    on_snapshot = None
    if png and o is not None:
        from fegran.figures.evolution import snapshot_title
        from fegran.figures.fields import density_png

        def on_snapshot(runner, rec):
            return density_png(runner.evo, o / "png" / f"density_{rec['index']:05d}.png",
                               snapshot_title(runner.evo, rec["t"], Yc=rec["Yc"], n_clusters=rec["n_clusters"]))

    runner = Runner(evo, out=o, checkpoint_every=checkpoint_every, snapshot_every=snapshot_every,
                    progress=progress, on_snapshot=on_snapshot, vtk=vtk)
    claim(o, before_writing)
    try:
        res = runner.run(t_end=t_end if t_end is not None else t_max, until_steady=until_steady,
                         steady_tol=steady_tol, resume=resume)
    except ConvergenceError as e:
        # the failure's answer; the checkpoint holds the last accepted state
        d = _failure(runner, cfg, p, o, e)
        if o is not None and comm.rank == 0:       # result.json describes this run: its failure
            from fegran.base.jsonutil import write_json_atomic
            write_json_atomic(o / "result.json", d)
        e.result = EvolveRun(d, None, runner)
        raise
    except KeyboardInterrupt:
        ck = None if o is None else o / "checkpoint" / "state.json"
        where = (f"last checkpoint {ck.parent} at t = {_ck_time(ck)}; continue with --resume"
                 if ck is not None and ck.exists() else "no checkpoint written yet")
        raise Interrupted(f"interrupted at t = {runner.t:.6g} (step {runner.step_no}); {where}") from None
    d = res.as_dict()
    if res.stopped_by == "t-max":
        log.warning("--until-steady: reached --t-max = %g before a steady state (relative rate %.3g > "
                    "--steady-tol = %g)", t_max, res.rate_final, steady_tol)
    if png and o is not None and comm.rank == 0:
        from fegran.figures.evolution import series_png

        d["clusters_png"] = str(series_png(runner.series, o / "clusters.png",
                                           title=f"L={p.L:g}, f={cfg.f:g}, Delta={cfg.delta:g}"))
    d["series"] = d["series_csv"]
    d.update(_ident(p, cfg))
    if cfg.init_mode is not None:       # the mode's amplitude in the series: its fitted rate
        d["mode"] = _mode_fit(runner, evo, cfg)
    snapshots = d.pop("snapshots")
    d["n_snapshots"] = len(snapshots)
    return EvolveRun(d, res, runner)


def _ident(p: Parameters, cfg) -> dict:
    return {"L": float(p.L), "L_crs": cfg.L, "f": cfg.f, "delta": cfg.delta, "crs": cfg.crs.name,
            "nx": cfg.nx, "ny": cfg.ny, "theta": cfg.theta, "seed": cfg.seed, "model": cfg.model,
            "tau": cfg.tau if cfg.model == "inertial" else None}


def _mode_fit(runner, evo, cfg) -> dict:
    """``sigma`` of the started mode (dispersion relation, this x-mesh) and the rate fitted to the run."""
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


def _failure(runner, cfg, p, o, e) -> dict:
    """The answer of a run whose Newton failed: where, with what dt, the run so far (exit code 3)."""
    last = runner.series[-1] if runner.series else {}
    return {"converged": False, "error": str(e), "t_failed": runner.t, "steps": runner.step_no,
            "rejected": runner.rejected, "residual_history": e.history, "dt_history": getattr(e, "dt_history", []),
            "checkpoint": e.path, "series": str(o / "series.csv") if (runner.series and o is not None) else None,
            "Yc_last": last.get("Yc"), "z_min_last": last.get("z_min"), "mass_drift": runner.max_drift,
            **_ident(p, cfg), "config": cfg.to_dict()}


def selection(p: Parameters, deltas: Optional[Sequence[float]] = None, seeds: int = 6, nx: int = 12, D: float = 1.0,
              noise: float = 1e-2, t_end: float = 1e6, dt_max: float = 1e4, steady_tol: float = 1e-9,
              model: str = "friction", tau: float = 1000.0, upwind: float = 1.0, predict: bool = True,
              out: PathLike = "results/selection", before_writing: BeforeWriting = None) -> Result:
    """How many clusters nucleate, and which state is selected: runs over ``deltas`` x seeds ``0 .. seeds-1``.

    One run from the strip plus seeded noise per ``(Delta, seed)`` until steady (``t_end`` caps each),
    into ``out/delta<D>_seed<s>/`` (each resumable, a finished one read back); per Delta the
    nucleated count per seed, the time to a single cluster, the final corner and Yc; ``predict``: the
    fastest admissible mode of the dispersion relation and the counts it predicts.  ``deltas``
    defaults to ``[p.delta]``.  Under ``mpirun -n N`` the runs are dealt out over the ranks.  Writes
    ``selection.json`` and ``selection.png`` into ``out``.  ``fegran selection``.
    """
    from fegran.evolve.selection import SelectionStudy, predictions
    from fegran.strip.stability import solve_stability

    if deltas is None:
        deltas = [p.need_delta("deltas")]
    deltas = [require_delta("deltas", d) for d in deltas]
    if seeds < 1 or seeds > 1000:
        raise ParameterError("seeds", seeds, "an integer in [1, 1000] (runs use seeds 0 .. N-1)")
    if nx < 2:
        raise ParameterError("nx", nx, "an integer >= 2")
    require_finite("D", D, 1e-6, 1e6, "in [1e-6, 1e6] (friction mobility)")
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ParameterError("t-end", t_end, "> 0 (finite)")
    _check_model(model, tau, upwind)
    study = SelectionStudy(L=p.L_crs, f=p.need_f(), deltas=deltas, seeds=list(range(seeds)), crs=p.relations,
                           nx=nx, D=D, noise=noise, t_end=t_end, dt_max=dt_max, steady_tol=steady_tol, model=model,
                           tau=tau, upwind=upwind).validate()
    o = Path(out)
    study.check_cache(o)
    claim(o, before_writing)
    comm = MPI.COMM_WORLD
    res = study.run(o, comm=comm, progress=False)
    st = solve_stability(study.L, study.f, study.crs)
    res["delta_c"] = st.delta_c
    if predict:
        res["predictions"] = predictions(study, st.delta_c) if st.delta_c else None
    if comm.rank == 0:
        from fegran.base.jsonutil import write_json_atomic
        from fegran.figures.selection import selection_png

        if st.delta_c:
            res["png"] = selection_png([res], o / "selection.png", st.delta_c, res.get("predictions"),
                                       title=f"L = {p.L:g}, f = {study.f:g} ({study.crs.name} CRs), "
                                             f"nx = {study.nx}, D = {study.D:g}, noise {study.noise:g}"
                                             + (f", inertial tau = {study.tau:g}" if study.model == "inertial" else ""))
        write_json_atomic(o / "selection.json", res)
    res["L_paper"] = float(p.L)
    return Result("selection", res, raw=study)
