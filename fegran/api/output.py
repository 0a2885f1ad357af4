"""Where a step writes: the output directory, claimed once every argument is checked."""
from __future__ import annotations

from pathlib import Path
from typing import Callable, List, Optional, Union

from mpi4py import MPI

PathLike = Union[str, Path]

#: ``before_writing()``: called once, after every check and before the step computes or writes; the
#: command line takes its lock on ``--out`` there and removes the previous run's files (their names:
#: the return value, or ``None``)
BeforeWriting = Optional[Callable[[], Optional[List[str]]]]


def claim(out: Optional[PathLike], before_writing: BeforeWriting = None) -> List[str]:
    """Run ``before_writing`` (if given), else create ``out`` (rank 0; collective); the names it removed."""
    removed = None
    if before_writing is not None:
        removed = before_writing()
    elif out is not None:
        comm = MPI.COMM_WORLD
        if comm.rank == 0:
            Path(out).mkdir(parents=True, exist_ok=True)
        comm.barrier()
    return list(removed or [])


def head(p) -> dict:
    """The parameters at the top of the 1D answers: the paper's ``L``, the set's ``L_crs``, the set."""
    crs = p.relations
    return {"L": float(p.L), "L_crs": p.L_crs, "crs": crs.name, "a": getattr(crs, "a", None)}
