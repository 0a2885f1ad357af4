"""Run a fixed set of small fegran commands and compare their JSON before and after a refactoring.

    .venv/bin/python tools/json_check.py run before        # -> /tmp/fegran_json_check/before/*.json
    .venv/bin/python tools/json_check.py run after
    .venv/bin/python tools/json_check.py compare before after
    FEGRAN_SRC=/path/to/other/checkout .venv/bin/python tools/json_check.py run main   # that checkout's fegran

Every command runs in the same scratch folder, so the paths in the JSON are equal between runs.  The
comparison is exact (floats compared as written) apart from the keys in ``TIMING_KEYS`` (wall times,
dates, host) which are dropped wherever they appear; runs under mpirun are compared to ``MPI_RTOL``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = str(ROOT / ".venv" / "bin" / "python")
STORE = Path(os.environ.get("FEGRAN_JSON_CHECK", "/tmp/fegran_json_check"))
WORK = Path(os.environ.get("FEGRAN_JSON_WORK", str(STORE / "work")))

#: keys that hold measured times or where and when a run happened: dropped before comparing
TIMING_KEYS = {"seconds", "_seconds", "wall_time", "wall", "wall_this_call", "steps_per_second", "date",
               "host", "seconds_checks", "seconds_total", "timings", "wall_seconds", "search_seconds", "time_per_step", "seconds_per_step", "elapsed"}

W = str(WORK)
#: name -> argv after ``fegran`` (all with --json; small meshes: the machine is shared)
COMMANDS = {
    "strip": ["strip", "--f", "0.0378"],
    "strip_fe": ["strip", "--f", "0.03", "--method", "fe", "--cells", "100"],
    "strip_jr": ["strip", "--f", "0.0378", "--crs", "jr"],
    "stability": ["stability", "--f", "0.03", "--cells", "100"],
    "stability_curve": ["stability-curve", "--n", "6", "--cells", "80", "--out", W + "/curve"],
    "wnl": ["wnl", "--f", "0.03"],
    "wnl_cheb": ["wnl", "--f", "0.03", "--method", "chebyshev"],
    "steady": ["steady", "--f", "0.03", "--delta", "1", "--nx", "8", "--ny", "8", "--perturb", "8",
               "--out", W + "/steady"],
    "steady_gamg": ["steady", "--f", "0.03", "--delta", "1", "--nx", "8", "--ny", "8", "--perturb", "8",
                    "--solver", "gmres-gamg"],
    "steady_hypre": ["steady", "--f", "0.03", "--delta", "1.5", "--nx", "8", "--ny", "8", "--solver",
                     "gmres-hypre"],
    "continue": ["continue", "--f", "0.03", "--delta-start", "0.8", "--delta-stop", "1.3", "--nx", "6",
                 "--ny", "6", "--max-steps", "12", "--out", W + "/continue"],
    "states": ["states", "--f", "0.03", "--delta", "2", "--nx", "6", "--ny", "8", "--amplitudes", "0.3",
               "--max-per-guess", "2", "--j-max", "2"],
    "dispersion": ["dispersion", "--f", "0.03", "--cells", "80", "--nk", "11", "--delta", "5",
                   "--out", W + "/dispersion"],
    "dispersion_inertial": ["dispersion", "--f", "0.03", "--cells", "60", "--nk", "9", "--model", "inertial",
                            "--tau", "1000", "--out", W + "/dispersion_in"],
    "evolve": ["evolve", "--f", "0.03", "--delta", "2", "--nx", "6", "--t-end", "200", "--snapshot-every", "0",
               "--out", W + "/evolve"],
    "evolve_mode": ["evolve", "--f", "0.03", "--delta", "2", "--nx", "8", "--ny", "8", "--init-mode", "1",
                    "--t-end", "300", "--snapshot-every", "0", "--out", W + "/evolve_mode"],
    "evolve_inertial": ["evolve", "--f", "0.03", "--delta", "2", "--nx", "4", "--model", "inertial",
                        "--t-end", "100", "--snapshot-every", "0", "--out", W + "/evolve_in"],
    "selection": ["selection", "--deltas", "2", "--seeds", "1", "--nx", "4", "--t-end", "2000",
                  "--out", W + "/selection"],
    "phase": ["phase-diagram", "--nL", "2", "--nf", "8", "--L-min", "1e4", "--L-max", "2e4", "--no-png",
              "--out", W + "/phase"],
    "reproduce": ["reproduce", "--quick", "--only", "marginal", "wnl", "states", "--out", W + "/reproduce"],
}
MPI_COMMANDS = {
    "steady_gamg_np2": ["steady", "--f", "0.03", "--delta", "1", "--nx", "8", "--ny", "8", "--perturb", "8",
                        "--solver", "gmres-gamg"],
}

#: the reproduction stages on the settings of tests/test_reproduce.py and tests/test_inertial_science.py,
#: through the Python API (report.json is written by fegran.reproduce.reproduce)
API_SCRIPT = r"""
import json, sys
from pathlib import Path
import fegran.reproduce as rp
from fegran.base.jsonutil import jsonable
out = Path(sys.argv[1])
rp.SETTINGS["tiny"] = {"curve_n": 8, "cells": 80, "nx": 16, "ny": 8, "evolve_nx": 8, "evolve_t_end": 10.0,
                       "coarsen_nx": 6, "coarsen_t_end": 10.0, "coarsen_snap": 0, "probe_t_end": 400.0}
rp.reproduce(out / "core", mode="tiny",
             only=["marginal", "wnl", "steady", "evolve", "fig3", "coarsening", "fig2_compare"])
rp.reproduce(out / "dynamics", mode="quick", only=["dynamics"])
from fegran.reproduce.cache import Context
from fegran.reproduce.inertial import stage_inertial
settings = {"inertial": {"delta": 2.0, "nx": 4, "seeds": 1, "taus": [1000.0], "t_end": 6e4, "jr": False,
                         "disp_cells": 40, "refine": {"nx": 6, "seeds": 1, "taus": []}}}
res = stage_inertial(Context(out=out / "inertial", mode="tiny", settings=settings))
(out / "inertial.json").write_text(json.dumps(jsonable(res), indent=1))
"""


def env():
    e = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMP_NUM_THREADS="1")
    if os.environ.get("FEGRAN_SRC"):         # another checkout's fegran/ (e.g. main's) ahead of the venv's
        e["PYTHONPATH"] = os.environ["FEGRAN_SRC"]
    return e


def run(label: str, only=None) -> None:
    dest = STORE / label
    dest.mkdir(parents=True, exist_ok=True)
    fegran = [PY, "-m", "fegran"]
    jobs = [(n, fegran + a + ["--json"]) for n, a in COMMANDS.items()]
    jobs += [(n, ["mpirun", "-n", "2", PY, "-m", "fegran"] + a + ["--json"]) for n, a in MPI_COMMANDS.items()]
    for name, argv in jobs:
        if only and name not in only:
            continue
        shutil.rmtree(WORK, ignore_errors=True)
        WORK.mkdir(parents=True)
        p = subprocess.run(["nice", "-n", "10"] + argv, capture_output=True, text=True, cwd=WORK, env=env())
        rec = {"argv": argv[argv.index("fegran") + 1:], "returncode": p.returncode}
        try:
            rec["stdout"] = json.loads(p.stdout)
        except ValueError:
            rec["stdout_text"] = p.stdout
            rec["stderr_tail"] = p.stderr[-2000:]
        files = {}
        for f in sorted(WORK.rglob("*.json")):
            if "cache" in f.parts and name != "reproduce":
                continue
            files[str(f.relative_to(WORK))] = json.loads(f.read_text())
        rec["files"] = files
        _store(dest / f"{name}.json", rec)
        print(f"{name}: exit {p.returncode}, {len(files)} files", flush=True)
    if not only or "api" in only:
        shutil.rmtree(WORK, ignore_errors=True)
        WORK.mkdir(parents=True)
        p = subprocess.run(["nice", "-n", "10", PY, "-c", API_SCRIPT, str(WORK)],
                           capture_output=True, text=True, cwd=WORK, env=env())
        files = {str(f.relative_to(WORK)): json.loads(f.read_text()) for f in sorted(WORK.rglob("*.json"))
                 if f.name in ("report.json", "durations.json", "inertial.json") or "selection" in f.parts
                 or "inertial" in f.parts}
        rec = {"returncode": p.returncode, "stderr_tail": p.stderr[-2000:] if p.returncode else "", "files": files}
        _store(dest / "api.json", rec)
        print(f"api: exit {p.returncode}, {len(files)} files", flush=True)


def _store(path: Path, rec: dict) -> None:
    """The record with the scratch folder written as ``$WORK`` (runs in other folders compare equal)."""
    path.write_text(json.dumps(rec, indent=1, sort_keys=True).replace(str(WORK), "$WORK"))


def strip_timings(o):
    if isinstance(o, dict):
        return {k: strip_timings(v) for k, v in o.items() if k not in TIMING_KEYS}
    if isinstance(o, list):
        return [strip_timings(v) for v in o]
    return o


#: runs under mpirun are not bit-reproducible (main against main: 1e-10 relative in the Newton residuals,
#: the last one at round-off): their floats are compared to this relative and absolute tolerance
MPI_RTOL, MPI_ATOL = 1e-8, 1e-10


def diff(a, b, path="", out=None, tol=False):
    out = [] if out is None else out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'after' if k in b else 'before'}")
            else:
                diff(a[k], b[k], f"{path}/{k}", out, tol)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out, tol)
    elif (tol and isinstance(a, float) and isinstance(b, float)
          and abs(a - b) <= MPI_RTOL * max(abs(a), abs(b)) + MPI_ATOL):
        pass
    elif a != b:
        out.append(f"{path}: {a!r:.120} != {b!r:.120}")
    return out


def compare(a: str, b: str) -> int:
    names = sorted({p.name for p in (STORE / a).glob("*.json")} | {p.name for p in (STORE / b).glob("*.json")})
    bad = 0
    for n in names:
        fa, fb = STORE / a / n, STORE / b / n
        if not (fa.exists() and fb.exists()):
            print(f"{n}: missing in {'before' if not fa.exists() else 'after'}")
            bad += 1
            continue
        mpi = n[:-len(".json")] in MPI_COMMANDS
        d = diff(strip_timings(json.loads(fa.read_text())), strip_timings(json.loads(fb.read_text())), tol=mpi)
        print(f"{n}: {'identical' if not d else f'{len(d)} differences'}{' (to MPI_RTOL, MPI_ATOL)' if mpi else ''}")
        for line in d[:20]:
            print("   ", line)
        bad += bool(d)
    print(f"{len(names) - bad} of {len(names)} identical apart from the keys {sorted(TIMING_KEYS)}")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "run":
        run(sys.argv[2], sys.argv[3:] or None)
    elif sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
