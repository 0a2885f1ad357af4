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
        "mode": "quick", "seconds": 653.1, "fresh": True, "host": "vm", "cpus": 2,
        "date": "2026-12-15 19:08 UTC",
        "load": "idle machine (load average below 1.5); every stage computed once from an empty --out",
        "stages": {
            "marginal": {"seconds": 18.4, "cached": False},
            "wnl": {"seconds": 11.1, "cached": False},
            "steady": {"seconds": 28.2, "cached": False},
            "evolve": {"seconds": 145.2, "cached": False},
            "fig3": {"seconds": 0.4, "cached": False},
            "fig2_compare": {"seconds": 192.3, "cached": False},
            "coarsening": {"seconds": 148.1, "cached": False},
            "states": {"seconds": 8.5, "cached": False},
            "phase": {"seconds": 24.9, "cached": False},
            "selection": {"seconds": 46.2, "cached": False},
            "dynamics": {"seconds": 29.5, "cached": False}},
    },
    "full": {
        "mode": "full", "seconds": 3914.0, "fresh": True, "host": "vm", "cpus": 2,
        "date": "2026-12-15 18:43 UTC",
        "load": "2 cores shared with other jobs, load average 4-15 during the run; the stages missing here, "
                "each measured alone under the same load: dynamics 183 s, states 770 s, phase about 4400 s "
                "(Grossman 2168 s + JR 2197 s), selection 36 runs of 12 s to 32 min each",
        "missing": ["states", "phase", "selection", "dynamics"],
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
