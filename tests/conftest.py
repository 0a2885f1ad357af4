"""Shared test set-up: headless plotting, one BLAS thread, mpirun allowed as root."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# OpenMPI refuses root unless told; CI runs as root.
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
os.environ.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
os.environ.setdefault("OMPI_MCA_btl_tcp_if_include", "lo")     # one machine: loopback (quiet Open MPI 5)

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


@pytest.fixture
def fegran_cmd():
    """argv prefix that runs the fegran command with this interpreter."""
    return [PYTHON, "-m", "fegran"]


def json_failure(stdout: str, code: int) -> dict:
    """``--json`` on a failed run: stdout is exactly one strict JSON object, ``ok: false`` with the exit code."""
    import json

    def no_constants(c):
        raise ValueError(f"non-strict JSON constant {c}")
    obj = json.loads(stdout, parse_constant=no_constants)
    assert isinstance(obj, dict) and obj["ok"] is False and obj["exit_code"] == code, stdout
    assert stdout.count("\n") == 1 and obj["error"], stdout
    return obj
