"""The staged cache of the reproduction report: a :class:`~fegran.reproduce.cache.Stage` is a function of a :class:`Context` (settings,
results of earlier stages) returning a JSON-able dict, cached in ``OUT/cache/<stage>.json`` with a hash of the
settings it depends on, so a second call reuses completed stages and an interrupted run resumes where it stopped.
"""
from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

from fegran.base.jsonutil import jsonable as _to_json, write_json_atomic

log = logging.getLogger("fegran")


@dataclass
class Context:
    """What a stage sees: the output folder, the settings and earlier stages' results."""

    out: Path
    mode: str
    settings: Dict[str, object]
    results: Dict[str, dict] = field(default_factory=dict)

    def fig(self, name: str) -> Path:
        p = self.out / "figures" / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p


@dataclass
class Stage:
    name: str
    run: Callable[[Context], dict]
    keys: List[str]                  #: the settings this stage depends on (for the cache hash)
    needs: List[str] = field(default_factory=list)
    title: str = ""

    def digest(self, ctx: Context) -> str:
        dep = {k: ctx.settings.get(k) for k in self.keys}      # a setting a mode lacks hashes as None
        dep["needs"] = {n: ctx.results.get(n, {}).get("_digest") for n in self.needs}
        return hashlib.sha256(json.dumps(dep, sort_keys=True).encode()).hexdigest()[:16]


def _read_cache(cfile: Path):
    """A stage's cached result, or None when absent or unreadable (a broken cache file is recomputed)."""
    if not cfile.exists():
        return None
    try:
        d = json.loads(cfile.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        log.warning("stage cache %s is unreadable (%s): recomputing the stage", cfile, e)
        return None
    return d if isinstance(d, dict) else None


def run_stages(ctx: Context, stages: Sequence[Stage], only: Optional[List[str]] = None, force: bool = False) -> None:
    """Run ``stages`` in order into ``ctx.results``, reusing valid caches in ``ctx.out/cache``.

    ``only``: run these and whatever they need (from the cache where it is valid); other stages are shown
    in the report only if a valid cache exists.  ``force``: recompute the stages asked for.
    """
    out = ctx.out
    cache = out / "cache"
    # --only runs the named stages and whatever they need (from the cache where it is valid)
    wanted = set(only or [s.name for s in stages])
    for st in reversed(stages):
        if st.name in wanted:
            wanted.update(st.needs)
    for st in stages:
        digest = st.digest(ctx)
        cfile = cache / f"{st.name}.json"
        if st.name not in wanted:       # not asked for: shown in the report if a valid cache exists
            old = _read_cache(cfile)
            if old is not None and old.get("_digest") == digest:
                ctx.results[st.name] = dict(old, _cached=True)
            continue
        refresh = force and (not only or st.name in only)
        cached = None if refresh else _read_cache(cfile)
        if cached is not None:
            if cached.get("_digest") == digest:
                log.info("stage %s: cached (%s)", st.name, cfile)
                cached["_cached"] = True
                ctx.results[st.name] = cached
                continue
        log.info("stage %s: running", st.name)
        t0 = time.perf_counter()
        res = _to_json(st.run(ctx))
        res["_digest"] = digest
        res["_seconds"] = time.perf_counter() - t0
        res["_cached"] = False
        write_json_atomic(cfile, res)
        ctx.results[st.name] = res
        log.info("stage %s: done in %.1f s", st.name, res["_seconds"])
