"""Stage ``evolve`` (Fig. 2, time-dependent side), and :func:`evolve_run`, the one time run of the report's stages."""
from __future__ import annotations

from typing import Optional

from fegran.reproduce.cache import Context, Stage
from fegran.reproduce.cases import FIG2_DELTAS, cases
from fegran.reproduce.paper import L_PAPER

#: the runs' x-cells and time cap
SETTINGS = {"quick": {"evolve_nx": 24, "evolve_t_end": 5000.0}, "full": {"evolve_nx": 32, "evolve_t_end": 20000.0}}

#: friction mobility of the time-dependent runs.  Steady states do not depend on D; the paper's
#: friction is "small", i.e. tau large, i.e. D = tau T_* t_0/L_x^2 large (docs/evolve.md).
D_EVOLVE = 1.0e4


def evolve_run(ctx: Context, case: dict, delta: float, nx: int, t_end: float, seed: int, tag: str,
               snapshot_every: int = 0, D: float = D_EVOLVE, noise: float = 0.05, ny: Optional[int] = None,
               until_steady: bool = True, figure: bool = True) -> dict:
    """One time-dependent run from the strip density plus seeded noise (the paper's initial state).

    ``ny`` (default ``ceil(nx Delta)``) fixes the mesh of a threshold probe to that of the run it belongs to.
    """
    from fegran.constitutive.relations import get_crs
    from fegran.evolve import EvolveConfig, Evolution, Runner
    from fegran.figures.evolution import snapshot_title
    from fegran.figures.fields import density_png

    crs = get_crs(case["crs"])
    L = crs.convert_L(L_PAPER)
    cfg = EvolveConfig(L=L, f=case["f"], delta=delta, crs=crs, nx=nx, ny=ny, D=D, noise=noise, seed=seed)
    evo = Evolution(cfg.validate())
    run_dir = ctx.out / "evolve" / f"{case['key']}_{tag}"

    def on_snapshot(runner, rec):
        # short titles: the panel (snapshot_panel) carries the parameters once, above all snapshots
        return density_png(runner.evo, run_dir / "png" / f"density_{rec['index']:04d}.png",
                           snapshot_title(runner.evo, rec["t"], Yc=rec["Yc"], n_clusters=rec["n_clusters"],
                                          parameters=False))

    runner = Runner(evo, out=run_dir, checkpoint_every=50, snapshot_every=snapshot_every, progress=False,
                    on_snapshot=on_snapshot if snapshot_every else None)
    # near threshold the unstable strip changes by ~ sigma * amplitude per unit time: a loose
    # steady test would stop there before the instability grows ("exponential slowdown")
    res = runner.run(t_end=t_end, until_steady=until_steady, steady_tol=1e-9,
                     resume=(run_dir / "checkpoint").exists())
    png = None if not figure else density_png(evo, ctx.fig(f"evolve_{case['key']}_{tag}.png"),
                      f"time-dependent run, t = {res.t_end:.4g}: L = {L:.6g}, f = {case['f']:.5g}, "
                      f"Delta = {delta:g} ({case['crs']} CRs), Yc = {res.Yc_final:+.3g}, "
                      f"{res.n_clusters_final} cluster(s); mesh {nx} x {cfg.ny} (P1, lumped)")
    return {"delta": delta, "seed": seed, "D": D, "t_end": res.t_end, "steps": res.steps, "steady": res.steady,
            "snapshots": res.snapshots,
            "Yc_final": res.Yc_final, "n_clusters_final": res.n_clusters_final, "z_min_final": res.z_min_final,
            "rate_final": res.rate_final, "mass_drift": res.mass_drift, "wall_time": res.wall_time,
            "steps_per_second": res.steps_per_second, "series": res.series_json, "xdmf": res.xdmf, "png": png,
            "nx": nx, "ny": cfg.ny}


def stage_evolve(ctx: Context) -> dict:
    """Fig. 2 (time-dependent side): final states at Delta = 1.2, 1.3, 3.0 for each case."""
    out = {"cases": {}, "D": D_EVOLVE}
    todo = cases(ctx)
    if ctx.mode == "quick":
        todo = todo[:2]
    for case in todo:
        runs = [evolve_run(ctx, case, D, int(ctx.settings["evolve_nx"]), float(ctx.settings["evolve_t_end"]),
                           seed=1, tag=f"delta{D:g}".replace(".", "p")) for D in FIG2_DELTAS]
        out["cases"][case["key"]] = {"label": case["label"], "f": case["f"], "crs": case["crs"], "runs": runs}
    return out


STAGE = Stage("evolve", stage_evolve, ["evolve_nx", "evolve_t_end"], needs=["marginal", "wnl"],
              title="Fig. 2: final states of the time-dependent runs")

__all__ = ["SETTINGS", "D_EVOLVE", "STAGE", "evolve_run", "stage_evolve"]
