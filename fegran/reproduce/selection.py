"""Stage ``selection``: cluster selection over (Delta, seed) (docs/selection.md), and its report section.

At L = 1.25e4, f = 0.030 (Grossman CRs; Delta_c = 0.841) the study of
:mod:`fegran.evolve.selection` runs every ``(Delta, seed)`` of the settings'
``select`` entry; a mesh-refinement check repeats some Deltas on a finer mesh,
and one Delta is run with the Jenkins-Richman CRs at the paper's f = 0.0378
(JR is unstable there).  The runs live in ``OUT/selection/<case>/`` (cached
and resumable by the driver itself), so ``fegran selection`` and this stage
share them when given the same folder and parameters.
"""
from __future__ import annotations

from typing import List

import numpy as np

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.paper import F_PAPER, F_STUDY, L_PAPER

#: the main study's Deltas, seeds and mesh; ``full`` adds a mesh check, JR and a variant
SETTINGS = {
    "quick": {"select": {"deltas": [3.0], "seeds": 3, "nx": 12}},
    "full": {"select": {"deltas": [3.0, 5.0, 8.0], "seeds": 6, "nx": 12, "refine_deltas": [3.0, 5.0], "refine_seeds": 3,
                        "refine_nx": 24, "jr_delta": 5.0, "t_end": 3e6,
                        "variants": {"var_noise": {"deltas": [5.0], "params": {"noise": 0.05}}}}},
}


def studies(settings: dict) -> List[tuple]:
    """``(key, label, SelectionStudy, folder name)`` of every study of the settings' ``select`` entry:
    ``main`` (Grossman, f = 0.030), ``refine`` (some Deltas on a finer mesh), ``jr`` (JR CRs at the
    paper's f) and the ``var_*`` variants (other noise or D)."""
    from fegran.constitutive.relations import get_crs
    from fegran.evolve.selection import SelectionStudy

    s = dict(settings["select"])
    todo = [("main", "grossman", F_STUDY, s["deltas"], s["seeds"], s["nx"], {})]
    if s.get("refine_nx"):
        todo.append(("refine", "grossman", F_STUDY, s["refine_deltas"], s["refine_seeds"], s["refine_nx"], {}))
    if s.get("jr_delta"):
        todo.append(("jr", "jr", F_PAPER, [s["jr_delta"]], s["seeds"], s["nx"], {}))
    for key, var in (s.get("variants") or {}).items():
        todo.append((key, "grossman", F_STUDY, var["deltas"], s["seeds"], s["nx"], dict(var["params"])))
    out = []
    for key, crs_name, f, deltas, seeds, nx, kw in todo:
        crs = get_crs(crs_name)
        study = SelectionStudy(L=crs.convert_L(L_PAPER), f=f, deltas=[float(d) for d in deltas],
                               seeds=list(range(int(seeds))), crs=crs, nx=int(nx), dt_max=1e4,
                               t_end=float(s.get("t_end", 1e6)), **kw)
        extra = "".join(f"_{k}{v:g}" for k, v in sorted(kw.items()))
        tag = f"{crs_name}_f{f:g}_nx{nx}{extra}".replace(".", "p")
        label = f"{crs_name}, f = {f:g}, nx = {nx}" + "".join(f", {k} = {v:g}" for k, v in sorted(kw.items()))
        out.append((key, label, study, tag))
    return out


def _run_study(ctx: Context, label: str, study, tag: str) -> dict:
    """One study's runs (cached by the driver), its Delta_c and the dispersion relation's fastest modes."""
    from fegran.evolve.selection import predictions
    from fegran.strip.stability import solve_stability

    res = study.run(ctx.out / "selection" / tag)
    cells = int(ctx.settings["cells"])
    st = solve_stability(study.L, study.f, study.crs, cells=cells)
    res.update({"delta_c": st.delta_c, "delta_c_method": f"fegran.strip.stability, P2 FE on {cells} cells",
                "tag": tag, "label": label})
    res["predictions"] = predictions(study, st.delta_c, cells=ctx.settings["select"].get("disp_cells"))
    for p, pd in zip(res["predictions"] or [], res["per_delta"]):
        pd["prediction"] = p
    for pd in res["per_delta"]:
        pd["delta_over_delta_c"] = pd["delta"] / st.delta_c
    return res


def stage_selection(ctx: Context) -> dict:
    """Cluster selection: nucleated count, time to a single cluster and the final corner over (Delta, seed);
    the fastest admissible mode of the dispersion relation and the paper's Delta/Delta_c beside them."""
    from fegran.figures.selection import selection_png

    out = {key: _run_study(ctx, label, study, tag) for key, label, study, tag in studies(ctx.settings)}
    main = out["main"]
    same_case = [main] + [v for k, v in out.items() if k != "main" and k != "jr"]
    out["png"] = selection_png(same_case, ctx.fig("selection_counts.png"), main["delta_c"], main["predictions"],
                               title=f"clusters after the first stage: Grossman CRs, L = 1.25e4, f = {F_STUDY}")
    if "jr" in out:
        jr = out["jr"]
        out["png_jr"] = selection_png([jr], ctx.fig("selection_counts_jr.png"), jr["delta_c"], jr["predictions"],
                                      title=f"JR CRs, same box, paper's f = {jr['f']:g}")
    return out


def _cap(res: dict) -> str:
    return f"{(res.get('main') or {}).get('t_end', float('nan')):g}"


def _cells(res: dict) -> str:
    p = (res.get("main") or {}).get("predictions") or [{}]
    return str(p[0].get("cells", "-"))


def _fmt(v) -> str:
    return "?" if v is None else f"{v:.2f}"


def _span(c) -> str:
    return f"{min(c)}" if min(c) == max(c) else f"{min(c)}-{max(c)}"


def _fmt_t(t) -> str:
    return "not by the cap" if t is None else f"{t:.3g}"


def report_lines(res: dict) -> List[str]:
    """The report section: one row per (case, Delta) with the measured counts, the prediction and Delta/Delta_c."""
    if not res:
        return []
    lines = ["", "## Cluster selection: nucleated clusters against the fastest mode and Delta/Delta_c", "",
             "Each run starts from the strip plus seeded noise (RMS 1 % unless the case says otherwise) and goes on "
             f"until steady (t <= {_cap(res)}). "
             "*Nucleated* = the maximum cluster count of the run from the first time it is 1 (the strip; "
             "maxima of a strong initial noise relax within ~10 time units) (fegran.base.clusters: maxima of the column "
             "density, corner maxima included, prominence > 10 % of the mean); *at dense* = the count when the "
             "first cluster is within 1 % of close packing (z_min < 1.01); *single* = the time from which one "
             "dense cluster remains. Prediction: the fastest admissible mode m pi/Delta of the dispersion "
             "relation (fegran.evolve.dispersion, 1D FE) and the maxima of +-cos(m pi y/Delta) "
             "(corner maxima included). Delta_c from fegran.strip.stability (1D FE).", "",
             "| case (mesh) | Delta | seeds | nucleated per seed | mean | at dense | fastest mode m: clusters (1D FE, "
             f"{_cells(res)} cells) | "
             "Delta/Delta_c | measured / (Delta/Delta_c) | t single per seed | final corner, Yc | wall per run (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in ("main", "refine", "jr", *[k for k in res if k.startswith("var_")]):
        st = res.get(key)
        if not st:
            continue
        runs = st["runs"]
        for pd in st["per_delta"]:
            rr = [r for r in runs if r["delta"] == pd["delta"]]
            p = pd.get("prediction")
            ptxt = "not computed" if p is None else (f"m = {p['m_fastest']} (k = {p['k_fastest']:.3f}): "
                                                     f"{_span(p['clusters_of_mode'])}")
            if p is not None and p.get("m_second") is not None:
                gap = 1.0 - p["sigma_second"] / p["sigma_fastest"]
                ptxt += f"; next m = {p['m_second']}: {_span(p['clusters_of_second'])}, sigma {100 * gap:.1f} % lower"
            corners = ", ".join(f"{r['corner'] or 'none'} {r['Yc_final']:+.3f}" if r.get("finished", True)
                                else f"(unfinished, t = {r['t_final']:.3g}: {r['n_clusters_final']} cl.)" for r in rr)
            walls = np.array([r["wall_time"] or np.nan for r in rr])
            lines.append(f"| {st['label']} (ny = {rr[0]['ny']}) | {pd['delta']:g} | {len(rr)} | "
                         f"{', '.join('?' if n is None else str(n) for n in pd['n_nucleated'])} | "
                         f"{_fmt(pd['mean'])} | "
                         f"{', '.join('?' if r['n_at_dense'] is None else str(r['n_at_dense']) for r in rr)} | {ptxt} | {pd['delta_over_delta_c']:.2f} | "
                         f"{_fmt(None if pd['mean'] is None else pd['mean'] / pd['delta_over_delta_c'])} | "
                         f"{', '.join(_fmt_t(r['t_single']) if r.get('finished', True) else '?' for r in rr)} | "
                         f"{corners} | {np.nanmin(walls):.0f}-{np.nanmax(walls):.0f} |")
    ref, main = res.get("refine"), res.get("main")
    for pdr in (ref["per_delta"] if ref and main else []):
        d = pdr["delta"]
        pairs = [(r, next((q for q in main["runs"] if q["delta"] == d and q["seed"] == r["seed"]), None))
                 for r in ref["runs"] if r["delta"] == d]
        same = sum(1 for r, q in pairs if q is not None and q["n_nucleated"] == r["n_nucleated"])
        each = ", ".join(f"seed {r['seed']}: {q['n_nucleated'] if q else '-'} vs {r['n_nucleated']}" for r, q in pairs)
        lines += ["", f"Mesh check at Delta = {d:g}: the nucleated count is the same on nx = {main['nx']} and "
                  f"nx = {ref['nx']} for {same} of {len(pairs)} seeds ({each})."]
    return lines + [""]


STAGE = Stage("selection", stage_selection, ["select", "cells"], title="Cluster selection over (Delta, seed)")

__all__ = ["SETTINGS", "STAGE", "studies", "stage_selection", "report_lines"]
