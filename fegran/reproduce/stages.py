"""The reproduction report: every quantitative claim of the paper, recomputed by fegran.

``fegran reproduce [--quick|--full] [--out results/]`` runs a list of
:class:`~fegran.reproduce.cache.Stage` s.  Each stage is a function of (settings, results of earlier
stages) returning a JSON-able dict.  The dict is cached in
``OUT/cache/<stage>.json`` together with a hash of the settings it depends on,
so a second call reuses completed stages and an interrupted run resumes
where it stopped.  At the end ``report.json`` (every number) and
``report.md`` (the table "paper vs fegran" with the figures) are written.

The paper's parameters are ``L = 1.25e4``, ``f = 0.0378``; docs/model.md's known
gap (the strip state is linearly *stable* there with the Grossman CRs as
reconstructed) means the ratio experiments are also run at the matched
``f*`` where fegran's own ``Delta_c(f*) = 1.28`` and the bifurcation is
supercritical, and with the Jenkins-Richman CRs for the same physical box.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.states import stage_states
from fegran.reproduce.phase import stage_phase
from fegran.reproduce.selection import stage_selection


L_PAPER = 1.25e4
F_PAPER = 0.0378
DELTA_C_PAPER = 1.28

#: resolution and run-length settings; "quick" must finish in minutes on 2 cores
SETTINGS: Dict[str, Dict[str, object]] = {
    "quick": {"curve_n": 24, "cells": 160, "nx": 32, "ny": 16, "evolve_nx": 24, "evolve_t_end": 5000.0,
              "coarsen_nx": 12, "coarsen_t_end": 1e6, "coarsen_snap": 10, "probe_t_end": 2000.0,
              "states": {"diagram_nx": 12, "diagram_ny": 12, "diagram_delta": 2.0, "nx": 12, "ny_per": 4.0,
                         "deltas": [2.0], "jr_deltas": [], "refined": None, "refined_delta": None},
              "phase_nL": 3, "phase_nf": 8,
              "select": {"deltas": [3.0], "seeds": 3, "nx": 12}},
    "full": {"curve_n": 60, "cells": 400, "nx": 96, "ny": 64, "evolve_nx": 32, "evolve_t_end": 20000.0,
             "coarsen_nx": 24, "coarsen_t_end": 1e6, "coarsen_snap": 10, "probe_t_end": 2000.0,
             "states": {"diagram_nx": 16, "diagram_ny": 18, "diagram_delta": 3.0, "nx": 16, "ny_per": 6.0,
                        "deltas": [2.0, 3.0, 5.0], "jr_deltas": [2.0, 3.0], "refined": [24, 9.0],
                        "refined_delta": 3.0},
             "phase_nL": 30, "phase_nf": 24,
             "select": {"deltas": [3.0, 5.0, 8.0], "seeds": 6, "nx": 12, "refine_deltas": [3.0, 5.0], "refine_seeds": 3,
                        "refine_nx": 24, "jr_delta": 5.0, "t_end": 3e6,
                        "variants": {"var_noise": {"deltas": [5.0], "params": {"noise": 0.05}}}}},
}


# ---------------------------------------------------------------------------
# Stages
# ---------------------------------------------------------------------------
def stage_marginal(ctx: Context) -> dict:
    """Fig. 1 (left): Delta_c(f), (f1, f2), Delta_c at f = 0.0378, the matched f*, both CR sets."""
    from fegran.constitutive.relations import get_crs
    from fegran.figures.base import marginal_curve_png
    from fegran.strip.stability import delta_c_crossings, marginal_curve, solve_stability

    out = {}
    for name in ("grossman", "jr"):
        crs = get_crs(name)
        L = crs.convert_L(L_PAPER)
        cells = int(ctx.settings["cells"])
        curve = marginal_curve(L, crs, n=int(ctx.settings["curve_n"]), cells=cells)
        st = solve_stability(L, F_PAPER, crs, cells=cells)
        fstar = delta_c_crossings(L, DELTA_C_PAPER, crs, curve=curve, cells=cells)
        png = marginal_curve_png(curve, ctx.fig(f"fig1_marginal_{name}.png"), L_paper=L_PAPER)
        out[name] = {"L": L, "f1": curve.f1, "f2": curve.f2, "f": curve.f, "delta_c": curve.delta_c,
                     "sigma_min_paper_f": st.sigma_min, "delta_c_paper_f": st.delta_c,
                     "unstable_paper_f": st.unstable, "f_star": fstar, "png": png}
    return out


def stage_wnl(ctx: Context) -> dict:
    """Fig. 1 (right): B(f), its zeros (sub/supercritical intervals) and B at the matched f*, both CR sets.

    The supercritical matched point ``f_star`` (B > 0 there) is the one the
    later stages use; it is selected here from fegran's own numbers.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.figures.base import plot_wnl_curve
    from fegran.wnl.coefficients import B_curve, wnl_coefficients

    out = {}
    for name in ("grossman", "jr"):
        crs = get_crs(name)
        m = ctx.results["marginal"][name]
        L = m["L"]
        curve = B_curve(L, crs, n=int(ctx.settings["curve_n"]) + 1, interval=(m["f1"], m["f2"]))
        at = {}
        for fs in m["f_star"]:
            w = wnl_coefficients(L, fs, crs, method="chebyshev")
            at[f"{fs:.6g}"] = {"f": fs, "B": w.B, "C": w.C, "delta_c": w.delta_c, "bifurcation": w.bifurcation,
                               "yc_coefficient": w.yc_coefficient}
        sup = [v for v in at.values() if v["B"] > 0]
        paper = None
        if m["unstable_paper_f"]:
            w = wnl_coefficients(L, F_PAPER, crs, method="chebyshev")
            paper = {"B": w.B, "C": w.C, "delta_c": w.delta_c, "bifurcation": w.bifurcation,
                     "yc_coefficient": w.yc_coefficient}
        png = plot_wnl_curve(curve, str(ctx.fig(f"fig1_{name}.png")), f_mark=F_PAPER, f_star=m["f_star"],
                             title=f"Fig. 1: L = {L:.6g} ({name} CRs; paper's L = {L_PAPER:g}); "
                                   "green: supercritical (B > 0)")
        out[name] = {"f": curve.f, "B": curve.B, "delta_c": curve.delta_c, "zeros": curve.zeros,
                     "supercritical": curve.supercritical, "subcritical": curve.subcritical,
                     "at_f_star": at, "f_star_supercritical": sup[0]["f"] if sup else None,
                     "at_paper_f": paper, "png": png}
    return out


def _cases(ctx: Context) -> List[dict]:
    """The (CR set, f) pairs of the 2D experiments: the supercritical matched f* (Grossman),
    the paper's f with JR (unstable and supercritical there), and the paper's f with Grossman
    (strip stable: the honest negative result)."""
    w = ctx.results["wnl"]
    m = ctx.results["marginal"]
    cases = []
    fs = w["grossman"]["f_star_supercritical"]
    if fs is not None:
        cases.append({"key": "grossman_fstar", "crs": "grossman", "f": fs, "delta_c": DELTA_C_PAPER,
                      "label": f"Grossman, matched f* = {fs:.5g}"})
    if m["jr"]["unstable_paper_f"]:
        cases.append({"key": "jr_paper", "crs": "jr", "f": F_PAPER, "delta_c": m["jr"]["delta_c_paper_f"],
                      "label": f"JR, paper's f = {F_PAPER}"})
    if m["grossman"]["unstable_paper_f"]:
        cases.append({"key": "grossman_paper", "crs": "grossman", "f": F_PAPER,
                      "delta_c": m["grossman"]["delta_c_paper_f"], "label": f"Grossman, paper's f = {F_PAPER}"})
    return cases


FIG2_DELTAS = (1.2, 1.3, 3.0)


def stage_steady(ctx: Context) -> dict:
    """Fig. 2 (steady-solver side) and Fig. 3 (2D branch): continuation through the pitchfork.

    For each case: the strip branch from 0.9 Delta_c, the pitchfork, the +Yc
    branch to Delta = 3 (stability of every point), and the steady states at
    the paper's Delta = 1.2, 1.3, 3.0 written as XDMF and PNG.  At the
    paper's (L, f) with the Grossman CRs the strip is stable: the 2D solve
    from strip + mode at Delta = 3 falls back to the strip, which is reported.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.figures.base import plot_bifurcation_curve
    from fegran.figures.fields import density_png
    from fegran.base.io import write_state
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    nx, ny = int(ctx.settings["nx"]), int(ctx.settings["ny"])
    out = {"cases": {}}
    for case in _cases(ctx) + [{"key": "grossman_paper_stable", "crs": "grossman", "f": F_PAPER, "delta_c": None,
                                "label": f"Grossman, paper's f = {F_PAPER} (strip stable)"}]:
        if case["key"] == "grossman_paper_stable" and ctx.results["marginal"]["grossman"]["unstable_paper_f"]:
            continue
        crs = get_crs(case["crs"])
        L = crs.convert_L(L_PAPER)
        res_case = {"label": case["label"], "crs": case["crs"], "f": case["f"], "L": L, "states": {}}
        fields_dir = ctx.out / "fields" / case["key"]
        if case["delta_c"] is None:
            # stable strip: one 2D solve from a strong perturbation at the largest Delta, and its spectrum
            prob = SteadyProblem(L, case["f"], 3.0, crs=crs, nx=nx, ny=ny)
            z0 = prob.strip.z0
            # the mode is Y(x)/F(Z) cos(pi y/Delta) with Y(0) = 1: this A moves z(0) halfway to 1
            prob.initial_guess(perturb=0.5 * (z0 - 1.0) * float(crs.F(z0)))
            SteadySolver(prob).solve()
            sp = LinearStability(prob).solve()
            d = prob.diagnostics()
            res_case["states"]["3"] = {"delta": 3.0, "Yc": d["Yc"], "z_min": d["z_min"], "stable": sp.stable,
                                       "xdmf": write_state(fields_dir / "delta3.xdmf", prob)}
            res_case["states"]["3"]["png"] = density_png(
                prob, ctx.fig(f"fig2_steady_{case['key']}_delta3.png"),
                f"steady solver: L = {L:.6g}, f = {case['f']:g}, Delta = 3 ({case['crs']}); strip stable, "
                f"Yc = {d['Yc']:+.3g}; mesh {nx} x {ny} (P1)")
            out["cases"][case["key"]] = res_case
            continue
        dc = float(case["delta_c"])
        # the whole +Yc branch to the largest Delta first: it gives the discrete pitchfork delta_bif,
        # which (not the 1D Delta_c) decides whether a Delta of Fig. 2 is on the strip or the branch
        D_max = max(FIG2_DELTAS)
        for D in sorted(FIG2_DELTAS, reverse=True):
            prob = SteadyProblem(L, case["f"], 0.9 * dc, crs=crs, nx=nx, ny=ny)
            d_bif = res_case.get("delta_bif")
            if d_bif is not None and D <= d_bif:
                prob.delta = D
                prob.initial_guess()
                SteadySolver(prob).solve()
                stable = LinearStability(prob).solve().stable
                kind = "strip"
            else:
                r = DeltaContinuation(prob).run(0.9 * dc, D, branches=(+1,))
                br = r.branches[0] if r.branches else None
                if br is None or not br.points or abs(br.points[-1].delta - D) > 1e-8:
                    raise RuntimeError(f"continuation for {case['key']} did not reach Delta = {D} "
                                       f"(pitchfork at {r.delta_bif})")
                stable = br.points[-1].stable
                kind = "branch +"
                if D == D_max:
                    res_case["branch"] = [p.as_dict() for p in r.strip.points + br.points]
                    res_case["delta_bif"] = r.delta_bif
            d = prob.diagnostics()
            tag = f"{D:g}".replace(".", "p")
            st = {"delta": D, "kind": kind, "Yc": d["Yc"], "z_min": d["z_min"], "lam": d["lam"],
                  "close_packed_area": d.get("close_packed_area"), "stable": stable,
                  "xdmf": write_state(fields_dir / f"delta{tag}.xdmf", prob)}
            st["png"] = density_png(prob, ctx.fig(f"fig2_steady_{case['key']}_delta{tag}.png"),
                                    f"steady solver: L = {L:.6g}, f = {case['f']:.5g}, Delta = {D:g} "
                                    f"({case['crs']} CRs): {kind}, Yc = {d['Yc']:+.3g}; mesh {nx} x {ny} (P1)")
            res_case["states"][tag] = st
        out["cases"][case["key"]] = res_case
    return out


def stage_fig3(ctx: Context) -> dict:
    """Fig. 3: Yc(Delta) from MT420 (line), the 2D continuation (points) and the final states of
    the time-dependent runs (squares, when that stage exists), for each supercritical case."""
    from fegran.figures.base import plot_bifurcation_curve

    out = {}
    for key, case in ctx.results["steady"]["cases"].items():
        if "branch" not in case:
            continue
        w = ctx.results["wnl"][case["crs"]]
        if case["f"] == F_PAPER:
            coef = (w["at_paper_f"] or {}).get("yc_coefficient")
            dc = ctx.results["marginal"][case["crs"]]["delta_c_paper_f"]
        else:
            at = min(w["at_f_star"].values(), key=lambda v: abs(v["f"] - case["f"]))
            coef, dc = at["yc_coefficient"], at["delta_c"]
        if coef is None:
            continue
        pts = [p for p in case["branch"] if p["branch"] != "strip"]
        series = [([p["delta"] for p in pts], [abs(p["Yc"]) for p in pts],
                   f"2D continuation, P1 {ctx.settings['nx']} x {ctx.settings['ny']}", [p.get("stable") for p in pts])]
        ev = (ctx.results.get("evolve") or {}).get("cases", {}).get(key)
        if ev:
            # their own meshes (nx x ceil(nx Delta)); the like-for-like comparison is the fig2_compare stage
            series.append(([r["delta"] for r in ev["runs"]], [abs(r["Yc_final"]) for r in ev["runs"]],
                           f"time-dependent end states, P1 lumped {ctx.settings['evolve_nx']} x ceil("
                           f"{ctx.settings['evolve_nx']} Delta)"))
        png = plot_bifurcation_curve(dc, coef, str(ctx.fig(f"fig3_{key}.png")), series=series,
                                     delta_bif=case.get("delta_bif"), L=case["L"], f=case["f"], crs=case["crs"])
        # the ratio 2D / MT420 at the branch points closest to threshold
        eps = [(p["delta"] / case["delta_bif"] - 1.0, abs(p["Yc"])) for p in pts if p["delta"] > case["delta_bif"]]
        ratio = [(e, y / (coef * e ** 0.5)) for e, y in eps if e > 0][:6]
        out[key] = {"png": png, "yc_coefficient": coef, "delta_c": dc, "delta_bif": case.get("delta_bif"),
                    "ratio_2d_over_mt420": ratio}
    return out


#: friction mobility of the time-dependent runs.  Steady states do not depend on D; the paper's
#: friction is "small", i.e. tau large, i.e. D = tau T_* t_0/L_x^2 large (docs/evolve.md).
D_EVOLVE = 1.0e4


def _evolve_run(ctx: Context, case: dict, delta: float, nx: int, t_end: float, seed: int, tag: str,
                snapshot_every: int = 0, D: float = D_EVOLVE, noise: float = 0.05, ny: Optional[int] = None,
                until_steady: bool = True, figure: bool = True) -> dict:
    """One time-dependent run from the strip density plus seeded noise (the paper's initial state).

    ``ny`` (default ``ceil(nx Delta)``) fixes the mesh of a threshold probe to that of the run it belongs to.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.evolve import EvolveConfig, Evolution, Runner
    from fegran.figures.evolution import snapshot_title
    from fegran.figures.fields import density_png

    crs = get_crs(case["crs"])
    L = crs.convert_L(L_PAPER)
    cfg = EvolveConfig(L=L, f=case["f"], delta=delta, crs=crs, nx=nx, ny=ny, D=D, noise=noise, seed=seed)
    evo = Evolution(cfg.validate())
    run_dir = ctx.out / "evolve" / f"{case['key']}_{tag}"

    def on_snapshot(runner, rec):
        # short titles: the panel (snapshot_panel) carries the parameters once, above all snapshots
        return density_png(runner.evo, run_dir / "png" / f"density_{rec['index']:04d}.png",
                           snapshot_title(runner.evo, rec["t"], Yc=rec["Yc"], n_clusters=rec["n_clusters"],
                                          parameters=False))

    runner = Runner(evo, out=run_dir, checkpoint_every=50, snapshot_every=snapshot_every, progress=False,
                    on_snapshot=on_snapshot if snapshot_every else None)
    # near threshold the unstable strip changes by ~ sigma * amplitude per unit time: a loose
    # steady test would stop there before the instability grows ("exponential slowdown")
    res = runner.run(t_end=t_end, until_steady=until_steady, steady_tol=1e-9,
                     resume=(run_dir / "checkpoint").exists())
    png = None if not figure else density_png(evo, ctx.fig(f"evolve_{case['key']}_{tag}.png"),
                      f"time-dependent run, t = {res.t_end:.4g}: L = {L:.6g}, f = {case['f']:.5g}, "
                      f"Delta = {delta:g} ({case['crs']} CRs), Yc = {res.Yc_final:+.3g}, "
                      f"{res.n_clusters_final} cluster(s); mesh {nx} x {cfg.ny} (P1, lumped)")
    return {"delta": delta, "seed": seed, "D": D, "t_end": res.t_end, "steps": res.steps, "steady": res.steady,
            "snapshots": res.snapshots,
            "Yc_final": res.Yc_final, "n_clusters_final": res.n_clusters_final, "z_min_final": res.z_min_final,
            "rate_final": res.rate_final, "mass_drift": res.mass_drift, "wall_time": res.wall_time, "steps_per_second": res.steps_per_second,
            "series": res.series_json, "xdmf": res.xdmf, "png": png, "nx": nx, "ny": cfg.ny}


def stage_evolve(ctx: Context) -> dict:
    """Fig. 2 (time-dependent side): final states at Delta = 1.2, 1.3, 3.0 for each case."""
    out = {"cases": {}, "D": D_EVOLVE}
    cases = _cases(ctx)
    if ctx.mode == "quick":
        cases = cases[:2]
    for case in cases:
        runs = [_evolve_run(ctx, case, D, int(ctx.settings["evolve_nx"]), float(ctx.settings["evolve_t_end"]),
                            seed=1, tag=f"delta{D:g}".replace(".", "p")) for D in FIG2_DELTAS]
        out["cases"][case["key"]] = {"label": case["label"], "f": case["f"], "crs": case["crs"], "runs": runs}
    return out


def growth_rate(series: Dict[str, Sequence[float]], theta: float = 1.0, floor: float = 1e-12) -> Optional[dict]:
    """Growth rate ``sigma`` of ``|Yc|(t)`` in the linear regime of a time-dependent run.

    Per accepted step, the rate of the theta scheme's amplification ``g = |Yc_{k+1}|/|Yc_k|`` of one
    linear mode, ``g = (1 + (1-theta) sigma dt)/(1 - theta sigma dt)``, solved for ``sigma``: this is the
    eigenvalue of the spatially discrete problem whatever ``sigma dt`` (backward Euler's late steps have
    ``|sigma| dt >> 1``, where ``ln g/dt`` would underestimate a decay tenfold).  The median over a window:
    a run that grows (``max |Yc| > 5 |Yc(0)|``) on ``[t_x/4, t_x]``, ``t_x`` the time ``|Yc|`` reaches 20 %
    of its maximum (before saturation); any other run on ``[t_last/4, t_last]``, ``t_last`` its last point
    above ``floor`` (a decayed mode's round-off level).  ``None`` without a step in the window.
    """
    t = np.asarray(series["t"], dtype=float)
    y = np.abs(np.asarray(series["Yc"], dtype=float))
    ok = y > floor
    if not np.any(ok):
        return None
    if y.max() > 5.0 * y[0]:
        t_hi = t[np.flatnonzero(y >= 0.2 * y.max())[0]]
    else:
        t_hi = t[ok][-1]
    win = ok & (t >= 0.25 * t_hi) & (t <= t_hi)
    idx = np.flatnonzero(win[:-1] & win[1:])
    if idx.size == 0:
        return None
    dt = t[idx + 1] - t[idx]
    g = y[idx + 1] / y[idx]
    sig = (g - 1.0) / (dt * (theta * g + 1.0 - theta))
    return {"sigma": float(np.median(sig)), "spread": float(np.ptp(sig)), "t_from": float(t[idx[0]]),
            "t_to": float(t[idx[-1] + 1]), "steps": int(idx.size)}


def threshold_from_rates(points: Sequence[Sequence[float]], near: float) -> Tuple[Optional[float], str]:
    """The Delta where the measured growth rate changes sign, and how it was found.

    ``"interpolated"``: linearly between the two ``(Delta, sigma)`` points of the sign change nearest
    ``near``; without a sign change ``"extrapolated"``: the zero of the line through the two points
    nearest ``near`` (a coarse mesh whose threshold lies outside the probes); ``(None, "none")`` with
    fewer than two points.
    """
    pts = sorted((float(d), float(s_)) for d, s_ in points if s_ is not None)
    cross = [((d0, s0), (d1, s1)) for (d0, s0), (d1, s1) in zip(pts, pts[1:]) if s0 < 0.0 <= s1]
    if cross:
        (d0, s0), (d1, s1) = min(cross, key=lambda c: abs(0.5 * (c[0][0] + c[1][0]) - near))
        how = "interpolated"
    else:
        two = sorted(sorted(pts, key=lambda p: abs(p[0] - near))[:2])
        if len(two) < 2 or two[1][1] == two[0][1]:
            return None, "none"
        (d0, s0), (d1, s1) = two
        how = "extrapolated"
    return d0 + (d1 - d0) * (-s0) / (s1 - s0), how


#: relative distance of the two threshold probes of a time-dependent mesh from the steady solver's pitchfork
PROBE_OFFSET = 0.015


def _steady_on_mesh(case: dict, D: float, nx: int, ny: int) -> dict:
    """The steady solver (P1 in z, bordered Newton, continuation) on the time-dependent run's mesh: its own
    pitchfork ``delta_bif`` on that mesh, and the state at ``D`` (strip below, the + branch above)."""
    import time as _time

    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    t0 = _time.perf_counter()
    crs = get_crs(case["crs"])
    L = crs.convert_L(L_PAPER)
    dc = float(case["delta_c"])
    prob = SteadyProblem(L, case["f"], 0.9 * dc, crs=crs, nx=nx, ny=ny)
    stop = max(D, 1.1 * dc)          # far enough past the 1D threshold to find the pitchfork of this mesh
    r = DeltaContinuation(prob).run(0.9 * dc, stop, branches=(+1,) if stop == D else ())
    d_bif = r.delta_bif
    if d_bif is not None and D > d_bif and stop != D:
        r = DeltaContinuation(prob).run(0.9 * dc, D, branches=(+1,))
    if d_bif is None or D <= d_bif:
        prob.delta = D
        prob.initial_guess()
        SteadySolver(prob).solve()
        stable, kind = LinearStability(prob).solve().stable, "strip"
    else:
        br = r.branches[0] if r.branches else None
        if br is None or not br.points or abs(br.points[-1].delta - D) > 1e-8:
            raise RuntimeError(f"continuation on {nx} x {ny} did not reach Delta = {D} (pitchfork at {d_bif})")
        stable, kind = br.points[-1].stable, "branch +"
    d = prob.diagnostics()
    return {"delta": D, "nx": nx, "ny": ny, "delta_bif": d_bif, "kind": kind, "Yc": d["Yc"], "z_min": d["z_min"],
            "stable": stable, "seconds": _time.perf_counter() - t0}


def time_dependent_threshold(ctx: Context, case: dict, nx: int, ny: int, near: float, t_end: float,
                             extra: Sequence[Sequence[float]] = ()) -> dict:
    """The time-dependent model's own discrete threshold on the mesh ``nx x ny``: two probe runs at
    ``near (1 -+ PROBE_OFFSET)`` (``near``: e.g. the steady solver's pitchfork on that mesh), their growth
    rates (:func:`growth_rate`) and, with any ``extra`` ``(Delta, sigma)``, :func:`threshold_from_rates`."""
    import json as _json

    probes, rates = [], list(extra)
    for sgn in (-1.0, +1.0):
        Dp = near * (1.0 + sgn * PROBE_OFFSET)
        pr = _evolve_run(ctx, case, Dp, nx, t_end, seed=1, tag=f"probe_{nx}x{ny}_{'lo' if sgn < 0 else 'hi'}",
                         ny=ny, until_steady=False, figure=False)
        g = growth_rate(_json.loads(Path(pr["series"]).read_text()))
        probes.append({"delta": Dp, "t_end": pr["t_end"], "growth": g, "wall_time": pr["wall_time"]})
        rates.append((Dp, g["sigma"] if g else None))
    dc, how = threshold_from_rates(rates, near)
    return {"delta_c": dc, "how": how, "probes": probes}


def stage_fig2_compare(ctx: Context) -> dict:
    """Fig. 2, like for like: each time-dependent end state beside the steady solver's state on the *same*
    mesh (nx x ceil(nx Delta), graded, the same nodes), each with epsilon from its own discrete threshold.

    The two discrete problems share the mesh and the P1 space but are not identical: the time-dependent
    model's unknown is the density nt = 1/z (P1) with its loss and mass lumped (vertex rule), the steady
    solver's is z (P1) with quadrature; so their thresholds differ by O(h^2) and each is measured:
    the steady solver's is the continuation's pitchfork on that mesh, the time-dependent one's is where
    the growth rate of ``|Yc|`` (``growth_rate``) changes sign, from two short probe runs on the same mesh at
    ``Delta_bif (1 -+ PROBE_OFFSET)`` (:func:`time_dependent_threshold`).
    """
    import json as _json

    nx = int(ctx.settings["evolve_nx"])
    t_probe = float(ctx.settings["probe_t_end"])
    out = {"cases": {}}
    for key, evc in ((ctx.results.get("evolve") or {}).get("cases") or {}).items():
        case = next(c for c in _cases(ctx) if c["key"] == key)
        rows = []
        for run in evc["runs"]:
            D, ny = float(run["delta"]), int(run["ny"])
            st = _steady_on_mesh(case, D, nx, ny)
            rate = growth_rate(_json.loads(Path(run["series"]).read_text()))
            near = st["delta_bif"] if st["delta_bif"] is not None else float(case["delta_c"])
            # the probes only: the run's own rate comes from whatever window its length allowed
            th = time_dependent_threshold(ctx, case, nx, ny, near, t_probe)
            dc_e, how, probes = th["delta_c"], th["how"], th["probes"]
            rows.append({"delta": D, "nx": nx, "ny": ny, "steady": st, "delta_c_evolve_how": how,
                         "evolve": {"Yc": run["Yc_final"], "z_min": run["z_min_final"], "t_end": run["t_end"],
                                    "steady": run["steady"], "rate_final": run.get("rate_final"), "growth": rate,
                                    "n_clusters": run["n_clusters_final"]},
                         "delta_c_evolve": dc_e, "probes": probes})
        out["cases"][key] = {"label": evc["label"], "crs": evc["crs"], "f": evc["f"], "rows": rows}
    return out


def stage_coarsening(ctx: Context) -> dict:
    """Fig. 4: the Delta = 5 run -- clusters nucleate at the wall x = 0, then coarsen through the gas
    to one dense corner cluster; cluster count against time; two noise seeds.

    Run at L = 1.25e4, f = 0.030 (Grossman; strip unstable, Delta_c = 0.841, Delta/Delta_c = 5.9) with
    the default mobility D = 1: unlike the steady states, the coarsening dynamics depend on D.
    """
    import json as _json

    from fegran.figures.evolution import series_png, snapshot_panel

    m = ctx.results["marginal"]["grossman"]
    f = 0.030
    dc = float(np.interp(f, m["f"], m["delta_c"]))
    case = {"key": "grossman_f030", "crs": "grossman", "f": f, "delta_c": dc}
    out = {"case": case, "delta": 5.0, "delta_over_delta_c": 5.0 / dc, "runs": []}
    for seed in (0, 1):
        r = _evolve_run(ctx, case, 5.0, int(ctx.settings["coarsen_nx"]), float(ctx.settings["coarsen_t_end"]),
                        seed=seed, tag=f"delta5_seed{seed}", snapshot_every=int(ctx.settings["coarsen_snap"]),
                        D=1.0, noise=0.01)
        ser = _json.loads(Path(r["series"]).read_text())
        nc = np.asarray(ser["n_clusters"])
        r["n_clusters_max"] = int(nc.max()) if nc.size else None
        t = np.asarray(ser["t"])
        r["t_single_cluster"] = float(t[np.flatnonzero(nc > 1)[-1] + 1]) if np.any(nc > 1) else None
        r["png_series"] = str(series_png(ser, ctx.fig(f"fig4_clusters_seed{seed}.png"),
                                         title=f"Fig. 4: Delta = 5, L = {L_PAPER:g}, f = {f:g} (Grossman CRs), "
                                               f"D = 1, noise seed {seed}, mesh {r['nx']} x {r['ny']} (P1, lumped)",
                                         delta_over_delta_c=5.0 / dc))
        snaps = [sn for sn in r.pop("snapshots", []) if sn.get("png")]
        if snaps:
            pick = [snaps[int(i)] for i in np.unique(np.linspace(0, len(snaps) - 1, 5).round())]
            r["png_panel"] = str(snapshot_panel(
                [sn["png"] for sn in pick], ctx.fig(f"fig4_snapshots_seed{seed}.png"),
                title=f"Fig. 4: density snapshots, Delta = 5, L = {L_PAPER:g}, f = {f:g} (Grossman CRs), D = 1, "
                      f"noise seed {seed}, mesh {r['nx']} x {r['ny']} (P1, lumped)"))
        out["runs"].append(r)
    return out


STAGES: List[Stage] = [
    Stage("marginal", stage_marginal, ["curve_n", "cells"], title="Marginal stability (Fig. 1, left)"),
    Stage("wnl", stage_wnl, ["curve_n"], needs=["marginal"], title="Fig. 1: Delta_c(f) and B(f)"),
    Stage("steady", stage_steady, ["nx", "ny"], needs=["marginal", "wnl"],
          title="Fig. 2 (steady solver) and the 2D branches"),
    Stage("evolve", stage_evolve, ["evolve_nx", "evolve_t_end"], needs=["marginal", "wnl"],
          title="Fig. 2: final states of the time-dependent runs"),
    Stage("fig3", stage_fig3, [], needs=["steady", "wnl", "evolve"], title="Fig. 3: Yc(Delta), MT420 and the 2D branch"),
    Stage("fig2_compare", stage_fig2_compare, ["probe_t_end"], needs=["marginal", "wnl", "evolve"],
          title="Fig. 2 like for like: time-dependent end states and the steady solver on the same mesh"),
    Stage("coarsening", stage_coarsening, ["coarsen_nx", "coarsen_t_end", "coarsen_snap"], needs=["marginal", "wnl"],
          title="Fig. 4: coarsening at Delta = 5"),
    Stage("states", stage_states, ["states"], title="Every steady state, all branches, the selection claim"),
    Stage("phase", stage_phase, ["phase_nL", "phase_nf"], needs=["marginal", "wnl"],
          title="The (L, f) phase diagram"),
    Stage("selection", stage_selection, ["select", "cells"], title="Cluster selection over (Delta, seed)"),
]

# issue 11, sections 1 and 3: the dispersion relation and critical slowing down (own module)
from fegran.reproduce.dynamics import DYNAMICS_KEYS, DYNAMICS_SETTINGS, stage_dynamics  # noqa: E402
for _mode, _s in DYNAMICS_SETTINGS.items():
    SETTINGS[_mode].update(_s)
STAGES.append(Stage("dynamics", stage_dynamics, DYNAMICS_KEYS, title="Dispersion relation and critical slowing down"))

# issue 12: Fig. 4's run with the inertial model at several tau (own module)
from fegran.reproduce.inertial import INERTIAL_KEYS, INERTIAL_SETTINGS, stage_inertial  # noqa: E402
for _mode, _s in INERTIAL_SETTINGS.items():
    SETTINGS[_mode].update(_s)
STAGES.append(Stage("inertial", stage_inertial, INERTIAL_KEYS, title="Inertia: Fig. 4's run at several tau"))
