"""Stage ``dynamics``: the strip's dispersion relation and critical slowing down (docs/dispersion.md).

At fegran's Grossman point (``L = 12500``, ``f = 0.030``; at the paper's f the strip is stable with
these CRs, see the report's known gap): ``sigma(k)`` and its zero ``k_c`` against shooting, ``sigma(D)``
and its quasi-static limit, fitted rates of evolve runs started on one mode, critical slowing down; the
inertial model's part is :mod:`fegran.reproduce.inertial_dispersion`.  :func:`report_lines` is the
stage's section of ``report.md``.
"""
from __future__ import annotations

import math
import time
from typing import List

import numpy as np

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.inertial_dispersion import report_lines as inertial_report_lines
from fegran.reproduce.inertial_dispersion import stage_part as inertial_stage_part
from fegran.reproduce.paper import F_STUDY, L_PAPER

#: ``dyn_*``: the friction model's part; ``dyn_in_*``: the inertial model's (cells, taus, 2D run meshes)
SETTINGS = {
    "quick": {"dyn_cells": (200, 400), "dyn_nx": 16, "dyn_eps": (-0.3, -0.15, 0.15, 0.3), "dyn_sd_ny": 24,
              "dyn_qs_n": (16, 32),
              "dyn_in_cells": 30, "dyn_in_taus": (1.0, 1e3, 1e4), "dyn_in_runs": ((16, 12),)},
    "full": {"dyn_cells": (400, 800), "dyn_nx": 24, "dyn_eps": (-0.4, -0.2, -0.1, 0.1, 0.2, 0.4), "dyn_sd_ny": 48,
             "dyn_qs_n": (24, 48),
             "dyn_in_cells": 200, "dyn_in_taus": (0.01, 0.1, 1.0, 10.0, 100.0, 1e3, 3e3, 1e4),
             "dyn_in_runs": ((16, 12), (24, 18))},
}

#: the mode runs of section 1: (f, Delta, m, ny); y-cells chosen so that the 2D run's y-error
#: stays below 1 % (it is measured in docs/dispersion.md)
MODE_RUNS = [(0.030, 2.0, 1, 12), (0.030, 1.0, 2, 32), (0.020, 4.0, 1, 24), (0.020, 1.0, 1, 8)]


def stage_dynamics(ctx: Context) -> dict:
    from fegran.evolve import EvolveConfig
    from fegran.evolve.dispersion import Dispersion
    from fegran.evolve.growth import mode_growth
    from fegran.figures.dispersion import dispersion_png, sigma_D_png, slowing_down_png
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import spectrum
    from fegran.strip.stability import sigma_min

    s = ctx.settings
    out: dict = {"L": L_PAPER, "f": F_STUDY, "crs": "grossman"}
    # -- k_c: dispersion zero crossing vs shooting ---------------------------------------------
    t0 = time.perf_counter()
    k_shoot = math.sqrt(-sigma_min(L_PAPER, F_STUDY, method="shooting"))
    kcs, kmax = [], []
    for n in s["dyn_cells"]:
        dn = Dispersion(L_PAPER, F_STUDY, cells=int(n))
        kcs.append(dn.k_c())
        kmax.append(dn.k_max())
    rich = (4.0 * kcs[1] - kcs[0]) / 3.0
    k_D100 = Dispersion(L_PAPER, F_STUDY, cells=int(s["dyn_cells"][0]), D=100.0).k_c()
    out["k_c"] = {"shooting": k_shoot, "cells": list(s["dyn_cells"]), "dispersion": kcs, "richardson": rich,
                  "rel_err": [k / k_shoot - 1.0 for k in kcs], "rel_err_richardson": rich / k_shoot - 1.0,
                  "order": math.log2(abs(kcs[0] / k_shoot - 1.0) / abs(kcs[1] / k_shoot - 1.0)),
                  "D100": k_D100, "D100_vs_D1": k_D100 / kcs[0] - 1.0, "seconds": time.perf_counter() - t0,
                  "k_max": [x[0] for x in kmax], "sigma_max": [x[1] for x in kmax]}
    # -- the curve and the admissible modes --------------------------------------------------
    d = Dispersion(L_PAPER, F_STUDY, cells=int(s["dyn_cells"][0]))
    kc = kcs[0]
    ks = np.linspace(0.0, 1.5 * kc, 46)
    cv = d.curve(ks)
    k_m, s_m = d.k_max()
    res = {"L": L_PAPER, "f": F_STUDY, "crs": "grossman", "D": 1.0, "cells": int(s["dyn_cells"][0]),
           "k": cv["k"].tolist(), "sigma": cv["sigma"].tolist(), "sigma_imag": cv["sigma_imag"].tolist(),
           "k_c": kc, "k_max": k_m, "sigma_max": s_m}
    md5 = d.modes(5.0)
    res.update({"delta": 5.0, "modes": md5["modes"], "fastest_mode": md5["fastest_mode"]})
    out["curve"] = {k: res[k] for k in ("k", "sigma", "sigma_imag", "k_c", "k_max", "sigma_max")}
    out["curve"]["sigma_k0"] = cv["sigma"][0]
    out["curve"]["max_imag"] = float(np.max(np.abs(cv["sigma_imag"])))
    out["fastest"] = {}
    for delta in (3.0, 5.0, 8.0):
        fm = d.modes(delta)["fastest_mode"]
        # cos(m pi y/Delta) has m/2 wavelengths in the box: m/2 dense clusters (m odd: one of
        # them split between a wall and the middle); Delta k_max/(2 pi) is the same count for
        # the fastest k of the continuum of k
        out["fastest"][f"{delta:g}"] = {"m": fm["m"], "k": fm["k"], "sigma": fm["sigma"],
                                        "wavelengths": fm["m"] / 2.0, "delta_k_max_over_2pi": delta * k_m / (2 * math.pi),
                                        "delta_over_delta_c": delta * kc / math.pi}
    out["png_dispersion"] = str(dispersion_png(res, ctx.fig("dispersion_grossman_f0.030.png")))
    # -- sigma(D) and the quasi-static limit -----------------------------------------------------
    Ds = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e8]
    cD = int(s["dyn_cells"][0])
    sD = [Dispersion(L_PAPER, F_STUDY, cells=cD, D=D).sigma(math.pi).real for D in Ds]
    qs = []
    for n in s["dyn_qs_n"]:
        t1 = time.perf_counter()
        p = SteadyProblem(L_PAPER, F_STUDY, 1.0, nx=int(n), ny=int(n))
        p.initial_guess()
        SteadySolver(p).solve()
        sp = spectrum(p)
        qs.append({"n": int(n), "rate": -float(sp.sigma[0].real), "seconds": time.perf_counter() - t1})
    qs_rich = (4.0 * qs[1]["rate"] - qs[0]["rate"]) / 3.0
    out["sigma_D"] = {"k": math.pi, "delta": 1.0, "cells": cD, "D": Ds, "sigma": sD,
                      "sigma_over_D_small": sD[0] / Ds[0], "sigma_inf": sD[-1], "quasistatic": qs,
                      "quasistatic_richardson": qs_rich, "inf_vs_quasistatic": sD[-1] / qs_rich - 1.0,
                      # sigma(D) = sigma_inf D/(D + D_*) <=> 1/sigma = 1/(c D) + 1/sigma_inf: the density
                      # rate c D and the quasi-static rate in series; D_* from each point, against sigma_inf/c
                      "D_star": [D * (sD[-1] / x - 1.0) for D, x in zip(Ds[:-1], sD[:-1])],
                      "D_star_from_limits": sD[-1] / (sD[0] / Ds[0])}
    out["sigma_D"]["png"] = str(sigma_D_png(Ds, sD, sD[0] / Ds[0], qs, qs_rich, ctx.fig("sigma_D_grossman_f0.030.png"),
                                            f"growth rate of k = pi against the mobility D, Grossman, L = {L_PAPER:g}, "
                                            f"f = {F_STUDY} ({cD} P1 cells)"))
    # -- evolve runs started on one mode -----------------------------------------------------------
    nx = int(s["dyn_nx"])
    runs = []
    for f, delta, m, ny in MODE_RUNS:
        cfg = EvolveConfig(L=L_PAPER, f=f, delta=delta, nx=nx, ny=ny, init_mode=m, init_amplitude=1e-3)
        r = mode_growth(cfg, growth=1.0, dt_factor=0.01)
        runs.append({k: r[k] for k in ("f", "delta", "m", "k", "sigma", "sigma_fit", "rel_diff", "nx", "ny", "dt",
                                       "steps", "wall_time")})
    out["mode_runs"] = runs
    # -- critical slowing down ---------------------------------------------------------------------
    delta_c = math.pi / kc
    eps = np.linspace(-0.5, 1.0, 61)
    sig = [d.sigma(kc / (1.0 + e)).real if abs(e) > 1e-12 else 0.0 for e in eps]
    h = 1e-4
    c_lin = (d.sigma(kc / (1.0 + h)).real - d.sigma(kc / (1.0 - h)).real) / (2 * h)
    # the 1D rate on the run's x-mesh: the runs' own threshold is that of their mesh
    d_run = Dispersion(L_PAPER, F_STUDY, cells=nx)
    kc_run = d_run.k_c()
    sd_runs = []
    ny_sd = int(s["dyn_sd_ny"])
    for e in s["dyn_eps"]:
        delta = (1.0 + e) * delta_c
        cfg = EvolveConfig(L=L_PAPER, f=F_STUDY, delta=delta, nx=nx, ny=ny_sd, init_mode=1, init_amplitude=1e-3)
        r = mode_growth(cfg, growth=1.0, dt_factor=0.01)
        sd_runs.append({"eps": e, "delta": delta, "sigma_fit": r["sigma_fit"], "sigma_run_mesh": r["sigma"],
                        "sigma_converged": d.sigma(kc / (1.0 + e)).real, "rel_diff": r["rel_diff"],
                        "eps_run_mesh": delta * kc_run / math.pi - 1.0, "nx": nx, "ny": ny_sd,
                        "wall_time": r["wall_time"]})
    # the scaling law read off the curve: sigma = c eps (1 + b eps + ...); tau = 1/|sigma| ~ 1/(c |eps|)
    e1 = 0.025
    s_p, s_m = d.sigma(kc / (1.0 + e1)).real, d.sigma(kc / (1.0 - e1)).real
    b = (s_p + s_m) / (2.0 * e1 ** 2) / c_lin
    out["slowing_down"] = {"delta_c": delta_c, "eps": eps.tolist(), "sigma": sig, "c": c_lin, "b": b,
                           "ratio_at_pm_0.025": [s_m / (-c_lin * e1), s_p / (c_lin * e1)],
                           "runs": sd_runs, "delta_c_run_mesh": math.pi / kc_run,
                           "png": str(slowing_down_png(eps, sig, sd_runs, c_lin, ctx.fig("slowing_down_grossman_f0.030.png"),
                                                       f"critical slowing down of the mode m = 1, Grossman, L = {L_PAPER:g}, "
                                                       f"f = {F_STUDY}: Delta_c = {delta_c:.5g}, c = {c_lin:.4g}"))}
    out["inertial"] = inertial_stage_part(ctx, L_PAPER, F_STUDY)
    return out


def res_cells(dy: dict) -> int:
    return int(dy["k_c"]["cells"][0])


def report_lines(r: dict) -> List[str]:
    """The section of ``report.md`` for the dynamics stage (empty when the stage has not run)."""
    dy = r.get("dynamics")
    if not dy:
        return []
    kc, cv, sd, sdn = dy["k_c"], dy["curve"], dy["sigma_D"], dy["slowing_down"]
    L = ["", f"## Linear dynamics of the strip (Grossman, L = {dy['L']:g}, f = {dy['f']})", "",
         "| quantity | side A (method, resolution) | side B (method, resolution) | agreement |", "|---|---|---|---|"]
    L.append(f"| k_c | dispersion zero, {kc['cells'][0]} / {kc['cells'][1]} P1 cells: {kc['dispersion'][0]:.10g} / "
             f"{kc['dispersion'][1]:.10g} (order {kc['order']:.2f}); Richardson {kc['richardson']:.10g} | "
             f"shooting (F130)-(F150): {kc['shooting']:.10g} | rel. {kc['rel_err'][1]:.2e}; Richardson "
             f"{kc['rel_err_richardson']:.1e} |")
    L.append(f"| k_max, sigma_max | {kc['cells'][0]} P1 cells: {kc['k_max'][0]:.6g}, {kc['sigma_max'][0]:.6g} | "
             f"{kc['cells'][1]} P1 cells: {kc['k_max'][1]:.6g}, {kc['sigma_max'][1]:.6g} | rel. "
             f"{kc['k_max'][1] / kc['k_max'][0] - 1:.1e}, {kc['sigma_max'][1] / kc['sigma_max'][0] - 1:.1e} |")
    L.append(f"| k_c independent of D | D = 1, {kc['cells'][0]} cells | D = 100, same mesh: {kc['D100']:.12g} | "
             f"rel. {kc['D100_vs_D1']:.1e} |")
    L.append(f"| sigma at k = 0 (fixed mass) | {cv['sigma_k0']:.4g} (no unstable mode) | – | – |")
    L.append(f"| sigma(D -> inf) at k = pi | dispersion, D = 1e8, {sd['cells']} cells: {sd['sigma_inf']:.6g} | "
             f"quasi-static 2D strip (Delta = 1), {', '.join(str(q['n']) + '^2' for q in sd['quasistatic'])} P1: "
             f"{', '.join(format(q['rate'], '.6g') for q in sd['quasistatic'])}; Richardson "
             f"{sd['quasistatic_richardson']:.6g} | rel. {sd['inf_vs_quasistatic']:.1e} |")
    dst = [x for x in sd["D_star"] if math.isfinite(x)]
    L.append(f"| sigma(D), D = 1e-3 ... 1e8, {sd['cells']} cells | sigma/D -> {sd['sigma_over_D_small']:.5g} as D -> 0, "
             f"sigma -> {sd['sigma_inf']:.5g}; D_* = D (sigma_inf/sigma - 1) from every D: {min(dst):.4g} ... "
             f"{max(dst):.4g} | D_* = sigma_inf/(sigma/D)_0 = {sd['D_star_from_limits']:.4g} | sigma = sigma_inf D/(D + D_*) "
             f"to {100 * (max(dst) / min(dst) - 1):.1f} % in D_*: linear in D only for D << D_* |")
    for x in dy["mode_runs"]:
        kind = "unstable" if x["sigma"] > 0 else "stable"
        L.append(f"| rate of mode m = {x['m']}, f = {x['f']}, Delta = {x['delta']:g} ({kind}) | evolve 2D "
                 f"{x['nx']}x{x['ny']}, fitted: {x['sigma_fit']:.5g} ({x['wall_time']:.1f} s) | dispersion on the "
                 f"run's x-mesh ({x['nx']} cells): {x['sigma']:.5g} | rel. {x['rel_diff']:+.2%} |")
    for key, v in dy["fastest"].items():
        L.append(f"| fastest admissible mode, Delta = {key} | m = {v['m']} (k = {v['k']:.4g}): m/2 = "
                 f"{v['wavelengths']:g} wavelength(s) (Delta k_max/2pi = {v['delta_k_max_over_2pi']:.3g}) | paper: "
                 f"number of clusters of order Delta/Delta_c = {v['delta_over_delta_c']:.3g} | the two differ by "
                 f"2 k_c/k_max = {2 * kc['richardson'] / cv['k_max']:.3g} |")
    L.append(f"| critical slowing down | sigma(eps) = c eps (1 + b eps), c = d sigma/d eps = {sdn['c']:.4g}, "
             f"b = {sdn['b']:.3g} (relaxation time 1/(c |eps|)); dispersion, {res_cells(dy)} cells | "
             f"sigma/(c eps) at eps = -0.025, +0.025: {sdn['ratio_at_pm_0.025'][0]:.4f}, "
             f"{sdn['ratio_at_pm_0.025'][1]:.4f} | – |")
    for x in sdn["runs"]:
        L.append(f"| rate at eps = {x['eps']:+g} (Delta = {x['delta']:.4g}) | evolve {x['nx']}x{x['ny']} fitted: "
                 f"{x['sigma_fit']:.4g} | dispersion, run's x-mesh: {x['sigma_run_mesh']:.4g}; converged: "
                 f"{x['sigma_converged']:.4g} | rel. {x['rel_diff']:+.2%} (run mesh) |")
    L += ["", "Rates are in units of the heat-diffusion time t_0 (docs/evolve.md) with D = 1. The paper states that "
          "relaxation slows down close to the bifurcation; fegran measures it: the rate of the critical mode "
          "vanishes linearly in eps = Delta/Delta_c - 1 on both sides, so the relaxation (growth) time diverges "
          "as 1/(c |eps|). Each evolve run is compared with the dispersion relation on its own x-mesh (whose "
          "threshold is its own); the rest of the difference is the run's 2D mesh (its y-spacing and "
          "crossed cells), and it grows as sigma -> 0 near the threshold (docs/dispersion.md). The paper's cluster count Delta/Delta_c and the count of "
          "the fastest mode (m/2 wavelengths) are compared in the rows above; the measured counts are in the "
          "section on cluster selection.", ""]
    L += inertial_report_lines(dy.get("inertial"))
    return L


STAGE = Stage("dynamics", stage_dynamics, list(SETTINGS["quick"]),
              title="Dispersion relation and critical slowing down")

__all__ = ["SETTINGS", "STAGE", "stage_dynamics", "report_lines"]
