"""The top-level API (:mod:`fegran.api`) and the ``fegran`` command give the same answers.

For every command, the ``--json`` answer of the real command line (a ``python -m fegran``
process) equals ``as_dict()`` of the API step called in this process with the API's own defaults
and the same small settings, key for key and bit for bit, apart from the wall-clock entries.  The
command runs in one directory, the API in another, with the same relative ``out``.  Then: the
parameters in the paper's ``L`` (a JR box is the same box as on the command line), the errors in
the command line's words, the fields a result writes against the command's files, the evolve
series kept in memory against the command's ``series.json``, and the package/step name clash.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fegran

#: entries that measure wall-clock time (different in two runs of the same computation)
TIMING = {"seconds", "seconds_total", "wall_time", "wall_this_call", "steps_per_second", "search_seconds"}


def _plain(d, roots=()):
    """``d`` as JSON reads it back, without wall-clock entries, absolute paths made relative to ``roots``."""
    if isinstance(d, dict):
        return {k: _plain(v, roots) for k, v in d.items() if k not in TIMING}
    if isinstance(d, list):
        return [_plain(v, roots) for v in d]
    if isinstance(d, str):
        for r in roots:
            d = d.replace(str(r) + os.sep, "")
        return d
    return d


def cli_json(argv, cwd: Path) -> dict:
    cwd.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "fegran", *argv, "--json"], capture_output=True, text=True,
                       cwd=str(cwd), env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout)


def api_dict(step, cwd: Path, monkeypatch, *args, **kwargs) -> dict:
    cwd.mkdir(parents=True, exist_ok=True)
    monkeypatch.chdir(cwd)
    return json.loads(json.dumps(step(*args, **kwargs).as_dict()))


#: (command line, API call) with the same small settings; the API's defaults are the command's
CASES = {
    "strip": (["strip", "--f", "0.03"], lambda: fegran.strip(fegran.Parameters(f=0.03))),
    "strip-fe-jr": (["strip", "--f", "0.03", "--crs", "jr", "--method", "fe", "--cells", "40"],
                    lambda: fegran.strip(fegran.Parameters(f=0.03, crs="jr"), method="fe", cells=40)),
    "stability": (["stability", "--L", "20000", "--f", "0.03", "--cells", "40"],
                  lambda: fegran.stability(fegran.Parameters(L=20000, f=0.03), cells=40)),
    "stability-curve": (["stability-curve", "--n", "2", "--cells", "24", "--out", "out"],
                        lambda: fegran.stability_curve(fegran.Parameters(), n=2, cells=24, out="out")),
    "wnl": (["wnl", "--f", "0.03", "--crs", "jr", "--check"],
            lambda: fegran.wnl(fegran.Parameters(f=0.03, crs="jr"), check=True)),
    "wnl-curve": (["wnl-curve", "--n", "3", "--out", "out"],
                  lambda: fegran.wnl_curve(fegran.Parameters(), n=3, out="out")),
    "dispersion": (["dispersion", "--f", "0.03", "--cells", "40", "--nk", "5", "--delta", "1.2", "--out", "out"],
                   lambda: fegran.dispersion(fegran.Parameters(f=0.03, delta=1.2), cells=40, nk=5, out="out")),
    "steady": (["steady", "--f", "0.03", "--delta", "1.0", "--nx", "8", "--ny", "4", "--perturb", "8",
                "--out", "out"],
               lambda: fegran.steady(fegran.Parameters(f=0.03, delta=1.0), nx=8, ny=4, perturb=8.0, out="out")),
    "continue": (["continue", "--f", "0.03", "--delta-start", "0.8", "--delta-stop", "0.95", "--nx", "8",
                  "--ny", "4", "--max-steps", "3", "--out", "out"],
                 lambda: fegran.continuation(fegran.Parameters(f=0.03, delta=0.8), delta_stop=0.95, nx=8, ny=4,
                                             max_steps=3, out="out")),
    "states": (["states", "--f", "0.03", "--delta", "1", "--nx", "6", "--ny", "6", "--max-per-guess", "1",
                "--amplitudes", "0.1", "--j-max", "1", "--out", "out"],
               lambda: fegran.states(fegran.Parameters(f=0.03, delta=1.0), nx=6, ny=6, max_per_guess=1,
                                     amplitudes=[0.1], j_max=1, out="out")),
    "evolve": (["evolve", "--f", "0.03", "--delta", "1", "--nx", "4", "--t-end", "0.2", "--out", "out",
                "--no-progress"],
               lambda: fegran.evolve(fegran.Parameters(f=0.03, delta=1.0), t_end=0.2, nx=4, out="out")),
    "selection": (["selection", "--deltas", "1.0", "--seeds", "1", "--nx", "4", "--t-end", "10", "--out", "out"],
                  lambda: fegran.selection(fegran.Parameters(f=0.03), deltas=[1.0], seeds=1, nx=4, t_end=10.0,
                                           out="out")),
    "phase-diagram": (["phase-diagram", "--L-min", "3000", "--L-max", "3000", "--nL", "1", "--nf", "8",
                       "--out", "out"],
                      lambda: fegran.phase_diagram(L_min=3000, L_max=3000, nL=1, nf=8, out="out")),
}
SLOW = {"phase-diagram", "wnl-curve", "stability-curve", "selection"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in CASES])
def test_as_dict_is_the_commands_json(name, tmp_path, monkeypatch):
    argv, call = CASES[name]
    cli = cli_json(argv, tmp_path / "cli")
    monkeypatch.chdir(tmp_path / "cli")
    api_dir = tmp_path / "api"
    api_dir.mkdir()
    monkeypatch.chdir(api_dir)
    api = json.loads(json.dumps(call().as_dict()))
    roots = (tmp_path / "cli", api_dir)
    assert _plain(api, roots) == _plain(cli, roots)


def test_every_command_has_a_case():
    from fegran.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    commands = set(sub.choices) - {"mesh", "reproduce"}         # file conversion and the report: no step
    assert commands == {argv[0] for argv, _ in CASES.values()}


# --------------------------------------------------------------------------- the paper's L, the errors
def test_a_jr_box_is_the_command_lines_box():
    """``Parameters(L, crs="jr")`` is the box of ``--L L --crs jr``: the strip's f_max and z0 agree with the
    subpackage called on the JR coefficient 0.44375 L of docs/model.md, not on L itself."""
    from fegran.constitutive.relations import get_crs
    from fegran.strip.shooting import shoot

    r = fegran.strip(fegran.Parameters(L=12500, f=0.03, crs="jr"))
    assert r.L_crs == pytest.approx(0.44375 * 12500, rel=1e-6)
    ref = shoot(0.44375 * 12500, 0.03, get_crs("jr"))
    assert r.z0 == pytest.approx(ref.z0, rel=1e-5) and r.f_max == pytest.approx(ref.f_max, rel=1e-5)
    assert abs(shoot(12500, 0.03, get_crs("jr")).z0 / r.z0 - 1) > 0.1          # the other box differs


@pytest.mark.parametrize("kwargs, argv", [
    ({"f": 0.5}, ["strip", "--f", "0.5"]),
    ({"f": 0.03, "crs": "jr", "a": 0.3}, ["strip", "--f", "0.03", "--crs", "jr", "--a", "0.3"]),
    ({"L": -1.0, "f": 0.03}, ["strip", "--L", "-1", "--f", "0.03"]),
    ({"f": 0.03, "delta": 1e4}, ["steady", "--f", "0.03", "--delta", "1e4"]),
])
def test_parameter_errors_in_the_command_lines_words(kwargs, argv, capsys):
    """The API's error is the line the command prints (``fegran.cli.main``, the ``fegran`` script's function)."""
    from fegran.cli import main

    with pytest.raises(fegran.ParameterError) as e:
        fegran.Parameters(**kwargs)
    with pytest.raises(SystemExit) as ex:
        main(argv)
    assert ex.value.code == 2
    assert f"fegran {argv[0]}: error: {e.value}" in capsys.readouterr().err.splitlines()


def test_a_step_refuses_an_option_before_computing():
    with pytest.raises(fegran.ParameterError, match="n-x must be >= 8"):
        fegran.wnl(fegran.Parameters(f=0.03), n_x=4)
    with pytest.raises(fegran.ParameterError, match="delta must be given"):
        fegran.steady(fegran.Parameters(f=0.03))


# --------------------------------------------------------------------------- fields and series
def test_steady_fields_are_the_commands_files(tmp_path, monkeypatch):
    """``to_xdmf``/``to_vtk`` of an API steady state hold the fields of the command's steady.xdmf."""
    from fegran.base.dolfinx_compat import import_pyvista
    from fegran.base.io import read_fields

    argv, call = CASES["steady"]
    cli_json(argv, tmp_path / "cli")
    monkeypatch.chdir(tmp_path)
    r = fegran.steady(fegran.Parameters(f=0.03, delta=1.0), nx=8, ny=4, perturb=8.0)     # no out: no file
    assert not (tmp_path / "out").exists() and "files" not in r
    pts_c, _, cli = read_fields(tmp_path / "cli" / "out" / "steady.xdmf")
    pts, _, mine = read_fields(r.to_xdmf(tmp_path / "mine.xdmf"))
    np.testing.assert_array_equal(pts, pts_c)
    for k in ("z", "n", "T", "psi"):
        np.testing.assert_allclose(mine[k], cli[k], rtol=1e-12, err_msg=k)
    grid = import_pyvista().read(r.to_vtk(tmp_path / "mine.vtu"))
    assert abs(r.Yc) > 0.01
    np.testing.assert_allclose(np.sort(grid.point_data["n"]), np.sort(cli["n"]), rtol=1e-12)


def test_an_evolve_run_keeps_its_series_in_memory(tmp_path, monkeypatch):
    """Without ``out`` nothing is written, and the series is the one the command writes to series.json;
    the final state written by ``to_vtk`` is the command's last snapshot."""
    from fegran.base.dolfinx_compat import import_pyvista

    argv, _ = CASES["evolve"]
    cli_json(argv, tmp_path / "cli")
    monkeypatch.chdir(tmp_path)
    run = fegran.evolve(fegran.Parameters(f=0.03, delta=1.0), t_end=0.2, nx=4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cli"] and run.series_csv is None
    s = run.series
    ref = json.loads((tmp_path / "cli" / "out" / "series.json").read_text())
    assert len(s["t"]) == run.steps + 1 == len(ref["t"])
    for k in ("t", "dt", "Yc", "z_min", "mass", "newton_its"):
        np.testing.assert_array_equal(s[k][1:], np.asarray(ref[k][1:], dtype=float), err_msg=k)
    pv = import_pyvista()
    reader = pv.get_reader(str(tmp_path / "cli" / "out" / "density.pvd"))
    reader.set_active_time_value(reader.time_values[-1])
    last = reader.read()
    last = last[0] if isinstance(last, pv.MultiBlock) else last
    mine = pv.read(run.to_vtk(tmp_path / "final.vtu"))
    np.testing.assert_allclose(np.asarray(mine.point_data["density"]), np.asarray(last.point_data["density"]),
                               rtol=1e-12)
    assert run.to_xdmf(tmp_path / "final.xdmf").with_suffix(".h5").is_file()


# --------------------------------------------------------------------------- names
def test_the_packages_stay_packages_and_the_steps_are_callable():
    import types

    import fegran.strip.shooting as sh
    from fegran.evolve.forms import FrictionForms

    assert sh.shoot is fegran.strip.shooting.shoot and FrictionForms is fegran.evolve.forms.FrictionForms
    for name in fegran.STEP_PACKAGES:
        pkg = getattr(fegran, name)
        assert isinstance(pkg, types.ModuleType) and pkg is sys.modules[f"fegran.{name}"] and callable(pkg)
    p = fegran.Parameters(f=0.03)
    assert fegran.strip(p).as_dict() == fegran.api.strip(p).as_dict()


def test_import_fegran_base_stays_light():
    code = ("import sys, fegran, fegran.base.errors; assert 'dolfinx' not in sys.modules; "
            "assert fegran.ParameterError is fegran.base.errors.ParameterError; print('ok')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.stdout.strip() == "ok", p.stderr
