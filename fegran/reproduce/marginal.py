"""Stage ``marginal`` (Fig. 1, left): Delta_c(f), the interval (f1, f2), Delta_c at the paper's f, the matched f*."""
from __future__ import annotations

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.paper import DELTA_C_PAPER, F_PAPER, L_PAPER

#: ``curve_n`` points of the marginal curve, ``cells`` of the 1D mesh (also used by later stages)
SETTINGS = {"quick": {"curve_n": 24, "cells": 160}, "full": {"curve_n": 60, "cells": 400}}


def stage_marginal(ctx: Context) -> dict:
    """Fig. 1 (left): Delta_c(f), (f1, f2), Delta_c at f = 0.0378, the matched f*, both CR sets."""
    from fegran.constitutive.relations import get_crs
    from fegran.figures.base import marginal_curve_png
    from fegran.strip.stability import delta_c_crossings, marginal_curve, solve_stability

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


STAGE = Stage("marginal", stage_marginal, ["curve_n", "cells"], title="Marginal stability (Fig. 1, left)")

__all__ = ["SETTINGS", "STAGE", "stage_marginal"]
