"""All steady states at one point by deflated Newton (fegran.continuation.deflation, .states, ``fegran states``).

The known case (independent of deflation): on the strip, the m = 2 branch of
the box ``[0,1] x [0,Delta]`` is the m = 1 branch of the half box
``[0,1] x [0,Delta/2]`` continued evenly across ``y = Delta/2``.  On a full
mesh whose lower half *is* the half-box mesh (same nx, ny_full = 2 ny_half,
crossed diagonals) the discrete problems are equivalent exactly, so every
state of the half box at ``Delta/2`` -- traced here by the pseudo-arclength
continuation of :mod:`fegran.continuation.driver`, no deflation -- reflected
about ``y = Delta/2``, is a state of the full box at ``Delta``.  Deflation at
``Delta`` must find each of them (to the Newton tolerance), plus the full
box's own m = 1 pair, with no state twice.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

L = 12500.0
F = 0.030
DELTA = 2.0                  # half box 1.0: above Delta_c = 0.841, below 2 Delta_c
NX, NY_HALF = 16, 8


def _key(x, eta):
    return (round(float(x) * 1e9), round(float(eta) * 1e9))


def half_to_full(p_half, z_half, p_full):
    """The half-box field reflected evenly about eta = 1/2 of the full box (serial, dof coordinates)."""
    xh = p_half.V.tabulate_dof_coordinates()[:, :2]
    index = {_key(x, e): i for i, (x, e) in enumerate(xh)}
    xf = p_full.V.tabulate_dof_coordinates()[:, :2]
    out = np.empty(len(xf))
    for i, (x, e) in enumerate(xf):
        out[i] = z_half[index[_key(x, 2 * e if e <= 0.5 else 2 - 2 * e)]]
    return out


@pytest.fixture(scope="module")
def half_box_states():
    """Strip and the two broken states of the half box at Delta/2, by continuation (no deflation)."""
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, F, 0.7, nx=NX, ny=NY_HALF)
    c = DeltaContinuation(p, stability=None)
    res = c.run(0.7, DELTA / 2)
    assert all(b.status == "reached delta_stop" for b in res.branches)
    c.solve_natural(DELTA / 2)
    p.initial_guess()
    c.solve_natural(DELTA / 2)
    strip = p.z.x.array.copy()
    return p, [strip] + [b.end_state.z for b in res.branches]


@pytest.fixture(scope="module")
def full_box_search():
    from fegran.continuation.states import StateSearch
    from fegran.steady.problem import SteadyProblem

    p = SteadyProblem(L, F, DELTA, nx=NX, ny=2 * NY_HALF)
    s = StateSearch(p)
    return p, s, s.run()


def test_deflation_finds_every_half_box_state(half_box_states, full_box_search):
    p_half, zs = half_box_states
    p_full, search, res = full_box_search
    op = search.deflated.op
    matched = []
    for z_half in zs:
        z_full = half_to_full(p_half, z_half, p_full)
        d = op.distances(z_full)
        i = int(np.argmin(d))
        assert d[i] < 1e-7, (d, [s.found_from for s in res.states])
        matched.append(i)
    assert len(set(matched)) == 3
    # the two m = 2 states: one cluster in the middle, clusters at both walls; both mirror-symmetric
    m2 = sorted((res.states[i] for i in matched[1:]), key=lambda s: s.islands)
    assert [s.islands for s in m2] == [1, 2]
    assert m2[0].positions == pytest.approx([DELTA / 2])
    assert m2[1].positions == pytest.approx([0.0, DELTA])
    assert all(s.mirror_of is None for s in m2)


def test_no_state_twice_and_mirror_pairs(full_box_search):
    from fegran.steady.stability import Reflection

    p, search, res = full_box_search
    op = search.deflated.op
    n = len(res.states)
    assert n >= 5                     # strip, m = 1 pair, two m = 2 states
    for i in range(n):
        for j in range(i):
            assert op.distance(res.states[i].z, j) > 1e-3, (i, j)
    R = Reflection(p.V, p.comm)
    pairs = [(s.index, s.mirror_of) for s in res.states if s.mirror_of is not None]
    assert pairs, "the corner-island pair"
    for a, b in pairs:
        assert res.states[b].mirror_of == a
        assert op.distance(R.apply(res.states[a].z), b) < 1e-12
        assert res.states[a].Yc == pytest.approx(-res.states[b].Yc, abs=1e-10)
    for s in res.states:
        if s.mirror_of is None:        # symmetric: its own mirror image
            assert op.distance(R.apply(s.z), s.index) < 1e-8


def test_deflation_step_is_sherman_morrison(full_box_search):
    """tau of (D2) against the Newton step of the deflated residual M F assembled densely (tiny case)."""
    from fegran.continuation.deflation import DeflationOperator

    rng = np.random.default_rng(1)
    k = 7
    W = rng.uniform(0.5, 1.5, k)
    op = DeflationOperator(__import__("mpi4py").MPI.COMM_SELF, W, power=2.0, shift=1.0)
    roots = [rng.uniform(1.0, 3.0, k) for _ in range(2)]
    for r in roots:
        op.add(r)
    z = rng.uniform(1.0, 3.0, k)

    def M(u):
        return np.prod([op.distance(u, i) ** -2.0 + 1.0 for i in range(2)])

    J = rng.normal(size=(k, k)) + 5 * np.eye(k)
    Fz = rng.normal(size=k)
    eps = 1e-7
    gM = np.array([(M(z + eps * e) - M(z - eps * e)) / (2 * eps) for e in np.eye(k)])
    JG = M(z) * J + np.outer(Fz, gM)
    du_G = np.linalg.solve(JG, -M(z) * Fz)
    du = np.linalg.solve(J, -Fz)
    assert du_G == pytest.approx(op.tau(z, du) * du, rel=1e-6)


def test_cli_states_bad_input(tmp_path):
    base = [sys.executable, "-m", "fegran", "states", "--f", "0.030", "--json"]
    for extra in (["--delta", "-1"], ["--delta", "2", "--amplitudes", "0.1,x"], ["--delta", "2", "--ny", "1"]):
        r = subprocess.run(base + extra + ["--out", str(tmp_path / "o")], capture_output=True, text=True)
        assert r.returncode == 2, (extra, r.stderr)
        assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.mpi
def test_cli_states_mpi_matches_serial(tmp_path):
    args = ["states", "--f", "0.030", "--delta", "2", "--nx", "12", "--ny", "12", "--json"]
    ser = subprocess.run([sys.executable, "-m", "fegran", *args], capture_output=True, text=True)
    par = subprocess.run(["mpirun", "-n", "2", sys.executable, "-m", "fegran", *args], capture_output=True,
                         text=True)
    assert ser.returncode == 0 and par.returncode == 0, (ser.stderr[-2000:], par.stderr[-2000:])
    a, b = json.loads(ser.stdout), json.loads(par.stdout)
    assert b["ranks"] == 2 and a["n_states"] == b["n_states"]
    for s, t in zip(a["states"], b["states"]):
        assert s["Yc"] == pytest.approx(t["Yc"], abs=1e-8)
        assert s["z_min"] == pytest.approx(t["z_min"], rel=1e-8)
        assert (s["islands"], s["n_unstable"], s["mirror_of"]) == (t["islands"], t["n_unstable"], t["mirror_of"])


@pytest.mark.slow
def test_reproduce_stage_states(tmp_path, monkeypatch):
    """The stage on a tiny setting: diagram to Delta = 2, deflation chain 2 -> 3, the verdict, the figure."""
    import fegran.reproduce as rp
    from pngcheck import LINE_BLUE, assert_png

    tiny = dict(rp.SETTINGS["quick"])
    tiny["states"] = {"diagram_nx": 12, "diagram_ny": 12, "diagram_delta": 2.0, "nx": 12, "ny_per": 4.0,
                      "deltas": [2.0, 3.0], "jr_deltas": [], "refined": None, "refined_delta": None}
    monkeypatch.setitem(rp.SETTINGS, "tiny", tiny)
    res = rp.reproduce(tmp_path, mode="tiny", only=["states"])["stages"]["states"]
    assert [pf["m"] for pf in res["diagram"]["pitchforks"]] == [1, 2]
    for r in res["points"]:
        # the corner-island pair is found (at Delta = 3 only through the seeds from Delta = 2) and stable
        assert len(r["corner_island_states"]) == 2, r["states"]
        assert r["states"][0]["found_from"] == "strip" and r["states"][0]["n_unstable"] >= 2
    assert_png(res["png"], colours=[LINE_BLUE, (0.173, 0.627, 0.173)])      # m = 1 (C0) and m = 2 (C2)
    assert "Every steady state and the selection claim" in (tmp_path / "report.md").read_text()


def test_cli_states_nothing_converges_exit3(tmp_path):
    """One SNES iteration allowed: no state, exit 3, one JSON object with the history, nothing but the summary."""
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "fegran", "states", "--f", "0.030", "--delta", "1", "--nx", "8",
                        "--ny", "8", "--j-max", "1", "--amplitudes", "0.1", "--petsc-options", "-fegran_snes_max_it 1",
                        "--json", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 3, r.stderr
    res = json.loads(r.stdout)
    assert res["converged"] is False and res["states"] == [] and len(res["residual_history"]) == 3
    assert all(math.isfinite(v) for v in res["residual_history"])
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["states.json"]
