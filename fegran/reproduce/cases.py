"""The (CR set, f) cases of the 2D experiments of Figs. 2 and 3, chosen from the ``marginal`` and ``wnl`` results."""
from __future__ import annotations

from typing import List

from fegran.reproduce.cache import Context
from fegran.reproduce.paper import DELTA_C_PAPER, F_PAPER

#: the paper's Deltas of Fig. 2
FIG2_DELTAS = (1.2, 1.3, 3.0)


def cases(ctx: Context) -> List[dict]:
    """The (CR set, f) pairs of the 2D experiments: the supercritical matched f* (Grossman),
    the paper's f with JR (unstable and supercritical there), and the paper's f with Grossman
    (strip stable: the honest negative result)."""
    w = ctx.results["wnl"]
    m = ctx.results["marginal"]
    out = []
    fs = w["grossman"]["f_star_supercritical"]
    if fs is not None:
        out.append({"key": "grossman_fstar", "crs": "grossman", "f": fs, "delta_c": DELTA_C_PAPER,
                    "label": f"Grossman, matched f* = {fs:.5g}"})
    if m["jr"]["unstable_paper_f"]:
        out.append({"key": "jr_paper", "crs": "jr", "f": F_PAPER, "delta_c": m["jr"]["delta_c_paper_f"],
                    "label": f"JR, paper's f = {F_PAPER}"})
    if m["grossman"]["unstable_paper_f"]:
        out.append({"key": "grossman_paper", "crs": "grossman", "f": F_PAPER,
                    "delta_c": m["grossman"]["delta_c_paper_f"], "label": f"Grossman, paper's f = {F_PAPER}"})
    return out


__all__ = ["FIG2_DELTAS", "cases"]
