"""Inertial model in the science runs: the steady test, SelectionStudy with the model, the stage."""
import json

import numpy as np
import pytest

from fegran.base.errors import ParameterError
from fegran.constitutive.relations import get_crs
from fegran.evolve import EvolveConfig, Evolution, Runner

CRS = get_crs("grossman")
L = CRS.convert_L(12500.0)


def test_inertial_start_is_not_called_steady():
    """A run starts with j = 0, so d nt/dt = -div j is ~0 for its first steps while j grows: the steady
    test must see the flux change too (the density test alone stopped this run after 3 steps, t = 5e-4)."""
    cfg = EvolveConfig(L=L, f=0.03, delta=2.0, nx=4, crs=CRS, model="inertial", tau=1000.0, dt_max=1e4)
    res = Runner(Evolution(cfg), out=None, progress=False).run(t_end=300.0, until_steady=True, steady_tol=1e-9)
    assert not res.steady and res.t_end == pytest.approx(300.0)


def test_inertial_steady_state_is_still_detected():
    """The other side of the steady test: a uniform closed elastic gas at rest is an exact steady state
    (v = 0, p constant) and is reported steady after the required 3 steps."""
    cfg = EvolveConfig(L=L, f=0.03, delta=1.0, nx=4, crs=CRS, model="inertial", tau=1000.0, closed=True,
                       init="uniform", noise=0.0)
    res = Runner(Evolution(cfg), out=None, progress=False).run(t_end=1e3, until_steady=True, steady_tol=1e-9)
    assert res.steady and res.steps == 3


def _tiny_settings(taus=(1000.0,)):
    return {"inertial": {"delta": 2.0, "nx": 4, "seeds": 1, "taus": list(taus), "t_end": 6e4, "jr": False,
                         "disp_cells": 40, "refine": {"nx": 6, "seeds": 1, "taus": []}}}


def test_selection_study_passes_the_model_on(tmp_path):
    """SelectionStudy hands model, tau and upwind to every run's EvolveConfig, and its cache key holds them:
    a folder with a friction run is refused to the inertial study of the same point (before any run)."""
    from fegran.evolve.selection import SelectionStudy

    kw = dict(L=L, f=0.03, deltas=[2.0], seeds=[0], crs=CRS, nx=4, t_end=20.0)
    inert = SelectionStudy(model="inertial", tau=10.0, upwind=0.5, **kw)
    cfg = inert.config(2.0, 0)
    assert (cfg.model, cfg.tau, cfg.upwind) == ("inertial", 10.0, 0.5)
    assert SelectionStudy(**kw).config(2.0, 0).model == "friction"
    SelectionStudy(**kw).run(tmp_path)
    with pytest.raises(ParameterError, match="other parameters"):
        inert.run(tmp_path)


@pytest.fixture(scope="module")
def tiny_stage(tmp_path_factory):
    """The stage on a tiny box (Delta = 2, 4 x 8 cells, one seed, friction and tau = 1000, to t = 6e4)."""
    from fegran.reproduce.cache import Context
    from fegran.reproduce.inertial import stage_inertial

    out = tmp_path_factory.mktemp("inertial")
    ctx = Context(out=out, mode="tiny", settings=_tiny_settings())
    return ctx, stage_inertial(ctx)


def test_first_stage_slows_down_as_linear_theory_says(tiny_stage):
    """Time runs against the dispersion relation (independent: 2D nonlinear runs vs 1D linear rates): the time
    to the first dense cluster grows with inertia by the factor sigma_max(friction)/sigma_max(tau) (1.24 at
    tau = 1000), to 15 % (measured 5 %: the nonlinear end of the first stage is not in the linear rate).
    Both models end in the same cluster: the steady states are the same (v = 0)."""
    from fegran.reproduce.inertial import comparisons

    _, res = tiny_stage
    rows = {r.quantity: r for r in comparisons(res)}
    slow = rows["slow-down of the first stage: t_dense / t_dense(friction)"]
    assert float(slow.b.value) > 1.2                      # inertia slows the growth (sigma_max 3.03e-4 -> 2.44e-4)
    assert abs(slow.agreement) < 0.15
    assert abs(rows["final single cluster, mean abs Yc"].agreement) < 1e-4
    fr, tau = res["cases"]["grossman"]["rows"]
    assert fr["runs"][0]["t_single"] is not None and tau["runs"][0]["t_single"] is not None


def test_report_section_rows_and_cached_runs(tiny_stage):
    """The section's rows read back as comparison rows with finite agreements; a second stage call reads
    every run back from its folder (no steps)."""
    import math
    import time

    from fegran.reproduce.inertial import report_lines, results
    from fegran.reproduce.comparison import comparison_rows

    ctx, res = tiny_stage
    text = "\n".join(report_lines(res))
    rows = comparison_rows(text)
    assert {r["quantity"] for r in rows} >= {"mean nucleated count vs the paper's Delta/Delta_c",
                                            "median time to a single cluster", "final single cluster, mean abs Yc"}
    assert all(math.isfinite(float(r["agreement"].split()[0])) for r in rows)
    assert "| inertial, tau = 1000 |" in text and "| friction (tau -> 0) |" in text
    # what the folders hold, read back without running (fegran.evolve.selection.collect): the same runs
    again = results(ctx.settings, ctx.out, compute=False)
    for a, b in zip(res["cases"]["grossman"]["rows"], again["cases"]["grossman"]["rows"]):
        assert [r["steps"] for r in a["runs"]] == [r["steps"] for r in b["runs"]]
        assert [r["t_single"] for r in a["runs"]] == [r["t_single"] for r in b["runs"]]
    assert again["cases"]["grossman"]["rows"][1]["complete"]


def test_mesh_check_rows(tiny_stage):
    """The refine case's runs beside the main mesh's (same model and seed): the same count, and the final
    cluster's abs Yc within the O(h^2) of these coarse meshes (4 x 8 against 6 x 12: 10 %)."""
    from fegran.reproduce.inertial import mesh_check

    _, res = tiny_stage
    rows = {r.quantity: r for r in mesh_check(res)}
    assert rows["nucleated count, friction (tau -> 0), seed 0"].agreement == 0.0
    yc = rows["final abs Yc, friction (tau -> 0), seed 0"]
    assert not yc.same_mesh and abs(yc.agreement) < 0.1


def test_study_keeps_going_past_a_failed_run(tmp_path, monkeypatch):
    """``SelectionStudy.run(keep_going=True)``: a run whose Newton fails is reported from its last checkpoint
    (``failed``, ``finished: False``, its time and steps) and the other seeds still run; without it the
    error propagates."""
    from fegran.base.errors import ConvergenceError
    from fegran.evolve.runner import Runner as R
    from fegran.evolve.selection import SelectionStudy

    real = R.run

    def failing(self, *a, **kw):
        if self.cfg.seed == 0:                      # 30 steps (a checkpoint at 25), then a Newton failure
            real(self, *a, **{**kw, "max_steps": 30})
            raise ConvergenceError(f"Newton failed at t = {self.t:.6g} (test)")
        return real(self, *a, **kw)

    monkeypatch.setattr(R, "run", failing)
    st = SelectionStudy(L=L, f=0.03, deltas=[2.0], seeds=[0, 1], crs=CRS, nx=4, t_end=200.0)
    with pytest.raises(ConvergenceError):
        st.run(tmp_path / "a")
    res = st.run(tmp_path / "b", keep_going=True)
    bad, good = res["runs"]
    assert "Newton failed" in bad["failed"] and not bad["finished"] and bad["steps"] == 25
    assert good.get("failed") is None and good["t_final"] == pytest.approx(200.0)
    # what the folder holds says so too (collect, running nothing): the failure is kept beside its checkpoint
    from fegran.evolve.selection import collect

    held = collect(st, tmp_path / "b")["runs"]
    assert "Newton failed" in held[0]["failed"] and held[1]["finished"]


def test_collapsed_steps_end_the_run(tmp_path, monkeypatch):
    """A run whose accepted steps have collapsed (dt < STALL_RATIO t for STALL_STEPS steps) ends with a
    ConvergenceError and a checkpoint of its last accepted state, instead of crawling on (the inertial
    model in jammed clusters crawled at dt ~ 5e-7, t ~ 3e4).  Provoked with a huge ratio: the start-up
    steps of any run have dt ~ t/5."""
    from fegran.base.errors import ConvergenceError
    from fegran.evolve.control import StepControl

    monkeypatch.setattr(StepControl, "STALL_RATIO", 10.0)
    monkeypatch.setattr(StepControl, "STALL_STEPS", 5)
    cfg = EvolveConfig(L=L, f=0.03, delta=1.0, nx=4, crs=CRS)
    runner = Runner(Evolution(cfg), out=tmp_path, progress=False, vtk=False)
    with pytest.raises(ConvergenceError, match="step size collapsed"):
        runner.run(t_end=100.0)
    assert runner.step_no == 5
    assert json.loads((tmp_path / "checkpoint" / "state.json").read_text())["step"] == 5
