"""Measured durations of the reproduction settings: the record a run writes (``OUT/durations.json``, made by
:func:`make_record` from the stages' own wall times) and the record shipped with fegran (:data:`MEASURED`),
which ``fegran reproduce`` announces before it starts.  No guessed durations: :data:`MEASURED` is copied from
the ``durations.json`` of fresh runs (every stage computed, none cached), with where and when they ran.
"""
from __future__ import annotations

import datetime
import os
import platform
from typing import Dict, Optional

#: fresh runs from an empty --out folder, copied from their durations.json (seconds per stage)
MEASURED: Dict[str, dict] = {
    "quick": {
        "mode": "quick", "seconds": 1942.9, "fresh": True, "host": "vm", "cpus": 2,
        "date": "2026-12-15 18:10 UTC",
        "load": "2 cores shared by five sessions, load average 10-15 during the run",
        "stages": {
            "marginal": {"seconds": 71.2, "cached": False},
            "wnl": {"seconds": 38.3, "cached": False},
            "steady": {"seconds": 112.9, "cached": False},
            "evolve": {"seconds": 446.5, "cached": False},
            "fig3": {"seconds": 1.8, "cached": False},
            "fig2_compare": {"seconds": 672.4, "cached": False},
            "coarsening": {"seconds": 599.8, "cached": False}},
    },
    "full": {
        "mode": "full", "seconds": 3914.0, "fresh": True, "host": "vm", "cpus": 2,
        "date": "2026-12-15 18:43 UTC",
        "load": "2 cores shared by five sessions, load average 4-15 during the run",
        "stages": {
            "marginal": {"seconds": 110.5, "cached": False},
            "wnl": {"seconds": 86.2, "cached": False},
            "steady": {"seconds": 2314.1, "cached": False},
            "evolve": {"seconds": 280.9, "cached": False},
            "fig3": {"seconds": 0.4, "cached": False},
            "fig2_compare": {"seconds": 396.6, "cached": False},
            "coarsening": {"seconds": 725.2, "cached": False}},
    },
}


def make_record(mode: str, results: Dict[str, dict], wall: Optional[float]) -> dict:
    """The record of a run: each stage's seconds (measured when it ran), whether it came from the cache
    now, the sum, this call's wall time, where and when."""
    stages = {k: {"seconds": v.get("_seconds"), "cached": bool(v.get("_cached"))} for k, v in results.items()}
    return {"mode": mode, "stages": stages,
            "seconds": sum(s["seconds"] or 0.0 for s in stages.values()),
            "fresh": not any(s["cached"] for s in stages.values()),
            "wall_this_call": wall, "host": platform.node(), "cpus": os.cpu_count(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def format_record(rec: dict) -> str:
    """One line: total minutes, the stages' seconds, where and when, fresh or partly cached, and the stages
    a record lacks (an interrupted run's record, :func:`record_from_cache`)."""
    st = ", ".join(f"{k} {v['seconds']:.0f} s" for k, v in rec["stages"].items() if v.get("seconds") is not None)
    cached = [k for k, v in rec["stages"].items() if v.get("cached")]
    fresh = ("fresh run" if rec.get("fresh") or not cached else
             f"{'every stage' if len(cached) == len(rec['stages']) else ', '.join(cached)} from the cache "
             "(seconds of the run that computed it)")
    missing = rec.get("missing") or []
    total = f"{rec['seconds'] / 60:.1f} min" + (f" for the stages run, NOT including {', '.join(missing)}"
                                                 if missing else "")
    return (f"{total} ({st}); measured {rec.get('date', '?')} on {rec.get('host', '?')} "
            f"({rec.get('cpus', '?')} cores), {fresh}" + (f"; {rec['load']}" if rec.get("load") else ""))


def record_from_cache(out, mode: str, stage_names) -> dict:
    """The record of a run that did not finish (no ``durations.json``): the seconds its completed stages
    wrote into ``OUT/cache``, and the names of the stages it lacks."""
    import json
    from pathlib import Path

    results, last = {}, None
    for name in stage_names:
        f = Path(out) / "cache" / f"{name}.json"
        if f.exists():
            results[name] = json.loads(f.read_text())
            last = max(last or 0.0, f.stat().st_mtime)
    rec = make_record(mode, results, wall=None)
    rec["missing"] = [n for n in stage_names if n not in results]
    if last is not None:
        rec["date"] = datetime.datetime.fromtimestamp(last, datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return rec


def announce(mode: str) -> Optional[str]:
    """The line ``fegran reproduce`` logs before it starts: the shipped measurement of ``mode``, if any."""
    rec = MEASURED.get(mode)
    return None if rec is None else f"setting {mode} took {format_record(rec)}"
