"""The text of the reproduction report: ``report.md``, the table "paper vs fegran" with the known gap, the
like-for-like comparisons, the figures and the measured durations.

Comparison rows (one format for every stage, see docs/DEVELOPING.md "Reproduction report"): a
:class:`Comparison` puts two computed numbers side by side, each :class:`Side` naming its method and its
mesh (or resolution), and states their agreement as a number.  Two sides on different meshes need a
``note`` that says why and what was done (extrapolated, or different methods at equal distance from each
one's own threshold); a row that would mix meshes silently cannot be built.  :func:`comparison_table`
writes rows under :data:`COMPARISON_HEADER`; :func:`comparison_rows` reads them back (tests).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from fegran.base.jsonutil import write_text_atomic
from fegran.reproduce.cache import Context
from fegran.reproduce.dynamics import report_lines as dynamics_report_lines
from fegran.reproduce.inertial import report_lines as inertial_report_lines
from fegran.reproduce.phase import report_section as phase_report_section
from fegran.reproduce.selection import report_lines as selection_report_lines
from fegran.reproduce.durations import MEASURED, format_record
from fegran.reproduce.stages import DELTA_C_PAPER, F_PAPER, L_PAPER, STAGES
from fegran.reproduce.states import report_section as states_report_section

#: the header of every comparison table of report.md
COMPARISON_HEADER = ("| quantity | A: method | A: mesh | A: value | B: method | B: mesh | B: value | same mesh "
                     "| agreement | note |")
_COLUMNS = [c.strip() for c in COMPARISON_HEADER.strip("|").split("|")]


@dataclass
class Side:
    """One side of a comparison: the method, the mesh or resolution it ran on, and its value (as text,
    with whatever qualifies it: epsilon from its own threshold, "not steady at t = ...")."""

    method: str
    mesh: str
    value: str


@dataclass
class Comparison:
    """Two computed numbers side by side and their agreement as a number (``measure`` says which)."""

    quantity: str
    a: Side
    b: Side
    agreement: float
    measure: str            #: e.g. ``"rel. diff of |Yc|"``, ``"ratio - 1"``, ``"abs. diff"``
    note: str = ""          #: required when the meshes differ

    def __post_init__(self):
        if not (isinstance(self.agreement, (int, float)) and math.isfinite(self.agreement)):
            raise ValueError(f"comparison {self.quantity!r}: agreement must be a finite number, got {self.agreement!r}")
        for s in (self.a, self.b):
            if not (s.method.strip() and s.mesh.strip()):
                raise ValueError(f"comparison {self.quantity!r}: every side names its method and mesh")
        if not self.same_mesh and not self.note.strip():
            raise ValueError(f"comparison {self.quantity!r}: sides on different meshes ({self.a.mesh} vs "
                             f"{self.b.mesh}) need a note saying why")

    @property
    def same_mesh(self) -> bool:
        return self.a.mesh == self.b.mesh

    def markdown(self) -> str:
        cells = [self.quantity, self.a.method, self.a.mesh, self.a.value, self.b.method, self.b.mesh, self.b.value,
                 "yes" if self.same_mesh else "no", f"{self.agreement:+.3g} ({self.measure})", self.note or "–"]
        return "| " + " | ".join(c.replace("|", "/") for c in cells) + " |"


def comparison_table(rows: Sequence[Comparison]) -> List[str]:
    """The markdown lines of a comparison table (header, rule, one line per row)."""
    return [COMPARISON_HEADER, "|" + "---|" * len(_COLUMNS)] + [r.markdown() for r in rows]


def comparison_rows(text: str) -> List[Dict[str, str]]:
    """Every row of every comparison table in a report's text, as ``{column: cell}`` (for tests)."""
    out, inside = [], False
    for line in text.splitlines():
        if line.strip() == COMPARISON_HEADER:
            inside = True
            continue
        if inside and line.startswith("|---"):
            continue
        if inside and line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            out.append(dict(zip(_COLUMNS, cells)))
            continue
        inside = False
    return out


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


def _mesh(nx, ny) -> str:
    return f"{nx} x {ny} graded box (P1)"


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
            return _fmt(x["delta_c_paper_f"]) if x["unstable_paper_f"] else "stable (sigma_min = %.3g)" % x["sigma_min_paper_f"]

        lines.append(f"| Delta_c at f = {F_PAPER} | ≈ {DELTA_C_PAPER} | {dc(g)} | {dc(j)} | {meth} |")
        lines.append(f"| instability interval (f1, f2) | contains {F_PAPER} | "
                     f"({_fmt(g['f1'])}, {_fmt(g['f2'])}) | ({_fmt(j['f1'])}, {_fmt(j['f2'])}) | {meth} |")
        lines.append(f"| matched f* with Delta_c(f*) = {DELTA_C_PAPER} | – | "
                     f"{', '.join(_fmt(x) for x in g['f_star'])} | {', '.join(_fmt(x) for x in j['f_star'])} | {meth} |")
    w = r.get("wnl")
    if w:
        g, j = w["grossman"], w["jr"]
        meth = "weakly nonlinear B, Chebyshev collocation (1D)"

        def iv(lst):
            return ", ".join(f"({_fmt(a)}, {_fmt(b)})" for a, b in lst) or "–"

        def pf(x):
            return "– (strip stable)" if x is None else f"{x['bifurcation']}, B = {_fmt(x['B'])}"

        lines.append(f"| supercritical f-intervals (B > 0) | inner part of (f1, f2) | {iv(g['supercritical'])} | "
                     f"{iv(j['supercritical'])} | {meth} |")
        lines.append(f"| subcritical f-intervals (B < 0) | near f1 and f2 | {iv(g['subcritical'])} | "
                     f"{iv(j['subcritical'])} | {meth} |")
        lines.append(f"| bifurcation at f = {F_PAPER} | supercritical | {pf(g['at_paper_f'])} | {pf(j['at_paper_f'])} "
                     f"| {meth} |")
        lines.append(f"| supercritical matched f* (used below) | – | {_fmt(g['f_star_supercritical'])} | "
                     f"{_fmt(j['f_star_supercritical'])} | {meth} |")
    co = r.get("coarsening")
    if co:
        runs = co["runs"]
        mesh = _mesh(runs[0]["nx"], runs[0]["ny"]) + ", lumped" if runs else "–"
        nmax = ", ".join(str(x["n_clusters_max"]) for x in runs)
        fin = ", ".join(f"{x['n_clusters_final']} (Yc = {x['Yc_final']:+.4f}{_not_steady(x)})" for x in runs)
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
                             f"{'stable' if s_.get('stable') else 'unstable'} | {_fmt(d_bif, '.5f')} | {eps} |")
        lines += ["", "The time-dependent end states are compared with the steady solver on *their* mesh below "
                  "(the meshes above are not theirs).", ""]
    return lines


def _not_steady(run: dict) -> str:
    """``""`` for a run that reached its steady test, else "not steady at t = ..., rate ...": said everywhere."""
    if run.get("steady", True):
        return ""
    rate = run.get("rate_final")
    return f"; not steady at t = {run['t_end']:.4g}" + ("" if rate is None else f", d ln nt/dt = {rate:.2g}")


def fig2_comparisons(res: dict) -> List[Comparison]:
    """Rows of the ``fig2_compare`` stage: time-dependent end state vs steady solver, same mesh."""
    rows = []
    for case in (res.get("cases") or {}).values():
        for row in case["rows"]:
            st, ev = row["steady"], row["evolve"]
            mesh = _mesh(row["nx"], row["ny"])
            D = row["delta"]
            ds, de = st["delta_bif"], row["delta_c_evolve"]
            eps_s = None if ds is None else D / ds - 1.0
            eps_e = None if de is None else D / de - 1.0
            g = ev.get("growth")
            a = Side("steady solver, z in P1, continuation", mesh,
                     f"{st['kind']}, abs Yc = {abs(st['Yc']):.4g}, z_min = {st['z_min']:.4g}, "
                     f"Delta_bif = {_fmt(ds, '.5f')}, eps = {_fmt(eps_s, '+.3g')}")
            tail = ("steady" if ev["steady"] else
                    f"NOT steady at t = {ev['t_end']:.4g} (d ln nt/dt = {_fmt(ev.get('rate_final'), '.2g')})")
            b = Side("time-dependent end state, nt in P1, lumped", mesh,
                     f"abs Yc = {abs(ev['Yc']):.4g}, z_min = {ev['z_min']:.4g}, Delta_c = {_fmt(de, '.5f')}"
                     f"{' (extrapolated from the probes)' if row.get('delta_c_evolve_how') == 'extrapolated' else ''}, "
                     f"eps = {_fmt(eps_e, '+.3g')}, growth rate of abs Yc = "
                     f"{_fmt(None if g is None else g['sigma'], '.3g')}, {tail}")
            ys, ye = abs(st["Yc"]), abs(ev["Yc"])
            notes = []
            if ys > 1e-8 and ye > 1e-8:
                agree, measure = ye / ys - 1.0, "rel. diff of abs Yc, B vs A, same Delta"
                if eps_s and eps_e and eps_s > 0 and eps_e > 0:
                    notes.append(f"at equal eps (abs Yc/eps^(1/2), each from its own threshold): "
                                 f"{(ye / eps_e ** 0.5) / (ys / eps_s ** 0.5) - 1.0:+.3g}")
                    if min(eps_s, eps_e) < 0.01:
                        # the probes' threshold is a linear interpolation over +-1.5 %: a few 1e-4 in Delta
                        notes.append("eps < 0.01: the equal-eps figure is limited by the accuracy of the "
                                     "time runs' threshold (linear between probes 3 % apart)")
            else:
                agree, measure = ye - ys, "abs. diff of abs Yc (strip or decaying)"
                notes.append(f"z_min rel. diff {ev['z_min'] / st['z_min'] - 1.0:+.2g}")
            if eps_s is not None and eps_e is not None and (eps_s > 0) != (eps_e > 0):
                notes.append("the two sides lie on opposite sides of their own thresholds")
            if not ev["steady"]:
                notes.append("time run not at steady state")
            if de is None:
                notes.append("no sign change of the growth rate among the probes: time-dependent threshold unknown")
            rows.append(Comparison(f"{case['label']}, Delta = {D:g}", a, b, agree, measure, "; ".join(notes)))
    return rows


def mt420_comparisons(ctx: Context) -> List[Comparison]:
    """Rows of ``fig3``: the 2D branch near threshold against MT420 (1D), each eps from its own threshold."""
    f3, st = ctx.results.get("fig3") or {}, ctx.results.get("steady") or {}
    rows = []
    for key, v in f3.items():
        if key.startswith("_"):
            continue
        label = ((st.get("cases") or {}).get(key) or {}).get("label", key)
        for e_, ratio in (v.get("ratio_2d_over_mt420") or [])[:3]:
            rows.append(Comparison(
                f"abs Yc near threshold, {label}, eps = {e_:.2g}",
                Side("2D continuation, z in P1", _mesh(ctx.settings["nx"], ctx.settings["ny"]),
                     f"Delta_bif = {_fmt(v.get('delta_bif'), '.5f')}"),
                Side("MT420 amplitude law A eps^(1/2), Chebyshev (1D)", "1D Chebyshev collocation",
                     f"A = {_fmt(v.get('yc_coefficient'))}, Delta_c = {_fmt(v.get('delta_c'), '.5f')}"),
                ratio - 1.0, "ratio A/B - 1",
                "different methods (2D FE vs 1D weakly nonlinear): compared at equal eps, each from its own threshold"))
    return rows


def seed_comparisons(ctx: Context) -> List[Comparison]:
    """Rows of ``coarsening``: the final states of the two noise seeds (same mesh)."""
    co = ctx.results.get("coarsening") or {}
    runs = co.get("runs") or []
    if len(runs) < 2:
        return []
    a, b = runs[0], runs[1]
    mesh = _mesh(a["nx"], a["ny"])

    def side(r):
        return Side(f"time-dependent run, seed {r['seed']}, lumped", mesh,
                    f"{r['n_clusters_final']} cluster(s), Yc = {r['Yc_final']:+.4f}, t = {r['t_end']:.4g}{_not_steady(r)}")

    ratio = abs(b["Yc_final"]) / abs(a["Yc_final"]) - 1.0 if abs(a["Yc_final"]) > 0 else abs(b["Yc_final"])
    return [Comparison("final state at Delta = 5, two noise seeds", side(a), side(b), ratio,
                       "rel. diff of abs Yc", "" if a["steady"] and b["steady"] else "a run is not at steady state")]


def write_report(ctx: Context, durations: Optional[dict] = None) -> Path:
    """``report.md``: the paper-vs-fegran table, the comparisons, the known gap, the figures, the durations."""
    r = ctx.results
    lines = ["# fegran reproduction report", "",
             f"Livne, Meerson & Sasorov (2002) at the paper's L = {L_PAPER:g}, f = {F_PAPER}; "
             f"setting `{ctx.mode}`. Every number below is recomputed by this run "
             "(`report.json` has them all).", ""]
    lines += _claims(ctx)
    comps = fig2_comparisons(r.get("fig2_compare") or {})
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
    more = mt420_comparisons(ctx) + seed_comparisons(ctx)
    if more:
        lines += ["", "### Other comparisons", ""] + comparison_table(more)
    lines += ["", "Yc is the paper's eq. (cmass) with y from the box middle; mirror states have opposite signs, "
              "so abs Yc is compared.", ""]
    lines += dynamics_report_lines(r)
    lines += states_report_section(r.get("states") or {})
    lines += phase_report_section(r.get("phase"))
    lines += selection_report_lines(r.get("selection"))
    lines += inertial_report_lines(r.get("inertial"))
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
        lines.append(f"| {st.name} | {_fmt(res.get('_seconds'), '.1f')} | {_fmt(res.get('_cached'))} |")
    if durations:
        lines += ["", f"This run: {format_record(durations)} (`durations.json`)."]
    lines += ["", "The record shipped with fegran (`fegran/reproduce/durations.py`, copied from such runs' "
              "`durations.json`):", ""]
    for mode in sorted(MEASURED):
        lines.append(f"* `{mode}`: {format_record(MEASURED[mode])}")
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
