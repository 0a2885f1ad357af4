"""Checkpoints of a run (``checkpoint/state.json`` + one ``rank<r>.npz`` per rank): writing, validating, restoring."""
from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from fegran.base.atomic import atomic_path
from fegran.base.errors import ParameterError
from fegran.base.atomic import write_text
from fegran.base.jsonutil import dumps
from fegran.evolve.config import EvolveConfig, PathLike
from fegran.evolve.output import SERIES_KEYS, _write_series

log = logging.getLogger("fegran.evolve")

SCHEMA = 1                     #: version of the checkpoint layout


#: keys of a checkpoint's state.json and a check of each value
_CK_KEYS = {
    "schema": lambda v: v == SCHEMA,
    "config": lambda v: isinstance(v, dict),
    "n_ranks": lambda v: isinstance(v, int) and v >= 1,
    "t": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "dt": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
    "step": lambda v: isinstance(v, int) and v >= 0,
    "rejected": lambda v: isinstance(v, int) and v >= 0,
    "hist_t": lambda v: isinstance(v, list) and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v),
    "series": lambda v: isinstance(v, list) and len(v) >= 1 and all(isinstance(r, dict) and set(SERIES_KEYS) <= set(r)
                                                                  for r in v),
    "snapshots": lambda v: isinstance(v, list) and all(isinstance(r, dict) and "index" in r and "t" in r for r in v),
    "mass0": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
    "max_drift": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "steady_count": lambda v: isinstance(v, int) and v >= 0,
    "wall_time": lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
    "steps_done": lambda v: isinstance(v, int) and v >= 0,
}


def validate_checkpoint(d: PathLike, cfg: EvolveConfig, n_ranks: int) -> dict:
    """The checked ``state.json`` of the checkpoint directory ``d`` (ParameterError naming what is wrong).

    Checked: the file exists and is strict JSON, every field is present with a
    finite value in its range (time, step size, counts, history), the
    parameters match ``cfg``, the number of MPI ranks matches and each rank's
    array file exists.  The arrays themselves are checked when they are loaded.
    """
    d = Path(d)
    f = d / "state.json"

    def bad(what: str):
        return ParameterError("resume", str(d), f"a complete, valid checkpoint ({what})")

    if not f.is_file():
        raise bad(f"{f} does not exist")
    try:
        text = f.read_text()
        st = json.loads(text)       # (NaN of older versions is read; the fields are checked below)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise bad(f"{f.name} is not valid JSON: {e}") from None
    if not isinstance(st, dict):
        raise bad(f"{f.name} holds no JSON object")
    missing = [k for k in _CK_KEYS if k not in st]
    if missing:
        raise bad(f"{f.name} lacks {missing}")
    wrong = [f"{k} = {st[k]!r}"[:80] for k, ok in _CK_KEYS.items() if not ok(st[k])]
    if wrong:
        raise bad(f"{f.name} has invalid values: {', '.join(wrong)}")
    if len(st["hist_t"]) > 3:
        raise bad(f"{f.name} has {len(st['hist_t'])} history times (at most 3)")
    mine = cfg.to_dict()
    theirs = st["config"]
    # everything that changes the trajectory must agree (the stop criterion may differ)
    diff = {k: (theirs.get(k), v) for k, v in mine.items() if theirs.get(k) != v}
    if diff:
        raise ParameterError("resume", str(d.parent), f"a run with the same parameters; differing: {diff}")
    if st["n_ranks"] != n_ranks:
        raise ParameterError("resume", st["n_ranks"], f"the checkpoint's number of MPI ranks ({n_ranks} now)")
    absent = [f"rank{r}.npz" for r in range(n_ranks) if not (d / f"rank{r}.npz").is_file()]
    if absent:
        raise bad(f"missing {absent}")
    return st


class Checkpoints:
    """Mixin of :class:`fegran.evolve.runner.Runner`: the run's state to and from ``out/checkpoint``."""

    def _state(self) -> dict:
        return {"schema": SCHEMA, "config": self.cfg.to_dict(), "n_ranks": self.comm.size,
                "t": self.t, "dt": self.dt, "step": self.step_no, "rejected": self.rejected,
                "hist_t": self.hist_t, "series": self.series, "snapshots": self.snapshots,
                "mass0": self.mass0, "max_drift": self.max_drift, "steady_count": self.steady_count,
                "wall_time": self.wall_before + (time.perf_counter() - self._t_start),
                "steps_done": self.steps_before + (self.step_no - self._step_start)}

    def _subdir(self, name: str) -> Path:
        """``out/name``, made by rank 0 before any rank writes into it (collective)."""
        d = self.out / name
        if self.comm.rank == 0:
            d.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        return d

    def checkpoint(self) -> None:
        if self.out is None:
            return
        d = self._subdir("checkpoint")
        arrays = {"u_n": self.evo.u_n.x.array}
        for i, h in enumerate(self.hist_u):
            arrays[f"hist_{i}"] = h
        with atomic_path(d / f"rank{self.comm.rank}.npz") as tmp:     # one file per rank
            np.savez(tmp, **arrays)
        self.comm.barrier()
        if self.comm.rank == 0:
            write_text(d / "state.json", dumps(self._state()))      # strict JSON (NaN -> null)
            _write_series(self.out, self.series)

    def _restore(self) -> bool:
        d = self.out / "checkpoint" if self.out is not None else None
        if d is None or not (d / "state.json").exists():
            if d is not None:
                log.info("no checkpoint in %s: starting afresh", d)
            return False
        st = validate_checkpoint(d, self.cfg, self.comm.size)
        z = self._load_rank_arrays(d, st)
        self.evo.u_n.x.array[:] = z["u_n"]
        self.evo.u.x.array[:] = z["u_n"]
        self.hist_u = [z[f"hist_{i}"] for i in range(len(st["hist_t"]))]
        self.hist_t = list(st["hist_t"])
        self.t, self.dt, self.step_no, self.rejected = st["t"], st["dt"], st["step"], st["rejected"]
        self.series, self.snapshots = st["series"], st["snapshots"]
        self.mass0, self.max_drift, self.steady_count = st["mass0"], st["max_drift"], st["steady_count"]
        self.wall_before, self.steps_before = st["wall_time"], st["steps_done"]
        return True

    def _load_rank_arrays(self, d: Path, st: dict):
        """This rank's arrays of the checkpoint, checked (sizes, finite) on every rank before any is used."""
        n = self.evo.u_n.x.array.size
        need = ["u_n"] + [f"hist_{i}" for i in range(len(st["hist_t"]))]
        err, z = None, None
        f = d / f"rank{self.comm.rank}.npz"
        try:
            with np.load(f) as npz:
                z = {k: np.array(npz[k]) for k in need}
            for k, a in z.items():
                if a.shape != (n,) or not np.all(np.isfinite(a)):
                    err = f"{f.name}: {k} has shape {a.shape} (expected ({n},)) or non-finite values"
                    break
        except KeyError as e:
            err = f"{f.name}: array {e} missing"
        except Exception as e:            # missing, truncated, not an npz
            err = f"{f.name}: {type(e).__name__}: {e}"
        if err is None:
            for s in st["snapshots"]:
                snap = self.out / "snapshots" / f"snap_{s['index']:05d}_r{self.comm.rank}.npz"
                if not snap.is_file():
                    err = f"snapshot file {snap} is missing"
                    break
        errs = [e for e in self.comm.allgather(err) if e]
        if errs:
            raise ParameterError("resume", str(d), f"a complete checkpoint ({'; '.join(errs)})")
        return z
