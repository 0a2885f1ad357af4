"""The reproduction report: every quantitative claim of the paper, recomputed by fegran.

``fegran reproduce [--quick|--full] [--out results/]`` runs a list of
:class:`Stage` s.  Each stage is a function of (settings, results of earlier
stages) returning a JSON-able dict.  The dict is cached in
``OUT/cache/<stage>.json`` together with a hash of the settings it depends on,
so a second call reuses completed stages and an interrupted run resumes
where it stopped.  At the end ``report.json`` (every number) and
``report.md`` (the table "paper vs fegran" with the figures) are written.

The paper's parameters are ``L = 1.25e4``, ``f = 0.0378``; model.md's known
gap (the strip state is linearly *stable* there with the Grossman CRs as
reconstructed) means the ratio experiments are also run at the matched
``f*`` where fegran's own ``Delta_c(f*) = 1.28`` and the bifurcation is
supercritical, and with the Jenkins-Richman CRs for the same physical box.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np

from .jsonutil import jsonable as _to_json, write_json_atomic

log = logging.getLogger("fegran")

L_PAPER = 1.25e4
F_PAPER = 0.0378
DELTA_C_PAPER = 1.28

#: resolution and run-length settings; "quick" must finish in minutes on 2 cores
SETTINGS: Dict[str, Dict[str, object]] = {
    "quick": {"curve_n": 24, "cells": 160, "nx": 40, "ny": 24, "evolve_nx": 32, "evolve_ny": 24,
              "evolve_t_end": 60.0, "coarsen_t_end": 200.0},
    "full": {"curve_n": 60, "cells": 400, "nx": 96, "ny": 64, "evolve_nx": 64, "evolve_ny": 64,
             "evolve_t_end": 2000.0, "coarsen_t_end": 8000.0},
}


@dataclass
class Context:
    """What a stage sees: the output folder, the settings and earlier stages' results."""

    out: Path
    mode: str
    settings: Dict[str, object]
    results: Dict[str, dict] = field(default_factory=dict)

    def fig(self, name: str) -> Path:
        p = self.out / "figures" / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p


@dataclass
class Stage:
    name: str
    run: Callable[[Context], dict]
    keys: List[str]                  #: the settings this stage depends on (for the cache hash)
    needs: List[str] = field(default_factory=list)
    title: str = ""

    def digest(self, ctx: Context) -> str:
        dep = {k: ctx.settings[k] for k in self.keys}
        dep["needs"] = {n: ctx.results.get(n, {}).get("_digest") for n in self.needs}
        return hashlib.sha256(json.dumps(dep, sort_keys=True).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------
# Stages
# ---------------------------------------------------------------------------
def stage_marginal(ctx: Context) -> dict:
    """Fig. 1 (left): Delta_c(f), (f1, f2), Delta_c at f = 0.0378, the matched f*, both CR sets."""
    from .constitutive import get_crs
    from .figures import marginal_curve_png
    from .stability import delta_c_crossings, marginal_curve, solve_stability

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
    from .constitutive import get_crs
    from .figures_wnl import plot_wnl_curve
    from .wnl import B_curve, wnl_coefficients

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


STAGES: List[Stage] = [
    Stage("marginal", stage_marginal, ["curve_n", "cells"], title="Marginal stability (Fig. 1, left)"),
    Stage("wnl", stage_wnl, ["curve_n"], needs=["marginal"], title="Fig. 1: Delta_c(f) and B(f)"),
]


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
    lines += ["", "## The known fidelity gap", "",
              "With the Grossman constitutive relations as reconstructed in `model.md`, the strip state at the "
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
    path = ctx.out / "report.md"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def _collect_pngs(o) -> List[str]:
    out = []
    if isinstance(o, dict):
        for k, v in o.items():
            out += _collect_pngs(v) if not (isinstance(v, str) and v.endswith(".png")) else [v]
    elif isinstance(o, list):
        for v in o:
            out += _collect_pngs(v)
    return out


def reproduce(out: Path, mode: str = "quick", only: Optional[List[str]] = None, force: bool = False) -> dict:
    """Run the stages (reusing cached ones), write ``report.json`` and ``report.md``; return all results."""
    if mode not in SETTINGS:
        raise ValueError(f"mode must be one of {sorted(SETTINGS)}; got {mode!r}")
    out = Path(out)
    ctx = Context(out=out, mode=mode, settings=dict(SETTINGS[mode]))
    cache = out / "cache"
    t_all = time.perf_counter()
    for st in STAGES:
        if only and st.name not in only:
            continue
        digest = st.digest(ctx)
        cfile = cache / f"{st.name}.json"
        if not force and cfile.exists():
            cached = json.loads(cfile.read_text())
            if cached.get("_digest") == digest:
                log.info("stage %s: cached (%s)", st.name, cfile)
                cached["_cached"] = True
                ctx.results[st.name] = cached
                continue
        log.info("stage %s: running", st.name)
        t0 = time.perf_counter()
        res = _to_json(st.run(ctx))
        res["_digest"] = digest
        res["_seconds"] = time.perf_counter() - t0
        res["_cached"] = False
        write_json_atomic(cfile, res)
        ctx.results[st.name] = res
        log.info("stage %s: done in %.1f s", st.name, res["_seconds"])
    summary = {"mode": mode, "settings": ctx.settings, "stages": ctx.results,
               "seconds": time.perf_counter() - t_all}
    write_json_atomic(out / "report.json", summary)
    summary["report"] = str(write_report(ctx))
    return summary
