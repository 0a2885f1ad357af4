"""Reproduction stage "inertial": Fig. 4's coarsening run with the inertial model at several friction times.

The paper's runs keep inertia (momentum with a model friction ``-n v/tau``, docs/evolve.md); fegran's
default model is their friction-dominated limit.  Linear theory (:class:`fegran.evolve.dispersion.Dispersion`,
``model="inertial"``) says inertia slows the lateral growth but keeps the fastest wavenumber, so the
nucleated count should not change; the time scales, the coarsening and the transients may.  This stage
tests that with time runs: for each case (Grossman CRs at the matched point f = 0.030; Jenkins-Richman CRs
at the paper's f = 0.0378, where the JR strip is unstable) it runs the *same* seeds on the *same* mesh with
the friction model and with the inertial model at each ``tau`` of the settings, through
:class:`fegran.evolve.selection.SelectionStudy` (one study per model and tau; its run statistics
unchanged), and compares

* the nucleated cluster count and the time to a single cluster with the friction model's (same seeds),
* the final state (``|Yc|``: the steady states of both models are the same, ``v = 0``),
* the count with the paper's "of the order of Delta/Delta_c" and with the fastest admissible mode of
  each model's dispersion relation (``sigma_max``, ``k_max`` per tau beside it),
* the time scales with the paper's Fig. 4 (snapshots at scaled times 650 ... 7000): the paper's text
  does not define its time unit, so its times cannot be converted to fegran's (the heat-diffusion time
  ``t_0``); only ratios are compared (the last snapshot, one corner island, over the first, the
  nucleated clusters: 7000/650).

Runs live in ``OUT/inertial/<case>_<model>/`` (each resumable from its checkpoint, a finished one read
back), so an interrupted ``--full`` continues where it stopped.  :func:`report_lines` is the section.
"""
from __future__ import annotations

import time
from typing import Dict, List, Optional

import numpy as np

from fegran.reproduce.cache import Context

#: the paper's Fig. 4 snapshot times ("scaled times"; unit not given in its text): first (A) and last (E)
PAPER_T_FIRST, PAPER_T_LAST = 650.0, 7000.0

#: settings of this stage (merged into fegran.reproduce.stages.SETTINGS); ``t_end`` caps every run
INERTIAL_SETTINGS: Dict[str, Dict[str, object]] = {
    # quick: the mechanics of the comparison only (coarse mesh, capped runs: counts, not the single-cluster time)
    "quick": {"inertial": {"delta": 5.0, "nx": 6, "seeds": 2, "taus": [1.0, 100.0, 1000.0], "t_end": 3e4,
                           "jr": False, "disp_cells": 200}},
    "full": {"inertial": {"delta": 5.0, "nx": 12, "seeds": 2, "taus": [1.0, 100.0, 1000.0], "t_end": 3e6,
                          "jr": True, "disp_cells": 200}},
}
INERTIAL_KEYS = ["inertial"]

F_GROSSMAN = 0.030


def cases(settings: dict) -> List[dict]:
    """``{key, crs, f, label}`` of each CR case of the settings (Grossman at f = 0.030; JR at the paper's f)."""
    from fegran.reproduce.stages import F_PAPER

    out = [{"key": "grossman", "crs": "grossman", "f": F_GROSSMAN, "label": f"Grossman CRs, f = {F_GROSSMAN:g}"}]
    if settings["inertial"].get("jr"):
        out.append({"key": "jr", "crs": "jr", "f": F_PAPER, "label": f"JR CRs, paper's f = {F_PAPER:g}"})
    return out


def models(settings: dict) -> List[dict]:
    """The friction model first (the reference), then the inertial model at each tau."""
    return [{"model": "friction"}] + [{"model": "inertial", "tau": float(t)} for t in settings["inertial"]["taus"]]


def _tag(m: dict) -> str:
    return "friction" if m["model"] == "friction" else f"inertial_tau{m['tau']:g}".replace(".", "p")


def _label(m: dict) -> str:
    return "friction (tau -> 0)" if m["model"] == "friction" else f"inertial, tau = {m['tau']:g}"


def study(settings: dict, case: dict, m: dict):
    """The :class:`~fegran.evolve.selection.SelectionStudy` of one case and model (same seeds and mesh for all)."""
    from fegran.constitutive.relations import get_crs
    from fegran.evolve.selection import SelectionStudy
    from fegran.reproduce.stages import L_PAPER

    s = settings["inertial"]
    crs = get_crs(case["crs"])
    return SelectionStudy(L=crs.convert_L(L_PAPER), f=case["f"], deltas=[float(s["delta"])],
                          seeds=list(range(int(s["seeds"]))), crs=crs, nx=int(s["nx"]), dt_max=1e4,
                          t_end=float(s["t_end"]), **m)


def stage_inertial(ctx: Context) -> dict:
    """Every (case, model, seed) run, each model's dispersion maximum and fastest admissible mode."""
    from fegran.evolve.dispersion import Dispersion
    from fegran.evolve.selection import predictions
    from fegran.strip.stability import solve_stability

    s = ctx.settings["inertial"]
    cells = int(s["disp_cells"])
    out = {"delta": float(s["delta"]), "t_end": float(s["t_end"]), "cases": {}}
    for case in cases(ctx.settings):
        rows = []
        dc = None
        for m in models(ctx.settings):
            st = study(ctx.settings, case, m)
            t0 = time.perf_counter()
            res = st.run(ctx.out / "inertial" / f"{case['key']}_{_tag(m)}")
            if dc is None:
                dc = solve_stability(st.L, st.f, st.crs, cells=cells).delta_c
            opts = {} if m["model"] == "friction" else {"model": "inertial", "tau": m["tau"]}
            disp = Dispersion(st.L, st.f, st.crs, D=st.D, cells=cells, **opts)
            k_max, s_max = disp.k_max()
            pred = predictions(st, dc, disp=disp)[0]
            rows.append({**m, "label": _label(m), "runs": res["runs"], "per_delta": res["per_delta"][0],
                         "k_max": k_max, "sigma_max": s_max, "prediction": pred, "nx": st.nx,
                         "ny": res["runs"][0]["ny"], "seconds": time.perf_counter() - t0})
        out["cases"][case["key"]] = {**case, "delta_c": dc, "delta_over_delta_c": float(s["delta"]) / dc,
                                     "cells": cells, "rows": rows}
    return out


# ---------------------------------------------------------------------------
# Report section
# ---------------------------------------------------------------------------
def _median(xs) -> Optional[float]:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def _mean(xs) -> Optional[float]:
    v = [x for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def _g(x, spec=".3g") -> str:
    return "–" if x is None else format(x, spec)


def _final(r: dict) -> str:
    if not r.get("finished", True):
        return f"unfinished at t = {r['t_final']:.3g}"
    if r["n_clusters_final"] == 1 and r.get("corner"):
        return f"1, {r['corner']}, Yc {r['Yc_final']:+.4f}" + ("" if r["steady"] else f", not steady at t = {r['t_final']:.3g}")
    return f"{r['n_clusters_final']} cl., Yc {r['Yc_final']:+.4f} at t = {r['t_final']:.3g}"


def comparisons(res: dict) -> List:
    """Rows: each inertial tau against the friction model (same seeds, same mesh), and the counts and
    time ratios against the paper's estimates."""
    from fegran.reproduce.report import Comparison, Side

    rows = []
    for c in (res.get("cases") or {}).values():
        ref = c["rows"][0]
        mesh = f"{ref['nx']} x {ref['ny']} graded box (P1), {len(ref['runs'])} seeds"
        n_ref = _mean(ref["per_delta"]["n_nucleated"])
        ts_ref = _median(ref["per_delta"]["t_single"])
        yc_ref = _mean([abs(r["Yc_final"]) for r in ref["runs"] if r.get("finished", True) and r["n_clusters_final"] == 1])
        for row in c["rows"]:
            pd = row["per_delta"]
            n = _mean(pd["n_nucleated"])
            meth = f"time runs, {row['label']} ({c['label']})"
            if row is not ref:
                fr = f"time runs, friction model ({c['label']})"
                if n is not None and n_ref:
                    rows.append(Comparison(f"mean nucleated count, Delta = {res['delta']:g}",
                                           Side(meth, mesh, f"{n:.2f} ({', '.join(map(str, pd['n_nucleated']))})"),
                                           Side(fr, mesh, f"{n_ref:.2f} ({', '.join(map(str, ref['per_delta']['n_nucleated']))})"),
                                           n / n_ref - 1.0, "ratio - 1"))
                ts = _median(pd["t_single"])
                if ts is not None and ts_ref is not None:
                    rows.append(Comparison("median time to a single cluster", Side(meth, mesh, f"{ts:.3g}"),
                                           Side(fr, mesh, f"{ts_ref:.3g}"), ts / ts_ref - 1.0, "ratio - 1"))
                # linear theory: the first stage lasts ~ ln(amplification)/sigma_max, so the times to the first
                # dense cluster should scale as the inverse rates (the nonlinear part of the stage aside)
                td, td_ref = _median([r["t_dense"] for r in row["runs"]]), _median([r["t_dense"] for r in ref["runs"]])
                if td is not None and td_ref:
                    lin = ref["sigma_max"] / row["sigma_max"]
                    rows.append(Comparison("slow-down of the first stage: t_dense / t_dense(friction)",
                                           Side(meth + " over friction runs", mesh, f"{td / td_ref:.3g}"),
                                           Side("linear theory sigma_max(friction)/sigma_max(tau), 1D FE dispersion",
                                                f"1D P1 FE, {c['cells']} cells", f"{lin:.3g}"),
                                           (td / td_ref) / lin - 1.0, "ratio - 1",
                                           "different methods: nonlinear 2D runs against the 1D linear rates"))
                yc = _mean([abs(r["Yc_final"]) for r in row["runs"] if r.get("finished", True) and r["n_clusters_final"] == 1])
                if yc is not None and yc_ref:
                    rows.append(Comparison("final single cluster, mean abs Yc", Side(meth, mesh, f"{yc:.6f}"),
                                           Side(fr, mesh, f"{yc_ref:.6f}"), yc / yc_ref - 1.0, "rel. diff"))
            if n is not None:
                rows.append(Comparison(f"mean nucleated count vs the paper's Delta/Delta_c",
                                       Side(meth, mesh, f"{n:.2f}"),
                                       Side("paper's estimate Delta/Delta_c, Delta_c from fegran.strip.stability",
                                            f"1D P2 FE, {c['cells']} cells", f"{c['delta_over_delta_c']:.2f}"),
                                       n / c["delta_over_delta_c"] - 1.0, "ratio - 1",
                                       "different methods: a 2D time run's count against a 1D threshold ratio"))
            ratio = _median([r["t_single"] / r["t_nucleated"] for r in row["runs"]
                             if r.get("t_single") is not None and r.get("t_nucleated")])
            if ratio is not None:
                rows.append(Comparison("time ratio: single cluster / nucleated clusters",
                                       Side(meth, mesh, f"{ratio:.3g} (median t_single/t_nucleated)"),
                                       Side("paper, Fig. 4 (VULCAN, inertial, its tau not given)", "not given",
                                            f"{PAPER_T_LAST / PAPER_T_FIRST:.3g} (7000/650, snapshots E/A)"),
                                       ratio / (PAPER_T_LAST / PAPER_T_FIRST) - 1.0, "ratio - 1",
                                       "the paper's time unit is not defined in its text: ratios only"))
    return rows


def report_lines(res: Optional[dict]) -> List[str]:
    """The section: per case a table of counts and times per model/tau and seed, then the comparison rows."""
    from fegran.reproduce.report import comparison_table

    if not res:
        return []
    lines = ["", f"## Inertia: Fig. 4's run (Delta = {res['delta']:g}) with the inertial model at several tau", "",
             "The same seeds on the same mesh with the friction model (the limit tau -> 0 at fixed D = 1) and the "
             "inertial model (momentum eps (dj/dt + div(j v)) = -D grad(p + q) - j, eps = tau in units of the "
             "heat-diffusion time t_0; docs/evolve.md). Each run goes from the strip plus 1 % noise until steady "
             f"(t <= {res['t_end']:g}). Nucleated, at dense and single as in the cluster-selection section "
             "(fegran.evolve.selection.run_statistics). sigma_max, k_max: the maximum of the model's dispersion "
             "relation (1D FE); the fastest admissible mode m pi/Delta and its clusters beside. The paper's Fig. 4 "
             "times (650 to 7000) are in a unit its text does not define: they are not converted, only the ratio "
             "7000/650 (one island / nucleated clusters) is compared.", ""]
    for c in res["cases"].values():
        lines += [f"### {c['label']}: Delta/Delta_c = {c['delta_over_delta_c']:.2f} (Delta_c = {c['delta_c']:.4f})", "",
                  "| model | sigma_max (k_max) | fastest mode m: clusters | seeds | nucleated per seed | mean | "
                  "at dense | t nucleated per seed | t single per seed | final state per seed | steps per run | "
                  "wall per run (s) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in c["rows"]:
            pd, rr, p = row["per_delta"], row["runs"], row["prediction"]
            cl = p["clusters_of_mode"]
            walls = [r["wall_time"] for r in rr if r.get("wall_time") is not None]
            lines.append(
                f"| {row['label']} | {row['sigma_max']:.4g} ({row['k_max']:.4g}) | m = {p['m_fastest']}: "
                f"{cl[0] if cl[0] == cl[1] else f'{min(cl)}-{max(cl)}'} | {len(rr)} | "
                f"{', '.join('?' if n is None else str(n) for n in pd['n_nucleated'])} | {_g(pd['mean'], '.2f')} | "
                f"{', '.join('?' if r['n_at_dense'] is None else str(r['n_at_dense']) for r in rr)} | "
                f"{', '.join(_g(r['t_nucleated']) for r in rr)} | "
                f"{', '.join('not by the cap' if r['t_single'] is None else _g(r['t_single']) for r in rr)} | "
                f"{'; '.join(_final(r) for r in rr)} | {', '.join(str(r['steps']) for r in rr)} | "
                f"{(f'{min(walls):.0f}-{max(walls):.0f}' if walls else '–')} |")
        walls = [r["wall_time"] for row in c["rows"] for r in row["runs"] if r.get("wall_time") is not None]
        lines += ["", f"Measured wall time of these {len(walls)} runs (serial, each on its own): {sum(walls):.0f} s in all "
                  "(the stage's own seconds, with the dispersion relations, are in the durations table).", ""]
    rows = comparisons(res)
    if rows:
        lines += comparison_table(rows) + [""]
    return lines


__all__ = ["stage_inertial", "report_lines", "comparisons", "INERTIAL_SETTINGS", "INERTIAL_KEYS", "study", "cases",
           "models"]
