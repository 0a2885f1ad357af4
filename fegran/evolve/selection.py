r"""Cluster selection: many time-dependent runs over ``(Delta, seed)`` and their statistics.

The paper's claims (issue 11, section 2): at large Delta "several clusters
nucleate ... their number is of the order of Delta/Delta_c, which apparently
corresponds to the maximum linear growth rate of the instability versus k",
and the selected final state is one cluster in a corner, whatever the noise.

:class:`SelectionStudy` is the physical question as one declarative object
(``L, f, crs, D, noise`` and the mesh), :meth:`SelectionStudy.run` the
driver: one :class:`~fegran.evolve.runner.Runner` per ``(Delta, seed)`` in
``out/delta<D>_seed<s>/`` (the runner's own checkpoint makes each run
resumable; a finished run is read back from its ``selection.json``, so a
second call computes nothing).  Under ``mpirun -n N`` the independent runs
are dealt out over the ranks (each run serial on ``COMM_SELF``).

Statistics of one run, read from its series (:func:`run_statistics`):

* ``n_nucleated`` -- the number of clusters *after the first stage*: the
  maximum of ``n_clusters`` (:mod:`fegran.base.clusters`) over the run,
  from the first time the count is 1 (a strong initial noise has maxima of
  its own, which relax to the strip within ~10 time units).
  Why the maximum: the strip starts as one cluster; during the linear
  stage the count stays 1 until a lateral ripple exceeds the 10 %
  prominence threshold; then the nucleated clusters appear at the wall
  x = 0 within a short time, and afterwards coarsening only merges or
  dissolves clusters (the count falls, in steps).  The maximum is the end
  of the first stage; ``t_nucleated`` (the first time the maximum is
  reached) and the whole count history are reported so that the choice can
  be judged from the data.
* ``n_at_dense`` -- a second reading: the count at ``t_dense``, the first
  time ``z_min`` falls below :data:`Z_DENSE` (the first cluster within 1 % of
  close packing: nucleation is over, coarsening begins).
* ``t_single`` -- the time from which there is one *dense* cluster for the
  rest of the run: the later of ``t_dense`` and the end of the last interval
  with several clusters (before ``t_dense`` a count of 1 is the strip);
  ``None`` if the run ends with several clusters.
* the final state: ``n_clusters_final``, ``Yc_final`` (eq. cmass, from the
  box middle), ``cluster_y`` (peak heights of the final column density) and
  ``corner``: ``"y=0"``/``"y=Delta"`` when the single final cluster's peak
  sits on a wall, else ``None``.

The prediction (:func:`clusters_of_mode`): a lateral mode ``cos(m pi y/Delta)``
with the no-flux walls as mirror planes, counted as
:func:`fegran.base.clusters.count_clusters` counts (a maximum on a wall is a
corner cluster).  Its maxima in ``[0, Delta]`` are at ``y = 2 j Delta/m``:
``floor(m/2) + 1`` of them for the sign ``+``; for ``-cos`` they are at
``(2 j + 1) Delta/m``: ``ceil(m/2)``.  The sign is set by the noise, so a
mode predicts the count ``m/2`` or ``m/2 + 1`` (m even), ``(m+1)/2`` (m odd).
The fastest admissible mode comes from
:class:`fegran.evolve.dispersion.Dispersion` (``modes(delta)``).
"""
from __future__ import annotations

import json
import logging
import os
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from mpi4py import MPI

from fegran.base.errors import ConvergenceError, ParameterError, require_positive
from fegran.base.atomic import write_text
from fegran.base.jsonutil import dumps
from fegran.constitutive.relations import CRSet, get_crs
from fegran.evolve.config import EvolveConfig, PathLike

log = logging.getLogger("fegran.evolve")

#: "dense": z_min below this (the first cluster within 1 % of close packing; jamming starts at 1/0.995)
Z_DENSE = 1.01

#: the file in each run directory that holds the run's statistics (written when the run is finished)
SUMMARY = "selection.json"
#: the file in a run directory whose last attempt failed (ConvergenceError): its message, time and step
FAILED = "failed.json"


def clusters_of_mode(m: int) -> Tuple[int, int]:
    """``(count for +cos, count for -cos)`` of ``cos(m pi y/Delta)`` on ``[0, Delta]`` with mirror walls.

    ``m = 0`` is the strip (one cluster).  Maxima of ``+cos`` at ``y = 2 j Delta/m``
    (``j = 0 .. floor(m/2)``), of ``-cos`` at ``(2 j + 1) Delta/m`` (``j = 0 .. ceil(m/2) - 1``).
    """
    m = int(m)
    if m < 0:
        raise ParameterError("m", m, "an integer >= 0")
    if m == 0:
        return 1, 1
    return m // 2 + 1, (m + 1) // 2


def run_statistics(series: Dict[str, list], z_dense: float = Z_DENSE) -> dict:
    """The statistics of one run from its series (``t``, ``n_clusters``, ``z_min``; :data:`fegran.evolve.output.SERIES_KEYS`).

    See the module docstring for the definitions: ``n_nucleated`` is the maximum count;
    ``n_at_dense`` the count when ``z_min`` first falls below ``z_dense`` (the first
    cluster close to close packing), a second reading of "after the first stage".
    """
    t = np.asarray(series["t"], dtype=float)
    nc = np.asarray(series["n_clusters"], dtype=int)
    if t.size == 0:
        raise ParameterError("series", "empty", "at least one row")
    # the initial noise can have prominent maxima of its own (RMS 5 %: 2-4 "clusters" at t = 0); they
    # relax within ~10 time units to the strip (count 1), from which the instability nucleates
    i0 = int(np.argmax(nc == 1)) if np.any(nc == 1) else 0
    n_max = int(nc[i0:].max())
    i_max = i0 + int(np.flatnonzero(nc[i0:] == n_max)[0])
    out = {"n_nucleated": n_max, "t_nucleated": float(t[i_max]), "t_single": None,
           "n_clusters_final": int(nc[-1]), "t_final": float(t[-1]), "n_at_dense": None, "t_dense": None}
    dense = np.flatnonzero(np.asarray(series["z_min"], dtype=float) < z_dense) if "z_min" in series else []
    if len(dense):
        out["n_at_dense"], out["t_dense"] = int(nc[dense[0]]), float(t[dense[0]])
    several = np.flatnonzero(nc > 1)
    if nc[-1] == 1 and out["t_dense"] is not None:
        # one cluster for good, and it is dense (before t_dense a count of 1 is the strip)
        t_one = float(t[several[-1] + 1]) if several.size else float(t[0])
        out["t_single"] = max(t_one, out["t_dense"])
    change = np.concatenate([[0], np.flatnonzero(np.diff(nc)) + 1])       # (t, count) at every change
    out["count_history"] = [[float(t[i]), int(nc[i])] for i in change]
    return out


def corner_of(cluster_y: Sequence[float], delta: float, n_clusters: int, tol: float = 1e-9) -> Optional[str]:
    """``"y=0"`` / ``"y=Delta"`` when the one final cluster's peak is on that wall, else ``None``."""
    if n_clusters != 1 or len(cluster_y) != 1:
        return None
    y = float(cluster_y[0])
    if abs(y) <= tol * max(1.0, delta):
        return "y=0"
    if abs(y - delta) <= tol * max(1.0, delta):
        return "y=Delta"
    return None


@dataclass
class SelectionStudy:
    """Runs from the strip plus seeded noise at each ``(Delta, seed)``; everything but Delta and the seed fixed.

    ``L`` is the CR set's own coefficient (``crs.convert_L(L_paper)``).  ``t_end`` caps
    each run; runs stop when steady (``steady_tol``, as the Fig. 4 stage).
    """

    L: float
    f: float
    deltas: Sequence[float]
    seeds: Sequence[int]
    crs: CRSet = field(default_factory=get_crs)
    nx: int = 12
    D: float = 1.0
    noise: float = 0.01
    t_end: float = 1e6
    dt_max: float = 1000.0
    steady_tol: float = 1e-9
    #: the time-dependent model and its parameters, passed on to every run's EvolveConfig
    #: ("friction", or "inertial" with the friction time ``tau`` and the advection's ``upwind`` share)
    model: str = "friction"
    tau: float = 1000.0
    upwind: float = 1.0

    def validate(self) -> "SelectionStudy":
        if not len(self.deltas):
            raise ParameterError("deltas", list(self.deltas), "at least one Delta > 0")
        if not len(self.seeds):
            raise ParameterError("seeds", list(self.seeds), "at least one seed")
        for s in self.seeds:
            if not (isinstance(s, (int, np.integer)) and s >= 0):
                raise ParameterError("seeds", s, "integers >= 0")
        require_positive("t_end", self.t_end)
        require_positive("steady_tol", self.steady_tol)
        for d in self.deltas:
            self.config(d, 0).validate()
        return self

    def config(self, delta: float, seed: int) -> EvolveConfig:
        return EvolveConfig(L=self.L, f=self.f, delta=float(delta), crs=self.crs, nx=int(self.nx), D=self.D,
                            noise=self.noise, seed=int(seed), dt_max=self.dt_max, model=self.model, tau=self.tau,
                            upwind=self.upwind)

    def model_key(self) -> dict:
        """The model and, for the inertial one, its ``tau`` and ``upwind`` (in the study's result)."""
        return {"model": self.model} if self.model == "friction" else \
            {"model": self.model, "tau": self.tau, "upwind": self.upwind}

    def key(self) -> dict:
        """What a cached run must match (everything that defines its result)."""
        return {"t_cap": self.t_end, "steady_tol": self.steady_tol}

    def check_cache(self, out: PathLike) -> None:
        """Refuse (ParameterError, before any run) an ``out`` holding finished runs with other parameters."""
        for d in self.deltas:
            for s in self.seeds:
                summ = self.run_dir(Path(out), d, s) / SUMMARY
                if summ.exists() and self._status(json.loads(summ.read_text()), d, s, out) == "other":
                    raise ParameterError("out", str(out), "a directory whose runs have the same parameters "
                                         f"(found a run with other parameters in {summ.parent}; use a new --out)")

    def _want(self, delta: float, seed: int) -> dict:
        return {"config": _plain(self.config(delta, seed).to_dict()), **self.key()}

    def _status(self, rec: dict, delta: float, seed: int, out: PathLike) -> str:
        """``"same"`` (the finished run is this study's), ``"extend"`` (it stopped at a smaller time cap
        before a steady state: continue it from its checkpoint) or ``"other"`` (other parameters)."""
        want = self._want(delta, seed)
        if rec.get("config") != want["config"] or rec.get("steady_tol") != want["steady_tol"]:
            return "other"
        cap, t_final = float(rec["t_cap"]), rec.get("t_final")
        if t_final is None:          # a record without its end time: the last row of its series
            t_final = json.loads((self.run_dir(out, delta, seed) / "series.json").read_text())["t"][-1]
        if cap == self.t_end or (rec.get("steady") and t_final <= self.t_end):
            return "same"            # a steady end before either cap is the same run
        return "extend" if (not rec.get("steady") and cap < self.t_end) else "other"

    @staticmethod
    def run_dir(out: Path, delta: float, seed: int) -> Path:
        return Path(out) / f"delta{float(delta):g}_seed{int(seed)}".replace(".", "p")

    # -- one run ---------------------------------------------------------------
    def run_one(self, delta: float, seed: int, out: PathLike, comm: MPI.Comm = MPI.COMM_SELF,
                progress: bool = False) -> dict:
        """One run (resumed from its checkpoint, or read back when finished) and its statistics."""
        from fegran.evolve.model import Evolution
        from fegran.evolve.runner import Runner

        cfg = self.config(delta, seed).validate()
        d = self.run_dir(Path(out), delta, seed)
        want = self._want(delta, seed)
        summ = d / SUMMARY
        if summ.exists():
            old = json.loads(summ.read_text())
            status = self._status(old, delta, seed, out)
            if status == "same":
                return _with_statistics(old, d)
            if status == "other":
                self.check_cache(out)                      # raises ParameterError naming the run
            log.info("selection: Delta = %g seed %d: continuing from t = %g to the cap %g", delta, seed,
                     json.loads((d / "series.json").read_text())["t"][-1], self.t_end)
        with _run_lock(d) if comm.rank == 0 else nullcontext():
            evo = Evolution(cfg, comm)
            runner = Runner(evo, out=d, checkpoint_every=25, snapshot_every=0, progress=progress, vtk=False)
            t0 = time.perf_counter()
            try:
                res = runner.run(t_end=self.t_end, until_steady=True, steady_tol=self.steady_tol,
                                 resume=(d / "checkpoint" / "state.json").exists())
            except ConvergenceError as e:
                if comm.rank == 0:          # the failure, beside the checkpoint it left (read by unfinished)
                    write_text(d / FAILED, dumps({"error": str(e), "t": runner.t, "step": runner.step_no}))
                raise
            if comm.rank == 0:
                (d / FAILED).unlink(missing_ok=True)
        diag = evo.diagnostics()
        rec = {**want, "delta": float(delta), "seed": int(seed), "nx": cfg.nx, "ny": cfg.ny,
               "Yc_final": res.Yc_final, "z_min_final": res.z_min_final, "cluster_y": diag.get("cluster_y", []),
               "steady": res.steady, "t_final": res.t_end, "steps": res.steps, "mass_drift": res.mass_drift,
               "wall_time": res.wall_time, "wall_this_call": time.perf_counter() - t0}
        if comm.rank == 0:
            write_text(summ, dumps(rec, indent=1))
        rec = _with_statistics(rec, d)
        log.info("selection: Delta = %g seed %d: %d nucleated, single from t = %s, corner %s (%.0f s)",
                 delta, seed, rec["n_nucleated"], rec["t_single"], rec["corner"], rec["wall_time"])
        return rec

    def unfinished(self, delta: float, seed: int, out: PathLike) -> Optional[dict]:
        """A run under way (or failed), from its last checkpoint: ``finished: False``, final state unknown;
        ``n_nucleated`` is the maximum so far, given only once ``z_min < Z_DENSE`` was reached.  ``None``
        without a checkpoint of this study's parameters."""
        ck = self.run_dir(Path(out), delta, seed) / "checkpoint" / "state.json"
        if not ck.exists():
            return None
        st = json.loads(ck.read_text())
        if st["config"] != self._want(delta, seed)["config"]:
            return None
        series = {k: [r[k] for r in st["series"]] for k in ("t", "n_clusters", "z_min", "Yc")}
        stats = run_statistics(series)
        if stats["t_dense"] is None:     # still in the first stage: its count is not known yet
            stats["n_nucleated"] = stats["t_nucleated"] = None
        rec = {"delta": float(delta), "seed": int(seed), "nx": self.nx, "ny": st["config"]["ny"], **stats,
               "t_single": None, "corner": None, "Yc_final": series["Yc"][-1],
               "z_min_final": series["z_min"][-1], "steady": False, "steps": st["step"],
               "wall_time": st.get("wall_time"), "finished": False}
        failed = self.run_dir(Path(out), delta, seed) / FAILED
        if failed.exists():
            rec["failed"] = json.loads(failed.read_text())["error"]
        return rec

    # -- the study -------------------------------------------------------------
    def run(self, out: PathLike, comm: MPI.Comm = MPI.COMM_WORLD, progress: bool = False,
            keep_going: bool = False) -> dict:
        """All runs (dealt out over the ranks of ``comm``, each serial) and the statistics per Delta.

        ``keep_going``: a run whose Newton fails (:class:`~fegran.base.errors.ConvergenceError`) does not stop the study; it is
        reported as :meth:`unfinished` from its last checkpoint, with ``failed`` (the error's message, also
        kept in the run's ``failed.json`` until a later attempt succeeds; a later call tries it again).
        """
        self.validate()
        self.check_cache(out)
        jobs = [(float(d), int(s)) for d in self.deltas for s in self.seeds]
        mine = [j for i, j in enumerate(jobs) if i % comm.size == comm.rank]
        recs = {}
        for d, s in mine:
            try:
                recs[(d, s)] = self.run_one(d, s, out, comm=MPI.COMM_SELF, progress=progress)
            except ConvergenceError as e:
                if not keep_going:
                    raise
                log.warning("selection: Delta = %g seed %d failed: %s", d, s, e)
                rec = self.unfinished(d, s, out)
                if rec is None:               # failed before its first checkpoint: nothing to report
                    raise
                recs[(d, s)] = {**rec, "failed": str(e)}
        allrecs = {}
        for part in comm.allgather(recs):
            allrecs.update(part)
        runs = [allrecs[j] for j in jobs]
        return {"L": self.L, "f": self.f, "crs": self.crs.name, "nx": self.nx, "D": self.D, "noise": self.noise,
                "t_end": self.t_end, "dt_max": self.dt_max, **self.model_key(), "runs": runs,
                "per_delta": [summarise([r for r in runs if r["delta"] == float(d)]) for d in self.deltas]}


def collect(study: "SelectionStudy", out: PathLike) -> dict:
    """What ``out`` holds of ``study``, without running anything: finished runs as :meth:`SelectionStudy.run`
    returns them, runs under way from their last checkpoint (``finished: False``, final state unknown;
    ``n_nucleated`` is the maximum so far, a lower bound, given only once ``z_min < Z_DENSE`` was
    reached), runs not started left out.  The same dict as ``run`` plus ``complete``."""
    out = Path(out)
    runs = []
    for d in study.deltas:
        for s in study.seeds:
            rd = study.run_dir(out, d, s)
            summ, ck = rd / SUMMARY, rd / "checkpoint" / "state.json"
            if summ.exists() and study._status(json.loads(summ.read_text()), d, s, out) == "same":
                runs.append({**_with_statistics(json.loads(summ.read_text()), rd), "finished": True})
            elif ck.exists():
                rec = study.unfinished(d, s, out)
                if rec is not None:
                    runs.append(rec)
    per = [summarise([r for r in runs if r["delta"] == float(d)]) for d in study.deltas
           if any(r["delta"] == float(d) for r in runs)]
    return {"L": study.L, "f": study.f, "crs": study.crs.name, "nx": study.nx, "D": study.D, "noise": study.noise,
            "t_end": study.t_end, "dt_max": study.dt_max, **study.model_key(), "runs": runs, "per_delta": per,
            "complete": len(runs) == len(study.deltas) * len(study.seeds) and all(r["finished"] for r in runs)}


def summarise(runs: List[dict]) -> dict:
    """Per Delta: counts per seed, their mean and spread, times to a single cluster, final corners."""
    n = np.array([r["n_nucleated"] for r in runs if r["n_nucleated"] is not None], dtype=float)
    ts = [r["t_single"] for r in runs]
    tsf = np.array([t for t in ts if t is not None], dtype=float)
    return {"delta": runs[0]["delta"], "seeds": [r["seed"] for r in runs],
            "n_nucleated": [r["n_nucleated"] for r in runs],
            "mean": float(n.mean()) if n.size else None, "std": float(n.std(ddof=0)) if n.size else None,
            "t_nucleated": [r["t_nucleated"] for r in runs],
            "t_single": ts, "t_single_median": float(np.median(tsf)) if tsf.size else None,
            "n_single": int(tsf.size), "corner": [r["corner"] for r in runs],
            "Yc_final": [r["Yc_final"] for r in runs],
            "all_one_corner_cluster": all(r["corner"] is not None for r in runs),
            "finished": [r.get("finished", True) for r in runs]}


def predictions(study: SelectionStudy, delta_c: float, cells: Optional[int] = None, disp=None) -> List[dict]:
    """Per Delta: the fastest admissible mode ``m pi/Delta`` of the dispersion relation
    (:class:`fegran.evolve.dispersion.Dispersion` at the study's ``L, f, crs, D`` and model; ``cells`` of its 1D
    mesh, default the class's), the count it predicts (:func:`clusters_of_mode`, both signs), the
    runner-up mode (how close the competition is) and the paper's ``Delta/Delta_c``.  ``disp``: a
    Dispersion of the study's point already built (it is then used as it is)."""
    from fegran.evolve.dispersion import Dispersion

    if disp is None:
        kw = {} if cells is None else {"cells": int(cells)}
        if study.model != "friction":
            kw.update(model=study.model, tau=study.tau)
        disp = Dispersion(study.L, study.f, study.crs, D=study.D, **kw)
    out = []
    for d in study.deltas:
        rows = sorted(disp.modes(float(d))["modes"], key=lambda r: -r["sigma"])
        fm, second = rows[0], (rows[1] if len(rows) > 1 else None)
        m = int(fm["m"])
        out.append({"delta": float(d), "m_fastest": m, "k_fastest": float(fm["k"]), "sigma_fastest": float(fm["sigma"]),
                    "clusters_of_mode": list(clusters_of_mode(m)),
                    "m_second": None if second is None else int(second["m"]),
                    "sigma_second": None if second is None else float(second["sigma"]),
                    "clusters_of_second": None if second is None else list(clusters_of_mode(int(second["m"]))),
                    "delta_over_delta_c": float(d) / delta_c, "cells": disp.cells})
    return out


@contextmanager
def _run_lock(run_dir: Path):
    """``run_dir/run.lock`` (this process's pid) while the run is stepped: a second process on the same
    run is refused (ParameterError); a lock left by a process that no longer exists is taken over."""
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = run_dir / "run.lock"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
                os.kill(pid, 0)
            except (ValueError, ProcessLookupError, FileNotFoundError):
                lock.unlink(missing_ok=True)       # stale
                continue
            except PermissionError:
                pass
            raise ParameterError("out", str(run_dir), f"a run folder that no other process is running "
                                 f"(process {pid} holds {lock})") from None
    else:
        raise ParameterError("out", str(run_dir), f"a run folder whose lock {lock} can be taken")
    try:
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        yield
    finally:
        lock.unlink(missing_ok=True)


def _with_statistics(rec: dict, run_dir: Path) -> dict:
    """A run's record with the statistics recomputed from its ``series.json`` (so the definitions
    of :func:`run_statistics` can change without running again) and its final corner."""
    series_file = run_dir / "series.json"
    stats = run_statistics(json.loads(series_file.read_text()))
    rec = {k: v for k, v in rec.items() if k not in stats}
    return {**rec, **stats, "series": str(series_file),
            "corner": corner_of(rec.get("cluster_y", []), rec["delta"], stats["n_clusters_final"])}


def _plain(d):
    """JSON round trip (tuples -> lists, numpy -> float) so that cached and fresh keys compare equal."""
    return json.loads(dumps(d))
