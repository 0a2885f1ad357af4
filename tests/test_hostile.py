"""Hostile input, failed solves and broken files, through the real command line (issue 10).

Every case runs ``python -m fegran ...`` in a subprocess with a timeout (a hang
fails the test) and checks the exit code, that the one message names the
offending option, that there is no traceback, and what is on disk afterwards.
The ``mpi`` cases run under ``mpirun -n 2``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import json_failure

FEGRAN = [sys.executable, "-m", "fegran"]
TINY_STEADY = ["--f", "0.030", "--delta", "0.7", "--nx", "8", "--ny", "4"]
TINY_EVOLVE = ["--f", "0.030", "--delta", "0.5", "--nx", "6", "--no-png", "--no-progress"]


def run(argv, n=1, timeout=120, env=None, cwd=None):
    """The CLI in a subprocess; a run that does not end within ``timeout`` is a hang and fails the test."""
    cmd = FEGRAN + list(argv)
    if n > 1:
        cmd = ["mpirun", "-n", str(n)] + cmd
    e = dict(os.environ)              # (not the C-level environment: see test_steady2d._cli)
    e.update(env or {})
    t0 = time.monotonic()
    try:
        pr = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=e, cwd=cwd)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hang: {' '.join(argv)} did not end within {timeout} s")
    pr.seconds = time.monotonic() - t0
    return pr


def fegran_lines(stderr: str, prog: str):
    return [ln for ln in stderr.splitlines() if ln.startswith(f"fegran {prog}:")]


def assert_refused(pr, prog, option, code=2):
    """Exit ``code``, exactly one fegran message, naming ``option``; no traceback; nothing on stdout."""
    assert pr.returncode == code, (pr.returncode, pr.stderr[-2000:])
    assert "Traceback" not in pr.stderr, pr.stderr[-2000:]
    msgs = fegran_lines(pr.stderr, prog)
    assert len(msgs) == 1, pr.stderr[-2000:]
    assert f"{option} must be" in msgs[0], msgs[0]
    if "--json" in pr.args:
        assert msgs[0] == json_failure(pr.stdout, code)["error"]     # the same one message
    else:
        assert pr.stdout == ""
    return msgs[0]


def strict_json(text: str):
    """Parse as strict JSON: NaN/Infinity are refused."""
    def no_constants(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=no_constants)


def tree(d: Path):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*")) if d.exists() else []


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "regular_file"
    f.write_text("not a directory\n")
    return f


# --------------------------------------------------------------------------- class 2: output locations
OUT_CASES = [
    ("steady", TINY_STEADY, "--out"),
    ("evolve", TINY_EVOLVE + ["--t-end", "1e-3"], "--out"),
    ("continue", ["--f", "0.03", "--delta-start", "0.7", "--delta-stop", "0.8", "--nx", "8", "--ny", "4"], "--out"),
    ("stability-curve", ["--n", "3", "--cells", "40"], "--out"),
    ("wnl-curve", ["--n", "3"], "--out"),
    ("dispersion", ["--f", "0.03", "--cells", "20"], "--out"),
    ("phase-diagram", ["--L-min", "100", "--L-max", "1000", "--nL", "2"], "--out"),
    ("reproduce", ["--quick", "--only", "wnl"], "--out"),
    ("mesh", [], "-o"),
]


@pytest.mark.parametrize("prog,argv,flag", OUT_CASES, ids=[c[0] for c in OUT_CASES])
def test_out_below_a_regular_file_is_refused_before_any_work(tmp_path, a_file, prog, argv, flag):
    target = a_file / "sub"
    if prog == "mesh":
        msh = tmp_path / "box.msh"
        _write_msh(msh)
        argv = [str(msh)]
        target = a_file / "box.xdmf"
    before = tree(tmp_path)
    pr = run([prog, *argv, flag, str(target), "--json"])
    msg = assert_refused(pr, prog, "out")
    assert str(target) in msg
    if prog != "mesh":
        assert f"{a_file} is a file" in msg
    assert tree(tmp_path) == before, "nothing may be written"


def _write_msh(path: Path):
    import meshio

    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    meshio.write(str(path), meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2], [0, 2, 3]]))]),
                 file_format="gmsh22", binary=False)


def test_out_that_is_a_file_and_empty_out_are_refused(tmp_path, a_file):
    assert_refused(run(["steady", *TINY_STEADY, "--out", str(a_file)]), "steady", "out")
    assert_refused(run(["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--out", ""]), "evolve", "out")
    assert a_file.read_text() == "not a directory\n"


# --------------------------------------------------------------------------- an evolve run to break
@pytest.fixture(scope="module")
def evolve_run(tmp_path_factory):
    """A finished tiny evolve run (checkpoint, series, result) to copy and break."""
    d = tmp_path_factory.mktemp("evolve") / "run"
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "2e-3", "--checkpoint-every", "2", "--out", str(d), "--json"])
    assert pr.returncode == 0, pr.stderr[-2000:]
    return d


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    return d


def _snapshot(d: Path):
    return {p: p.read_bytes() for p in d.rglob("*") if p.is_file()}


# --------------------------------------------------------------------------- class 3: checkpoints
def _break_empty(d):
    (d / "checkpoint" / "state.json").write_text("")


def _break_truncated(d):
    f = d / "checkpoint" / "state.json"
    f.write_text(f.read_text()[: len(f.read_text()) // 2])


def _break_nan_time(d):
    f = d / "checkpoint" / "state.json"
    st = json.loads(f.read_text())
    st["t"] = float("nan")
    f.write_text(json.dumps(st))


def _break_negative_dt(d):
    f = d / "checkpoint" / "state.json"
    st = json.loads(f.read_text())
    st["dt"] = -1.0
    f.write_text(json.dumps(st))


def _break_missing_key(d):
    f = d / "checkpoint" / "state.json"
    st = json.loads(f.read_text())
    del st["series"]
    f.write_text(json.dumps(st))


def _break_not_object(d):
    (d / "checkpoint" / "state.json").write_text("[1, 2, 3]\n")


def _break_missing_npz(d):
    (d / "checkpoint" / "rank0.npz").unlink()


def _break_truncated_npz(d):
    f = d / "checkpoint" / "rank0.npz"
    f.write_bytes(f.read_bytes()[:100])


def _break_wrong_size_npz(d):
    np.savez(d / "checkpoint" / "rank0.npz", u_n=np.ones(7), hist_0=np.ones(7), hist_1=np.ones(7))


def _break_nan_npz(d):
    f = d / "checkpoint" / "rank0.npz"
    z = dict(np.load(f))
    z["u_n"][3] = np.nan
    np.savez(f, **z)


def _break_missing_snapshot(d):
    for f in (d / "snapshots").glob("snap_00000_*"):
        f.unlink()


CHECKPOINT_CASES = {
    "empty": (_break_empty, "not valid JSON"),
    "truncated": (_break_truncated, "not valid JSON"),
    "nan-time": (_break_nan_time, "t = nan"),
    "negative-dt": (_break_negative_dt, "dt = -1.0"),
    "missing-key": (_break_missing_key, "lacks ['series']"),
    "not-an-object": (_break_not_object, "no JSON object"),
    "missing-npz": (_break_missing_npz, "rank0.npz"),
    "truncated-npz": (_break_truncated_npz, "rank0.npz"),
    "wrong-size-npz": (_break_wrong_size_npz, "shape (7,)"),
    "nan-npz": (_break_nan_npz, "non-finite"),
    "missing-snapshot": (_break_missing_snapshot, "snap_00000"),
}


@pytest.mark.parametrize("case", sorted(CHECKPOINT_CASES))
def test_broken_checkpoint_is_refused_with_what_is_wrong(evolve_run, tmp_path, case):
    d = _copy(evolve_run, tmp_path)
    breaker, what = CHECKPOINT_CASES[case]
    breaker(d)
    before = _snapshot(d)
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "4e-3", "--out", str(d), "--resume", "--json"])
    msg = assert_refused(pr, "evolve", "resume")
    assert what in msg, msg
    assert _snapshot(d) == before, "a refused resume changes nothing on disk"


def test_resume_without_checkpoint_says_so(tmp_path):
    d = tmp_path / "fresh"
    msg = assert_refused(run(["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--out", str(d), "--resume"]),
                         "evolve", "resume")
    assert "state.json does not exist" in msg and "without --resume" in msg
    assert not d.exists()


def test_resume_with_other_parameters_is_refused(evolve_run, tmp_path):
    d = _copy(evolve_run, tmp_path)
    argv = [a if a != "0.5" else "0.6" for a in TINY_EVOLVE]        # another Delta
    msg = assert_refused(run(["evolve", *argv, "--t-end", "4e-3", "--out", str(d), "--resume"]), "evolve", "resume")
    assert "differing" in msg and "delta" in msg


# --------------------------------------------------------------------------- class 7: strict files
def test_every_json_file_is_strict_and_csv_has_no_nan(evolve_run, tmp_path):
    files = list(evolve_run.rglob("*.json"))
    assert {f.name for f in files} >= {"state.json", "result.json", "series.json"}
    for f in files:
        strict_json(f.read_text())
    rows = (evolve_run / "series.csv").read_text().splitlines()
    header = rows[0].split(",")
    first = dict(zip(header, rows[1].split(",")))
    assert first["rate"] == "", "the rate of step 0 does not exist: an empty field"
    assert "nan" not in (evolve_run / "series.csv").read_text().lower()
    assert all(len(r.split(",")) == len(header) for r in rows[1:])


def test_resume_of_a_strict_checkpoint_continues(evolve_run, tmp_path):
    d = _copy(evolve_run, tmp_path)
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "3e-3", "--out", str(d), "--resume", "--json"])
    assert pr.returncode == 0, pr.stderr[-2000:]
    r = strict_json(pr.stdout)
    assert r["t_end"] == pytest.approx(3e-3) and r["stopped_by"] == "t-end"
    for f in d.rglob("*.json"):
        strict_json(f.read_text())
    assert not (d / ".fegran.lock").exists()


# --------------------------------------------------------------------------- class 4: failed runs
STEADY_FAIL = ["--f", "0.030", "--delta", "1.2", "--perturb", "8", "--nx", "16", "--ny", "8", "--max-it", "1"]


def test_failed_steady_into_previous_out_leaves_only_this_run(tmp_path):
    out = tmp_path / "out"
    ok = run(["steady", *TINY_STEADY, "--out", str(out), "--json"])
    assert ok.returncode == 0 and (out / "steady.json").exists() and (out / "steady.xdmf").exists()
    pr = run(["steady", *STEADY_FAIL, "--out", str(out), "--json"])
    assert pr.returncode == 3 and "Traceback" not in pr.stderr
    d = strict_json(pr.stdout)
    assert d["converged"] is False and d["delta"] == 1.2
    on_disk = strict_json((out / "steady.json").read_text())
    assert on_disk["converged"] is False and on_disk["delta"] == 1.2, "steady.json describes this run"
    assert not (out / "steady.xdmf").exists() and not (out / "steady.h5").exists()
    assert (out / "failed_iterate.xdmf").exists() and d["failed_iterate"] == str(out / "failed_iterate.xdmf")
    assert sorted(p.name for p in out.iterdir()) == ["failed_iterate.h5", "failed_iterate.xdmf", "steady.json"]


def test_failed_steady_without_out_leaves_no_temporary_dump(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    pr = run(["steady", *STEADY_FAIL, "--json"], env={"TMPDIR": str(tmp)})
    assert pr.returncode == 3
    d = strict_json(pr.stdout)
    assert d["converged"] is False and d["failed_iterate"] is None
    assert not [p for p in tmp.iterdir() if p.name.startswith("fegran-failure-")]


EVOLVE_FAIL = ["--f", "0.030", "--delta", "1", "--nx", "8", "--no-png", "--no-progress", "--t-end", "3000",
               "--theta", "0.5", "--fixed-dt", "--dt0", "1000", "--noise", "0.49", "--D", "1e5"]


def test_failed_evolve_prints_one_json_and_exits_3(tmp_path):
    out = tmp_path / "ev"
    pr = run(["evolve", *EVOLVE_FAIL, "--out", str(out), "--json"])
    assert pr.returncode == 3, pr.stderr[-2000:]
    assert "Traceback" not in pr.stderr
    d = strict_json(pr.stdout)                  # exactly one object
    assert d["converged"] is False and "Newton failed" in d["error"]
    assert d["dt_history"] == [1000.0] and d["checkpoint"] == str(out / "checkpoint")
    res = strict_json((out / "result.json").read_text())
    assert res["converged"] is False and res["error"] == d["error"], "result.json describes the failure"


def test_fresh_evolve_removes_an_earlier_runs_leftovers(tmp_path):
    out = tmp_path / "ev"
    (out / "png").mkdir(parents=True)
    (out / "png" / "density_00009.png").write_bytes(b"old")
    (out / "result.json").write_text('{"t_end": 99.0}')
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--out", str(out), "--json"])
    assert pr.returncode == 0, pr.stderr[-2000:]
    assert not (out / "png" / "density_00009.png").exists()
    assert strict_json((out / "result.json").read_text())["t_end"] == pytest.approx(1e-3)


# --------------------------------------------------------------------------- class 5: mesh files
def _mesh_3d(path: Path):
    import meshio

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    meshio.write(str(path), meshio.Mesh(pts, [("tetra", np.array([[0, 1, 2, 3]]))]), file_format="xdmf")


def _mesh_2d(path: Path, scale=1.0):
    import meshio

    pts = scale * np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    meshio.write(str(path), meshio.Mesh(pts, [("triangle", tri)]), file_format="xdmf")


MESH_CASES = {
    "empty": (lambda p: p.write_bytes(b""), "the file is empty"),
    "random": (lambda p: p.write_bytes(np.random.default_rng(1).bytes(4096)), "not XML"),
    "other-xml": (lambda p: p.write_text("<html><body/></html>"), "not <Xdmf>"),
    "tetrahedra": (_mesh_3d, "expected 'triangle'"),
    "not-reference-square": (lambda p: _mesh_2d(p, 2.0), "reference square"),
    "missing-h5": (lambda p: (_mesh_2d(p), p.with_suffix(".h5").unlink()), "is missing"),
}


@pytest.mark.parametrize("case", sorted(MESH_CASES))
def test_bad_mesh_file_is_refused_with_what_was_expected(tmp_path, case):
    m = tmp_path / "m.xdmf"
    make, what = MESH_CASES[case]
    make(m)
    out = tmp_path / "out"
    msg = assert_refused(run(["steady", "--f", "0.03", "--delta", "0.7", "--mesh", str(m), "--out", str(out)]),
                         "steady", "mesh")
    assert what in msg, msg
    assert not out.exists()


def test_evolve_density_file_is_no_mesh_but_a_real_mesh_works(evolve_run, tmp_path):
    msg = assert_refused(run(["steady", "--f", "0.03", "--delta", "0.7", "--mesh", str(evolve_run / "density.xdmf")]),
                         "steady", "mesh")
    assert "not a mesh" in msg
    m = tmp_path / "ok.xdmf"
    _mesh_2d(m)
    pr = run(["steady", "--f", "0.03", "--delta", "0.7", "--mesh", str(m), "--json"])
    assert pr.returncode == 0, pr.stderr[-2000:]
    assert strict_json(pr.stdout)["converged"] is True


# --------------------------------------------------------------------------- class 6: ranges
RANGE_CASES = [
    (["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--seed", "-1"], "seed"),
    (["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--seed", str(2**40)], "seed"),
    (["evolve", *TINY_EVOLVE, "--until-steady", "--t-max", "-1"], "t-max"),
    (["evolve", *TINY_EVOLVE, "--until-steady", "--t-max", "inf"], "t-max"),
    (["evolve", *TINY_EVOLVE, "--until-steady", "--steady-tol", "nan"], "steady-tol"),
    (["steady", *TINY_STEADY, "--beta", "1e6"], "beta"),
    (["continue", "--f", "0.03", "--delta-start", "0.7", "--delta-stop", "0.8", "--beta", "50"], "beta"),
    (["steady", "--f", "0.03", "--delta", "0.7", "--nx", "100000", "--ny", "100000"], "nx"),
    (["evolve", "--f", "0.03", "--delta", "1", "--nx", "1000000", "--t-end", "1"], "nx"),
    (["continue", "--f", "0.03", "--delta-start", "0.7", "--delta-stop", "0.8", "--nx", "10000000"], "nx"),
    (["steady", *TINY_STEADY, "--max-it", str(10**12)], "max-it"),
    (["steady", *TINY_STEADY, "--petsc-options", "-fegran_ksp_type nosuchksp"], "petsc-options"),
    (["steady", *TINY_STEADY, "--petsc-options", "-fegran_pc_type bogus"], "petsc-options"),
    (["steady", *TINY_STEADY, "--petsc-options", "-fegran_snes_max_it abc"], "petsc-options"),
    (["continue", "--f", "0.03", "--delta-start", "0.7", "--delta-stop", "0.8", "--petsc-options",
      "-fegran_snes_type xx"], "petsc-options"),
    (["stability", "--f", "0.03", "--cells", "1000000000"], "cells"),
    (["steady", "--f", "0.03", "--delta", "1e-300"], "delta"),
    (["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--delta", "1e-300"], "delta"),
    (["continue", "--f", "0.03", "--delta-start", "1e-9", "--delta-stop", "0.8"], "delta-start"),
    (["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--rtol", "1e-300"], "rtol"),
    (["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--D", "1e300"], "D"),
    (["strip", "--L", "1e300", "--f", "1e-300"], "L"),
    (["steady", "--L", "1e50", "--delta", "0.7"], "L"),
    (["wnl-curve", "--L", "1e300", "--no-png"], "L"),
    (["strip", "--method", "fe", "--cells", "-5"], "cells"),
    (["wnl-curve", "--n", "100000000", "--no-png"], "n"),
]


@pytest.mark.parametrize("argv,option", RANGE_CASES, ids=[f"{a[0]}-{o}-{i}" for i, (a, o) in enumerate(RANGE_CASES)])
def test_out_of_range_is_refused_and_nothing_written(tmp_path, argv, option):
    out = tmp_path / "out"
    if argv[0] in ("evolve", "steady", "continue"):
        argv = argv + ["--out", str(out)]
    pr = run(argv, timeout=60)
    msg = assert_refused(pr, argv[0], option)
    if option == "nx":
        assert "GB" in msg and "--no-memory-check" in msg
    if option == "petsc-options" and "type" in argv[-1]:
        assert argv[-1].split()[-1] in msg
    assert not out.exists()


def test_memory_estimate_refuses_and_no_memory_check_insists(tmp_path):
    env = {"FEGRAN_MEMORY_AVAILABLE": "1e8"}          # a machine with 100 MB
    pr = run(["steady", *TINY_STEADY, "--json"], env=env)
    assert "--no-memory-check" in assert_refused(pr, "steady", "nx")
    pr = run(["steady", *TINY_STEADY, "--json", "--no-memory-check"], env=env)
    assert pr.returncode == 0 and strict_json(pr.stdout)["converged"] is True
    assert "more than the" in pr.stderr


# --------------------------------------------------------------------------- class 8: small things
def test_until_steady_reaching_t_max_says_so(tmp_path):
    out = tmp_path / "ev"
    pr = run(["evolve", *TINY_EVOLVE, "--until-steady", "--t-max", "1e-3", "--out", str(out), "--json"])
    assert pr.returncode == 0, pr.stderr[-2000:]
    d = strict_json(pr.stdout)
    assert d["steady"] is False and d["stopped_by"] == "t-max" and d["t_end"] == pytest.approx(1e-3)
    assert "reached --t-max" in pr.stderr
    assert strict_json((out / "result.json").read_text())["stopped_by"] == "t-max"


def test_evolve_help_shows_the_png_default():
    pr = run(["evolve", "--help"])
    assert pr.returncode == 0
    text = " ".join(pr.stdout.split())
    i = text.index("--no-png ")
    assert "default: PNGs are written" in text[i:i + 120] and "default: True" not in text[i:i + 120]


SLOW_EVOLVE = ["evolve", "--f", "0.03", "--delta", "1", "--nx", "12", "--fixed-dt", "--dt0", "1e-4", "--t-end",
               "10", "--checkpoint-every", "10", "--no-png"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_sigint_one_line_naming_the_checkpoint_and_lock_refuses_a_second_run(tmp_path, sig):
    out = tmp_path / "ev"
    p = subprocess.Popen(FEGRAN + SLOW_EVOLVE + ["--out", str(out), "--json"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        t0 = time.monotonic()
        while not (out / "checkpoint" / "state.json").exists():
            assert p.poll() is None and time.monotonic() - t0 < 120, "the run ended or never checkpointed"
            time.sleep(0.1)
        # a second run on the same --out, while the first one runs: refused by the lock
        second = run(SLOW_EVOLVE + ["--out", str(out), "--resume", "--json"])
        msg = assert_refused(second, "evolve", "out")
        assert "no other fegran run" in msg and f"pid {p.pid}" in msg
        assert (out / ".fegran.lock").exists()
        p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130
    assert "Traceback" not in stderr and "interrupted" in json_failure(stdout, 130)["error"]
    msgs = fegran_lines(stderr, "evolve")
    assert len(msgs) == 1 and "interrupted" in msgs[0] and str(out / "checkpoint") in msgs[0], stderr[-1000:]
    assert "--resume" in msgs[0]
    assert not (out / ".fegran.lock").exists(), "the lock goes with the run"
    strict_json((out / "checkpoint" / "state.json").read_text())


# --------------------------------------------------------------------------- class 1: MPI
@pytest.mark.mpi
def test_mpi_bad_out_ends_both_ranks_with_one_message(tmp_path, a_file):
    for prog, argv in (("steady", TINY_STEADY), ("evolve", TINY_EVOLVE + ["--t-end", "1e-3"])):
        pr = run([prog, *argv, "--out", str(a_file / "x"), "--json"], n=2, timeout=60)
        assert pr.returncode == 2, pr.stderr[-2000:]
        msgs = fegran_lines(pr.stderr, prog)
        assert len(msgs) == 1 and "out must be" in msgs[0], pr.stderr[-2000:]
        assert "Traceback" not in pr.stderr and "out must be" in json_failure(pr.stdout, 2)["error"]


@pytest.mark.mpi
def test_mpi_failure_on_one_rank_ends_every_rank_promptly(tmp_path):
    """Rank 0 alone fails (the file it must move into place is a directory): before, rank 1 waited forever."""
    out = tmp_path / "out"
    (out / "steady.xdmf").mkdir(parents=True)
    pr = run(["steady", *TINY_STEADY, "--out", str(out), "--json"], n=2, timeout=90)
    assert pr.returncode == 1, pr.stderr[-2000:]
    msgs = fegran_lines(pr.stderr, "steady")
    assert len(msgs) == 1 and "Is a directory" in msgs[0] and "ending all ranks" in msgs[0], pr.stderr[-2000:]
    assert pr.stdout == ""             # MPI_Abort ends the ranks: no answer is printed
    assert pr.seconds < 60, f"took {pr.seconds:.1f} s"
    assert not [p for p in out.iterdir() if p.name.startswith(".steady.")], "no staging directory left"
    assert not (out / "steady.json").exists()


@pytest.mark.mpi
def test_mpi_broken_checkpoint_of_one_rank_is_refused_on_all(tmp_path):
    out = tmp_path / "ev"
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "1e-3", "--out", str(out), "--json"], n=2, timeout=180)
    assert pr.returncode == 0, pr.stderr[-2000:]
    f = out / "checkpoint" / "rank1.npz"
    f.write_bytes(f.read_bytes()[:50])
    pr = run(["evolve", *TINY_EVOLVE, "--t-end", "2e-3", "--out", str(out), "--resume", "--json"], n=2, timeout=90)
    assert pr.returncode == 2, pr.stderr[-2000:]
    msgs = fegran_lines(pr.stderr, "evolve")
    assert len(msgs) == 1 and "resume must be" in msgs[0] and "rank1.npz" in msgs[0], pr.stderr[-2000:]


# --------------------------------------------------------------------------- reproduce (a sibling)
@pytest.mark.slow
def test_reproduce_recomputes_a_broken_stage_cache(tmp_path):
    out = tmp_path / "r"
    pr = run(["reproduce", "--quick", "--only", "wnl", "--out", str(out), "--json"], timeout=900)
    assert pr.returncode == 0, pr.stderr[-2000:]
    (out / "cache" / "wnl.json").write_text('{"_digest": ')          # truncated
    pr = run(["reproduce", "--quick", "--only", "wnl", "--out", str(out), "--json"], timeout=900)
    assert pr.returncode == 0 and "Traceback" not in pr.stderr, pr.stderr[-2000:]
    assert "unreadable" in pr.stderr
    strict_json((out / "cache" / "wnl.json").read_text())
    assert not (out / ".fegran.lock").exists()


@pytest.mark.mpi
def test_mpi_ctrl_c_one_line_naming_the_checkpoint(tmp_path):
    """Ctrl-C on mpirun (which sends SIGTERM to every rank): one line, the checkpoint named, no lock left."""
    out = tmp_path / "ev"
    p = subprocess.Popen(["mpirun", "-n", "2"] + FEGRAN + SLOW_EVOLVE + ["--out", str(out), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        t0 = time.monotonic()
        while not (out / "checkpoint" / "state.json").exists():
            assert p.poll() is None and time.monotonic() - t0 < 180, "the run ended or never checkpointed"
            time.sleep(0.1)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    # Open MPI 4: rank 0 answers (130); Open MPI 5 kills the ranks first: nothing
    assert p.returncode != 0 and "Traceback" not in stderr
    assert stdout == "" or "interrupted" in json_failure(stdout, 130)["error"]
    strict_json((out / "checkpoint" / "state.json").read_text())
    if _openmpi_major() >= 5:
        # Open MPI 5's mpirun (PRRTE) ends the ranks itself on Ctrl-C without waiting for them to
        # report: no line, and the lock file may stay (unlocked: the next run takes it).
        assert len(fegran_lines(stderr, "evolve")) <= 1
        return
    msgs = fegran_lines(stderr, "evolve")
    assert len(msgs) == 1 and "interrupted" in msgs[0] and str(out / "checkpoint") in msgs[0], stderr[-1000:]
    assert not (out / ".fegran.lock").exists()


def _openmpi_major() -> int:
    import re

    v = subprocess.run(["mpirun", "--version"], capture_output=True, text=True).stdout
    m = re.search(r"Open MPI\)?\s+(\d+)\.", v)
    return int(m.group(1)) if m else 0
