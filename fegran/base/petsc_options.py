"""One convention for PETSc options: fegran's defaults under an explicit prefix; the user's options win.

Every PETSc object fegran builds (the steady SNES, the continuation's tangent
KSP, the time stepper's SNES, the SLEPc eigensolvers) has an options prefix
(``fegran_``, ``fegran_evolve_``, ``fegran_stability_``) and a dict of
defaults.  The defaults live in an :class:`Options` object, not in PETSc's
options database: they are inserted only while fegran configures or runs the
object (:meth:`Options.active`) and are removed afterwards.  So

* whatever the user put into the database under the prefix (command line,
  ``PETSC_OPTIONS``, ``fegran --petsc-options``) always wins, and
* the database never holds a default that an earlier solver left behind.

Options that PETSc reads late (MUMPS's ``mat_mumps_icntl_*`` at the first
factorisation, the AMG of :class:`fegran.steady.bordered_amg.BorderedAMG` at every
Jacobian) are present because the solve runs inside :meth:`Options.active`.
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Dict, Iterator, Optional

from petsc4py import PETSc

OptionDict = Dict[str, Optional[str]]


class Options:
    """Defaults (keys without prefix; ``None`` for a flag) of the PETSc objects under ``prefix``."""

    def __init__(self, prefix: str, defaults: Dict[str, object]):
        self.prefix = prefix
        self.defaults: OptionDict = {k: (None if v is None else str(v)) for k, v in defaults.items()}

    def user(self) -> OptionDict:
        """The options the user set under the prefix (keys without prefix)."""
        n = len(self.prefix)
        return {k[n:]: (v if v != "" else None) for k, v in PETSc.Options().getAll().items()
                if k.startswith(self.prefix)}

    @property
    def effective(self) -> OptionDict:
        """The defaults with the user's options applied: what the objects use."""
        out = dict(self.defaults)
        out.update(self.user())
        return out

    @contextmanager
    def active(self) -> Iterator[None]:
        """The defaults the user did not set are in the database for the duration, then removed.

        Also the place where PETSc runs: SIGINT/SIGTERM are deferred to the end of the block
        (:func:`deferred_interrupts`).
        """
        db = PETSc.Options()
        added = []
        for k, v in self.defaults.items():
            key = self.prefix + k
            if not db.hasName(key):
                db.setValue(key, "" if v is None else v)
                added.append(key)
        try:
            with deferred_interrupts():
                yield
        finally:
            for key in added:
                db.delValue(key)

    def configure(self, obj) -> None:
        """``obj.setOptionsPrefix(prefix)`` and ``obj.setFromOptions()`` with the defaults active."""
        obj.setOptionsPrefix(self.prefix)
        with self.active():
            obj.setFromOptions()


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """SIGINT and SIGTERM that arrive inside the block are delivered when it ends.

    A Python exception raised in a PETSc callback (residual, Jacobian,
    preconditioner) does not reliably leave ``SNES.solve``: petsc4py 3.22
    turns a KeyboardInterrupt there into a failed solve, which a time
    stepper would retry with a smaller step.  So while PETSc runs, a signal
    is only recorded; at the end of the block the previous handler gets it
    (Python's: KeyboardInterrupt; fegran's CLI maps SIGTERM to the same).
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for s in sigs:
            signal.signal(s, old[s])
        for signum in pending[:1]:
            handler = old[signum]
            if callable(handler):
                handler(signum, None)                 # e.g. raises KeyboardInterrupt
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def snes_reason_name(reason: int) -> str:
    """The ``PETSc.SNES.ConvergedReason`` name of ``reason`` (e.g. ``"DIVERGED_MAX_IT"``)."""
    R = PETSc.SNES.ConvergedReason
    for name in dir(R):
        if not name.startswith("_") and name != "ITERATING" and getattr(R, name) == reason:
            return name
    return str(reason)


__all__ = ["Options", "deferred_interrupts", "snes_reason_name"]
