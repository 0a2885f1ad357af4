"""The command-line contract of ``fegran strip | stability | stability-curve``."""
import json
import math
import subprocess

import pytest

from fegran.cli import main
from fegran.constitutive.relations import get_crs
from fegran.strip.stability import sigma_min, solve_stability
from fegran.strip.shooting import shoot
from conftest import json_failure


def _run_json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, "--json prints exactly one object"
    return json.loads(out[0])


def test_python_m_fegran_strip_json(fegran_cmd):
    p = subprocess.run(fegran_cmd + ["strip", "--L", "12500", "--f", "0.0378", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert {"L", "f", "z0", "z1", "int_Q", "f_max", "method", "crs"} <= set(d)
    assert d["method"] == "shooting" and d["crs"] == "grossman"
    assert d["z0"] == pytest.approx(2.69556, rel=1e-4) and d["z1"] == pytest.approx(139.657, rel=1e-4)


def test_python_m_fegran_help_lists_the_subcommands(fegran_cmd):
    p = subprocess.run(fegran_cmd + ["--help"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0
    for sub in ("strip", "stability", "stability-curve"):
        assert sub in p.stdout


@pytest.mark.parametrize("crs", ["grossman", "jr"])
def test_strip_methods_agree(capsys, crs):
    a = _run_json(capsys, ["strip", "--f", "0.034", "--crs", crs, "--json"])
    b = _run_json(capsys, ["strip", "--f", "0.034", "--crs", crs, "--method", "fe", "--json"])
    assert b["method"] == "fe"
    assert b["z0"] == pytest.approx(a["z0"], rel=1e-6) and b["z1"] == pytest.approx(a["z1"], rel=1e-6)
    c = get_crs(crs)
    assert a["L"] == 12500.0 and a["L_crs"] == pytest.approx(c.convert_L(12500.0), rel=1e-14)
    assert a["z0"] == pytest.approx(shoot(c.convert_L(12500.0), 0.034, c).z0, rel=1e-12)


def test_stability_json_stable_and_unstable(capsys):
    d = _run_json(capsys, ["stability", "--L", "12500", "--f", "0.0378", "--json"])
    assert {"sigma_min", "kc", "delta_c", "unstable"} <= set(d)
    assert d["unstable"] is False and d["kc"] is None and d["delta_c"] is None and d["sigma_min"] > 0
    d = _run_json(capsys, ["stability", "--L", "12500", "--f", "0.034", "--json"])
    assert d["delta_c"] == pytest.approx(1.1031, rel=1e-3)                  # docs/model.md's table
    # k_c against the independent Pruefer shooting (not against its own definition pi/Delta_c)
    assert d["kc"] == pytest.approx(math.sqrt(-sigma_min(12500.0, 0.034, method="shooting")), rel=1e-7)
    # --a reaches the CRs
    e = _run_json(capsys, ["stability", "--L", "12500", "--f", "0.034", "--a", "0.3", "--json"])
    assert e["a"] == 0.3 and e["sigma_min"] != d["sigma_min"]
    assert e["sigma_min"] == pytest.approx(solve_stability(12500.0, 0.034, get_crs("grossman", 0.3)).sigma_min,
                                           rel=1e-12)


def test_stability_curve_json_and_png(capsys, tmp_path):
    out = tmp_path / "curve"
    d = _run_json(capsys, ["stability-curve", "--L", "1000", "--crs", "jr", "--n", "4", "--out", str(out),
                           "--json"])
    assert {"f1", "f2", "f", "delta_c", "png"} <= set(d)
    assert 0 < d["f1"] < d["f2"] < d["f_max"]
    assert len(d["f"]) == len(d["delta_c"]) == 4
    assert all(d["f1"] < f < d["f2"] for f in d["f"]) and all(dc > 0 for dc in d["delta_c"])
    png = out / "marginal_curve_jr_L1000.png"
    assert d["png"] == str(png) and png.stat().st_size > 10_000
    assert json.loads((out / "marginal_curve_jr_L1000.json").read_text())["f1"] == d["f1"]


BAD = [
    (["strip", "--f", "0.06"], "f", "(0, f_max(L))"),
    (["strip", "--f", "0"], "f", "(0, f_max(L))"),
    (["strip", "--crs", "jr", "--f", "0.2"], "f", "(0, f_max(L))"),
    (["strip", "--L", "0", "--f", "0.03"], "L", "> 0"),
    (["stability", "--L", "-5"], "L", "> 0"),
    (["stability", "--a", "1.0"], "a", "[0, 1)"),
    (["stability", "--a", "-0.1"], "a", "[0, 1)"),
    (["stability", "--f", "1.5"], "f", "(0, f_max(L))"),
    (["stability-curve", "--L", "-1"], "L", "> 0"),
    (["stability-curve", "--a", "2"], "a", "[0, 1)"),
    (["stability-curve", "--n", "1"], "n", ">= 2"),
]


@pytest.mark.parametrize("argv,name,allowed", BAD)
def test_bad_input_exits_2_and_names_the_range(capsys, tmp_path, argv, name, allowed):
    out = tmp_path / "never"
    if argv[0] == "stability-curve":
        argv = argv + ["--out", str(out)]
    with pytest.raises(SystemExit) as e:
        main(argv + ["--json"])
    assert e.value.code == 2
    cap = capsys.readouterr()
    assert f"{name} must be" in cap.err and allowed in cap.err
    assert f"{name} must be" in json_failure(cap.out, 2)["error"]      # --json: the one answer, on stdout
    assert not out.exists(), "nothing is written for bad input"


def test_bad_input_exit_code_through_python_m(fegran_cmd, tmp_path):
    out = tmp_path / "never"
    p = subprocess.run(fegran_cmd + ["stability-curve", "--L", "0", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "L must be > 0" in p.stderr
    assert "L must be > 0" in json_failure(p.stdout, 2)["error"]
    assert not out.exists()
