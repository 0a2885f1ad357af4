r"""Curve figures of fegran, one function per figure (matplotlib figures on their own Agg canvas, PNG).

Each function takes computed data (never recomputes), writes one PNG
atomically and returns its path.  Conventions, so that a figure stands on its
own:

* every quantity is the paper's scaled, dimensionless one: lengths in units
  of ``L_x`` (``Delta = L_y/L_x``), ``Y_c`` in units of ``L_y`` (cmass), the
  area fraction ``f`` relative to hexagonal close packing (F60);
* axis labels carry the paper's symbols and equation labels;
* titles carry the parameters: ``L`` (plain "L": mathtext's ``\mathcal``
  falls back to STIX with log noise on stderr), the CR set, and the paper's
  values where fegran's differ (the fidelity gap of ``docs/model.md``);
* the paper's showcase ``f = 0.0378`` is a dash-dot line, as in its Fig. 1.

Figures:

* :func:`marginal_curve_png` -- ``Delta_c(f)`` (the left curve of Fig. 1);
* :func:`plot_wnl_curve` -- Fig. 1: ``Delta_c(f)`` and ``B(f)`` on a shared f axis;
* :func:`plot_bifurcation_curve` -- Fig. 3: the MT420 line ``|Y_c|(Delta)``
  with computed points.

Field pictures (pyvista) are in :mod:`fegran.figures.fields`.
"""
from __future__ import annotations

import math
import os
import re
import textwrap
from pathlib import Path
from typing import Iterable, Optional, Sequence, Union

import numpy as np
from matplotlib.patches import Patch

from fegran.base.atomic import save_figure

#: the paper's showcase area fraction (vertical line in its Fig. 1)
F_PAPER = 0.0378
#: the paper's Delta_c at F_PAPER for L = 1.25e4 (its text; drawn for comparison, never fitted)
PAPER_DELTA_C = 1.28

_CRS_LABEL = {"grossman": "Grossman et al. CRs", "jr": "Jenkins-Richman CRs"}

PathLike = Union[str, os.PathLike]


def crs_label(name: str) -> str:
    """``"grossman"`` -> ``"Grossman et al. CRs"`` (the name itself for unknown sets)."""
    return _CRS_LABEL.get(str(name), f"{name} CRs")


def _title(ax_or_fig, text: str, width: int = 78, fontsize: float = 9) -> None:
    """A title wrapped to ``width`` characters per line (never cut off at the figure edge)."""
    # keep "L = 12500", "B > 0" on one line: no-break spaces around relations
    lines = [re.sub(r" ([=<>]) ", "\u00a0\\1\u00a0", line) for line in text.splitlines()]
    wrapped = "\n".join(textwrap.fill(line, width) for line in lines)
    if hasattr(ax_or_fig, "set_title"):
        ax_or_fig.set_title(wrapped, fontsize=fontsize)
    else:
        ax_or_fig.suptitle(wrapped, fontsize=fontsize)


def new_figure(nrows: int = 1, ncols: int = 1, **kw):
    """``(figure, axes)`` like ``pyplot.subplots``, but a plain :class:`matplotlib.figure.Figure` on its own
    Agg canvas: no pyplot, so no backend is chosen for the process and no global figure list keeps it alive.

    ``figsize`` and ``dpi`` go to the figure, everything else to ``Figure.subplots``.  Every fegran figure
    is made here.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**{k: kw.pop(k) for k in ("figsize", "dpi") if k in kw})
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kw)


def _savefig_atomic(fig, path: PathLike, dpi: int = 150) -> str:
    """Write the PNG atomically (:func:`fegran.base.atomic.save_figure`)."""
    return str(save_figure(fig, os.path.abspath(os.fspath(path)), dpi=dpi))


# --------------------------------------------------------------------------- Fig. 1, left
def marginal_curve_png(curve, path: PathLike, f_mark: Optional[float] = F_PAPER,
                       L_paper: Optional[float] = None, paper_delta_c: Optional[float] = PAPER_DELTA_C,
                       dpi: int = 150) -> Path:
    """``Delta_c(f) = pi/k_c(f)`` on the instability interval (the left curve of the paper's Fig. 1).

    ``curve`` is a :class:`fegran.strip.stability.MarginalCurve`.  The region above
    the curve (boxes with ``Delta > Delta_c``, where the strip state is
    unstable) is shaded.  The ends ``f1, f2`` (where ``k_c = 0`` and
    ``Delta_c`` diverges) are dashed lines, ``f_mark`` (default the paper's
    f = 0.0378) a dash-dot line.  ``Delta_c`` spans decades near ``f1``,
    hence the logarithmic axis.  ``L_paper``: the paper's L of the same
    physical box, shown in the title when the CR set rescales it.
    ``paper_delta_c``: the paper's reported value at ``f_mark`` (open
    diamond, for comparison only; see the fidelity gap in ``docs/model.md``),
    ``None`` to omit.
    """
    path = Path(path)
    fig, ax = new_figure(figsize=(6.4, 4.6))
    name = getattr(curve.crs, "name", str(curve.crs))
    if len(curve.f):
        f = np.asarray(curve.f, dtype=float)
        dc = np.asarray(curve.delta_c, dtype=float)
        top = 10.0 ** math.ceil(math.log10(np.nanmax(dc)) + 0.3)
        ax.fill_between(f, dc, top, color="C3", alpha=0.07, lw=0,
                        label=r"strip unstable ($\Delta > \Delta_c$)")
        ax.semilogy(f, dc, "-o", ms=2.5, lw=1.2, color="C0", label=r"$\Delta_c(f)=\pi/k_c(f)$ (F130-F150)")
        for fe, lab, dx, ha in ((curve.f1, r"$f_1$", 3, "left"), (curve.f2, r"$f_2$", -3, "right")):
            ax.axvline(fe, color="0.5", ls="--", lw=0.8)
            ax.annotate(f"{lab} = {fe:.4g}", (fe, 0.0), xycoords=("data", "axes fraction"),
                        xytext=(dx, 4), textcoords="offset points", fontsize=8, color="0.3", ha=ha)
        ax.set_ylim(top=top)
    else:
        ax.text(0.5, 0.5, "strip state stable for all f", transform=ax.transAxes, ha="center")
    if f_mark is not None:
        lab = f"paper's $f$ = {f_mark:g}" if math.isclose(f_mark, F_PAPER) else f"$f$ = {f_mark:g}"
        ax.axvline(f_mark, color="C3", ls="-.", lw=1.0, label=lab)
        if len(curve.f) and curve.f1 < f_mark < curve.f2:
            dcm = float(np.interp(f_mark, curve.f, curve.delta_c))
            ax.plot([f_mark], [dcm], "s", color="C3", ms=4, label=rf"fegran: $\Delta_c$ = {dcm:.3g}")
    if paper_delta_c is not None and f_mark is not None:
        ax.plot([f_mark], [paper_delta_c], "D", mfc="none", color="k", ms=5,
                label=rf"paper: $\Delta_c \simeq$ {paper_delta_c:g} at $f$ = {f_mark:g}")
    ax.set_xlabel(r"area fraction $f$ (F60; relative to hexagonal close packing)")
    ax.set_ylabel(r"critical aspect ratio $\Delta_c = \pi / k_c$  ($L_y/L_x$)")
    Ltxt = f"L = {curve.L:.6g}"
    if L_paper is not None and not math.isclose(L_paper, curve.L):
        Ltxt += f" (paper's L = {L_paper:.6g}, same physical box)"
    _title(ax, f"Marginal stability of the strip state (F130-F150)\n{Ltxt}, {crs_label(name)}; "
               "scaled, dimensionless units")
    ax.legend(fontsize=7.5, loc="upper center", framealpha=0.9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _savefig_atomic(fig, path, dpi=dpi)
    return path


# --------------------------------------------------------------------------- Fig. 1
def plot_wnl_curve(curve, path: PathLike, f_mark: float = F_PAPER,
                   f_star: Optional[Sequence[float]] = None, title: Optional[str] = None,
                   delta_star: float = PAPER_DELTA_C) -> str:
    """The paper's Fig. 1: ``Delta_c(f)`` (top, log axis) and ``B(f)`` (bottom) on a shared f axis.

    ``curve``: a :class:`fegran.wnl.coefficients.WNLCurve` or its ``as_dict()``.  Shades
    the supercritical intervals (``B > 0``, green), marks the zeros of B (red
    dots: sub/supercritical boundaries), the matched ``f*``
    (``Delta_c = delta_star``) if given, and ``f = f_mark`` by a dash-dot
    line.  The B axis is symmetric-logarithmic (linear for ``|B| < 1``):
    B spans five decades toward ``f1, f2``.  ``title`` replaces the default
    (parameters and legend of the shading); it is wrapped, never cut off.
    Returns the absolute PNG path.
    """
    d = curve if isinstance(curve, dict) else curve.as_dict()
    f = np.asarray(d["f"], dtype=float)
    B = np.asarray(d["B"], dtype=float)
    dc = np.asarray(d["delta_c"], dtype=float)
    fig, (a1, a2) = new_figure(2, 1, sharex=True, figsize=(6.4, 6.6))
    a1.semilogy(f, dc, "k-", lw=1.5, label=r"$\Delta_c(f)$")
    a1.set_ylabel(r"critical aspect ratio $\Delta_c = \pi/k_c$")
    a2.plot(f, B, "b-", lw=1.5, label=r"$B(f)$")
    a2.set_yscale("symlog", linthresh=1.0)
    a2.axhline(0.0, color="0.5", lw=0.8)
    a2.set_ylabel(r"$B = C f^2/(2 k_c^2 f_1^2)$ (MT420)" + "\n(symlog: linear for |B| < 1)")
    a2.set_xlabel(r"area fraction $f$ (F60)")
    for lo, hi in d.get("supercritical", []):
        for ax in (a1, a2):
            ax.axvspan(lo, hi, color="tab:green", alpha=0.12, lw=0)
    zeros = list(d.get("zeros", []))
    if zeros:
        a2.plot(zeros, [0.0] * len(zeros), "ro", ms=5,
                label="B = 0: " + ", ".join(f"f = {z:.4g}" for z in zeros))
    for i, fs in enumerate(f_star or []):
        for ax in (a1, a2):
            ax.axvline(fs, color="tab:orange", ls=":", lw=1.2,
                       label=(r"matched $f^*$: $\Delta_c(f^*) = %g$" % delta_star) if (ax is a1 and i == 0) else None)
    if f_star:
        a1.axhline(delta_star, color="tab:orange", ls=":", lw=0.8)
    lo, hi = d["instability_interval"]
    xmin = min(float(np.nanmin(f)), lo if math.isfinite(lo) else np.inf)
    xmax = max(float(np.nanmax(f)), hi if math.isfinite(hi) else -np.inf, f_mark * 1.01)
    fm_label = f"paper's f = {f_mark:g}" if math.isclose(f_mark, F_PAPER) else f"f = {f_mark:g}"
    for ax in (a1, a2):
        ax.axvline(f_mark, color="k", ls="-.", lw=1.0, label=(fm_label if ax is a1 else None))
        ax.set_xlim(xmin - 0.01 * (xmax - xmin), xmax + 0.01 * (xmax - xmin))
        ax.grid(alpha=0.3)
    handles, labels = a1.get_legend_handles_labels()
    if d.get("supercritical"):
        handles.append(Patch(color="tab:green", alpha=0.25))
        labels.append("supercritical (B > 0)")
    a1.legend(handles, labels, loc="upper center", fontsize=7.5, framealpha=0.9)
    a2.legend(loc="lower left", fontsize=7.5, framealpha=0.9)
    crs = d.get("crs", "")
    default = (f"Fig. 1: marginal curve and bifurcation parameter, L = {d['L']:.6g}, {crs_label(crs)}; "
               "scaled, dimensionless units")
    _title(a1, title or default)
    fig.tight_layout()
    out = _savefig_atomic(fig, path)
    return out


# --------------------------------------------------------------------------- Fig. 3
def plot_bifurcation_curve(delta_c: float, yc_coefficient: float, path: PathLike,
                           delta: Optional[Iterable[float]] = None, yc: Optional[Iterable[float]] = None,
                           label: str = "computed branch", title: Optional[str] = None,
                           series: Optional[Sequence[tuple]] = None,
                           delta_bif: Optional[float] = None, L: Optional[float] = None,
                           f: Optional[float] = None, crs: Optional[str] = None) -> str:
    """The paper's Fig. 3: MT420 ``|Y_c| = 2/(pi^2 B^(1/2)) (Delta/Delta_c - 1)^(1/2)`` (line) with points.

    ``yc_coefficient`` is ``2/(pi^2 B^(1/2))`` (:attr:`fegran.wnl.coefficients.WNLResult.yc_coefficient`).
    ``delta, yc`` (open squares, ``label``, as the paper's simulations) and
    ``series`` (a list of ``(delta, yc, label)`` or ``(delta, yc, label,
    stable)``, other markers) are computed points; ``|Y_c|`` is drawn (the
    two mirror branches of the pitchfork coincide).  ``stable``: one
    bool/None per point; stable points are filled, unstable (or unknown)
    ones open.  ``delta_bif``: the discrete pitchfork of a 2D continuation
    (star on the axis), compared with the 1D ``Delta_c`` (dotted line).
    ``L, f, crs`` build the default title.  Returns the absolute PNG path.
    """
    fig, ax = new_figure(figsize=(6.0, 4.4))
    sets = []
    if delta is not None:
        sets.append((delta, yc, label, None))
    for item in series or []:
        sets.append(tuple(item) + (None,) * (4 - len(item)))
    dmax = delta_c * 1.1
    markers = ["s", "^", "o", "v", "D"]
    with_stability = False
    for i, (dd, yy, lab, stable) in enumerate(sets):
        dd = np.asarray(list(dd), dtype=float)
        yy = np.abs(np.asarray(list(yy), dtype=float))
        if dd.size:
            dmax = max(dmax, float(np.max(dd)))
        mk, col = markers[i % len(markers)], f"C{i}"
        if stable is None:
            ax.plot(dd, yy, mk, mfc="none", ms=5, color=col, label=lab, clip_on=False)
            continue
        with_stability = True
        st = np.array([bool(v) if v is not None else False for v in stable])
        ax.plot(dd, yy, "-", color=col, lw=0.6, alpha=0.6)
        ax.plot(dd[st], yy[st], mk, ms=5, color=col, label=lab, clip_on=False)
        ax.plot(dd[~st], yy[~st], mk, mfc="white", ms=5, color=col, label=None if np.any(st) else lab,
                clip_on=False)
    dd = np.linspace(delta_c, dmax, 300)
    B = (2.0 / (math.pi**2 * yc_coefficient)) ** 2
    ymax = max([float(yc_coefficient * np.sqrt(dmax / delta_c - 1.0))]
               + [float(np.max(np.abs(np.asarray(list(s_[1]), dtype=float)))) for s_ in sets if len(list(s_[1]))])
    ax.plot(dd, yc_coefficient * np.sqrt(dd / delta_c - 1.0), "k-", lw=1.3,
            label=rf"MT420: $|Y_c| = {yc_coefficient:.3g}\,(\Delta/\Delta_c - 1)^{{1/2}}$, $B$ = {B:.3g}")
    ax.axvline(delta_c, color="k", ls=":", lw=0.8, label=rf"1D $\Delta_c = \pi/k_c$ = {delta_c:.4g}")
    if delta_bif is not None:
        ax.plot([delta_bif], [0.0], "k*", ms=9, clip_on=False,
                label=rf"2D pitchfork $\Delta_{{bif}}$ = {delta_bif:.4g}")
    ax.set_xlabel(r"aspect ratio $\Delta = L_y/L_x$")
    ax.set_ylabel(r"$|Y_c|$, lateral centre of mass (cmass), units of $L_y$")
    # headroom: the legend (upper left) sits above every curve and point, never on them
    ax.set_ylim(0.0, 1.75 * ymax)
    if with_stability:
        ax.plot([], [], "o", color="0.4", ms=5, label="filled: linearly stable")
        ax.plot([], [], "o", color="0.4", mfc="white", ms=5, label="open: unstable")
    ax.legend(fontsize=7.5, loc="upper left", framealpha=0.9)
    ax.grid(alpha=0.3)
    if title is None:
        parts = [p for p in (None if L is None else f"L = {L:.6g}", None if f is None else f"f = {f:g}",
                             None if crs is None else crs_label(crs)) if p]
        title = r"Fig. 3: bifurcation curve $Y_c(\Delta)$" + (" at " + ", ".join(parts) if parts else "")
    _title(ax, title)
    fig.tight_layout()
    out = _savefig_atomic(fig, path)
    return out


__all__ = ["F_PAPER", "PAPER_DELTA_C", "crs_label", "marginal_curve_png", "plot_wnl_curve",
           "plot_bifurcation_curve"]
