"""Stage ``wnl`` (Fig. 1, right): B(f), its zeros and B at the matched f*, both CR sets."""
from __future__ import annotations

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.paper import F_PAPER, L_PAPER


def stage_wnl(ctx: Context) -> dict:
    """Fig. 1 (right): B(f), its zeros (sub/supercritical intervals) and B at the matched f*, both CR sets.

    The supercritical matched point ``f_star`` (B > 0 there) is the one the
    later stages use; it is selected here from fegran's own numbers.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.figures.base import plot_wnl_curve
    from fegran.wnl.coefficients import B_curve, wnl_coefficients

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


STAGE = Stage("wnl", stage_wnl, ["curve_n"], needs=["marginal"], title="Fig. 1: Delta_c(f) and B(f)")

__all__ = ["STAGE", "stage_wnl"]
