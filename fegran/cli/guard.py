"""Guards of the command line: one clean answer under MPI, output locations, lock files, memory.

* :func:`run_command` runs a subcommand and maps every failure to one exit
  code and one message.  Under ``mpirun`` the ranks agree on the outcome
  (a non-blocking all-reduce on a private communicator): when every rank
  finishes, rank 0 prints the one message and all ranks return the same
  code; when a rank fails while others are still inside the computation
  (they would wait forever in the next collective operation), the failing
  rank prints its message and calls ``MPI_Abort`` with the exit code after
  a grace period (``FEGRAN_MPI_GRACE`` seconds, default 3), and Open MPI
  ends every rank with that code.
* :func:`check_out_dir` / :func:`check_out_file`: an output location is
  validated before anything is computed (``ParameterError``, exit 2).
* :func:`lock_out`: a lock file (``DIR/.fegran.lock``, ``flock``) refuses a
  second run on the same output directory; the kernel drops the lock when the
  process ends, however it ends.
* :func:`check_memory`: a rough estimate of the memory a mesh needs, refused
  above what the machine has unless the user insists.

Exit codes: 0 success, 1 an I/O error (one line) or an internal error (a bug:
traceback), 2 bad input
(nothing computed), 3 a solver did not converge (a JSON object says so),
130 interrupted (SIGINT).
"""
from __future__ import annotations

import logging
import math
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Callable, Optional

from fegran.base.errors import (DELTA_RANGE, ConvergenceError, Interrupted, ParameterError,  # noqa: F401
                                require_delta, require_finite)

log = logging.getLogger("fegran")

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_CONVERGENCE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _grace() -> float:
    try:
        return max(0.0, float(os.environ.get("FEGRAN_MPI_GRACE", "3")))
    except ValueError:
        return 3.0


def classify(exc: BaseException, prog: str):
    """``(exit code, message)`` of an exception raised by a subcommand."""
    if isinstance(exc, ParameterError):
        return EXIT_INPUT, f"{prog}: error: {exc}"
    if isinstance(exc, ConvergenceError):
        return EXIT_CONVERGENCE, f"{prog}: not converged: {exc}"
    if isinstance(exc, Interrupted):
        return EXIT_INTERRUPTED, f"{prog}: {exc}"
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED, f"{prog}: interrupted"
    if isinstance(exc, SystemExit):
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        return code, (None if isinstance(exc.code, int) or exc.code is None else str(exc.code))
    if isinstance(exc, OSError):         # the file system refused (full, permissions, a directory in the way)
        return EXIT_INTERNAL, f"{prog}: error: cannot read or write a file: {exc}"
    if isinstance(exc, MemoryError):
        return EXIT_INPUT, f"{prog}: error: out of memory ({exc}); use a smaller mesh"
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return EXIT_INTERNAL, f"{tb}{prog}: internal error (a bug in fegran): {type(exc).__name__}: {exc}"


#: ``(exit code, message)`` of the last failed :func:`run_command` on this rank (rank 0 holds the one
#: message of an MPI run); :func:`fegran.cli.main` turns it into the ``--json`` answer of a failure
last_failure: Optional[tuple] = None


def failure_json(code: int, msg: Optional[str]) -> dict:
    """The one JSON object ``--json`` prints for a run that ends with ``code`` and printed no answer itself
    (exit 2, 1 or 130; a non-converged solve, exit 3, prints its own object with the history)."""
    text = (msg or "").strip().splitlines()
    return {"ok": False, "exit_code": int(code), "error": text[-1] if text else f"failed with exit code {code}"}


def _say(msg: Optional[str]) -> None:
    if msg:
        sys.stderr.write(msg.rstrip("\n") + "\n")
        sys.stderr.flush()
    sys.stdout.flush()


def run_command(func: Callable, args, prog: str) -> int:
    """Run ``func(args)``; return its exit code, the same on every rank, with one message on stderr."""
    from mpi4py import MPI

    _sigterm_as_interrupt()
    world = MPI.COMM_WORLD
    if world.size == 1:
        try:
            return int(func(args) or 0)
        except BaseException as e:       # noqa: B902 (SIGINT, SystemExit included: one clean line)
            code, msg = classify(e, prog)
            _say(msg)
            _remember(code, msg)
            return code
        finally:
            release_locks()
    import numpy as np

    gcomm = world.Dup()                  # private: never mixes with the computation's collectives
    code, msg, said = 0, None, None
    try:
        code = int(func(args) or 0)
    except BaseException as e:           # noqa: B902
        code, msg = classify(e, prog)
        if code == 0:
            msg = None
        if code == EXIT_INTERRUPTED:
            # mpirun ends every rank soon after Ctrl-C: say it (rank 0) and free the lock at once
            release_locks()
            if world.rank == 0:
                _say(msg)
            said, msg = msg, None
    mine = np.array([code], dtype="i")
    worst = np.zeros(1, dtype="i")
    req = gcomm.Iallreduce(mine, worst, op=MPI.MAX)
    if code == 0:
        req.Wait()                       # the others finish, fail together, or abort this rank
    else:
        deadline = time.monotonic() + _grace()
        while not req.Test():
            if time.monotonic() > deadline:
                # the other ranks are still computing (or wait in a collective that this
                # rank will never join): end them all, with this rank's code
                _say(f"{msg or prog + ': failed'} (rank {world.rank} of {world.size}; ending all ranks)")
                release_locks()
                world.Abort(code)
            time.sleep(0.005)
    total = int(worst[0])
    if total != 0:
        msgs = gcomm.allgather(msg)
        one = next((m for m in msgs if m), None)
        if world.rank == 0:
            _say(one)
        _remember(total, one or said)
    release_locks()
    gcomm.Free()
    return total


def _remember(code: int, msg: Optional[str]) -> None:
    global last_failure
    last_failure = (code, msg) if code != 0 else None


def check_parsed(args, prog: str, lists=("only", "deltas")) -> None:
    """argparse turns a value ``--`` (``--a=--``) into an empty list: refuse it like any bad value (exit 2)."""
    for k, v in vars(args).items():
        if isinstance(v, list) and k not in lists:
            msg = f"{prog}: error: argument --{k.replace('_', '-')}: expected one value, got {v!r}"
            _say(msg)
            _remember(EXIT_INPUT, msg)
            raise SystemExit(EXIT_INPUT)


def _sigterm_as_interrupt() -> None:
    """SIGTERM (what ``mpirun`` sends every rank on Ctrl-C, and ``kill``'s default) ends a run as SIGINT does."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt
    try:
        signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):          # not the main thread
        pass


# --------------------------------------------------------------------------- output locations
def _first_existing(p: Path) -> Path:
    p = Path(os.path.abspath(p))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(name: str, path) -> Optional[Path]:
    """Raise :class:`~fegran.base.errors.ParameterError` unless ``path`` is (or can be made) a writable directory.

    Nothing is created.  ``None`` passes (no output requested).
    """
    if path is None:
        return None
    s = str(path)
    if s.strip() == "" or "\0" in s:
        raise ParameterError(name, s, "a directory path (not empty)")
    p = Path(s)
    try:
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                raise ParameterError(name, s, "a directory (it is an existing file)")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ParameterError(name, s, "a writable directory (no write permission)")
            return p
        base = _first_existing(p)
        if not base.is_dir():
            raise ParameterError(name, s, f"a directory that can be created ({base} is a file, not a directory)")
        if not os.access(base, os.W_OK | os.X_OK):
            raise ParameterError(name, s, f"a directory that can be created (no write permission in {base})")
    except OSError as e:                 # e.g. name too long
        raise ParameterError(name, s, f"a usable directory path ({e.strerror or e})") from None
    return p


def check_out_file(name: str, path) -> Path:
    """An output *file* (e.g. ``fegran mesh -o X.xdmf``): its directory must be usable."""
    p = Path(str(path))
    if p.exists() and p.is_dir():
        raise ParameterError(name, str(p), "a file name (it is an existing directory)")
    check_out_dir(name, p.parent if str(p.parent) else Path("."))
    return p


# --------------------------------------------------------------------------- lock files
_LOCKS = []


def lock_out(path, name: str = "out") -> None:
    """Take ``path/.fegran.lock`` (creating ``path``) or raise ParameterError if another run holds it.

    Collective under MPI (rank 0 locks, all ranks learn the outcome).  Released
    by :func:`release_locks` (called by :func:`run_command`) or when the
    process ends.
    """
    if path is None:
        return
    import fcntl

    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    err = None
    if comm.rank == 0:
        p = Path(path)
        lock = p / ".fegran.lock"
        created = []                     # directories made here: removed again if the run leaves them empty
        q = Path(os.path.abspath(p))
        while not q.exists() and q != q.parent:
            created.append(q)
            q = q.parent
        try:
            p.mkdir(parents=True, exist_ok=True)
            fh = open(lock, "a+")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.seek(0)
                who = fh.read().strip() or "another process"
                fh.close()
                err = (name, str(path), f"a directory no other fegran run is using (locked by {who})")
            else:
                fh.seek(0)
                fh.truncate()
                fh.write(f"fegran pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
                fh.flush()
                _LOCKS.append((lock, fh, created))
        except OSError as e:
            err = (name, str(path), f"a directory that can be created and locked ({e.strerror or e})")
    if comm.size > 1:
        err = comm.bcast(err, root=0)
    if err is not None:
        raise ParameterError(*err)


def release_locks() -> None:
    while _LOCKS:
        lock, fh, created = _LOCKS.pop()
        try:
            os.remove(lock)
        except OSError:
            pass
        fh.close()
        for d in created:                # innermost first; only if nothing was written into them
            try:
                d.rmdir()
            except OSError:
                break


# --------------------------------------------------------------------------- memory
#: rough bytes per mesh unit (nx*ny for P1, 4 nx*ny for P2), measured with /usr/bin/time on
#: this machine (steady P1 LU: ~3 kB per unit at 192x96, evolve: ~13 kB), doubled for safety
BYTES_PER_UNIT = {"steady": 8e3, "continue": 12e3, "evolve": 25e3}
BASE_BYTES = 0.3e9


def available_memory() -> float:
    """Bytes the machine can give (MemAvailable of /proc/meminfo, else physical memory).

    ``FEGRAN_MEMORY_AVAILABLE`` (bytes) overrides it, e.g. to leave room for other jobs (and for tests).
    """
    env = os.environ.get("FEGRAN_MEMORY_AVAILABLE")
    if env:
        try:
            return float(env)
        except ValueError:
            log.warning("FEGRAN_MEMORY_AVAILABLE=%r is no number; ignored", env)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def check_memory(kind: str, nx: int, ny: int, degree: int = 1, insist: bool = False,
                 option: str = "no-memory-check") -> float:
    """Refuse a mesh whose estimated memory exceeds the machine's (ParameterError on ``nx``)."""
    units = float(nx) * float(ny) * degree * degree
    need = BASE_BYTES + BYTES_PER_UNIT[kind] * units
    have = available_memory()
    if need > have and not insist:
        raise ParameterError("nx", nx, f"small enough for this machine: --nx {nx} --ny {ny} (P{degree}) needs "
                             f"about {need / 1e9:.3g} GB, {have / 1e9:.3g} GB available "
                             f"(give --{option} to insist)")
    if need > have:
        log.warning("the mesh needs about %.3g GB, more than the %.3g GB available (--%s given)",
                    need / 1e9, have / 1e9, option)
    return need


def check_box_mesh(args) -> None:
    """``--nx``, ``--ny`` (cells, >= 2) and ``--beta`` (grading, in [0, 10]) of the 2D commands."""
    for name in ("nx", "ny"):
        if getattr(args, name) < 2:
            raise ParameterError(name, getattr(args, name), "an integer >= 2")
    if not (math.isfinite(args.beta) and 0 <= args.beta <= 10):
        raise ParameterError("beta", args.beta, "in [0, 10]")


# --------------------------------------------------------------------------- PETSc options
def check_petsc_options(text: str, prefix: str = "fegran_", name: str = "petsc-options") -> None:
    """Insert ``text`` into the PETSc options database after checking it (ParameterError if PETSc refuses).

    Checks the form (``-option [value] ...``), every ``-<prefix>{snes,ksp,pc}_type``
    against PETSc's registered types, and then lets a throwaway SNES (with
    its KSP and PC) read all options, so a bad number or type is reported here,
    before any work, and not as a PETSc traceback later.  Identical on every rank.
    """
    import shlex

    if not text:
        return
    from petsc4py import PETSc

    try:
        tokens = shlex.split(text)
    except ValueError as e:
        raise ParameterError(name, text, f"a list of PETSc options ({e})") from None
    if tokens and not tokens[0].startswith("-"):
        raise ParameterError(name, text, "PETSc options of the form '-name [value] ...'")
    kinds = {"snes": PETSc.SNES, "ksp": PETSc.KSP, "pc": PETSc.PC}
    types = {}
    for i, tok in enumerate(tokens):
        for kind in kinds:
            if tok.lstrip("-").endswith(f"{kind}_type") and tok.lstrip("-").startswith(prefix):
                if i + 1 >= len(tokens) or tokens[i + 1].startswith("-"):
                    raise ParameterError(name, text, f"{tok} followed by a {kind.upper()} type")
                types[tok] = (kind, tokens[i + 1])
    PETSc.Sys.pushErrorHandler("ignore")
    try:
        for tok, (kind, value) in types.items():
            obj = kinds[kind]().create(PETSc.COMM_SELF)
            try:
                obj.setType(value)
            except PETSc.Error:
                raise ParameterError(name, text, f"options with known PETSc types: {tok} {value} is no "
                                     f"{kind.upper()} type of this PETSc") from None
            finally:
                obj.destroy()
        opts = PETSc.Options()
        opts.insertString(text)
        snes = PETSc.SNES().create(PETSc.COMM_SELF)
        try:
            snes.setOptionsPrefix(prefix)
            snes.setFromOptions()
        except PETSc.Error as e:
            for tok in tokens:           # leave the database as it was
                if tok.startswith("-") and not _is_number(tok):
                    opts.delValue(tok[1:])
            raise ParameterError(name, text, f"options PETSc accepts (PETSc error {e.ierr} while reading them)") \
                from None
        finally:
            snes.destroy()
    finally:
        PETSc.Sys.popErrorHandler()


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- mesh files
def check_mesh_file(path, name: str = "mesh") -> None:
    """Check that ``path`` is an XDMF file of a 2D triangle mesh (``fegran mesh`` output), before reading.

    Reads only the XML (and that the HDF5 files it names exist): empty files,
    random bytes, other programs' XDMF, fegran's own field files (e.g.
    ``density.xdmf``, whose grid is not ``"Grid"``) and 3D meshes are refused
    with what was expected.
    """
    import xml.etree.ElementTree as ET

    p = Path(str(path))
    want = "an XDMF mesh file of 2D triangles from `fegran mesh`"
    if not p.is_file():
        raise ParameterError(name, str(p), f"{want} (no such file)")
    if p.stat().st_size == 0:
        raise ParameterError(name, str(p), f"{want} (the file is empty)")
    try:
        root = ET.parse(str(p)).getroot()
    except (ET.ParseError, UnicodeDecodeError, ValueError) as e:
        raise ParameterError(name, str(p), f"{want} (not XML: {e})") from None
    if root.tag.lower() != "xdmf":
        raise ParameterError(name, str(p), f"{want} (the XML root is <{root.tag}>, not <Xdmf>)")
    grids = [g for g in root.iter() if g.tag == "Grid"]
    mesh_grids = [g for g in grids if g.get("Name") == "Grid" and g.find("Topology") is not None]
    if not mesh_grids:
        found = sorted({g.get("Name", "?") for g in grids})
        raise ParameterError(name, str(p), f"{want} (no mesh grid named 'Grid'; grids found: {found}; "
                             "a field file such as density.xdmf or steady.xdmf is not a mesh)")
    g = mesh_grids[0]
    topo, geom = g.find("Topology"), g.find("Geometry")
    ttype = (topo.get("TopologyType") or topo.get("Type") or "").lower()
    if ttype != "triangle":
        raise ParameterError(name, str(p), f"{want} (its cells are {ttype or 'unknown'!r}, expected 'triangle')")
    gtype = (geom.get("GeometryType") or geom.get("Type") or "").upper() if geom is not None else ""
    if gtype != "XY":
        raise ParameterError(name, str(p), f"{want} (its geometry is {gtype or 'missing'!r}, expected 'XY': "
                             "2D coordinates)")
    for item in g.iter("DataItem"):
        if (item.get("Format") or "").upper() == "HDF":
            h5 = (item.text or "").strip().split(":")[0]
            if h5 and not (p.parent / h5).is_file():
                raise ParameterError(name, str(p), f"{want} (its data file {h5} is missing)")


def read_mesh_checked(path, comm, name: str = "mesh"):
    """:func:`check_mesh_file`, then read it with dolfinx and check that it covers the reference square."""
    import numpy as np
    from mpi4py import MPI

    from fegran.base.io import read_mesh

    check_mesh_file(path, name)
    err = None
    mesh = None
    try:
        mesh = read_mesh(path, comm)
    except Exception as e:               # a corrupt HDF5 file, wrong sizes, ...
        err = f"{type(e).__name__}: {e}"
    errs = comm.allgather(err)
    if any(errs):
        raise ParameterError(name, str(path), "an XDMF mesh file dolfinx can read "
                             f"({next(e for e in errs if e)})")
    x = mesh.geometry.x[:, :2]
    lo = comm.allreduce(x.min(axis=0) if x.size else np.full(2, np.inf), op=MPI.MIN)
    hi = comm.allreduce(x.max(axis=0) if x.size else np.full(2, -np.inf), op=MPI.MAX)
    if mesh.topology.dim != 2 or not (np.allclose(lo, 0.0, atol=1e-10) and np.allclose(hi, 1.0, atol=1e-10)):
        raise ParameterError(name, str(path), "a mesh of the reference square [0,1]^2 "
                             f"(this one spans {lo.tolist()} - {hi.tolist()}, dimension {mesh.topology.dim})")
    return mesh


def remove_previous(out, names) -> list:
    """Remove an earlier run's result files ``names`` from ``out`` (rank 0; collective); their names."""
    from mpi4py import MPI

    if out is None:
        return []
    comm = MPI.COMM_WORLD
    gone = []
    if comm.rank == 0:
        for name in names:
            f = Path(out) / name
            if f.is_file():
                f.unlink()
                gone.append(name)
    if comm.size > 1:
        gone = comm.bcast(gone, root=0)
    if gone:
        log.info("removed the previous run's %s from %s", ", ".join(gone), out)
    return gone
