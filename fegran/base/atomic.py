"""The one way fegran writes a file: atomically (a reader never sees half a file).

Every file is written under a temporary name in its target directory and
renamed into place (``os.replace``, atomic on POSIX) only when complete; on
an exception the temporary file is removed and an existing file is left as
it was.  The temporary name keeps the final suffix, so writers that choose
the format from the suffix (matplotlib, imageio, ``numpy.savez``) work on it.

* :func:`atomic_path` -- the context manager every writer uses (collective
  over an optional MPI communicator: rank 0 owns the file system operations);
* :func:`write_text` -- text files (JSON, CSV, Markdown);
* :func:`save_figure` -- matplotlib figures.

An XDMF pair (``name.xdmf`` + ``name.h5``, whose ``.xdmf`` names its ``.h5``)
is staged in a temporary directory by :mod:`fegran.base.io` and moved into place
with the same rename, ``.h5`` first.

A leaf module: no fegran, dolfinx or matplotlib import.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Union

PathLike = Union[str, os.PathLike]


@contextmanager
def atomic_path(path: PathLike, comm=None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` only on success.

    Collective over ``comm`` (an mpi4py communicator; default: serial): rank 0
    creates the directory and the temporary file, every rank gets the same
    temporary name, and the file is renamed only if every rank succeeded.
    """
    path = Path(path)
    rank = comm.rank if comm is not None else 0
    tmp = None
    if rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp makes 0600; give the final file the usual mode
    if comm is not None:
        tmp = comm.bcast(tmp, root=0)
    ok = False
    try:
        yield Path(tmp)
        ok = True
    finally:
        if comm is not None:
            from mpi4py import MPI

            ok = comm.allreduce(ok, op=MPI.LAND)
        if rank == 0:
            if ok:
                os.replace(tmp, path)
            elif os.path.exists(tmp):
                os.remove(tmp)


def write_text(path: PathLike, text: str, comm=None) -> Path:
    """Write ``text`` to ``path`` atomically (rank 0 writes when ``comm`` is given)."""
    with atomic_path(path, comm) as tmp:
        if comm is None or comm.rank == 0:
            tmp.write_text(text)
    return Path(path)


def save_figure(fig, path: PathLike, **savefig_kw) -> Path:
    """``fig.savefig`` to ``path`` atomically (serial; the format follows the suffix)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **savefig_kw)
    return Path(path)


__all__ = ["atomic_path", "write_text", "save_figure"]
