"""Reproduction stage ``states``: every steady state, its stability, and the paper's selection claim.

The paper concludes from time runs that all 2D steady states but one (one
island in a corner: the largest period, twice the box) are unstable.  This
stage tests it with steady states and their spectra:

* the bifurcation diagram at f = 0.030 (L = 12500, Grossman) up to Delta = 3
  (:func:`fegran.continuation.diagram.bifurcation_diagram`: strip, every
  pitchfork, every branch, stability along each);
* the states found by deflation (:class:`fegran.continuation.states.StateSearch`)
  at Delta = 3 and 5, seeded in a chain from Delta = 2 (the states found at one
  Delta are starting guesses at the next, besides the strip and its lateral
  modes), and at one Jenkins-Richman point (the paper's f = 0.0378, L converted,
  Delta = 3);
* for each point: the list of states, which are stable, and whether the stable
  ones are exactly the corner-island mirror pair; ``full`` also repeats Delta = 3
  on a refined mesh (seeded by the coarse mesh's states there, interpolated).

Settings: ``SETTINGS[mode]["states"]`` below.
"""
from __future__ import annotations

import time
from typing import Dict, List

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.paper import F_PAPER, F_STUDY, L_PAPER

#: the diagram's mesh and last Delta, the deflation points and meshes
SETTINGS = {
    "quick": {"states": {"diagram_nx": 12, "diagram_ny": 12, "diagram_delta": 2.0, "nx": 12, "ny_per": 4.0,
                         "deltas": [2.0], "jr_deltas": [], "refined": None, "refined_delta": None}},
    "full": {"states": {"diagram_nx": 16, "diagram_ny": 18, "diagram_delta": 3.0, "nx": 16, "ny_per": 6.0,
                        "deltas": [2.0, 3.0, 5.0], "jr_deltas": [2.0, 3.0], "refined": [24, 9.0],
                        "refined_delta": 3.0}},
}


def _search(L: float, f: float, crs, delta: float, nx: int, ny_per: float, seeds=None) -> dict:
    from fegran.continuation.states import StateSearch
    from fegran.steady.problem import SteadyProblem

    ny = max(4, int(round(ny_per * delta)))
    t0 = time.perf_counter()
    p = SteadyProblem(L, f, delta, crs=crs, nx=nx, ny=ny)
    s = StateSearch(p)
    res = s.run(extra=s.seeds(seeds) if seeds is not None else ())
    tol = delta / ny
    stable = [x for x in res.states if x.stable]
    corner = [x.index for x in stable if x.corner_island(delta, tol)]
    out = res.as_dict()
    out.update(nx=nx, ny=ny, ndofs=p.ndofs, crs=crs.name, wall_seconds=time.perf_counter() - t0,
               stable_states=[x.index for x in stable], corner_island_states=corner,
               corner_island_only_stable=bool(stable) and len(corner) == len(stable))
    return out, res, (nx, ny)


def stage_states(ctx: Context) -> dict:
    """Bifurcation diagram to Delta = 3 and deflation at Delta = 3, 5 (Grossman) and one JR point."""
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.diagram import bifurcation_diagram
    from fegran.figures.states import diagram_png
    from fegran.steady.problem import SteadyProblem

    if not ctx.settings.get("states"):
        raise ValueError(f"setting 'states' missing in mode {ctx.mode!r} (see SETTINGS in fegran.reproduce.states)")
    cfg: Dict[str, object] = dict(ctx.settings["states"])
    nx, ny_per = int(cfg["nx"]), float(cfg["ny_per"])
    g = get_crs("grossman")
    out: dict = {"settings": cfg, "points": []}
    t0 = time.perf_counter()
    dstop = float(cfg["diagram_delta"])
    p = SteadyProblem(L_PAPER, F_STUDY, 0.5, crs=g, nx=int(cfg["diagram_nx"]), ny=int(cfg["diagram_ny"]))
    dia = bifurcation_diagram(p, 0.5, dstop).as_dict()
    out["diagram"] = {k: dia[k] for k in ("delta_c_1d", "pitchforks", "stability_changes", "seconds", "timings",
                                          "mirrored")}
    out["diagram"].update(nx=int(cfg["diagram_nx"]), ny=int(cfg["diagram_ny"]),
                          branches=[{"name": b["name"], "status": b["status"], "folds": b["folds"],
                                     "n_points": len(b["points"]),
                                     "n_unstable": sorted({q["n_unstable"] for q in b["points"]
                                                           if q["n_unstable"] is not None})}
                                    for b in [dia["strip"]] + dia["branches"]])
    prev = None
    found = {}
    overlay: List[dict] = []
    for delta in cfg["deltas"]:
        r, res, _ = _search(L_PAPER, F_STUDY, g, float(delta), nx, ny_per, seeds=prev)
        r["label"] = f"Grossman, L = {L_PAPER:g}, f = {F_STUDY}"
        prev = found[float(delta)] = res
        out["points"].append(r)
        if float(delta) <= dstop:
            overlay.append(r)
    if cfg.get("refined"):
        nxr, nyr = cfg["refined"]
        d = float(cfg["refined_delta"])
        # seeded by the coarse mesh's states at the same Delta (interpolated), plus the usual guesses
        r, _, _ = _search(L_PAPER, F_STUDY, g, d, int(nxr), float(nyr), seeds=found.get(d))
        r["label"] = f"Grossman, L = {L_PAPER:g}, f = {F_STUDY} (refined mesh)"
        out["points"].append(r)
    jr = get_crs("jr")
    Ljr = jr.convert_L(L_PAPER)
    prev = None
    for delta in cfg["jr_deltas"]:
        r, res, _ = _search(Ljr, F_PAPER, jr, float(delta), nx, ny_per, seeds=prev)
        r["label"] = f"JR, L = {L_PAPER:g} (JR {Ljr:.5g}), f = {F_PAPER}"
        prev = res
        out["points"].append(r)
    title = (f"L = {L_PAPER:g} (Grossman), f = {F_STUDY}: every branch, P1 {cfg['diagram_nx']}x{cfg['diagram_ny']}"
             f"; deflation P1 {nx} x {ny_per:g}/unit")
    out["png"] = str(diagram_png(dia, ctx.fig("states_diagram.png"), states=overlay, title=title))
    out["seconds"] = time.perf_counter() - t0
    for r in out["points"]:                   # the fields are not cached, only the numbers
        for s in r["states"]:
            s.pop("z", None)
    return out


def report_section(res: dict) -> List[str]:
    """Markdown lines: the states at each point against the paper's claim (mesh and seconds on every row)."""
    if not res:
        return []
    lines = ["", "## Every steady state and the selection claim", "",
             "Paper: all 2D steady states but one -- one island in a corner, period twice the box -- are "
             "unstable (from time runs). fegran: every state found by deflated Newton at fixed (L, f, Delta), "
             "its quasi-static stability (SLEPc), and whether the stable states are exactly the corner-island "
             "mirror pair.", "",
             "| point | Delta | mesh (P1) | states found | stable states | only the corner island stable? | "
             "seconds |", "|---|---|---|---|---|---|---|"]
    for r in res["points"]:
        desc = "; ".join(f"{s['index']}: {s['islands']} cl. at "
                         f"{'/'.join(f'{y:.2g}' for y in s['positions']) or 'strip'}, "
                         f"{s['n_unstable']} unst." for s in r["states"])
        lines.append(f"| {r['label']} | {r['delta']:g} | {r['nx']}x{r['ny']} | {r['n_states']} ({desc}) | "
                     f"{r['stable_states']} | {'yes' if r['corner_island_only_stable'] else 'NO'} | "
                     f"{r['wall_seconds']:.0f} |")
    d = res["diagram"]
    lines += ["", f"Pitchforks of the strip (diagram mesh P1 {d['nx']}x{d['ny']}) against the 1D "
              f"m pi/k_c (P2, 200 cells):", "", "| m | 1D m pi/k_c | 2D crossing | rel. difference |", "|---|---|---|---|"]
    for pf in d["pitchforks"]:
        lines.append(f"| {pf['m']} | {pf['delta_1d']:.6f} | {pf['delta_2d']:.6f} | {pf['rel_error']:+.2e} |")
    lines += ["", "Branches: " + "; ".join(f"{b['name']} ({b['status']}, {b['n_points']} points, "
                                           f"n_unstable {b['n_unstable']}, {len(b['folds'])} folds)"
                                           for b in d["branches"]) +
              f". Stability changes without a fold: {len(d['stability_changes'])}. "
              f"Diagram wall time {d['seconds']:.0f} s.", ""]
    return lines


STAGE = Stage("states", stage_states, ["states"], title="Every steady state, all branches, the selection claim")

__all__ = ["SETTINGS", "STAGE", "stage_states", "report_section"]
