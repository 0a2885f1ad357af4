"""Figures of the linear dynamics: the dispersion relation sigma(k) and critical slowing down."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

import numpy as np

from fegran.figures.base import _savefig_atomic, _title, crs_label, new_figure

PathLike = Union[str, Path]


def dispersion_png(res: dict, path: PathLike, dpi: int = 150) -> Path:
    """``sigma(k)`` (leading real rate; its imaginary part dashed where nonzero), ``k_c``, ``k_max``
    and, when present, the admissible modes ``m pi/Delta`` (``res``: the ``fegran dispersion`` JSON)."""
    path = Path(path)
    fig, ax = new_figure(figsize=(6.8, 4.6))
    fig.subplots_adjust(left=0.16)
    k, s, si = (np.asarray(res[x], dtype=float) for x in ("k", "sigma", "sigma_imag"))
    # k = 0 is its own sector (fixed mass: the branch that tends to 0 as k -> 0 is the mass mode
    # there, left out), so it is a point, not the end of the curve
    pos = k > 0
    ax.plot(k[pos], s[pos], "-", color="C0", lw=1.4, label=r"Re $\sigma(k)$ (leading), $k > 0$")
    if np.any(np.abs(si[pos]) > 0):
        ax.plot(k[pos], si[pos], "--", color="C0", lw=0.8, label=r"Im $\sigma(k)$")
    if np.any(~pos):
        ax.annotate(rf"$k = 0$ (fixed mass): $\sigma$ = {s[~pos][0]:.3g}", (0.60, 0.72), xycoords="axes fraction",
                    fontsize=7, color="C0")
    if np.any(pos):
        lo, hi = float(np.min(s[pos])), float(np.max(s[pos]))
        pad = 0.08 * (hi - lo if hi > lo else abs(hi) + 1e-30)
        ax.set_ylim(lo - pad, hi + pad)
    ax.axhline(0.0, color="0.5", lw=0.7)
    if res.get("k_c"):
        ax.axvline(res["k_c"], color="C3", ls="--", lw=0.9, label=rf"$k_c$ = {res['k_c']:.6g}")
        ax.plot([res["k_max"]], [res["sigma_max"]], "o", color="C1", ms=5,
                label=rf"$k_{{max}}$ = {res['k_max']:.4g}, $\sigma_{{max}}$ = {res['sigma_max']:.4g}")
    if res.get("modes"):
        km = [m["k"] for m in res["modes"]]
        sm = [m["sigma"] for m in res["modes"]]
        ax.plot(km, sm, "s", mfc="none", color="k", ms=5, label=rf"modes $m\pi/\Delta$, $\Delta$ = {res['delta']:g}")
        fm = res["fastest_mode"]
        ax.plot([fm["k"]], [fm["sigma"]], "s", color="k", ms=5, label=f"fastest: m = {fm['m']}")
    ax.set_xlabel(r"$k$ (lateral wavenumber, units $1/L_x$)")
    ax.set_ylabel(r"$\sigma$ (units $1/t_0$)")
    ax.legend(fontsize=7, loc="best")
    _title(ax, f"dispersion relation of the strip, {crs_label(res['crs'])}, L = {res['L']:g}, f = {res['f']:g}, "
               f"D = {res['D']:g} ({res['cells']} P1 cells)")
    return Path(_savefig_atomic(fig, path, dpi))


def sigma_D_png(D: Sequence[float], sigma: Sequence[float], slope: float, quasistatic: Sequence[dict],
                quasistatic_limit: float, path: PathLike, title: str, dpi: int = 150) -> Path:
    """``sigma(D)`` at one k on log axes, with its two limits: ``slope D`` (small D: the pressure
    follows the density) and the quasi-static rate (D -> inf) of the 2D strip's pencil."""
    path = Path(path)
    fig, ax = new_figure(figsize=(6.4, 4.4))
    D = np.asarray(D, dtype=float)
    s = np.asarray(sigma, dtype=float)
    ax.loglog(D, s, "o-", color="C0", ms=4, lw=1.3, label=r"dispersion relation $\sigma(D)$")
    ax.loglog(D, slope * D, ":", color="C3", lw=1.0, label=rf"$\sigma/D \to$ {slope:.4g} ($D \to 0$)")
    ax.axhline(quasistatic_limit, color="C2", ls="--", lw=1.0,
               label=rf"quasi-static rate (2D strip, Richardson) = {quasistatic_limit:.5g}")
    for q in quasistatic:
        ax.plot([D[-1]], [q["rate"]], "s", mfc="none", color="C2", ms=5)
    ax.set_ylim(0.3 * float(np.min(s)), 3.0 * max(float(np.max(s)), quasistatic_limit))
    ax.set_xlabel(r"mobility $D$")
    ax.set_ylabel(r"$\sigma$ (units $1/t_0$)")
    ax.legend(fontsize=7, loc="lower right")
    _title(ax, title)
    return Path(_savefig_atomic(fig, path, dpi))


def slowing_down_png(eps_curve: Sequence[float], sigma_curve: Sequence[float], runs: Sequence[dict],
                     c_lin: float, path: PathLike, title: str, dpi: int = 150) -> Path:
    """Critical slowing down: ``sigma(eps)`` of mode m = 1 from the dispersion relation (line) and
    from evolve runs (points), with the linear law ``c eps``; right panel the relaxation (or growth)
    time ``1/|sigma|`` on log axes against ``|eps|``."""
    path = Path(path)
    fig, (a1, a2) = new_figure(1, 2, figsize=(10.0, 4.2))
    e = np.asarray(eps_curve, dtype=float)
    s = np.asarray(sigma_curve, dtype=float)
    a1.plot(e, s, "-", color="C0", lw=1.3, label=r"dispersion relation $\sigma(\pi/\Delta)$")
    a1.plot(e, c_lin * e, ":", color="C3", lw=1.0, label=rf"$c\,\epsilon$, $c$ = {c_lin:.4g}")
    if runs:
        a1.plot([r["eps"] for r in runs], [r["sigma_fit"] for r in runs], "o", mfc="none", color="k", ms=6,
                label="evolve runs (fitted rate)")
    a1.axhline(0.0, color="0.5", lw=0.6)
    a1.axvline(0.0, color="0.5", lw=0.6)
    a1.set_xlabel(r"$\epsilon = \Delta/\Delta_c - 1$")
    a1.set_ylabel(r"$\sigma$ of the mode $m = 1$")
    a1.legend(fontsize=7)
    pos, neg = e > 0, e < 0
    for sel, lab, col in ((pos, r"$\epsilon > 0$ (growth)", "C1"), (neg, r"$\epsilon < 0$ (relaxation)", "C2")):
        if np.any(sel):
            a2.loglog(np.abs(e[sel]), 1.0 / np.abs(s[sel]), "-", color=col, lw=1.2, label=lab)
    if runs:
        er = np.array([r["eps"] for r in runs])
        sr = np.array([r["sigma_fit"] for r in runs])
        a2.loglog(np.abs(er), 1.0 / np.abs(sr), "o", mfc="none", color="k", ms=6, label="evolve runs")
    ee = np.abs(e[e != 0])
    if ee.size:
        a2.loglog(ee, 1.0 / (c_lin * ee), ":", color="C3", lw=1.0, label=r"$1/(c|\epsilon|)$")
    a2.set_xlabel(r"$|\epsilon|$")
    a2.set_ylabel(r"$1/|\sigma|$ (units $t_0$)")
    a2.legend(fontsize=7)
    _title(fig, title)
    return Path(_savefig_atomic(fig, path, dpi))


def tau_scan_png(scan: dict, path: PathLike, dpi: int = 150) -> Path:
    """``sigma_max`` and ``k_max`` of the inertial model against the friction time ``tau`` (log axis), the
    friction model's values as the ``tau -> 0`` reference lines; with modes (``scan["delta"]``) a third
    panel: the rate of each admissible mode ``m pi/Delta`` against ``tau`` (``scan``: :func:`fegran.evolve.dispersion.tau_scan`)."""
    path = Path(path)
    rows, fr = scan["rows"], scan["friction"]
    has_modes = bool(scan.get("delta")) and "modes" in fr
    fig, axes = new_figure(1, 3 if has_modes else 2, figsize=(13.5 if has_modes else 9.5, 4.2))
    fig.subplots_adjust(wspace=0.38, left=0.07, right=0.98)
    tau = np.array([r["tau"] for r in rows], dtype=float)
    o = np.argsort(tau)
    for ax, key, lab in ((axes[0], "sigma_max", r"$\sigma_{max}$ (units $1/t_0$)"), (axes[1], "k_max", r"$k_{max}$")):
        v = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
        ax.semilogx(tau[o], v[o], "o-", color="C0", ms=5, lw=1.3, label=f"inertial model ({scan['cells']} P1 cells)")
        if fr[key] is not None:
            ax.axhline(fr[key], color="C3", ls="--", lw=1.0, label=rf"friction model ($\tau \to 0$): {fr[key]:.5g}")
        if key == "k_max" and fr[key]:
            # k_max barely moves: a +-2 % window around the friction value shows it as it is
            ax.set_ylim(0.98 * fr[key], 1.02 * fr[key])
            ax.ticklabel_format(axis="y", useOffset=False)
            dev = np.nanmax(np.abs(v / fr[key] - 1.0))
            ax.annotate(rf"max $|k_{{max}}/k_{{max}}^{{friction}} - 1|$ = {dev:.1e}", (0.04, 0.08),
                        xycoords="axes fraction", fontsize=7)
        ax.set_xlabel(r"friction time $\tau$ (units $t_0$)")
        ax.set_ylabel(lab)
        ax.legend(fontsize=7, loc="best")
    if has_modes:
        ax = axes[2]
        ms = [x["m"] for x in fr["modes"]]
        for i, m in enumerate(ms):
            sv = np.array([r["modes"][i]["sigma"] for r in rows], dtype=float)[o]
            cplx = np.array([r["modes"][i]["sigma_imag"] != 0.0 for r in rows])[o]
            ax.semilogx(tau[o], sv, "-", color=f"C{i % 10}", lw=1.0, label=f"m = {m}")
            ax.semilogx(tau[o][~cplx], sv[~cplx], "o", color=f"C{i % 10}", ms=4)
            # a complex leading pair (a weakly damped sound mode above the lateral branch): open marker
            ax.semilogx(tau[o][cplx], sv[cplx], "o", mfc="none", color=f"C{i % 10}", ms=6)
            ax.axhline(fr["modes"][i]["sigma"], color=f"C{i % 10}", ls=":", lw=0.7)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_xlabel(r"friction time $\tau$ (units $t_0$)")
        ax.set_ylabel(rf"Re $\sigma(m\pi/\Delta)$, $\Delta$ = {scan['delta']:g}")
        ax.set_title("dotted: friction model; open: complex leading pair", fontsize=7)
        ax.legend(fontsize=6, loc="lower left", ncol=2)
    _title(fig, f"inertia and the lateral instability: {crs_label(scan['crs'])}, L = {scan['L']:g}, f = {scan['f']:g}, "
                f"D = {scan['D']:g}; friction model dashed")
    return Path(_savefig_atomic(fig, path, dpi))


__all__ = ["dispersion_png", "sigma_D_png", "slowing_down_png", "tau_scan_png"]
