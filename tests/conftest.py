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


def mpirun_env() -> dict:
    """The environment for an ``mpirun`` started from the tests: this process has initialised MPI
    (singleton), and its own OMPI_*/PMIX_* variables would confuse mpirun; the settings above stay."""
    keep = ("OMPI_ALLOW_RUN_AS_ROOT", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "OMPI_MCA_rmaps_base_oversubscribe",
            "OMPI_MCA_btl_tcp_if_include")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_")) or k in keep}
    env["OMP_NUM_THREADS"] = "1"
    return env


def serial_and_two_ranks(cmd: list, argv: list, tmp_path, timeout: float = 600) -> dict:
    """``{1: json, 2: json}``: the ``--json`` answers of ``cmd + argv`` run serially and under ``mpirun -n 2``,
    each with its own ``--out`` under ``tmp_path``."""
    import json
    import subprocess

    out = {}
    for n in (1, 2):
        pre = ["mpirun", "-n", "2"] if n == 2 else []
        p = subprocess.run(pre + cmd + argv + ["--out", str(tmp_path / f"r{n}")], capture_output=True,
                           text=True, timeout=timeout, env=mpirun_env())
        assert p.returncode == 0, p.stderr[-2000:]
        out[n] = json.loads(p.stdout)
    return out


def json_failure(stdout: str, code: int) -> dict:
    """``--json`` on a failed run: stdout is exactly one strict JSON object, ``ok: false`` with the exit code."""
    import json

    def no_constants(c):
        raise ValueError(f"non-strict JSON constant {c}")
    obj = json.loads(stdout, parse_constant=no_constants)
    assert isinstance(obj, dict) and obj["ok"] is False and obj["exit_code"] == code, stdout
    assert stdout.count("\n") == 1 and obj["error"], stdout
    return obj
