"""Errors fegran raises on purpose (the command line maps them to exit codes)."""
from __future__ import annotations


class ParameterError(ValueError):
    """A parameter outside its allowed range; the message names both (exit code 2)."""

    def __init__(self, name: str, value, allowed: str):
        self.name, self.value, self.allowed = name, value, allowed
        super().__init__(f"{name} must be {allowed}; got {name} = {value!r}")


class ConvergenceError(RuntimeError):
    """A solver did not converge.  ``history`` holds residual norms, ``path`` the saved last iterate."""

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


class Interrupted(RuntimeError):
    """The run was interrupted (SIGINT); the message says where its checkpoint is (exit code 130)."""
