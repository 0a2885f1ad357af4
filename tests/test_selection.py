"""Cluster selection (fegran.evolve.selection, fegran selection): statistics, prediction, cache, CLI, MPI.

Independent checks: the count a mode predicts (``clusters_of_mode``) against
``fegran.base.clusters.count_clusters`` applied to the sampled mode; the
driver's statistics against the run's ``series.csv`` parsed here; the final
corner (from the peak of the column density) against the sign of ``Yc``
(from the mass moment); a 2-rank study against the serial one; the nucleated
count on two meshes (slow).
"""
import csv
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from conftest import mpirun_env

from fegran.base.clusters import count_clusters
from fegran.base.errors import ParameterError
from fegran.constitutive.relations import get_crs
from fegran.evolve.selection import SUMMARY, Z_DENSE, SelectionStudy, clusters_of_mode, collect, run_statistics

CRS = get_crs("grossman")
L = CRS.convert_L(12500.0)


@pytest.mark.parametrize("delta", [3.0, 5.0])
def test_mode_count_against_sampled_maxima(delta):
    """``clusters_of_mode(m)`` = the maxima that count_clusters finds in f (1 +- 0.5 cos(m pi y/Delta))."""
    y = np.linspace(0.0, delta, 601)
    for m in range(0, 12):
        plus, minus = clusters_of_mode(m)
        for sign, want in ((1.0, plus), (-1.0, minus)):
            rho = 0.03 * (1.0 + 0.5 * sign * np.cos(m * np.pi * y / delta))
            assert count_clusters(rho)[0] == want, (m, sign)
    with pytest.raises(ParameterError):
        clusters_of_mode(-1)


def test_statistics_of_a_known_history():
    """A hand-made series: 3 clusters at most, 2 when the first gets dense, one dense cluster from t = 7."""
    t = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    nc = [1, 1, 2, 3, 3, 2, 2, 1, 1]
    zmin = [3.0, 2.0, 1.5, 1.2, 1.05, 1.005, 1.003, 1.002, 1.002]
    s = run_statistics({"t": t, "n_clusters": nc, "z_min": zmin})
    assert (s["n_nucleated"], s["t_nucleated"], s["n_at_dense"], s["t_dense"], s["t_single"]) == (3, 3.0, 2, 5.0, 7.0)
    assert s["count_history"] == [[0.0, 1], [2.0, 2], [3.0, 3], [5.0, 2], [7.0, 1]]
    # maxima of the initial noise (count 3 at t = 0, relaxed to the strip by t = 1) are not nucleated clusters
    s = run_statistics({"t": t, "n_clusters": [3, 1, 2, 2, 2, 2, 1, 1, 1], "z_min": zmin})
    assert (s["n_nucleated"], s["t_nucleated"], s["n_at_dense"], s["t_single"]) == (2, 2.0, 2, 6.0)
    # one cluster all along: "single" only once it is dense; never dense: no single cluster yet
    assert run_statistics({"t": t, "n_clusters": [1] * 9, "z_min": zmin})["t_single"] == 5.0
    assert run_statistics({"t": t, "n_clusters": [1] * 9, "z_min": [2.0] * 9})["t_single"] is None


def _csv_series(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return (np.array([float(r["t"]) for r in rows]), np.array([int(r["n_clusters"]) for r in rows]),
            np.array([float(r["z_min"]) for r in rows]))


def test_driver_statistics_against_its_series(tmp_path):
    """A tiny study (Delta = 3, 6 x 18 cells, two seeds, t <= 3e4): every statistic recomputed here from
    series.csv; the corner against the sign of Yc; a second call reads the cache; other parameters are refused."""
    study = SelectionStudy(L=L, f=0.030, deltas=[3.0], seeds=[0, 2], crs=CRS, nx=6, t_end=3e4, dt_max=1e4)
    res = study.run(tmp_path)
    assert [r["seed"] for r in res["runs"]] == [0, 2]
    for r in res["runs"]:
        t, nc, zmin = _csv_series(tmp_path / f"delta3_seed{r['seed']}" / "series.csv")
        assert r["n_nucleated"] == nc.max() and r["t_nucleated"] == t[np.argmax(nc)]
        dense = [i for i in range(len(t)) if zmin[i] < Z_DENSE]
        if dense:
            assert (r["n_at_dense"], r["t_dense"]) == (nc[dense[0]], t[dense[0]])
        else:
            assert r["n_at_dense"] is None and r["t_dense"] is None
        assert r["n_clusters_final"] == nc[-1]
        if nc[-1] == 1 and dense:
            last_several = max([i for i in range(len(nc)) if nc[i] > 1], default=-1)
            assert r["t_single"] == max(t[last_several + 1], t[dense[0]])
        else:
            assert r["t_single"] is None
        if r["corner"] is not None:          # the peak of the column density vs the mass moment
            assert nc[-1] == 1 and r["corner"] == ("y=Delta" if r["Yc_final"] > 0 else "y=0")
    assert any(r["t_single"] is not None for r in res["runs"])     # both branches are exercised
    assert any(r["t_single"] is None for r in res["runs"])
    pd = res["per_delta"][0]
    assert pd["n_nucleated"] == [r["n_nucleated"] for r in res["runs"]]
    assert pd["mean"] == pytest.approx(np.mean(pd["n_nucleated"]))
    got = collect(study, tmp_path)                     # read-only: the same records
    assert got["complete"] and [r["n_nucleated"] for r in got["runs"]] == pd["n_nucleated"]
    # cached: nothing is run or written again
    summ = tmp_path / "delta3_seed0" / SUMMARY
    mtime = summ.stat().st_mtime_ns
    again = study.run(tmp_path)
    assert summ.stat().st_mtime_ns == mtime
    assert [r["n_nucleated"] for r in again["runs"]] == pd["n_nucleated"]
    # a larger time cap continues the runs that stopped at the cap, from their checkpoints
    longer = SelectionStudy(L=L, f=0.030, deltas=[3.0], seeds=[0], crs=CRS, nx=6, t_end=3.3e4, dt_max=1e4)
    t0, nc0, _ = _csv_series(tmp_path / "delta3_seed0" / "series.csv")
    ext = longer.run(tmp_path)["runs"][0]
    t1, nc1, _ = _csv_series(tmp_path / "delta3_seed0" / "series.csv")
    assert t1[-1] == pytest.approx(3.3e4) and ext["t_final"] == t1[-1] and ext["t_cap"] == 3.3e4
    assert np.array_equal(t1[: t0.size], t0) and np.array_equal(nc1[: nc0.size], nc0)
    assert ext["n_nucleated"] == nc1.max()
    other = SelectionStudy(L=L, f=0.030, deltas=[3.0], seeds=[0], crs=CRS, nx=6, t_end=3e4, dt_max=1e4, noise=0.02)
    with pytest.raises(ParameterError, match="out"):
        other.run(tmp_path)


def test_cli_bad_input_writes_nothing(tmp_path, fegran_cmd):
    for bad in (["--deltas", "3", "0"], ["--deltas", "3", "--seeds", "0"]):
        out = tmp_path / "o"
        p = subprocess.run(fegran_cmd + ["selection", *bad, "--out", str(out), "--json"], capture_output=True,
                           text=True, timeout=120)
        assert p.returncode == 2, (bad, p.stderr[-500:])
        assert "error" in p.stderr and not out.exists()


@pytest.mark.mpi
def test_cli_two_ranks_match_serial(tmp_path, fegran_cmd):
    """The runs dealt out over 2 ranks give the serial records (and the JSON/PNG of the CLI)."""
    if shutil.which("mpirun") is None:
        pytest.skip("no mpirun")
    argv = ["selection", "--deltas", "3", "--seeds", "2", "--nx", "4", "--t-end", "1.5e4", "--no-predict", "--json"]
    res = {}
    for n in (1, 2):
        pre = ["mpirun", "-n", "2"] if n == 2 else []
        p = subprocess.run(pre + fegran_cmd + argv + ["--out", str(tmp_path / f"r{n}")], capture_output=True,
                           text=True, timeout=600, env=mpirun_env())
        assert p.returncode == 0, p.stderr[-2000:]
        res[n] = json.loads(p.stdout)
    for a, b in zip(res[1]["runs"], res[2]["runs"]):
        assert (a["seed"], a["n_nucleated"], a["steps"], a["t_final"]) == (b["seed"], b["n_nucleated"], b["steps"],
                                                                           b["t_final"])
        assert a["Yc_final"] == pytest.approx(b["Yc_final"], rel=1e-10, abs=1e-14)
    assert (tmp_path / "r2" / "selection.png").exists() and (tmp_path / "r2" / "selection.json").exists()


@pytest.mark.slow
def test_nucleated_count_does_not_change_with_the_mesh(tmp_path):
    """Delta = 3, seeds 0-2: the nucleated count on 12 x 36 and 24 x 72 cells is the same."""
    counts = {}
    for nx in (12, 24):
        st = SelectionStudy(L=L, f=0.030, deltas=[3.0], seeds=[0, 1, 2], crs=CRS, nx=nx, dt_max=1e4)
        counts[nx] = [r["n_nucleated"] for r in st.run(tmp_path / f"nx{nx}")["runs"]]
    assert counts[12] == counts[24]


def test_reproduce_stage_reports_its_runs(tmp_path, monkeypatch):
    """The reproduce stage on a tiny study: the report row holds the counts of the runs and the prediction
    of the dispersion relation (its fastest mode is the maximum of sigma over the admissible m)."""
    import fegran.reproduce as rp
    from pngcheck import assert_png

    monkeypatch.setitem(rp.SETTINGS, "tiny", dict(rp.SETTINGS["quick"], cells=80, select={
        "deltas": [3.0], "seeds": 2, "nx": 4, "t_end": 1.5e4, "disp_cells": 12}))
    res = rp.reproduce(tmp_path, mode="tiny", only=["selection"])["stages"]["selection"]
    main = res["main"]
    counts = [r["n_nucleated"] for r in main["runs"]]
    p = main["predictions"][0]
    from fegran.evolve.dispersion import Dispersion
    disp = Dispersion(main["L"], main["f"], get_crs("grossman"), cells=12)
    rates = {m: disp.sigma(m * np.pi / 3.0).real for m in range(1, 8)}
    assert p["m_fastest"] == max(rates, key=rates.get)
    assert p["delta_over_delta_c"] == pytest.approx(3.0 / main["delta_c"])
    row = next(line for line in (tmp_path / "report.md").read_text().splitlines()
               if line.startswith("| grossman, f = 0.03, nx = 4"))
    assert f"| 3 | 2 | {', '.join(map(str, counts))} |" in row and f"m = {p['m_fastest']} " in row
    assert_png(res["png"], colours=[(0.0, 0.0, 0.0)])


def test_a_run_in_use_is_refused(tmp_path):
    """A run folder locked by a live process is refused before anything is built; a stale lock is taken over."""
    from fegran.evolve.selection import _run_lock

    run = tmp_path / "delta3_seed0"
    with _run_lock(run):
        assert (run / "run.lock").read_text() == str(os.getpid())
        study = SelectionStudy(L=L, f=0.030, deltas=[3.0], seeds=[0], crs=CRS, nx=4, t_end=10.0)
        with pytest.raises(ParameterError, match="no other process"):
            study.run_one(3.0, 0, tmp_path)
    assert not (run / "run.lock").exists()
    (run / "run.lock").write_text("999999999")        # no such process
    with _run_lock(run):
        pass
    assert not (run / "run.lock").exists()
