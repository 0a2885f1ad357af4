"""Errors fegran raises on purpose (the command line maps them to exit codes)."""
from __future__ import annotations

import math
from typing import Optional


class ParameterError(ValueError):
    """A parameter outside its allowed range; the message names both (exit code 2)."""

    def __init__(self, name: str, value, allowed: str):
        self.name, self.value, self.allowed = name, value, allowed
        super().__init__(f"{name} must be {allowed}; got {name} = {value!r}")


class ConvergenceError(RuntimeError):
    """A solver did not converge.  ``history`` holds residual norms, ``path`` the saved last iterate.

    A step of :mod:`fegran.api` sets ``result`` to its failed result (``result.as_dict()`` is the
    command's ``--json`` answer of the failure, exit code 3) before raising.
    """

    result = None

    def __init__(self, message: str, history=None, path=None):
        self.history = list(history or [])
        self.path = path
        tail = ""
        if self.history:
            tail = " residual history: " + ", ".join(f"{r:.3e}" for r in self.history[-8:])
        if path:
            tail += f"; last iterate saved to {path}"
        super().__init__(message + tail)


def require_positive(name: str, value: float) -> float:
    value = float(value)
    if not (value > 0.0) or value != value or value == float("inf"):
        raise ParameterError(name, value, "> 0 (finite)")
    return value


def require_finite(name: str, value: float, lo: float = -math.inf, hi: float = math.inf,
                   allowed: Optional[str] = None) -> float:
    """``value`` finite and in ``[lo, hi]``, else ParameterError."""
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ParameterError(name, value, allowed or f"finite, in [{lo:g}, {hi:g}]")
    return v


#: the aspect ratios fegran accepts: outside, the box degenerates (zero-height cells, a meaningless multiplier)
DELTA_RANGE = (1e-3, 1e3)


def require_delta(name: str, value: float) -> float:
    """An aspect ratio ``L_y/L_x`` in :data:`DELTA_RANGE`, else ParameterError."""
    lo, hi = DELTA_RANGE
    return require_finite(name, value, lo, hi, f"in [{lo:g}, {hi:g}] (the aspect ratio L_y/L_x)")


class Interrupted(RuntimeError):
    """The run was interrupted (SIGINT); the message says where its checkpoint is (exit code 130)."""
