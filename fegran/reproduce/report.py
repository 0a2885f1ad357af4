"""``report.md``: the table "paper vs fegran", each stage's section and comparison rows, the known gap, the
figures and the measured durations (docs/DEVELOPING.md, "Reproduction report")."""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional

from fegran.base.atomic import write_text
from fegran.reproduce import coarsening, dynamics, fig2_compare, fig3, inertial, phase, selection, states
from fegran.reproduce.cache import Context
from fegran.reproduce.comparison import box_mesh, comparison_table, fmt
from fegran.reproduce.durations import MEASURED, format_record
from fegran.reproduce.paper import DELTA_C_PAPER, F_PAPER, L_PAPER
from fegran.reproduce.stages import STAGES


def _claims(ctx: Context) -> List[str]:
    """The claims of the paper against fegran's numbers (each cell says how fegran computed it)."""
    r = ctx.results
    cells = ctx.settings.get("cells")
    lines = ["## Paper vs fegran", "", "| claim | paper | fegran, Grossman CRs | fegran, JR CRs (same box) | fegran method |",
             "|---|---|---|---|---|"]
    m = r.get("marginal")
    if m:
        g, j = m["grossman"], m["jr"]
        meth = f"1D strip stability, P1 FE, {cells} cells"

        def dc(x):
            return fmt(x["delta_c_paper_f"]) if x["unstable_paper_f"] else "stable (sigma_min = %.3g)" % x["sigma_min_paper_f"]

        lines.append(f"| Delta_c at f = {F_PAPER} | ≈ {DELTA_C_PAPER} | {dc(g)} | {dc(j)} | {meth} |")
        lines.append(f"| instability interval (f1, f2) | contains {F_PAPER} | "
                     f"({fmt(g['f1'])}, {fmt(g['f2'])}) | ({fmt(j['f1'])}, {fmt(j['f2'])}) | {meth} |")
        lines.append(f"| matched f* with Delta_c(f*) = {DELTA_C_PAPER} | – | "
                     f"{', '.join(fmt(x) for x in g['f_star'])} | {', '.join(fmt(x) for x in j['f_star'])} | {meth} |")
    w = r.get("wnl")
    if w:
        g, j = w["grossman"], w["jr"]
        meth = "weakly nonlinear B, Chebyshev collocation (1D)"

        def iv(lst):
            return ", ".join(f"({fmt(a)}, {fmt(b)})" for a, b in lst) or "–"

        def pf(x):
            return "– (strip stable)" if x is None else f"{x['bifurcation']}, B = {fmt(x['B'])}"

        lines.append(f"| supercritical f-intervals (B > 0) | inner part of (f1, f2) | {iv(g['supercritical'])} | "
                     f"{iv(j['supercritical'])} | {meth} |")
        lines.append(f"| subcritical f-intervals (B < 0) | near f1 and f2 | {iv(g['subcritical'])} | "
                     f"{iv(j['subcritical'])} | {meth} |")
        lines.append(f"| bifurcation at f = {F_PAPER} | supercritical | {pf(g['at_paper_f'])} | {pf(j['at_paper_f'])} "
                     f"| {meth} |")
        lines.append(f"| supercritical matched f* (used below) | – | {fmt(g['f_star_supercritical'])} | "
                     f"{fmt(j['f_star_supercritical'])} | {meth} |")
    co = r.get("coarsening")
    if co:
        runs = co["runs"]
        mesh = box_mesh(runs[0]["nx"], runs[0]["ny"]) + ", lumped" if runs else "–"
        nmax = ", ".join(str(x["n_clusters_max"]) for x in runs)
        fin = ", ".join(f"{x['n_clusters_final']} (Yc = {x['Yc_final']:+.4f}{coarsening.not_steady(x)})" for x in runs)
        meth = f"time-dependent run, D = 1, {mesh}"
        lines.append(f"| clusters nucleating at Delta = 5 (f = {co['case']['f']}) | of order Delta/Delta_c = "
                     f"{co['delta_over_delta_c']:.2f} | max count per seed: {nmax} | | {meth} |")
        lines.append(f"| final state at Delta = 5, two noise seeds | one corner cluster, the same for both seeds | "
                     f"{fin} | | {meth} |")
    st = r.get("steady")
    if st:
        nx, ny = ctx.settings["nx"], ctx.settings["ny"]
        paper_kind = {1.2: "strip", 1.3: "slightly asymmetric", 3.0: "single dense cluster in a corner"}
        lines += ["", f"### Final states (Fig. 2): the steady solver on its own mesh ({nx} x {ny} reference mesh, "
                  "P1, y = Delta eta)", "",
                  "| case | Delta | paper | steady solver: state | its pitchfork Delta_bif | eps = Delta/Delta_bif - 1 |",
                  "|---|---|---|---|---|---|"]
        for case in st["cases"].values():
            d_bif = case.get("delta_bif")
            for s_ in sorted(case["states"].values(), key=lambda v: v["delta"]):
                D = s_["delta"]
                eps = "–" if d_bif is None else f"{D / d_bif - 1.0:+.3g}"
                lines.append(f"| {case['label']} | {D:g} | {paper_kind.get(D, '–')} | {s_.get('kind') or 'strip'}, "
                             f"Yc = {s_['Yc']:+.3g}, z_min = {s_['z_min']:.3g}, "
                             f"{'stable' if s_.get('stable') else 'unstable'} | {fmt(d_bif, '.5f')} | {eps} |")
        lines += ["", "The time-dependent end states are compared with the steady solver on *their* mesh below "
                  "(the meshes above are not theirs).", ""]
    return lines


def write_report(ctx: Context, durations: Optional[dict] = None) -> Path:
    """``report.md``: the paper-vs-fegran table, the comparisons, the known gap, the figures, the durations."""
    r = ctx.results
    lines = ["# fegran reproduction report", "",
             f"Livne, Meerson & Sasorov (2002) at the paper's L = {L_PAPER:g}, f = {F_PAPER}; "
             f"setting `{ctx.mode}`. Every number below is recomputed by this run "
             "(`report.json` has them all).", ""]
    lines += _claims(ctx)
    comps = fig2_compare.comparisons(r.get("fig2_compare") or {})
    if comps:
        lines += ["", "### Fig. 2 like for like: time-dependent end states and the steady solver on the same mesh", "",
                  "Each time-dependent run's end state beside the steady solver on the same mesh (the same nodes, "
                  "nx x ceil(nx Delta)). The two discrete problems differ (the time-dependent unknown is nt = 1/z in "
                  "P1 with lumped loss and mass, the steady one z in P1 with quadrature), so each side's threshold "
                  "is its own: the steady solver's pitchfork on that mesh, and for the time runs the Delta where the "
                  "measured growth rate of abs Yc changes sign (two probe runs at Delta_bif (1 -+ 0.015) on the same "
                  "mesh; interpolated, or extrapolated where both probes have the same sign). Near threshold Yc ~ eps^(1/2), so the agreement at the same Delta follows "
                  "the difference of the thresholds; the note gives it at equal eps.", ""]
        lines += comparison_table(comps)
    more = fig3.comparisons(ctx) + coarsening.comparisons(ctx)
    if more:
        lines += ["", "### Other comparisons", ""] + comparison_table(more)
    lines += ["", "Yc is the paper's eq. (cmass) with y from the box middle; mirror states have opposite signs, "
              "so abs Yc is compared.", ""]
    lines += dynamics.report_lines(r)
    lines += states.report_section(r.get("states") or {})
    lines += phase.report_section(r.get("phase"))
    lines += selection.report_lines(r.get("selection"))
    lines += inertial.report_lines(r.get("inertial"))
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
    lines += ["## Measured durations", "",
              "Wall seconds of each stage, measured when the stage ran (a cached stage shows the seconds of the "
              "run that computed it).", "", "| stage | seconds | cached now |", "|---|---|---|"]
    for st in STAGES:
        res = r.get(st.name) or {}
        lines.append(f"| {st.name} | {fmt(res.get('_seconds'), '.1f')} | {fmt(res.get('_cached'))} |")
    if durations:
        lines += ["", f"This run: {format_record(durations)} (`durations.json`)."]
    lines += ["", "The record shipped with fegran (`fegran/reproduce/durations.py`, copied from such runs' "
              "`durations.json`):", ""]
    for mode in sorted(MEASURED):
        lines.append(f"* `{mode}`: {format_record(MEASURED[mode])}")
    return write_text(ctx.out / "report.md", "\n".join(lines) + "\n")


def _collect_pngs(o) -> List[str]:
    out = []
    if isinstance(o, dict):
        for k, v in o.items():
            out += _collect_pngs(v) if not (isinstance(v, str) and v.endswith(".png")) else [v]
    elif isinstance(o, list):
        for v in o:
            out += _collect_pngs(v)
    return out
