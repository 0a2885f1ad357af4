"""``fegran phase-diagram`` (issue 11 section 4): a small diagram against independent calls.

The diagram is made with FE sigma (interval) and Chebyshev WNL (B, Delta_c roots); it is
checked against the Pruefer-shooting sigma (``instability_interval(method="shooting")``,
``sigma_min(method="shooting")``) and the WNL route (a) (``method="ivp"``): no number of the
diagram is reused as its own reference.  Plus: serial == ``mpirun -n 2``; the cache resumes;
bad input exits 2 with nothing written.
"""
import json
import math
import os
import shutil
import subprocess
import sys

import pytest

from fegran.base.errors import ParameterError
from pngcheck import assert_png
from conftest import json_failure

# 2 L values, the paper's L at the top end (so no extra marked point is computed)
SMALL = ["--L-min", "1250", "--L-max", "12500", "--nL", "2", "--nf", "8", "--delta-c", "1.28,3"]


def _cli(args, cwd, mpi: int = 0):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "fegran", "phase-diagram", *args]
    if mpi:
        cmd = ["mpirun", "-n", str(mpi), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=900)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("phase")
    r = _cli([*SMALL, "--out", "out", "--json"], d)
    assert r.returncode == 0, r.stderr
    return d, json.loads(r.stdout)


def _numbers(res):
    """The computed content of a diagram (without timings, cache counts and paths)."""
    drop = {"seconds", "cached", "ranks", "png", "json", "key"}

    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items() if k not in drop}
        if isinstance(o, list):
            return [clean(v) for v in o]
        return o

    return clean(res)


def test_grid_and_contract(small):
    _, res = small
    Ls = [p["L"] for p in res["points"]]
    assert Ls == [1250.0, 12500.0]                                         # both ends, exactly
    for p in res["points"]:
        for k in ("L", "f_max", "f1", "f2", "supercritical", "subcritical"):
            assert k in p
        assert 0 < p["f1"] < p["f2"] < p["f_max"]
        # the intervals tile (f1, f2) without gaps
        iv = sorted(p["supercritical"] + p["subcritical"])
        assert iv[0][0] == p["f1"] and iv[-1][1] == p["f2"]
        assert all(a[1] == b[0] for a, b in zip(iv[:-1], iv[1:]))
    assert set(res["delta_c_contours"]) == {"1.28", "3"}
    assert res["marked"]["paper"]["region"] in ("stable", "supercritical", "subcritical", "infeasible")
    assert_png(res["png"], colours=[(0.812, 0.890, 0.969), (0.498, 0.820, 0.498), (0.957, 0.635, 0.380)])


def test_against_independent_methods(small):
    """f1, f2: sign changes of the shooting sigma; B signs by route (a); Delta_c roots by the shooting sigma;
    f_max by the strip ODE.

    f1 is the sign change of a tiny sigma_min (~1e-8 at L = 1.25e4, docs/phase.md): FE (200 P2 cells)
    and shooting place it 1.6e-5 apart (relative), so its bracket is +-1e-3; f2 is sharp (+-1e-6).
    """
    from fegran.constitutive.relations import get_crs
    from fegran.strip.shooting import shoot
    from fegran.strip.stability import sigma_min
    from fegran.wnl.coefficients import wnl_coefficients

    crs = get_crs("grossman")
    _, res = small
    for p in res["points"]:
        L = p["L_scaled"]
        sig = lambda f: sigma_min(L, f, crs, method="shooting")  # noqa: E731
        assert sig(p["f1"] * (1 - 1e-3)) > 0 > sig(p["f1"] * (1 + 1e-3))
        assert sig(p["f2"] * (1 - 1e-6)) < 0 < sig(p["f2"] * (1 + 1e-6))
        # f_max: the strip exists just below it (z0 close to 1) and not above
        st = shoot(L, p["f_max"] * (1 - 1e-6), crs)
        assert st.z0 - 1 < 1e-3
        for sign, ivs in ((+1, p["supercritical"]), (-1, p["subcritical"])):
            for a, b in ivs:
                w = wnl_coefficients(L, 0.5 * (a + b), crs, method="ivp")
                assert sign * w.B > 0, (p["L"], a, b, w.B)
        for z in p["B_zeros"]:                           # a sign change of route (a)'s B across each zero
            h = 1e-3 * (p["f2"] - p["f1"])
            bl = wnl_coefficients(L, z - h, crs, method="ivp").B
            br = wnl_coefficients(L, z + h, crs, method="ivp").B
            assert bl * br < 0, (p["L"], z, bl, br)
        for lvl, roots in p["delta_c"].items():
            for fr in roots or []:
                assert sig(fr) == pytest.approx(-(math.pi / float(lvl)) ** 2, rel=1e-6)


def _largest_relative_difference(new, old):
    """The largest relative difference of a boundary between two records of the same L (the same boundaries)."""
    from fegran.wnl.phase import boundaries

    a, b = boundaries(new), boundaries(old)
    assert a.keys() == b.keys(), (sorted(a), sorted(b))
    assert all((a[k] is None) == (b[k] is None) for k in a)
    return max((abs(a[k] - b[k]) / abs(b[k]), k) for k in a if b[k] is not None)


def test_continued_strip_states_against_scratch(small):
    """The diagram's route (every strip state at an L continued in f from the ones solved before there)
    against the route from scratch (every state a new shooting search, every collocation Newton started
    from it): every boundary within 1e-6 relative (f1, the sign change of a sigma near its round-off
    floor, moves most)."""
    from fegran.wnl.phase import PhaseSettings, phase_point

    _, res = small
    assert res["settings"]["strip_start"] == "continued"
    scratch = PhaseSettings(L_min=1250.0, L_max=12500.0, nL=2, nf=8, levels=(1.28, 3.0), strip_start="scratch")
    for p in res["points"]:
        rel, name = _largest_relative_difference(p, phase_point(p["L"], scratch))
        assert rel <= 1e-6, (p["L"], name, rel)


@pytest.mark.slow
@pytest.mark.parametrize("crs,Ls", [("grossman", (1e2, 1e4, 1e6)), ("jr", (1e3, 1e5))])
def test_continued_against_scratch_on_default_settings(crs, Ls):
    """As above with the default nf and levels, across the default L range, both CR sets."""
    from fegran.wnl.phase import PhaseSettings, phase_point

    new, old = PhaseSettings(crs=crs), PhaseSettings(crs=crs, strip_start="scratch")
    for L in Ls:
        rel, name = _largest_relative_difference(phase_point(L, new), phase_point(L, old))
        assert rel <= 1e-6, (crs, L, name, rel)


@pytest.mark.mpi
def test_serial_equals_two_ranks(small, tmp_path):
    _, res = small
    r = _cli([*SMALL, "--out", "out", "--json", "--no-png"], tmp_path, mpi=2)
    assert r.returncode == 0, r.stderr
    res2 = json.loads(r.stdout)
    assert res2["ranks"] == 2
    assert _numbers(res2) == _numbers(res)


def test_cache_resumes(small, tmp_path):
    d, res = small
    shutil.copytree(d / "out", tmp_path / "out")
    cache = tmp_path / "out" / "cache" / "phase"
    recs = sorted(cache.glob("*.json"))
    assert len(recs) == 2
    recs[0].unlink()                                      # a run killed before this point ...
    r = _cli([*SMALL, "--out", "out", "--json", "--no-png"], tmp_path)
    assert r.returncode == 0, r.stderr
    res2 = json.loads(r.stdout)
    assert res2["cached"] == 1
    assert _numbers(res2) == _numbers(res)
    # a damaged record (a run killed by hand while copying, a full disk) is recomputed, not trusted
    from fegran.wnl.phase import _read

    rec = sorted(cache.glob("*.json"))[0]
    key = json.loads(rec.read_text())["key"]
    assert _read(rec, key) is not None and _read(rec, "0" * 16) is None
    rec.write_text(rec.read_text()[:40])
    assert _read(rec, key) is None
    # a changed setting (nf) does not reuse the records: the keys differ
    from fegran.wnl.phase import PhaseSettings

    a, b = PhaseSettings(nf=10), PhaseSettings(nf=12)
    assert a.point_key(1250.0) != b.point_key(1250.0) and a.point_key(1250.0) == PhaseSettings(nf=10).point_key(1250.0)
    assert PhaseSettings(nf=10, strip_start="scratch").point_key(1250.0) != a.point_key(1250.0)
    with pytest.raises(ParameterError, match="strip-start must be"):
        PhaseSettings(strip_start="guess")


@pytest.mark.parametrize("bad, name", [(["--nL", "1"], "nL"), (["--L-min", "-5"], "L-min"), (["--L-max", "10"], "L-max"),
                                       (["--nf", "3"], "nf"), (["--delta-c", "x"], "delta-c"),
                                       (["--delta-c", "0"], "delta-c"), (["--crs", "jr", "--a", "0.2"], "a")])
def test_bad_input_exits_2_nothing_written(tmp_path, bad, name):
    r = _cli(["--L-min", "100", "--L-max", "1000", "--nL", "3", *bad, "--out", "out", "--json"], tmp_path)
    assert r.returncode == 2, (bad, r.stderr)
    assert f"{name} must be" in r.stderr and f"{name} must be" in json_failure(r.stdout, 2)["error"]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_reproduce_stage_and_report(tmp_path):
    """The ``phase`` stage on a tiny grid: the paper's point classified as the FE sigma and route (a)'s B say."""
    from fegran.base.jsonutil import jsonable
    from fegran.constitutive.relations import get_crs
    from fegran.reproduce.cache import Context
    from fegran.reproduce.phase import report_section, stage_phase
    from fegran.strip.stability import sigma_min
    from fegran.wnl.coefficients import wnl_coefficients

    ctx = Context(out=tmp_path, mode="tiny", settings={"phase_nL": 2, "phase_nf": 8, "cells": 200, "curve_n": 8})
    res = jsonable(stage_phase(ctx))
    for name in ("grossman", "jr"):
        crs = get_crs(name)
        L = crs.convert_L(12500.0)
        s = sigma_min(L, 0.0378, crs, method="fe", cells=400)
        want = "stable" if s >= 0 else ("supercritical" if wnl_coefficients(L, 0.0378, crs, method="ivp").B > 0
                                        else "subcritical")
        assert res[name]["diagram"]["marked"]["paper"]["region"] == want
        assert_png(res[name]["png"])
    text = "\n".join(report_section(res))
    assert "phase diagram" in text and text.count("| point (L, f) = (1.25e4, 0.0378)") == 2


def test_figure_module_chooses_no_backend():
    code = ("import sys, matplotlib\n"
            "b0 = dict.__getitem__(matplotlib.rcParams, 'backend')\n"
            "import fegran.figures.phase\n"
            "assert dict.__getitem__(matplotlib.rcParams, 'backend') is b0, 'backend changed'\n"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
