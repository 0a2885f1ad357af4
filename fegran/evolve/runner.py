"""The run loop of a time-dependent simulation (:class:`Runner`) and :func:`evolve`.

The pieces of a run live in their own modules: the model and its forms (:mod:`fegran.evolve.model`),
step control, rejection and the steady test (:mod:`fegran.evolve.control`), output and its cadence
(:mod:`fegran.evolve.output`), checkpoints (:mod:`fegran.evolve.checkpoint`).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, List, Optional, Tuple

import numpy as np
from mpi4py import MPI

from fegran.base.clusters import PROMINENCE
from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.base.atomic import write_text
from fegran.base.jsonutil import dumps
from fegran.evolve.checkpoint import Checkpoints
from fegran.evolve.config import EvolveConfig, PathLike
from fegran.evolve.control import SteadyTest, StepControl
from fegran.evolve.model import Evolution, snes_reason_name
from fegran.evolve.output import EvolveResult, Output, _Progress, _write_series


class Runner(StepControl, SteadyTest, Checkpoints, Output):
    """Drives an :class:`~fegran.evolve.model.Evolution`: adaptive theta steps to ``t_end`` or to a steady state.

    Output directory layout (``out``): ``series.csv``/``series.json`` (one row
    per accepted step), ``density.xdmf`` (snapshots of ``nt`` and ``T``),
    ``density.pvd`` + ``vtk/`` (the same snapshots as a VTK series, unless ``vtk=False``),
    ``snapshots/`` (the snapshot dofs, from which the XDMF is rebuilt on
    resume), ``checkpoint/`` (``state.json`` + ``rank<r>.npz``; resuming needs
    the same number of MPI ranks), ``result.json``.
    """

    def __init__(self, evo: Evolution, out: Optional[PathLike] = None, checkpoint_every: int = 50,
                 snapshot_every: int = 50, progress: bool = True,
                 on_snapshot: Optional[Callable[["Runner", dict], None]] = None, prominence: float = PROMINENCE,
                 vtk: bool = True):
        self.evo = evo
        self.vtk = bool(vtk)
        self.cfg = evo.cfg
        self.comm = evo.comm
        self.out = Path(out) if out is not None else None
        self.checkpoint_every = int(checkpoint_every)
        self.snapshot_every = int(snapshot_every)
        self.progress = progress and self.comm.rank == 0
        self.on_snapshot = on_snapshot
        self.prominence = prominence
        # state of the run (all of it goes into the checkpoint)
        self.t = 0.0
        self.dt = self.cfg.dt0
        self.step_no = 0
        self.rejected = 0
        self.hist_t: List[float] = []
        self.hist_u: List[np.ndarray] = []
        self.series: List[dict] = []
        self.snapshots: List[dict] = []
        self.mass0 = float("nan")
        self.max_drift = 0.0
        self.steady_count = 0
        self.wall_before = 0.0
        self.steps_before = 0
        self._xdmf = None
        self._vtk = None

    # -- the loop ------------------------------------------------------------
    def run(self, t_end: Optional[float] = None, until_steady: bool = False, steady_tol: float = 1e-7,
            steady_steps: int = 3, resume: bool = False, max_steps: Optional[int] = None) -> EvolveResult:
        """Step until ``t >= t_end`` or, with ``until_steady``, until the density's relative rate
        of change ``||nt^{k+1} - nt^k||_2 / (dt ||nt^{k+1}||_2)`` stays below ``steady_tol`` for
        ``steady_steps`` consecutive steps (``t_end`` then caps the time).

        ``max_steps`` stops after that many accepted steps *of this call*
        without a final checkpoint, as an interrupted run would (tests).
        """
        if t_end is None and not until_steady:
            raise ParameterError("t_end", None, "given, or until_steady set")
        if t_end is not None:
            require_positive("t_end", t_end)
        t_cap = float("inf") if t_end is None else float(t_end)
        self._t_start = time.perf_counter()
        self._until_steady = until_steady
        evo, cfg = self.evo, self.cfg
        resumed = resume and self._restore()
        self._step_start = self.step_no
        if self.out is not None and self.comm.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        self._open_xdmf(rebuild=resumed)
        if not resumed and not self.series:          # a fresh run (a second call continues)
            evo.set_initial_state()
            self.mass0 = evo.mass()
            dg = self._record(0.0, 0, float("nan"))
            self.snapshot(dg)
            self._push_history()
        bar = _Progress(self.progress, None if (t_end is None or until_steady) else t_cap, self.t)
        steady = False
        stopped_early = False
        done_here = 0
        dt_tried: List[float] = []
        try:
            while self.t < t_cap * (1 - 1e-12):
                if max_steps is not None and done_here >= max_steps:
                    stopped_early = True
                    break
                dt = min(self.dt, cfg.dt_max, t_cap - self.t)
                res = evo.step(dt)
                err = None
                if res.converged and cfg.adaptive:
                    err = self._error_norm(self.t + dt, dt)
                    if self._reject_inaccurate(err, dt):
                        continue
                if not res.converged:
                    self.rejected += 1
                    if not cfg.adaptive or dt <= cfg.dt_min * (1 + 1e-12):
                        path = None
                        self.checkpoint()
                        if self.out is not None:
                            path = str(self.out / "checkpoint")
                        err = ConvergenceError(f"Newton failed at t = {self.t:.6g} with dt = {dt:.3g} "
                                               f"(SNES reason {snes_reason_name(res.reason)}, {res.newton_its} its)",
                                               path=path)
                        err.dt_history = dt_tried + [dt]
                        raise err
                    dt_tried.append(dt)
                    self._shrink_after_newton_failure(dt)
                    continue
                # accepted
                dt_tried = []                # the step sizes that failed since the last accepted step
                rate = self._density_rate(dt)
                evo.accept()
                self.t += dt
                self.step_no += 1
                done_here += 1
                self._push_history()
                dg = self._record(dt, res.newton_its, rate)
                if cfg.adaptive:
                    self._next_dt(dt, err, res.newton_its, t_cap)
                    self._check_stall(dt)
                bar.update(self.t, dt=dt, Yc=dg["Yc"], clusters=dg["n_clusters"], zmin=dg["z_min"])
                self._output_cadence(dg)
                if until_steady and self._steady_reached(rate, steady_tol, steady_steps):
                    steady = True
                    break
        finally:
            bar.close()
        if not stopped_early:
            if not self.snapshots or self.snapshots[-1]["step"] != self.step_no:
                self.snapshot(self.evo.diagnostics(self.prominence))
            self.checkpoint()
        if self._xdmf is not None:
            self._xdmf.close()
        return self._result(steady)

    def _result(self, steady: bool) -> EvolveResult:
        last = self.series[-1]
        wall = self.wall_before + (time.perf_counter() - self._t_start)
        steps_all = self.steps_before + (self.step_no - self._step_start)
        csv = js = xd = vt = None
        if self.out is not None:
            if self.comm.rank == 0:
                csv, js = _write_series(self.out, self.series)
            csv, js = self.comm.bcast((csv, js), root=0)
            xd = self.out / "density.xdmf"
            vt = self.out / "density.pvd" if self.vtk else None
        res = EvolveResult(t_end=self.t, steps=self.step_no, rejected=self.rejected, mass0=self.mass0,
                           mass_final=last["mass"], mass_drift=self.max_drift, Yc_final=last["Yc"],
                           n_clusters_final=int(last["n_clusters"]), z_min_final=last["z_min"],
                           rate_final=last["rate"], steady=steady, wall_time=wall,
                           steps_per_second=steps_all / wall if wall > 0 else float("nan"),
                           series_csv=str(csv) if csv else None, series_json=str(js) if js else None,
                           xdmf=str(xd) if xd else None, vtk=str(vt) if vt else None, snapshots=list(self.snapshots),
                           config=self.cfg.to_dict(),
                           stopped_by="steady" if steady else ("t-max" if getattr(self, "_until_steady", False)
                                                               else "t-end"))
        if self.out is not None and self.comm.rank == 0:
            write_text(self.out / "result.json", dumps(res.as_dict(), indent=1))
        return res



def evolve(cfg: EvolveConfig, t_end: Optional[float] = None, until_steady: bool = False,
           out: Optional[PathLike] = None, resume: bool = False, comm: MPI.Comm = MPI.COMM_WORLD,
           **runner_kw) -> Tuple[EvolveResult, Evolution]:
    """Build the problem and run it (convenience wrapper; see :class:`Runner`)."""
    run_kw = {k: runner_kw.pop(k) for k in ("steady_tol", "steady_steps", "max_steps") if k in runner_kw}
    evo = Evolution(cfg, comm)
    runner = Runner(evo, out=out, **runner_kw)
    res = runner.run(t_end=t_end, until_steady=until_steady, resume=resume, **run_kw)
    return res, evo
