"""Figures of fegran, one function per figure (matplotlib, Agg backend, PNG).

Each function takes the computed data (never recomputes), writes one PNG and
returns its path.  Axis labels carry the paper's symbols; titles carry the
parameters (L, CR set) so that a figure is never ambiguous on its own.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Union

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: the paper's showcase area fraction (vertical line in its Fig. 1)
F_PAPER = 0.0378
#: the paper's Delta_c at F_PAPER for L = 1.25e4 (its text; drawn for comparison, never fitted)
PAPER_DELTA_C = 1.28

_CRS_LABEL = {"grossman": "Grossman et al. CRs", "jr": "Jenkins-Richman CRs"}


def marginal_curve_png(curve, path: Union[str, Path], f_mark: Optional[float] = F_PAPER,
                       L_paper: Optional[float] = None, paper_delta_c: Optional[float] = PAPER_DELTA_C,
                       dpi: int = 150) -> Path:
    """``Delta_c(f) = pi/k_c(f)`` on the instability interval (the left curve of the paper's Fig. 1).

    ``curve`` is a :class:`fegran.stability.MarginalCurve`.  The ends ``f1, f2``
    (where ``k_c = 0`` and ``Delta_c`` diverges) are dashed lines, ``f_mark``
    (default the paper's f = 0.0378) a dash-dot line.  ``Delta_c`` spans
    decades near ``f1``, hence the logarithmic axis.  ``L_paper``: the paper's L
    of the same physical box, shown in the title when the CR set rescales it.
    ``paper_delta_c``: the paper's reported value at ``f_mark`` (open diamond,
    for comparison only; see the fidelity gap in ``model.md``), ``None`` to omit.
    """
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    name = getattr(curve.crs, "name", str(curve.crs))
    if len(curve.f):
        ax.semilogy(curve.f, curve.delta_c, "-o", ms=2.5, lw=1.2, color="C0",
                    label=r"$\Delta_c(f)=\pi/k_c(f)$")
        for fe, lab, dx, ha in ((curve.f1, r"$f_1$", 3, "left"), (curve.f2, r"$f_2$", -3, "right")):
            ax.axvline(fe, color="0.5", ls="--", lw=0.8)
            ax.annotate(f"{lab} = {fe:.4g}", (fe, 0.0), xycoords=("data", "axes fraction"),
                        xytext=(dx, 4), textcoords="offset points", fontsize=8, color="0.3", ha=ha)
    else:
        ax.text(0.5, 0.5, "strip state stable for all f", transform=ax.transAxes, ha="center")
    if f_mark is not None:
        ax.axvline(f_mark, color="C3", ls="-.", lw=1.0, label=f"$f$ = {f_mark:g}")
        if len(curve.f) and curve.f1 < f_mark < curve.f2:
            dcm = float(np.interp(f_mark, curve.f, curve.delta_c))
            ax.plot([f_mark], [dcm], "s", color="C3", ms=4)
    if paper_delta_c is not None and f_mark is not None:
        ax.plot([f_mark], [paper_delta_c], "D", mfc="none", color="k", ms=5,
                label=rf"paper: $\Delta_c \simeq$ {paper_delta_c:g} at $f$ = {f_mark:g}")
    ax.set_xlabel(r"area fraction $f$")
    ax.set_ylabel(r"critical aspect ratio $\Delta_c = \pi / k_c$")
    # plain "L": mathtext's \mathcal falls back to STIX with log noise on stderr
    Ltxt = f"L = {curve.L:.6g}"
    if L_paper is not None and not math.isclose(L_paper, curve.L):
        Ltxt += f" (paper's L = {L_paper:.6g}, same physical box)"
    ax.set_title(f"Marginal stability of the strip state (F130-F150)\n{Ltxt}, {_CRS_LABEL.get(name, name)}",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper center")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
