"""``reproduce()``: run the stages through the cache, write ``report.json`` and ``report.md``.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

from fegran.base.jsonutil import write_json_atomic
from fegran.reproduce.cache import Context, run_stages
from fegran.reproduce.durations import make_record
from fegran.reproduce.report import write_report
from fegran.reproduce.stages import SETTINGS, STAGES


def reproduce(out: Path, mode: str = "quick", only: Optional[List[str]] = None, force: bool = False) -> dict:
    """Run the stages (reusing cached ones), write ``durations.json`` (:func:`~fegran.reproduce.durations.make_record`),
    ``report.json`` and ``report.md``; return all results."""
    if mode not in SETTINGS:
        raise ValueError(f"mode must be one of {sorted(SETTINGS)}; got {mode!r}")
    out = Path(out)
    ctx = Context(out=out, mode=mode, settings=dict(SETTINGS[mode]))
    t_all = time.perf_counter()
    run_stages(ctx, STAGES, only, force)
    wall = time.perf_counter() - t_all
    durations = make_record(mode, ctx.results, wall)
    summary = {"mode": mode, "settings": ctx.settings, "stages": ctx.results, "seconds": wall,
               "durations": durations}
    write_json_atomic(out / "durations.json", durations)
    write_json_atomic(out / "report.json", summary)
    summary["report"] = str(write_report(ctx, durations))
    return summary
