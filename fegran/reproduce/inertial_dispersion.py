"""The inertial model's part of stage ``dynamics``: its dispersion relation against tau (docs/dispersion.md, section 8).

At the stage's Grossman point (``L = 12500``, ``f = 0.030``, ``D = 1``): the tau scan of
:func:`fegran.evolve.dispersion.tau_scan`, the inertial rate against the fixed point of the friction pencil
(:func:`fegran.evolve.dispersion.sigma_reduced_mobility`), and fitted rates of 2D inertial runs started on
one eigenmode (:func:`fegran.evolve.growth.mode_growth`).  Its settings (``dyn_in_*``) are the stage's.
"""
from __future__ import annotations

import time
from typing import List

from fegran.reproduce.comparison import Comparison, Side, comparison_table

#: an independent linear estimate of sigma_max at this point, quoted to 3 digits: at tau -> 0, 1e3, 1e4
LINEAR_ESTIMATE = {0.0: 3.03e-4, 1e3: 2.44e-4, 1e4: 1.31e-4}
#: the 2D run started on one eigenmode: Delta = 2, mode m = 1 (unstable), tau = 1e3
RUN_DELTA, RUN_M, RUN_TAU = 2.0, 1, 1e3


def stage_part(ctx, L: float, f: float) -> dict:
    """The inertial part of the dynamics stage (JSON-able)."""
    from fegran.evolve import EvolveConfig
    from fegran.evolve.dispersion import Dispersion, sigma_reduced_mobility, tau_scan
    from fegran.evolve.growth import mode_growth
    from fegran.figures.dispersion import tau_scan_png

    s = ctx.settings
    t0 = time.perf_counter()
    cells = int(s["dyn_in_cells"])
    scan = tau_scan(L, f, list(s["dyn_in_taus"]), delta=5.0, cells=cells)
    scan["png"] = str(tau_scan_png(scan, ctx.fig(f"dispersion_tau_grossman_f{f:.3f}.png")))
    scan["seconds"] = time.perf_counter() - t0
    # the fixed point of the friction pencil at the friction model's k_max, every tau, the same mesh
    t1 = time.perf_counter()
    k = scan["friction"]["k_max"]
    df = Dispersion(L, f, cells=cells)
    fixed = []
    for tau in s["dyn_in_taus"]:
        s_in = Dispersion(L, f, cells=cells, model="inertial", tau=float(tau)).sigma(k).real
        s_fp = sigma_reduced_mobility(df, k, float(tau))
        fixed.append({"tau": float(tau), "k": k, "inertial": s_in, "fixed_point": s_fp, "rel_diff": s_in / s_fp - 1.0})
    runs = []
    for nx, ny in s["dyn_in_runs"]:
        cfg = EvolveConfig(L=L, f=f, delta=RUN_DELTA, nx=int(nx), ny=int(ny), init_mode=RUN_M, init_amplitude=1e-3,
                           model="inertial", tau=RUN_TAU)
        r = mode_growth(cfg, growth=0.5, dt_factor=0.01)
        s_fric = Dispersion(L, f, cells=int(nx)).sigma(r["k"]).real
        runs.append({k_: r[k_] for k_ in ("m", "k", "delta", "tau", "nx", "ny", "sigma", "sigma_fit", "rel_diff", "dt",
                                          "steps", "wall_time")} | {"sigma_friction": s_fric})
    return {"scan": scan, "fixed_point": fixed, "runs": runs, "seconds": time.perf_counter() - t0,
            "seconds_checks": time.perf_counter() - t1}


def comparisons(part: dict) -> list:
    """The part's rows of ``report.md``."""
    sc = part["scan"]
    fr, mesh = sc["friction"], f"{sc['cells']} P1 cells (1D)"
    rows = []
    for r in sc["rows"]:
        rows.append(Comparison(f"k_c, tau = {r['tau']:g}", Side("inertial dispersion zero", mesh, f"{r['k_c']:.10g}"),
                               Side("friction dispersion zero", mesh, f"{fr['k_c']:.10g}"),
                               r["k_c"] / fr["k_c"] - 1.0, "ratio - 1"))
        rows.append(Comparison(f"k_max, tau = {r['tau']:g}", Side("inertial dispersion", mesh, f"{r['k_max']:.6g}"),
                               Side("friction dispersion (tau -> 0)", mesh, f"{fr['k_max']:.6g}"),
                               r["k_max"] / fr["k_max"] - 1.0, "ratio - 1"))
        est = LINEAR_ESTIMATE.get(r["tau"])
        if est is not None:
            rows.append(Comparison(f"sigma_max, tau = {r['tau']:g}", Side("inertial dispersion", mesh,
                                                                          f"{r['sigma_max']:.5g}"),
                                   Side("independent linear estimate", "not stated", f"{est:.3g}"),
                                   r["sigma_max"] / est - 1.0, "ratio - 1",
                                   note="the estimate is quoted to 3 digits; its mesh is not stated"))
    rows.append(Comparison("sigma_max, friction model", Side("friction dispersion", mesh, f"{fr['sigma_max']:.5g}"),
                           Side("independent linear estimate", "not stated", f"{LINEAR_ESTIMATE[0.0]:.3g}"),
                           fr["sigma_max"] / LINEAR_ESTIMATE[0.0] - 1.0, "ratio - 1",
                           note="the estimate is quoted to 3 digits; its mesh is not stated"))
    for x in part["fixed_point"]:
        rows.append(Comparison(f"sigma(k = {x['k']:.4g}), tau = {x['tau']:g}",
                               Side("inertial pencil (SLEPc)", mesh, f"{x['inertial']:.8g}"),
                               Side("friction pencil at D/(1 + eps sigma), fixed point", mesh, f"{x['fixed_point']:.8g}"),
                               x["rel_diff"], "rel. diff", note="differ by the DG0 projection of k dP: O(h^2)"))
    for x in part["runs"]:
        rows.append(Comparison(f"rate of mode m = {x['m']}, Delta = {x['delta']:g}, tau = {x['tau']:g}",
                               Side(f"2D inertial run, fitted ({x['steps']} steps, {x['wall_time']:.1f} s)",
                                    f"{x['nx']} cells in x (2D {x['nx']}x{x['ny']})", f"{x['sigma_fit']:.5g}"),
                               Side("inertial dispersion on the run's x-mesh", f"{x['nx']} cells in x",
                                    f"{x['sigma']:.5g} (friction: {x['sigma_friction']:.5g})"),
                               x["rel_diff"], "rel. diff",
                               note="the 2D run's y-mesh and crossed cells are the remaining difference"))
    return rows


def report_lines(part) -> List[str]:
    """The part's lines in the dynamics section of ``report.md`` (empty when it has not run)."""
    if not part:
        return []
    sc = part["scan"]
    lines = ["", "### Inertia: the inertial model's dispersion relation against tau", "",
             f"Friction time tau in units of t_0 (docs/evolve.md), D = 1; {sc['cells']} P1 cells; figure "
             f"`{sc['png']}`; the scan took {sc['seconds']:.1f} s, the checks {part['seconds_checks']:.1f} s.", "",
             "| tau | k_c | k_max | sigma_max | unstable modes m pi/Delta at Delta = 5, fastest first | "
             "rates of m = 1 ... (1e-4) | seconds |", "|---|---|---|---|---|---|---|"]
    for r in [sc["friction"]] + sc["rows"]:
        tau = "friction (tau -> 0)" if r["tau"] is None else f"{r['tau']:g}"
        rates = ", ".join(f"{x['sigma'] * 1e4:.4f}" + ("i" if x["sigma_imag"] else "") for x in r["modes"])
        lines.append(f"| {tau} | {r['k_c']:.10g} | {r['k_max']:.6g} | {r['sigma_max']:.5g} | {r['ranking']} | "
                     f"{rates} | {r['seconds']:.1f} |")
    same = all(r["ranking"] == sc["friction"]["ranking"] for r in sc["rows"])
    lines += ["", f"The ranking of the unstable admissible modes is {'the same for every tau' if same else 'NOT the same for every tau'}"
              " (a rate marked i is the real part of a complex leading pair: a weakly damped sound mode, Re ~ "
              "-1/(2 tau), lies above the lateral branch there).", ""]
    lines += comparison_table(comparisons(part))
    return lines


__all__ = ["LINEAR_ESTIMATE", "stage_part", "comparisons", "report_lines"]
