"""Stage ``inertial``: Fig. 4's coarsening run with the inertial model at several friction times tau.

For each case (Grossman CRs at f = 0.030; Jenkins-Richman CRs at the paper's f, where the JR strip is
unstable) the *same* seeds on the *same* mesh run with the friction model and with the inertial model at
each ``tau`` of the settings, through :class:`fegran.evolve.selection.SelectionStudy`; the rows compare
the nucleated count, the time to a single cluster and the final state with the friction model's, the
count with the paper's Delta/Delta_c and with each model's fastest admissible mode, and the time ratios
with the paper's Fig. 4 (its time unit is not given: ratios only).  Runs live in
``OUT/inertial/<case>_<model>/``, each resumable from its checkpoint.  :func:`report_lines` is the section.
"""
from __future__ import annotations

import time
from typing import Dict, List, Optional

import numpy as np

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.comparison import Comparison, Side, comparison_table, fmt
from fegran.reproduce.paper import F_PAPER, F_STUDY, L_PAPER, PAPER_T_FIRST, PAPER_T_LAST

#: ``t_end`` caps every run
SETTINGS: Dict[str, Dict[str, object]] = {
    # quick: the mechanics of the comparison only (coarse mesh, capped runs: counts, not the single-cluster time)
    "quick": {"inertial": {"delta": 5.0, "nx": 6, "seeds": 2, "taus": [1.0, 100.0, 1000.0], "t_end": 3e4,
                           "jr": False, "disp_cells": 200}},
    # full: the comparison on the 8 x 40 mesh (an inertial run costs ~10x a friction one per step: the LU of the
    # mixed system with the DG0 flux has 7x the factor entries), JR with more seeds (its runs take ~40 s, the
    # Grossman ones up to 7 min), and a mesh check on 12 x 60 for one seed
    "full": {"inertial": {"delta": 5.0, "nx": 8, "seeds": 2, "taus": [1.0, 100.0, 1000.0], "t_end": 3e6,
                          "jr": True, "jr_seeds": 4, "disp_cells": 200, "refine": {"nx": 12, "seeds": 1, "taus": [1000.0]}}},
}


def cases(settings: dict) -> List[dict]:
    """``{key, crs, f, label, nx, seeds, taus}`` of each case of the settings: Grossman at f = 0.030, JR at the
    paper's f (``jr``), and the mesh check (``refine``: Grossman on a finer mesh, fewer seeds and taus)."""
    s = settings["inertial"]
    base = {"nx": int(s["nx"]), "seeds": int(s["seeds"]), "taus": [float(t) for t in s["taus"]]}
    out = [{"key": "grossman", "crs": "grossman", "f": F_STUDY, "label": f"Grossman CRs, f = {F_STUDY:g}", **base}]
    if s.get("jr"):
        out.append({"key": "jr", "crs": "jr", "f": F_PAPER, "label": f"JR CRs, paper's f = {F_PAPER:g}",
                    **{**base, "seeds": int(s.get("jr_seeds", base["seeds"]))}})
    ref = s.get("refine")
    if ref:
        out.append({"key": "grossman_refine", "crs": "grossman", "f": F_STUDY, "refines": "grossman",
                    "label": f"Grossman CRs, f = {F_STUDY:g}, mesh check nx = {int(ref['nx'])}",
                    "nx": int(ref["nx"]), "seeds": int(ref["seeds"]), "taus": [float(t) for t in ref["taus"]]})
    return out


def models(case: dict) -> List[dict]:
    """The friction model first (the reference), then the inertial model at each tau of the case."""
    return [{"model": "friction"}] + [{"model": "inertial", "tau": float(t)} for t in case["taus"]]


def folder(case: dict, m: dict) -> str:
    """The runs' folder under ``OUT/inertial/`` of one case and model (the mesh in the name)."""
    return f"{case['crs']}_nx{case['nx']}_{_tag(m)}"


def _tag(m: dict) -> str:
    return "friction" if m["model"] == "friction" else f"inertial_tau{m['tau']:g}".replace(".", "p")


def _label(m: dict) -> str:
    return "friction (tau -> 0)" if m["model"] == "friction" else f"inertial, tau = {m['tau']:g}"


def study(settings: dict, case: dict, m: dict):
    """The :class:`~fegran.evolve.selection.SelectionStudy` of one case and model (same seeds and mesh for all)."""
    from fegran.constitutive.relations import get_crs
    from fegran.evolve.selection import SelectionStudy

    s = settings["inertial"]
    crs = get_crs(case["crs"])
    return SelectionStudy(L=crs.convert_L(L_PAPER), f=case["f"], deltas=[float(s["delta"])],
                          seeds=list(range(case["seeds"])), crs=crs, nx=case["nx"], dt_max=1e4,
                          t_end=float(s["t_end"]), **m)


def stage_inertial(ctx: Context) -> dict:
    """Every (case, model, seed) run, each model's dispersion maximum and fastest admissible mode."""
    return results(ctx.settings, ctx.out, compute=True)


def results(settings: dict, out, compute: bool = True) -> dict:
    """The stage's result; ``compute=False``: from what ``OUT/inertial/`` holds, running nothing
    (:func:`fegran.evolve.selection.collect`: unfinished runs from their checkpoints, marked so)."""
    from fegran.evolve.dispersion import Dispersion
    from fegran.evolve.selection import collect, predictions
    from fegran.strip.stability import solve_stability

    s = settings["inertial"]
    cells = int(s["disp_cells"])
    res = {"delta": float(s["delta"]), "t_end": float(s["t_end"]), "cases": {}}
    disps: Dict[tuple, tuple] = {}               # one dispersion relation per (CR set, model, tau)
    for case in cases(settings):
        rows = []
        dc = None
        for m in models(case):
            st = study(settings, case, m)
            t0 = time.perf_counter()
            where = out / "inertial" / folder(case, m)
            # a run whose Newton fails is reported from its last checkpoint, with the failure
            got = st.run(where, keep_going=True) if compute else collect(st, where)
            if not got["runs"]:
                continue
            if dc is None:
                dc = solve_stability(st.L, st.f, st.crs, cells=cells).delta_c
            key = (case["crs"], m["model"], m.get("tau"))
            if key not in disps:
                opts = {} if m["model"] == "friction" else {"model": "inertial", "tau": m["tau"]}
                disp = Dispersion(st.L, st.f, st.crs, D=st.D, cells=cells, **opts)
                disps[key] = (*disp.k_max(), predictions(st, dc, disp=disp)[0])
            k_max, s_max, pred = disps[key]
            rows.append({**m, "label": _label(m), "runs": got["runs"], "per_delta": got["per_delta"][0],
                         "k_max": k_max, "sigma_max": s_max, "prediction": pred, "nx": st.nx,
                         "ny": got["runs"][0]["ny"], "complete": got.get("complete", True),
                         "seconds": time.perf_counter() - t0})
        if rows:
            res["cases"][case["key"]] = {**case, "delta_c": dc, "delta_over_delta_c": float(s["delta"]) / dc,
                                         "cells": cells, "rows": rows}
    return res


# ---------------------------------------------------------------------------
# Report section
# ---------------------------------------------------------------------------
def _median(xs) -> Optional[float]:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def _mean(xs) -> Optional[float]:
    v = [x for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def _final(r: dict) -> str:
    if r.get("failed"):
        what = "steps collapsed" if "collapsed" in r["failed"] else "Newton failed"
        return f"**{what}** at t = {r['t_final']:.4g} ({r['n_clusters_final']} cl., z_min {r['z_min_final']:.4f})"
    if not r.get("finished", True):
        return f"unfinished at t = {r['t_final']:.3g}"
    if r["n_clusters_final"] == 1 and r.get("corner"):
        return f"1, {r['corner']}, Yc {r['Yc_final']:+.4f}" + ("" if r["steady"] else f", not steady at t = {r['t_final']:.3g}")
    return f"{r['n_clusters_final']} cl., Yc {r['Yc_final']:+.4f} at t = {r['t_final']:.3g}"


def comparisons(res: dict) -> List[Comparison]:
    """Rows: each inertial tau against the friction model (same seeds, same mesh), and the counts and
    time ratios against the paper's estimates."""
    rows = []
    for c in (res.get("cases") or {}).values():
        ref = c["rows"][0]
        if ref["model"] != "friction":
            continue
        for row in c["rows"]:
            meth = f"time runs, {row['label']} ({c['label']})"
            n = _mean([r["n_nucleated"] for r in row["runs"]])
            mesh = f"{row['nx']} x {row['ny']} graded box (P1), {len(row['runs'])} seeds"
            if row is not ref:
                fr = f"time runs, friction model ({c['label']})"
                # the first stage is known once a run has a dense cluster (also for a run that failed or
                # is under way later); the end only for runs both models finished
                pairs = [(a, b) for a in row["runs"] for b in ref["runs"] if a["seed"] == b["seed"]]
                both = [(a, b) for a, b in pairs if a["n_nucleated"] is not None and b["n_nucleated"] is not None]
                done = [(a, b) for a, b in pairs if a.get("finished", True) and b.get("finished", True)]
            if row is not ref and both:
                pm = f"{row['nx']} x {row['ny']} graded box (P1), seeds {', '.join(str(a['seed']) for a, _ in both)}"
                na, nb = [a["n_nucleated"] for a, _ in both], [b["n_nucleated"] for _, b in both]
                rows.append(Comparison(f"mean nucleated count, Delta = {res['delta']:g}",
                                       Side(meth, pm, f"{np.mean(na):.2f} ({', '.join(map(str, na))})"),
                                       Side(fr, pm, f"{np.mean(nb):.2f} ({', '.join(map(str, nb))})"),
                                       float(np.mean(na) / np.mean(nb)) - 1.0, "ratio - 1"))
                ts = [(a["t_single"], b["t_single"]) for a, b in done if a["t_single"] is not None and b["t_single"] is not None]
                if ts:
                    ta, tb = float(np.median([x for x, _ in ts])), float(np.median([y for _, y in ts]))
                    rows.append(Comparison("median time to a single cluster", Side(meth, pm, f"{ta:.3g}"),
                                           Side(fr, pm, f"{tb:.3g}"), ta / tb - 1.0, "ratio - 1"))
                # linear theory: the first stage lasts ~ ln(amplification)/sigma_max, so the times to the first
                # dense cluster should scale as the inverse rates (the nonlinear part of the stage aside)
                td = [(a["t_dense"], b["t_dense"]) for a, b in both if a["t_dense"] and b["t_dense"]]
                if td:
                    ratio = float(np.median([x / y for x, y in td]))
                    lin = ref["sigma_max"] / row["sigma_max"]
                    rows.append(Comparison("slow-down of the first stage: t_dense / t_dense(friction)",
                                           Side(meth + " over friction runs", pm, f"{ratio:.3g}"),
                                           Side("linear theory sigma_max(friction)/sigma_max(tau), 1D FE dispersion",
                                                f"1D P1 FE, {c['cells']} cells", f"{lin:.3g}"),
                                           ratio / lin - 1.0, "ratio - 1",
                                           "different methods: nonlinear 2D runs against the 1D linear rates"))
                yc = [(abs(a["Yc_final"]), abs(b["Yc_final"])) for a, b in done
                      if a["n_clusters_final"] == 1 and b["n_clusters_final"] == 1]
                if yc:
                    ya, yb = float(np.mean([x for x, _ in yc])), float(np.mean([y for _, y in yc]))
                    rows.append(Comparison("final single cluster, mean abs Yc", Side(meth, pm, f"{ya:.6f}"),
                                           Side(fr, pm, f"{yb:.6f}"), ya / yb - 1.0, "rel. diff"))
            if n is not None:
                rows.append(Comparison("mean nucleated count vs the paper's Delta/Delta_c",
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


def mesh_check(res: dict) -> List[Comparison]:
    """Rows: each run of a ``refine`` case against the same model and seed on the main case's mesh."""
    rows = []
    cs = res.get("cases") or {}
    for c in cs.values():
        main = cs.get(c.get("refines") or "")
        if not main:
            continue
        for row in c["rows"]:
            twin = next((r for r in main["rows"] if r["model"] == row["model"] and r.get("tau") == row.get("tau")), None)
            for r in row["runs"] if twin else []:
                q = next((x for x in twin["runs"] if x["seed"] == r["seed"]), None)
                if q is None or not (r.get("finished", True) and q.get("finished", True)):
                    continue
                m_a = f"{c['nx']} x {row['ny']} graded box (P1)"
                m_b = f"{main['nx']} x {twin['ny']} graded box (P1)"
                what = f"{row['label']}, seed {r['seed']}"
                note = "mesh check: the same model and seed on two meshes"
                if r["n_nucleated"] is not None and q["n_nucleated"]:
                    rows.append(Comparison(f"nucleated count, {what}", Side("time run", m_a, str(r["n_nucleated"])),
                                           Side("time run", m_b, str(q["n_nucleated"])),
                                           r["n_nucleated"] / q["n_nucleated"] - 1.0, "ratio - 1", note))
                if r["t_single"] is not None and q["t_single"] is not None:
                    rows.append(Comparison(f"time to a single cluster, {what}", Side("time run", m_a, f"{r['t_single']:.3g}"),
                                           Side("time run", m_b, f"{q['t_single']:.3g}"),
                                           r["t_single"] / q["t_single"] - 1.0, "ratio - 1", note))
                if r["n_clusters_final"] == 1 and q["n_clusters_final"] == 1:
                    rows.append(Comparison(f"final abs Yc, {what}", Side("time run", m_a, f"{abs(r['Yc_final']):.5f}"),
                                           Side("time run", m_b, f"{abs(q['Yc_final']):.5f}"),
                                           abs(r["Yc_final"]) / abs(q["Yc_final"]) - 1.0, "rel. diff",
                                           note + " (the O(h^2) of the steady state)"))
    return rows


def report_lines(res: Optional[dict]) -> List[str]:
    """The section: per case a table of counts and times per model/tau and seed, then the comparison rows."""
    if not res:
        return []
    lines = ["", f"## Inertia: Fig. 4's run (Delta = {res['delta']:g}) with the inertial model at several tau", "",
             "The same seeds on the same mesh with the friction model (the limit tau -> 0 at fixed D = 1) and the "
             "inertial model (momentum eps (dj/dt + div(j v)) = -D grad P - j with P = p + q nodal, eps = tau in units of the "
             "heat-diffusion time t_0; docs/evolve.md). Each run goes from the strip plus 1 % noise until steady "
             f"(t <= {res['t_end']:g}" + ("; this cap ends the runs in the coarsening stage: they show the first stage "
                                         "(counts, t_dense), not the time to one cluster or the final state"
                                         if res["t_end"] < 1e5 else "") + "). A run whose Newton fails (or whose steps "
             "collapse) is shown as failed, with its first stage. Nucleated, at dense and single as in the cluster-selection section "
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
                f"{', '.join('?' if n is None else str(n) for n in pd['n_nucleated'])} | {fmt(pd['mean'], '.2f')} | "
                f"{', '.join('?' if r['n_at_dense'] is None else str(r['n_at_dense']) for r in rr)} | "
                f"{', '.join(fmt(r['t_nucleated'], '.3g') for r in rr)} | "
                f"{', '.join('not by the cap' if r['t_single'] is None else fmt(r['t_single'], '.3g') for r in rr)} | "
                f"{'; '.join(_final(r) for r in rr)} | {', '.join(str(r['steps']) for r in rr)} | "
                f"{(f'{min(walls):.0f}-{max(walls):.0f}' if walls else '–')} |")
        walls = [r["wall_time"] for row in c["rows"] for r in row["runs"] if r.get("wall_time") is not None]
        lines += ["", f"Measured wall time of these {len(walls)} runs (serial, each on its own): {sum(walls):.0f} s in all "
                  "(the stage's own seconds, with the dispersion relations, are in the durations table).", ""]
    rows = comparisons(res) + mesh_check(res)
    if rows:
        lines += comparison_table(rows) + [""]
    return lines


STAGE = Stage("inertial", stage_inertial, ["inertial"], title="Inertia: Fig. 4's run at several tau")

__all__ = ["SETTINGS", "STAGE", "stage_inertial", "results", "report_lines", "comparisons", "mesh_check", "folder",
           "study", "cases", "models"]
