"""The benchmarks' driver: run a script's ``--worker`` mode on 1 or more MPI ranks and collect its JSON rows.

Each rank count runs in its own process (``mpirun -n N`` for N > 1), with one
BLAS thread per rank, so the timings of different rank counts do not share a
process.  The worker prints one JSON object per line on rank 0; lines of its
stderr that start with ``#`` are passed on (per-run notes), the rest is shown
only when the worker fails.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import List, Optional, Sequence

ENV = dict(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
           OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1")


def run_worker(script: str, worker_args: Sequence[str], ranks: int) -> Optional[List[dict]]:
    """The JSON rows ``script --worker worker_args`` printed on ``ranks`` ranks; None (stderr shown) if it failed."""
    cmd = [sys.executable, os.path.abspath(script), "--worker", *worker_args]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    pr = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, **ENV))
    sys.stderr.write("".join(line + "\n" for line in pr.stderr.splitlines() if line.startswith("#")))
    if pr.returncode != 0:
        sys.stderr.write(pr.stderr[-3000:])
        return None
    return [json.loads(line) for line in pr.stdout.splitlines() if line.startswith("{")]
