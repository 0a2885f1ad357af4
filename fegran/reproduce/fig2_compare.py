"""Stage ``fig2_compare`` (Fig. 2 like for like): each time-dependent end state beside the steady solver on
the same mesh, each side's epsilon from its own discrete threshold; and its comparison rows."""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from fegran.evolve.growth import step_growth_rate
from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.cases import cases
from fegran.reproduce.comparison import Comparison, Side, box_mesh, fmt
from fegran.reproduce.evolve import evolve_run
from fegran.reproduce.paper import L_PAPER

#: the end time of the threshold probes
SETTINGS = {"quick": {"probe_t_end": 2000.0}, "full": {"probe_t_end": 2000.0}}


def _rate(series_json: str) -> Optional[dict]:
    """:func:`~fegran.evolve.growth.step_growth_rate` of ``|Yc|`` of a run's series file."""
    s = json.loads(Path(series_json).read_text())
    return step_growth_rate(s["t"], s["Yc"])


def threshold_from_rates(points: Sequence[Sequence[float]], near: float) -> Tuple[Optional[float], str]:
    """The Delta where the measured growth rate changes sign, and how it was found.

    ``"interpolated"``: linearly between the two ``(Delta, sigma)`` points of the sign change nearest
    ``near``; without a sign change ``"extrapolated"``: the zero of the line through the two points
    nearest ``near`` (a coarse mesh whose threshold lies outside the probes); ``(None, "none")`` with
    fewer than two points.
    """
    pts = sorted((float(d), float(s_)) for d, s_ in points if s_ is not None)
    cross = [((d0, s0), (d1, s1)) for (d0, s0), (d1, s1) in zip(pts, pts[1:]) if s0 < 0.0 <= s1]
    if cross:
        (d0, s0), (d1, s1) = min(cross, key=lambda c: abs(0.5 * (c[0][0] + c[1][0]) - near))
        how = "interpolated"
    else:
        two = sorted(sorted(pts, key=lambda p: abs(p[0] - near))[:2])
        if len(two) < 2 or two[1][1] == two[0][1]:
            return None, "none"
        (d0, s0), (d1, s1) = two
        how = "extrapolated"
    return d0 + (d1 - d0) * (-s0) / (s1 - s0), how


#: relative distance of the two threshold probes of a time-dependent mesh from the steady solver's pitchfork
PROBE_OFFSET = 0.015


def steady_on_mesh(case: dict, D: float, nx: int, ny: int) -> dict:
    """The steady solver (P1 in z, bordered Newton, continuation) on the time-dependent run's mesh: its own
    pitchfork ``delta_bif`` on that mesh, and the state at ``D`` (strip below, the + branch above)."""
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    t0 = time.perf_counter()
    crs = get_crs(case["crs"])
    L = crs.convert_L(L_PAPER)
    dc = float(case["delta_c"])
    prob = SteadyProblem(L, case["f"], 0.9 * dc, crs=crs, nx=nx, ny=ny)
    stop = max(D, 1.1 * dc)          # far enough past the 1D threshold to find the pitchfork of this mesh
    r = DeltaContinuation(prob).run(0.9 * dc, stop, branches=(+1,) if stop == D else ())
    d_bif = r.delta_bif
    if d_bif is not None and D > d_bif and stop != D:
        r = DeltaContinuation(prob).run(0.9 * dc, D, branches=(+1,))
    if d_bif is None or D <= d_bif:
        prob.delta = D
        prob.initial_guess()
        SteadySolver(prob).solve()
        stable, kind = LinearStability(prob).solve().stable, "strip"
    else:
        br = r.branches[0] if r.branches else None
        if br is None or not br.points or abs(br.points[-1].delta - D) > 1e-8:
            raise RuntimeError(f"continuation on {nx} x {ny} did not reach Delta = {D} (pitchfork at {d_bif})")
        stable, kind = br.points[-1].stable, "branch +"
    d = prob.diagnostics()
    return {"delta": D, "nx": nx, "ny": ny, "delta_bif": d_bif, "kind": kind, "Yc": d["Yc"], "z_min": d["z_min"],
            "stable": stable, "seconds": time.perf_counter() - t0}


def time_dependent_threshold(ctx: Context, case: dict, nx: int, ny: int, near: float, t_end: float,
                             extra: Sequence[Sequence[float]] = ()) -> dict:
    """The time-dependent model's own discrete threshold on the mesh ``nx x ny``: two probe runs at
    ``near (1 -+ PROBE_OFFSET)`` (``near``: e.g. the steady solver's pitchfork on that mesh), their growth
    rates (:func:`~fegran.evolve.growth.step_growth_rate`) and, with any ``extra`` ``(Delta, sigma)``, :func:`threshold_from_rates`."""
    probes, rates = [], list(extra)
    for sgn in (-1.0, +1.0):
        Dp = near * (1.0 + sgn * PROBE_OFFSET)
        pr = evolve_run(ctx, case, Dp, nx, t_end, seed=1, tag=f"probe_{nx}x{ny}_{'lo' if sgn < 0 else 'hi'}",
                        ny=ny, until_steady=False, figure=False)
        g = _rate(pr["series"])
        probes.append({"delta": Dp, "t_end": pr["t_end"], "growth": g, "wall_time": pr["wall_time"]})
        rates.append((Dp, g["sigma"] if g else None))
    dc, how = threshold_from_rates(rates, near)
    return {"delta_c": dc, "how": how, "probes": probes}


def stage_fig2_compare(ctx: Context) -> dict:
    """Fig. 2, like for like: each time-dependent end state beside the steady solver's state on the *same*
    mesh (nx x ceil(nx Delta), graded, the same nodes), each with epsilon from its own discrete threshold.

    The two discrete problems share the mesh and the P1 space but are not identical: the time-dependent
    model's unknown is the density nt = 1/z (P1) with its loss and mass lumped (vertex rule), the steady
    solver's is z (P1) with quadrature; so their thresholds differ by O(h^2) and each is measured:
    the steady solver's is the continuation's pitchfork on that mesh, the time-dependent one's is where
    the growth rate of ``|Yc|`` (``step_growth_rate``) changes sign, from two short probe runs on the same mesh at
    ``Delta_bif (1 -+ PROBE_OFFSET)`` (:func:`time_dependent_threshold`).
    """
    nx = int(ctx.settings["evolve_nx"])
    t_probe = float(ctx.settings["probe_t_end"])
    out = {"cases": {}}
    for key, evc in ((ctx.results.get("evolve") or {}).get("cases") or {}).items():
        case = next(c for c in cases(ctx) if c["key"] == key)
        rows = []
        for run in evc["runs"]:
            D, ny = float(run["delta"]), int(run["ny"])
            st = steady_on_mesh(case, D, nx, ny)
            rate = _rate(run["series"])
            near = st["delta_bif"] if st["delta_bif"] is not None else float(case["delta_c"])
            # the probes only: the run's own rate comes from whatever window its length allowed
            th = time_dependent_threshold(ctx, case, nx, ny, near, t_probe)
            dc_e, how, probes = th["delta_c"], th["how"], th["probes"]
            rows.append({"delta": D, "nx": nx, "ny": ny, "steady": st, "delta_c_evolve_how": how,
                         "evolve": {"Yc": run["Yc_final"], "z_min": run["z_min_final"], "t_end": run["t_end"],
                                    "steady": run["steady"], "rate_final": run.get("rate_final"), "growth": rate,
                                    "n_clusters": run["n_clusters_final"]},
                         "delta_c_evolve": dc_e, "probes": probes})
        out["cases"][key] = {"label": evc["label"], "crs": evc["crs"], "f": evc["f"], "rows": rows}
    return out


def comparisons(res: dict) -> List[Comparison]:
    """Rows of the ``fig2_compare`` stage: time-dependent end state vs steady solver, same mesh."""
    rows = []
    for case in (res.get("cases") or {}).values():
        for row in case["rows"]:
            st, ev = row["steady"], row["evolve"]
            mesh = box_mesh(row["nx"], row["ny"])
            D = row["delta"]
            ds, de = st["delta_bif"], row["delta_c_evolve"]
            eps_s = None if ds is None else D / ds - 1.0
            eps_e = None if de is None else D / de - 1.0
            g = ev.get("growth")
            a = Side("steady solver, z in P1, continuation", mesh,
                     f"{st['kind']}, abs Yc = {abs(st['Yc']):.4g}, z_min = {st['z_min']:.4g}, "
                     f"Delta_bif = {fmt(ds, '.5f')}, eps = {fmt(eps_s, '+.3g')}")
            tail = ("steady" if ev["steady"] else
                    f"NOT steady at t = {ev['t_end']:.4g} (d ln nt/dt = {fmt(ev.get('rate_final'), '.2g')})")
            b = Side("time-dependent end state, nt in P1, lumped", mesh,
                     f"abs Yc = {abs(ev['Yc']):.4g}, z_min = {ev['z_min']:.4g}, Delta_c = {fmt(de, '.5f')}"
                     f"{' (extrapolated from the probes)' if row.get('delta_c_evolve_how') == 'extrapolated' else ''}, "
                     f"eps = {fmt(eps_e, '+.3g')}, growth rate of abs Yc = "
                     f"{fmt(None if g is None else g['sigma'], '.3g')}, {tail}")
            ys, ye = abs(st["Yc"]), abs(ev["Yc"])
            notes = []
            if ys > 1e-8 and ye > 1e-8:
                agree, measure = ye / ys - 1.0, "rel. diff of abs Yc, B vs A, same Delta"
                if eps_s and eps_e and eps_s > 0 and eps_e > 0:
                    notes.append(f"at equal eps (abs Yc/eps^(1/2), each from its own threshold): "
                                 f"{(ye / eps_e ** 0.5) / (ys / eps_s ** 0.5) - 1.0:+.3g}")
                    if min(eps_s, eps_e) < 0.01:
                        # the probes' threshold is a linear interpolation over +-1.5 %: a few 1e-4 in Delta
                        notes.append("eps < 0.01: the equal-eps figure is limited by the accuracy of the "
                                     "time runs' threshold (linear between probes 3 % apart)")
            else:
                agree, measure = ye - ys, "abs. diff of abs Yc (strip or decaying)"
                notes.append(f"z_min rel. diff {ev['z_min'] / st['z_min'] - 1.0:+.2g}")
            if eps_s is not None and eps_e is not None and (eps_s > 0) != (eps_e > 0):
                notes.append("the two sides lie on opposite sides of their own thresholds")
            if not ev["steady"]:
                notes.append("time run not at steady state")
            if de is None:
                notes.append("no sign change of the growth rate among the probes: time-dependent threshold unknown")
            rows.append(Comparison(f"{case['label']}, Delta = {D:g}", a, b, agree, measure, "; ".join(notes)))
    return rows


STAGE = Stage("fig2_compare", stage_fig2_compare, ["probe_t_end"], needs=["marginal", "wnl", "evolve"],
              title="Fig. 2 like for like: time-dependent end states and the steady solver on the same mesh")

__all__ = ["SETTINGS", "PROBE_OFFSET", "STAGE", "threshold_from_rates", "steady_on_mesh",
           "time_dependent_threshold", "stage_fig2_compare", "comparisons"]
