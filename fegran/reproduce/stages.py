"""The registry of the reproduction stages: :data:`STAGES` in run order and :data:`SETTINGS` per mode.

Each stage lives in its own module (its function, its ``STAGE`` and the ``SETTINGS`` it owns); this
module only lists them.  A stage is a function of a :class:`~fegran.reproduce.cache.Context` returning a
JSON-able dict, cached with a hash of the settings it names (:mod:`fegran.reproduce.cache`).
"""
from __future__ import annotations

from typing import Dict, List

from fegran.reproduce import (coarsening, dynamics, evolve, fig2_compare, fig3, inertial, marginal, phase, selection,
                              states, steady, wnl)
from fegran.reproduce.cache import Stage

_MODULES = (marginal, wnl, steady, evolve, fig3, fig2_compare, coarsening, states, phase, selection, dynamics,
            inertial)

#: the stages in the order they run (a stage runs after those it needs)
STAGES: List[Stage] = [m.STAGE for m in _MODULES]


def _settings(mode: str) -> Dict[str, object]:
    out: Dict[str, object] = {}
    for m in _MODULES:
        own = getattr(m, "SETTINGS", {}).get(mode, {})
        twice = set(own) & set(out)
        if twice:
            raise ValueError(f"settings {sorted(twice)} of mode {mode!r} are defined twice ({m.__name__})")
        out.update(own)
    return out


#: resolution and run-length settings; "quick" must finish in minutes on 2 cores
SETTINGS: Dict[str, Dict[str, object]] = {mode: _settings(mode) for mode in ("quick", "full")}

__all__ = ["STAGES", "SETTINGS"]
