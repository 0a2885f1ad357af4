"""Stage ``steady`` (Fig. 2, steady side; Fig. 3's 2D branch): continuation through the pitchfork, states at Fig. 2's Deltas."""
from __future__ import annotations

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.cases import FIG2_DELTAS, cases
from fegran.reproduce.paper import F_PAPER, L_PAPER

#: the reference mesh of the 2D steady states
SETTINGS = {"quick": {"nx": 32, "ny": 16}, "full": {"nx": 96, "ny": 64}}


def stage_steady(ctx: Context) -> dict:
    """Fig. 2 (steady-solver side) and Fig. 3 (2D branch): continuation through the pitchfork.

    For each case: the strip branch from 0.9 Delta_c, the pitchfork, the +Yc
    branch to Delta = 3 (stability of every point), and the steady states at
    the paper's Delta = 1.2, 1.3, 3.0 written as XDMF and PNG.  At the
    paper's (L, f) with the Grossman CRs the strip is stable: the 2D solve
    from strip + mode at Delta = 3 falls back to the strip, which is reported.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.continuation.driver import DeltaContinuation
    from fegran.figures.fields import density_png
    from fegran.base.io import write_state
    from fegran.steady.problem import SteadyProblem
    from fegran.steady.solver import SteadySolver
    from fegran.steady.stability import LinearStability

    nx, ny = int(ctx.settings["nx"]), int(ctx.settings["ny"])
    out = {"cases": {}}
    for case in cases(ctx) + [{"key": "grossman_paper_stable", "crs": "grossman", "f": F_PAPER, "delta_c": None,
                                "label": f"Grossman, paper's f = {F_PAPER} (strip stable)"}]:
        if case["key"] == "grossman_paper_stable" and ctx.results["marginal"]["grossman"]["unstable_paper_f"]:
            continue
        crs = get_crs(case["crs"])
        L = crs.convert_L(L_PAPER)
        res_case = {"label": case["label"], "crs": case["crs"], "f": case["f"], "L": L, "states": {}}
        fields_dir = ctx.out / "fields" / case["key"]
        if case["delta_c"] is None:
            # stable strip: one 2D solve from a strong perturbation at the largest Delta, and its spectrum
            prob = SteadyProblem(L, case["f"], 3.0, crs=crs, nx=nx, ny=ny)
            z0 = prob.strip.z0
            # the mode is Y(x)/F(Z) cos(pi y/Delta) with Y(0) = 1: this A moves z(0) halfway to 1
            prob.initial_guess(perturb=0.5 * (z0 - 1.0) * float(crs.F(z0)))
            SteadySolver(prob).solve()
            sp = LinearStability(prob).solve()
            d = prob.diagnostics()
            res_case["states"]["3"] = {"delta": 3.0, "Yc": d["Yc"], "z_min": d["z_min"], "stable": sp.stable,
                                       "xdmf": write_state(fields_dir / "delta3.xdmf", prob)}
            res_case["states"]["3"]["png"] = density_png(
                prob, ctx.fig(f"fig2_steady_{case['key']}_delta3.png"),
                f"steady solver: L = {L:.6g}, f = {case['f']:g}, Delta = 3 ({case['crs']}); strip stable, "
                f"Yc = {d['Yc']:+.3g}; mesh {nx} x {ny} (P1)")
            out["cases"][case["key"]] = res_case
            continue
        dc = float(case["delta_c"])
        # the whole +Yc branch to the largest Delta first: it gives the discrete pitchfork delta_bif,
        # which (not the 1D Delta_c) decides whether a Delta of Fig. 2 is on the strip or the branch
        D_max = max(FIG2_DELTAS)
        for D in sorted(FIG2_DELTAS, reverse=True):
            prob = SteadyProblem(L, case["f"], 0.9 * dc, crs=crs, nx=nx, ny=ny)
            d_bif = res_case.get("delta_bif")
            if d_bif is not None and D <= d_bif:
                prob.delta = D
                prob.initial_guess()
                SteadySolver(prob).solve()
                stable = LinearStability(prob).solve().stable
                kind = "strip"
            else:
                r = DeltaContinuation(prob).run(0.9 * dc, D, branches=(+1,))
                br = r.branches[0] if r.branches else None
                if br is None or not br.points or abs(br.points[-1].delta - D) > 1e-8:
                    raise RuntimeError(f"continuation for {case['key']} did not reach Delta = {D} "
                                       f"(pitchfork at {r.delta_bif})")
                stable = br.points[-1].stable
                kind = "branch +"
                if D == D_max:
                    res_case["branch"] = [p.as_dict() for p in r.strip.points + br.points]
                    res_case["delta_bif"] = r.delta_bif
            d = prob.diagnostics()
            tag = f"{D:g}".replace(".", "p")
            st = {"delta": D, "kind": kind, "Yc": d["Yc"], "z_min": d["z_min"], "lam": d["lam"],
                  "close_packed_area": d.get("close_packed_area"), "stable": stable,
                  "xdmf": write_state(fields_dir / f"delta{tag}.xdmf", prob)}
            st["png"] = density_png(prob, ctx.fig(f"fig2_steady_{case['key']}_delta{tag}.png"),
                                    f"steady solver: L = {L:.6g}, f = {case['f']:.5g}, Delta = {D:g} "
                                    f"({case['crs']} CRs): {kind}, Yc = {d['Yc']:+.3g}; mesh {nx} x {ny} (P1)")
            res_case["states"][tag] = st
        out["cases"][case["key"]] = res_case
    return out


STAGE = Stage("steady", stage_steady, ["nx", "ny"], needs=["marginal", "wnl"],
              title="Fig. 2 (steady solver) and the 2D branches")

__all__ = ["SETTINGS", "STAGE", "stage_steady"]
