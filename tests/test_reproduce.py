"""The reproduction report: stages, cache and report.md (tiny settings; the real run is `make demo`)."""
import json
import math

import pytest

import fegran.reproduce as rp
from fegran.reproduce.cases import cases
from fegran.reproduce.comparison import Comparison, Side, comparison_rows
from fegran.evolve.growth import step_growth_rate
from fegran.reproduce.fig2_compare import steady_on_mesh, threshold_from_rates, time_dependent_threshold

TINY = {"curve_n": 8, "cells": 80, "nx": 16, "ny": 8, "evolve_nx": 8, "evolve_t_end": 10.0, "coarsen_nx": 6,
        "coarsen_t_end": 10.0, "coarsen_snap": 0, "probe_t_end": 400.0}
CORE = ("marginal", "wnl", "steady", "evolve", "fig3", "coarsening", "fig2_compare")


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    """The report on tiny settings, run twice into one folder: ``--only steady`` first (it pulls in what it
    needs), then every stage (reusing those from the cache).  One run of the whole report for the module."""
    mp = pytest.MonkeyPatch()
    mp.setitem(rp.SETTINGS, "tiny", dict(TINY))
    out = tmp_path_factory.mktemp("report")
    try:
        first = rp.reproduce(out, mode="tiny", only=["steady"])
        report_first = (out / "report.md").read_text()
        # the stages of the paper's Figs. 1-4 and their like-for-like rows; the dispersion, states, phase and
        # selection stages have their own tests (tests/test_dispersion.py, test_states.py, test_phase.py,
        # test_selection.py) and no tiny setting
        res = rp.reproduce(out, mode="tiny", only=list(CORE))
        again = rp.reproduce(out, mode="tiny", only=["steady"])
    finally:
        mp.undo()
    return {"out": out, "first": first, "report_first": report_first, "all": res, "again": again}


def test_stages_report_and_cache(tiny_report):
    tmp_path, res = tiny_report["out"], tiny_report["first"]
    st = res["stages"]
    assert set(st) == {"marginal", "wnl", "steady"}          # steady pulls in what it needs
    g = st["marginal"]["grossman"]
    # the paper's point is stable with these CRs (docs/model.md's gap); the matched f* brackets the minimum
    assert g["unstable_paper_f"] is False and len(g["f_star"]) == 2
    assert g["f1"] < g["f_star"][0] < g["f_star"][1] < g["f2"]
    # the supercritical f* is chosen by the WNL sign of B, not assumed
    fs = st["wnl"]["grossman"]["f_star_supercritical"]
    assert fs == pytest.approx(g["f_star"][0]) and st["wnl"]["grossman"]["at_f_star"]
    case = st["steady"]["cases"]["grossman_fstar"]
    assert case["delta_bif"] == pytest.approx(1.28, rel=0.02)   # coarse P1 mesh: its own pitchfork
    assert abs(case["states"]["1p2"]["Yc"]) < 1e-8              # below threshold: the strip
    assert case["states"]["3"]["z_min"] == pytest.approx(1.0, abs=1e-6)    # corner cluster at close packing
    assert abs(case["states"]["3"]["Yc"]) > 0.15
    report = tiny_report["report_first"]
    assert "| Delta_c at f = 0.0378 | ≈ 1.28 | stable" in report and "Final states (Fig. 2)" in report
    for text in (report, (tmp_path / "report.md").read_text()):
        for line in text.splitlines():
            if line.startswith("!["):
                assert (tmp_path / line.split("(")[1].rstrip(")")).exists()
    assert json.loads((tmp_path / "report.json").read_text())["mode"] == "tiny"
    assert all(v["_cached"] for v in tiny_report["again"]["stages"].values())


def test_cli_rejects_unknown_stage(tmp_path, fegran_cmd):
    import subprocess

    p = subprocess.run(fegran_cmd + ["reproduce", "--out", str(tmp_path / "r"), "--only", "nonsense"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "only" in p.stderr
    assert not (tmp_path / "r").exists()


def test_every_comparison_row_names_meshes_and_agreement(tiny_report):
    out, res = tiny_report["out"], tiny_report["all"]
    text = (out / "report.md").read_text()
    rows = comparison_rows(text)
    kinds = {"fig2": 0, "mt420": 0, "seeds": 0}
    for row in rows:
        assert row["A: mesh"] not in ("", "–") and row["B: mesh"] not in ("", "–"), row
        assert math.isfinite(float(row["agreement"].split()[0])), row      # a number, never NaN
        same = row["A: mesh"] == row["B: mesh"]
        assert row["same mesh"] == ("yes" if same else "no"), row
        if not same:                                                        # never mixed silently
            assert row["note"] not in ("", "–"), row
        if "Delta =" in row["quantity"] and "eps" in row["A: value"]:
            kinds["fig2"] += 1
            assert same                                                     # Fig. 2 rows: like for like
            assert "eps = " in row["B: value"]                              # each side's own threshold
            # the tiny time runs stop at t = 10, far from steady: the row says so, with time and rate
            assert "NOT steady at t = 10" in row["B: value"] and "d ln nt/dt" in row["B: value"]
        elif "MT420" in row["B: method"]:
            kinds["mt420"] += 1
        elif "seed" in row["A: method"]:
            kinds["seeds"] += 1
    assert kinds["fig2"] == 6 and kinds["mt420"] >= 1 and kinds["seeds"] == 1, kinds
    assert "NOT steady" not in text.split("## Paper vs fegran")[0]
    # durations: measured per stage and recorded beside the report
    rec = json.loads((out / "durations.json").read_text())
    assert set(rec["stages"]) == set(CORE) and not rec["fresh"]          # 3 stages from the cache
    assert rec["seconds"] == pytest.approx(sum(v["_seconds"] for v in res["stages"].values()))
    assert "## Measured durations" in text and f"{rec['seconds'] / 60:.1f} min" in text


def test_time_dependent_threshold_against_steady_pitchfork(tiny_report, tmp_path):
    """Two methods on one mesh: where the measured growth rate of |Yc| in time runs changes sign, and the
    continuation's pitchfork (odd eigenvalue through zero) of the steady solver.  Their discrete problems
    differ (nt or z in P1, lumping), so the thresholds differ by O(h^2): halving h divides the gap by ~4."""
    res = tiny_report["all"]["stages"]
    rows = [r for c in res["fig2_compare"]["cases"].values() for r in c["rows"]]
    assert len(rows) == 6
    for row in rows:
        d_bif, d_c = row["steady"]["delta_bif"], row["delta_c_evolve"]
        assert d_bif is not None and d_c == pytest.approx(d_bif, rel=0.06)     # 8 cells in x
    # convergence of the gap, Grossman f*, the mesh of Delta = 1.3 at nx = 8 and 16 (same aspect ratio)
    case = next(c for c in cases(rp.Context(tmp_path, "tiny", dict(TINY), res)) if c["key"] == "grossman_fstar")
    ctx = rp.Context(tmp_path, "tiny", dict(TINY), res)
    gaps = []
    for nx in (8, 16):
        ny = math.ceil(nx * 1.3)
        st = steady_on_mesh(case, 1.3, nx, ny)
        th = time_dependent_threshold(ctx, case, nx, ny, st["delta_bif"], 400.0)
        gaps.append(th["delta_c"] / st["delta_bif"] - 1.0)
    assert gaps[0] > 0 and 2.5 < gaps[0] / gaps[1] < 6.0, gaps


def test_growth_rate_recovers_a_backward_euler_mode():
    """step_growth_rate inverts the theta scheme's amplification: a mode e^{sigma t} stepped by backward Euler
    with steps up to |sigma| dt = 50 gives sigma back (ln g/dt would give a tenth of it)."""
    sigma = -0.04
    t, y = [0.0], [1e-3]
    for dt in [0.1 * 1.5 ** k for k in range(25)]:
        t.append(t[-1] + dt)
        y.append(y[-1] / (1.0 - sigma * dt))
    g = step_growth_rate(t, y)
    assert g["sigma"] == pytest.approx(sigma, rel=1e-9)
    dc, how = threshold_from_rates([(1.0, -0.02), (1.1, 0.02), (2.0, 0.5)], near=1.05)
    assert dc == pytest.approx(1.05) and how == "interpolated"
    dc, how = threshold_from_rates([(1.0, -0.04), (1.1, -0.02), (2.0, None)], near=1.05)
    assert dc == pytest.approx(1.2) and how == "extrapolated"


def test_comparison_refuses_silent_mesh_mix_and_nan():
    a, b = Side("steady", "8 x 10", "1"), Side("time run", "16 x 20", "1")
    with pytest.raises(ValueError, match="different meshes"):
        Comparison("x", a, b, 0.1, "rel. diff")
    with pytest.raises(ValueError, match="finite"):
        Comparison("x", a, Side("time run", "8 x 10", "1"), float("nan"), "rel. diff")
    assert Comparison("x", a, b, 0.1, "rel. diff", note="extrapolated").markdown().count("|") == 11
