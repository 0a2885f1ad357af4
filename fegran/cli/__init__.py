"""The ``fegran`` command.  Each topic registers its subcommands from its own module.

Contract for every subcommand: ``--crs grossman|jr`` and ``--a``; ``--json`` prints
exactly one JSON object on stdout (rank 0 only under MPI), logs go to stderr;
bad parameters exit with code 2 and a message naming the parameter and its
allowed range, leaving nothing half-written on disk.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Callable, List, Optional

from fegran.base.jsonutil import dumps, jsonable

# Topic modules; each defines ``register(subparsers)``.
_TOPICS = ["fegran.cli.strip", "fegran.cli.steady", "fegran.cli.continue_", "fegran.cli.wnl", "fegran.cli.evolve",
           "fegran.cli.mesh", "fegran.cli.dispersion", "fegran.cli.states", "fegran.cli.phase",
           "fegran.cli.selection",
           "fegran.cli.reproduce"]

log = logging.getLogger("fegran")

__all__ = ["main", "build_parser", "configure_logging", "add_common", "crs_and_L", "emit"]


def add_common(p: argparse.ArgumentParser, L: bool = True, f: bool = True) -> None:
    """Options shared by the physics subcommands."""
    if L:
        p.add_argument("--L", type=float, default=12500.0, help="the paper's coefficient L (default 1.25e4); "
                       "with --crs jr it is converted to the JR coefficient of the same physical box")
    if f:
        p.add_argument("--f", type=float, default=0.0378, help="area fraction f, in (0, f_max(L))")
    p.add_argument("--crs", choices=["grossman", "jr"], default="grossman", help="constitutive relations")
    p.add_argument("--a", type=float, default=None, help="Grossman free-volume constant a (default 1-sqrt(3/8))")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")


def crs_and_L(args):
    """The CR set of ``--crs/--a`` and its scaled coefficient for the paper's ``--L``."""
    from fegran.constitutive.relations import A_GROSSMAN, get_crs
    from fegran.base.errors import ParameterError, require_positive

    a = A_GROSSMAN if args.a is None else args.a
    if args.crs != "grossman" and args.a is not None:
        raise ParameterError("a", args.a, "unset with --crs jr (a is the Grossman free-volume constant)")
    if not (0.0 <= a < 1.0):
        raise ParameterError("a", a, "in [0, 1)")
    crs = get_crs(args.crs, a)
    L = require_positive("L", getattr(args, "L", 12500.0))
    if L > 1e18:        # above it f_max(L) < 1e-8, the smallest f accepted: no admissible f (and f_max is slow)
        raise ParameterError("L", L, "in (0, 1e18] (above it no area fraction f is admissible)")
    return crs, crs.convert_L(L)


def _rank() -> int:
    try:
        from mpi4py import MPI
        return MPI.COMM_WORLD.rank
    except Exception:  # pragma: no cover
        return 0


#: set by :func:`emit`: the command printed its answer (on failure too: exit 3 carries the history)
_emitted = False


def emit(args, result: dict, human: Optional[Callable[[dict], str]] = None) -> None:
    """Print the result: one JSON object with ``--json``, else a short human summary (rank 0)."""
    global _emitted
    _emitted = True
    if _rank() != 0:
        return
    if getattr(args, "json", False):
        sys.stdout.write(dumps(result) + "\n")
    else:
        if human is not None:
            sys.stdout.write(human(result) + "\n")
        else:
            for k, v in jsonable(result).items():
                if not isinstance(v, (list, dict)):
                    sys.stdout.write(f"{k:>20s} = {v}\n")
    sys.stdout.flush()


class _Parser(argparse.ArgumentParser):
    """argparse, remembering its one error line for the ``--json`` answer (subparsers inherit the class)."""

    last_error: Optional[str] = None

    def error(self, message: str):
        _Parser.last_error = f"{self.prog}: error: {message}"
        super().error(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fegran", description=__doc__.splitlines()[0])
    from fegran import __version__
    p.add_argument("--version", action="version", version=f"fegran {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _TOPICS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:      # topic not written yet
                continue
            raise
        mod.register(sub)
    return p


class _Stderr(logging.StreamHandler):
    """A handler on whatever ``sys.stderr`` is when a record is emitted (pytest swaps it per test)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):      # StreamHandler.__init__ assigns it; the property always wins
        pass


class _QuietRoot(logging.Filter):
    """Drops records below WARNING that are logged *directly* on the root logger, unless ``-v``.

    That is where the JIT's compiler chatter comes from: FFCx runs cffi with
    ``verbose=True``, whose setuptools build logs every ``gcc`` command line at
    INFO on the root logger, and FFCx's import installs a root handler
    (``logging.basicConfig()``).  A logger filter sees only the records of its
    own logger, so records of other loggers that propagate to the root (a
    library's warnings, or the user's own logging) pass unchanged; the root
    logger's level and handlers are left alone.
    """

    verbose = False

    def filter(self, record: logging.LogRecord) -> bool:
        return self.verbose or record.levelno >= logging.WARNING


_HANDLER: Optional[logging.Handler] = None
_QUIET_ROOT = _QuietRoot()


def configure_logging(verbose: bool = False) -> None:
    """fegran's logging for the command line; idempotent (one handler, however often ``main`` runs).

    fegran logs through the ``"fegran"`` logger only: progress at INFO (rank 0
    only under mpirun: every rank computes the same diagnostics), debug with
    ``-v``.  The JIT's compiler lines are silent unless ``-v`` (:class:`_QuietRoot`).
    """
    global _HANDLER
    if _HANDLER is None:
        _HANDLER = _Stderr()
        _HANDLER.setFormatter(logging.Formatter("fegran: %(message)s"))
        log.addHandler(_HANDLER)
        log.propagate = False
        logging.getLogger().addFilter(_QUIET_ROOT)
    _QUIET_ROOT.verbose = bool(verbose)
    log.setLevel(logging.DEBUG if verbose else (logging.INFO if _rank() == 0 else logging.WARNING))


def _json_failure(code: int, msg: Optional[str]) -> None:
    """``--json`` answers every failure with one JSON object on stdout (rank 0), as it answers success."""
    from fegran.cli.guard import failure_json

    if _rank() == 0:
        sys.stdout.write(dumps(failure_json(code, msg)) + "\n")
        sys.stdout.flush()


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:         # argparse refused the command line (its message is on stderr)
        if e.code not in (0, None) and "--json" in argv:
            _json_failure(int(e.code) if isinstance(e.code, int) else 2,
                          _Parser.last_error or "invalid command line (see stderr)")
        raise
    configure_logging(getattr(args, "verbose", False))
    from fegran.cli import guard

    prog = f"fegran {args.command}"
    guard.last_failure = None
    try:
        guard.check_parsed(args, prog)
    except SystemExit as e:
        if getattr(args, "json", False):
            _json_failure(int(e.code), (guard.last_failure or (e.code, None))[1])
        raise
    # every failure, on any rank, ends every rank with one exit code and one message (fegran.cli.guard)
    global _emitted
    _emitted = False
    code = guard.run_command(args.func, args, prog)
    # the --json answer of a failure that printed none (a non-converged solve usually prints its own,
    # with the residual history, through emit)
    if code != 0 and not _emitted and getattr(args, "json", False):
        _json_failure(code, (guard.last_failure or (code, None))[1])
    if code == 2:
        raise SystemExit(2)         # as argparse does for bad input
    return code
