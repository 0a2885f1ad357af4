"""The reproduction report: stages, cache and report.md (tiny settings; the real run is `make demo`)."""
import json

import pytest

import fegran.reproduce as rp


@pytest.fixture
def tiny(monkeypatch):
    # the quick settings of every stage (so that each stage's cache digest is defined), made tiny
    monkeypatch.setitem(rp.SETTINGS, "tiny", dict(rp.SETTINGS["quick"], **{
        "curve_n": 8, "cells": 80, "nx": 16, "ny": 8, "evolve_nx": 8, "evolve_t_end": 10.0, "coarsen_nx": 6,
        "coarsen_t_end": 10.0, "coarsen_snap": 0}))
    return "tiny"


def test_stages_report_and_cache(tmp_path, tiny):
    res = rp.reproduce(tmp_path, mode=tiny, only=["steady"])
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
    report = (tmp_path / "report.md").read_text()
    assert "| Delta_c at f = 0.0378 | ≈ 1.28 | stable" in report and "Final states (Fig. 2)" in report
    for line in report.splitlines():
        if line.startswith("!["):
            assert (tmp_path / line.split("(")[1].rstrip(")")).exists()
    assert json.loads((tmp_path / "report.json").read_text())["mode"] == "tiny"
    again = rp.reproduce(tmp_path, mode=tiny, only=["steady"])
    assert all(v["_cached"] for v in again["stages"].values())


def test_cli_rejects_unknown_stage(tmp_path, fegran_cmd):
    import subprocess

    p = subprocess.run(fegran_cmd + ["reproduce", "--out", str(tmp_path / "r"), "--only", "nonsense"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "only" in p.stderr
    assert not (tmp_path / "r").exists()
