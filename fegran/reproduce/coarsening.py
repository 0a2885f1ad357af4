"""Stage ``coarsening`` (Fig. 4): the Delta = 5 run from nucleation to one corner cluster, two noise seeds;
and its comparison row."""
from __future__ import annotations

import json
from pathlib import Path
from typing import List

import numpy as np

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.comparison import Comparison, Side, box_mesh
from fegran.reproduce.evolve import evolve_run
from fegran.reproduce.paper import F_STUDY, L_PAPER

#: x-cells, time cap and snapshot interval (steps) of the runs
SETTINGS = {"quick": {"coarsen_nx": 12, "coarsen_t_end": 1e6, "coarsen_snap": 10},
            "full": {"coarsen_nx": 24, "coarsen_t_end": 1e6, "coarsen_snap": 10}}


def stage_coarsening(ctx: Context) -> dict:
    """Fig. 4: the Delta = 5 run -- clusters nucleate at the wall x = 0, then coarsen through the gas
    to one dense corner cluster; cluster count against time; two noise seeds.

    Run at L = 1.25e4, f = 0.030 (Grossman; strip unstable, Delta_c = 0.841, Delta/Delta_c = 5.9) with
    the default mobility D = 1: unlike the steady states, the coarsening dynamics depend on D.
    """
    from fegran.figures.evolution import series_png, snapshot_panel

    m = ctx.results["marginal"]["grossman"]
    f = F_STUDY
    dc = float(np.interp(f, m["f"], m["delta_c"]))
    case = {"key": "grossman_f030", "crs": "grossman", "f": f, "delta_c": dc}
    out = {"case": case, "delta": 5.0, "delta_over_delta_c": 5.0 / dc, "runs": []}
    for seed in (0, 1):
        r = evolve_run(ctx, case, 5.0, int(ctx.settings["coarsen_nx"]), float(ctx.settings["coarsen_t_end"]),
                       seed=seed, tag=f"delta5_seed{seed}", snapshot_every=int(ctx.settings["coarsen_snap"]),
                       D=1.0, noise=0.01)
        ser = json.loads(Path(r["series"]).read_text())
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


def not_steady(run: dict) -> str:
    """``""`` for a run that reached its steady test, else "not steady at t = ..., rate ...": said everywhere."""
    if run.get("steady", True):
        return ""
    rate = run.get("rate_final")
    return f"; not steady at t = {run['t_end']:.4g}" + ("" if rate is None else f", d ln nt/dt = {rate:.2g}")


def comparisons(ctx: Context) -> List[Comparison]:
    """Rows of ``coarsening``: the final states of the two noise seeds (same mesh)."""
    co = ctx.results.get("coarsening") or {}
    runs = co.get("runs") or []
    if len(runs) < 2:
        return []
    a, b = runs[0], runs[1]
    mesh = box_mesh(a["nx"], a["ny"])

    def side(r):
        return Side(f"time-dependent run, seed {r['seed']}, lumped", mesh,
                    f"{r['n_clusters_final']} cluster(s), Yc = {r['Yc_final']:+.4f}, "
                    f"t = {r['t_end']:.4g}{not_steady(r)}")

    ratio = abs(b["Yc_final"]) / abs(a["Yc_final"]) - 1.0 if abs(a["Yc_final"]) > 0 else abs(b["Yc_final"])
    return [Comparison("final state at Delta = 5, two noise seeds", side(a), side(b), ratio,
                       "rel. diff of abs Yc", "" if a["steady"] and b["steady"] else "a run is not at steady state")]


STAGE = Stage("coarsening", stage_coarsening, ["coarsen_nx", "coarsen_t_end", "coarsen_snap"],
              needs=["marginal", "wnl"], title="Fig. 4: coarsening at Delta = 5")

__all__ = ["SETTINGS", "STAGE", "stage_coarsening", "not_steady", "comparisons"]
