"""Stage ``fig3`` (Fig. 3): Yc(Delta) of the 2D branch against MT420, and its comparison rows."""
from __future__ import annotations

from typing import List

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.comparison import Comparison, Side, box_mesh, fmt
from fegran.reproduce.paper import F_PAPER


def stage_fig3(ctx: Context) -> dict:
    """Fig. 3: Yc(Delta) from MT420 (line), the 2D continuation (points) and the final states of
    the time-dependent runs (squares, when that stage exists), for each supercritical case."""
    from fegran.figures.base import plot_bifurcation_curve

    out = {}
    for key, case in ctx.results["steady"]["cases"].items():
        if "branch" not in case:
            continue
        w = ctx.results["wnl"][case["crs"]]
        if case["f"] == F_PAPER:
            coef = (w["at_paper_f"] or {}).get("yc_coefficient")
            dc = ctx.results["marginal"][case["crs"]]["delta_c_paper_f"]
        else:
            at = min(w["at_f_star"].values(), key=lambda v: abs(v["f"] - case["f"]))
            coef, dc = at["yc_coefficient"], at["delta_c"]
        if coef is None:
            continue
        pts = [p for p in case["branch"] if p["branch"] != "strip"]
        series = [([p["delta"] for p in pts], [abs(p["Yc"]) for p in pts],
                   f"2D continuation, P1 {ctx.settings['nx']} x {ctx.settings['ny']}", [p.get("stable") for p in pts])]
        ev = (ctx.results.get("evolve") or {}).get("cases", {}).get(key)
        if ev:
            # their own meshes (nx x ceil(nx Delta)); the like-for-like comparison is the fig2_compare stage
            series.append(([r["delta"] for r in ev["runs"]], [abs(r["Yc_final"]) for r in ev["runs"]],
                           f"time-dependent end states, P1 lumped {ctx.settings['evolve_nx']} x ceil("
                           f"{ctx.settings['evolve_nx']} Delta)"))
        png = plot_bifurcation_curve(dc, coef, str(ctx.fig(f"fig3_{key}.png")), series=series,
                                     delta_bif=case.get("delta_bif"), L=case["L"], f=case["f"], crs=case["crs"])
        # the ratio 2D / MT420 at the branch points closest to threshold
        eps = [(p["delta"] / case["delta_bif"] - 1.0, abs(p["Yc"])) for p in pts if p["delta"] > case["delta_bif"]]
        ratio = [(e, y / (coef * e ** 0.5)) for e, y in eps if e > 0][:6]
        out[key] = {"png": png, "yc_coefficient": coef, "delta_c": dc, "delta_bif": case.get("delta_bif"),
                    "ratio_2d_over_mt420": ratio}
    return out


def comparisons(ctx: Context) -> List[Comparison]:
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
                Side("2D continuation, z in P1", box_mesh(ctx.settings["nx"], ctx.settings["ny"]),
                     f"Delta_bif = {fmt(v.get('delta_bif'), '.5f')}"),
                Side("MT420 amplitude law A eps^(1/2), Chebyshev (1D)", "1D Chebyshev collocation",
                     f"A = {fmt(v.get('yc_coefficient'))}, Delta_c = {fmt(v.get('delta_c'), '.5f')}"),
                ratio - 1.0, "ratio A/B - 1",
                "different methods (2D FE vs 1D weakly nonlinear): compared at equal eps, each from its own threshold"))
    return rows


STAGE = Stage("fig3", stage_fig3, [], needs=["steady", "wnl", "evolve"],
              title="Fig. 3: Yc(Delta), MT420 and the 2D branch")

__all__ = ["STAGE", "stage_fig3", "comparisons"]
