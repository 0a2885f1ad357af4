"""Stage ``phase``: the (L, f) phase diagram for both CR sets (docs/phase.md), and its report rows.

``--quick``: a coarse diagram (``phase_nL`` L values, ``phase_nf`` f samples);
``--full``: the default one of ``fegran phase-diagram`` (30 L values, nf = 24).
The per-point records are cached in ``OUT/cache/phase/`` (shared with the
command's cache format), so an interrupted stage resumes point by point.

The rows compare, at the paper's L = 1.25e4, the diagram's own numbers with
the ``marginal`` stage (f* by FE, ``cells`` P2 cells, vs the diagram's
Chebyshev roots) and the ``wnl`` stage (B zeros from ``curve_n + 1``
samples vs ``phase_nf``), with the agreement as a number.
"""
from __future__ import annotations

from typing import List

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.comparison import fmt

#: L values and f samples of the diagrams
SETTINGS = {"quick": {"phase_nL": 3, "phase_nf": 8}, "full": {"phase_nL": 30, "phase_nf": 24}}


def stage_phase(ctx: Context) -> dict:
    """Both CR sets: the diagram (JSON as ``fegran phase-diagram``), its PNG, and the rows at the paper's L."""
    from mpi4py import MPI

    from fegran.figures.phase import phase_diagram_png
    from fegran.wnl.phase import PhaseSettings, compute_diagram

    out = {}
    for name in ("grossman", "jr"):
        s = PhaseSettings(crs=name, nL=int(ctx.settings["phase_nL"]), nf=int(ctx.settings["phase_nf"]))
        d = compute_diagram(s, cache_dir=ctx.out / "cache" / "phase", comm=MPI.COMM_SELF).as_dict()
        d["png"] = str(phase_diagram_png(d, ctx.fig(f"phase_diagram_{name}.png")))
        rec = d["marked"]["record_at_paper_L"]
        m = (ctx.results.get("marginal") or {}).get(name) or {}
        w = (ctx.results.get("wnl") or {}).get(name) or {}
        cmp = {"f_star_phase": [x["f"] for x in d["marked"]["f_star"]], "f_star_marginal": m.get("f_star"),
               "B_zeros_phase": rec["B_zeros"], "B_zeros_wnl": w.get("zeros")}
        for a, b in (("f_star_phase", "f_star_marginal"), ("B_zeros_phase", "B_zeros_wnl")):
            x, y = cmp[a], cmp[b]
            cmp[a.replace("_phase", "_max_rel_diff")] = (max(abs(p / q - 1) for p, q in zip(x, y))
                                                         if x and y and len(x) == len(y) else None)
        n_sub_only = [p["L"] for p in d["points"] if p["f1"] is not None and not p["supercritical"]]
        n_stable = [p["L"] for p in d["points"] if p["f1"] is None]
        out[name] = {"diagram": d, "png": d["png"], "at_paper_L": rec, "compare": cmp,
                     "L_without_supercritical": n_sub_only, "L_stable_everywhere": n_stable,
                     "cells_marginal": ctx.settings.get("cells"), "curve_n": ctx.settings.get("curve_n")}
        d["marked"]["record_at_paper_L"] = None      # kept once, as at_paper_L
    return out


def report_section(res: dict) -> List[str]:
    """Markdown rows for the report: the phase diagram against the paper's claims, per CR set."""
    if not res:
        return []
    lines = ["", "## The (L, f) phase diagram", "",
             "Per L value: instability interval (f1, f2) by FE + SLEPc (200 P2 cells), B zeros and Delta_c roots by "
             "Chebyshev collocation (route b), each a root found at its own L. Comparisons at L = 1.25e4 (the "
             "paper's): f* against the `marginal` stage (FE, its `cells`), B zeros against the `wnl` stage "
             "(same route, its own f samples).", "",
             "| claim | paper | CR set | fegran | agreement |", "|---|---|---|---|---|"]
    for name in ("grossman", "jr"):
        r = res.get(name)
        if not r:
            continue
        d, rec, c = r["diagram"], r["at_paper_L"], r["compare"]
        s = d["settings"]
        sup = ", ".join(f"({a:.4g}, {b:.4g})" for a, b in rec["supercritical"]) or "none"
        sub = ", ".join(f"({a:.4g}, {b:.4g})" for a, b in rec["subcritical"]) or "none"
        lines.append(f"| point (L, f) = (1.25e4, 0.0378) | unstable, supercritical, Delta_c ≈ 1.28 | {name} | "
                     f"region: {_region(rec, 0.0378)} | – |")
        lines.append(f"| supercritical interior of (f1, f2) at L = 1.25e4 | yes | {name} | "
                     f"(f1, f2) = ({fmt(rec['f1'])}, {fmt(rec['f2'])}); supercritical {sup} | "
                     f"B zeros vs `wnl` stage (n = {fmt(r['curve_n'], 'd') if r['curve_n'] else '–'}+1 vs "
                     f"nf = {s['nf']}): max rel. diff {fmt(c['B_zeros_max_rel_diff'], '.1e')} |")
        lines.append(f"| subcritical near f1 and f2 at L = 1.25e4 | yes | {name} | subcritical {sub} | – |")
        lines.append(f"| matched f* (Delta_c = 1.28) | – | {name} | "
                     f"{', '.join(f'{x:.6g}' for x in c['f_star_phase']) or 'none'} | vs `marginal` stage (FE, "
                     f"{r['cells_marginal']} cells): max rel. diff {fmt(c['f_star_max_rel_diff'], '.1e')} |")
        lines.append(f"| over L in [{s['L_min']:g}, {s['L_max']:g}] ({s['nL']} values) | – | {name} | "
                     f"stable at every f: {len(r['L_stable_everywhere'])} L values; unstable but no supercritical "
                     f"f: {', '.join(f'{x:.3g}' for x in r['L_without_supercritical']) or 'none'} | "
                     f"{d['seconds']:.0f} s measured ({d['cached']} points cached) |")
    return lines


def _region(rec: dict, f: float) -> str:
    from fegran.wnl.phase import region

    return region(rec, f)


STAGE = Stage("phase", stage_phase, ["phase_nL", "phase_nf"], needs=["marginal", "wnl"],
              title="The (L, f) phase diagram")

__all__ = ["SETTINGS", "STAGE", "stage_phase", "report_section"]
