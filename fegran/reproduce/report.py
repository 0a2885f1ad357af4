"""The text of the reproduction report: ``report.md``, the table "paper vs fegran" with the known gap and the figures.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import List

from fegran.base.jsonutil import write_text_atomic
from fegran.reproduce.cache import Context
from fegran.reproduce.dynamics import report_lines as dynamics_report_lines
from fegran.reproduce.phase import report_section as phase_report_section
from fegran.reproduce.selection import report_lines as selection_report_lines
from fegran.reproduce.stages import DELTA_C_PAPER, F_PAPER, L_PAPER, STAGES
from fegran.reproduce.states import report_section as states_report_section


# ---------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------
def _fmt(v, spec: str = ".4g") -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(v, spec)
    return str(v)


def write_report(ctx: Context) -> Path:
    """``report.md``: the paper-vs-fegran table, the known gap, and the figures."""
    r = ctx.results
    lines = ["# fegran reproduction report", "",
             f"Livne, Meerson & Sasorov (2002) at the paper's L = {L_PAPER:g}, f = {F_PAPER}; "
             f"setting `{ctx.mode}`. Every number below is recomputed by this run "
             "(`report.json` has them all).", ""]
    lines += ["## Paper vs fegran", "", "| claim | paper | fegran, Grossman CRs | fegran, JR CRs (same box) |",
              "|---|---|---|---|"]
    m = r.get("marginal")
    if m:
        g, j = m["grossman"], m["jr"]
        lines.append(f"| Delta_c at f = {F_PAPER} | ≈ {DELTA_C_PAPER} | "
                     f"{_fmt(g['delta_c_paper_f']) if g['unstable_paper_f'] else 'stable (sigma_min = %.3g)' % g['sigma_min_paper_f']} | "
                     f"{_fmt(j['delta_c_paper_f']) if j['unstable_paper_f'] else 'stable (sigma_min = %.3g)' % j['sigma_min_paper_f']} |")
        lines.append(f"| instability interval (f1, f2) | contains {F_PAPER} | "
                     f"({_fmt(g['f1'])}, {_fmt(g['f2'])}) | ({_fmt(j['f1'])}, {_fmt(j['f2'])}) |")
        lines.append(f"| matched f* with Delta_c(f*) = {DELTA_C_PAPER} | – | "
                     f"{', '.join(_fmt(x) for x in g['f_star'])} | {', '.join(_fmt(x) for x in j['f_star'])} |")
    w = r.get("wnl")
    if w:
        g, j = w["grossman"], w["jr"]

        def iv(lst):
            return ", ".join(f"({_fmt(a)}, {_fmt(b)})" for a, b in lst) or "–"

        def pf(x):
            return "– (strip stable)" if x is None else f"{x['bifurcation']}, B = {_fmt(x['B'])}"

        lines.append(f"| supercritical f-intervals (B > 0) | inner part of (f1, f2) | {iv(g['supercritical'])} | "
                     f"{iv(j['supercritical'])} |")
        lines.append(f"| subcritical f-intervals (B < 0) | near f1 and f2 | {iv(g['subcritical'])} | "
                     f"{iv(j['subcritical'])} |")
        lines.append(f"| bifurcation at f = {F_PAPER} | supercritical | {pf(g['at_paper_f'])} | {pf(j['at_paper_f'])} |")
        lines.append(f"| supercritical matched f* (used below) | – | {_fmt(g['f_star_supercritical'])} | "
                     f"{_fmt(j['f_star_supercritical'])} |")
    f3 = r.get("fig3")
    if f3:
        for key, v in f3.items():
            if key.startswith("_"):          # the cache's own entries (_digest, _seconds, ...)
                continue
            rr = v.get("ratio_2d_over_mt420") or []
            if rr:
                txt = ", ".join(f"{y:.3f} (eps = {e_:.2g})" for e_, y in rr[:3])
                col = f"{key}: {txt}"
                lines.append(f"| Yc near threshold, 2D branch / MT420 | excellent agreement near threshold | "
                             + (f"{col} | |" if key.startswith("grossman") else f"| {col} |"))
    co = r.get("coarsening")
    if co:
        runs = co["runs"]
        nmax = ", ".join(str(x["n_clusters_max"]) for x in runs)
        fin = ", ".join(f"{x['n_clusters_final']} (Yc = {x['Yc_final']:+.4f})" for x in runs)
        lines.append(f"| clusters nucleating at Delta = 5 (f = {co['case']['f']}) | of order Delta/Delta_c = "
                     f"{co['delta_over_delta_c']:.2f} | max count per seed: {nmax} | |")
        lines.append(f"| final state at Delta = 5, two noise seeds | one corner cluster, the same for both seeds | "
                     f"{fin} | |")
    st, ev = r.get("steady"), r.get("evolve")
    if st:
        lines += ["", "### Final states (Fig. 2): steady solver and time-dependent runs", "",
                  "| case | Delta | paper | steady solver (2D continuation) | time-dependent run |", "|---|---|---|---|---|"]
        paper_kind = {1.2: "strip", 1.3: "slightly asymmetric", 3.0: "single dense cluster in a corner"}
        for key, case in st["cases"].items():
            evc = ((ev or {}).get("cases") or {}).get(key)
            for tag, s_ in sorted(case["states"].items(), key=lambda kv: kv[1]["delta"]):
                D = s_["delta"]
                e = None
                if evc:
                    e = next((x for x in evc["runs"] if abs(x["delta"] - D) < 1e-12), None)
                etxt = "–" if e is None else (f"Yc = {e['Yc_final']:+.3g}, {e['n_clusters_final']} cluster(s), "
                                              f"z_min = {e['z_min_final']:.3g}"
                                              f"{'' if e['steady'] else ' (not yet steady at t = %g)' % e['t_end']}")
                lines.append(f"| {case['label']} | {D:g} | {paper_kind.get(D, '–')} | {s_.get('kind') or 'strip'}, "
                             f"Yc = {s_['Yc']:+.3g}, z_min = {s_['z_min']:.3g}, "
                             f"{'stable' if s_.get('stable') else 'unstable'} | {etxt} |")
        lines += ["", "Yc is the paper's eq. (cmass) with y from the box middle; mirror states have opposite signs. "
                  "Near threshold each discretisation's own Delta_c decides (exponential slowdown: a run that "
                  "is not yet steady is marked).", ""]
    lines += dynamics_report_lines(r)
    lines += states_report_section(r.get("states") or {})
    lines += phase_report_section(r.get("phase"))
    lines += selection_report_lines(r.get("selection"))
    lines += ["", "## The known fidelity gap", "",
              "With the Grossman constitutive relations as reconstructed in `docs/model.md`, the strip state at the "
              "paper's showcase point is linearly stable (f = 0.0378 lies above the upper end f2 of the "
              "instability interval), whereas the paper reports Delta_c ≈ 1.28 there. No constant is tuned "
              "to close this gap; the experiments that need the paper's ratio Delta/Delta_c are repeated at "
              "the matched point f* (and with the Jenkins-Richman CRs).", ""]
    lines += ["## Figures", ""]
    for st in STAGES:
        res = r.get(st.name) or {}
        pngs = _collect_pngs(res)
        if pngs:
            lines += [f"### {st.title or st.name}", ""]
            for p in pngs:
                lines.append(f"![{Path(p).stem}]({os.path.relpath(p, ctx.out)})")
            lines.append("")
    lines += ["## Timing", "", "| stage | seconds | cached |", "|---|---|---|"]
    for st in STAGES:
        res = r.get(st.name) or {}
        lines.append(f"| {st.name} | {_fmt(res.get('_seconds'), '.1f')} | {_fmt(res.get('_cached'))} |")
    return write_text_atomic(ctx.out / "report.md", "\n".join(lines) + "\n")


def _collect_pngs(o) -> List[str]:
    out = []
    if isinstance(o, dict):
        for k, v in o.items():
            out += _collect_pngs(v) if not (isinstance(v, str) and v.endswith(".png")) else [v]
    elif isinstance(o, list):
        for v in o:
            out += _collect_pngs(v)
    return out
