# %% [markdown]
# # The study in a dozen calls: fegran as a library
#
# The paper's path through the driven granular gas with the top-level API ({py:mod}`fegran.api`), in
# the paper's units ($\mathcal{L} = 12500$, $f = 0.030$): the strip state and its marginal stability,
# the weakly nonlinear coefficients, the growth rates $\sigma(k)$, a symmetry-broken steady state,
# the continuation through the pitchfork and a short time-dependent run.  Each call returns a result
# whose `as_dict()` is the JSON of the `fegran` command of the same name.
#
#     .venv/bin/python demos/demo_study.py [--tiny] [--out DIR]

# %%
import argparse, json, os
from pathlib import Path

from mpi4py import MPI

import fegran
from fegran.base.atomic import save_figure
from fegran.figures.base import new_figure

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--tiny", action="store_true", help="coarse and fast (seconds)")
parser.add_argument("--out", default="demos/output", help="output directory")
args = parser.parse_args()
tiny = args.tiny or os.environ.get("FEGRAN_DEMO_TINY") == "1"
out = Path(args.out)
nx, ny = (16, 8) if tiny else (48, 24)

# %% [markdown]
# ## The strip, its stability, C and B, $\sigma(k)$
# The strip is unstable to lateral modes $\cos(k y)$ with $k < k_c$: boxes wider than
# $\Delta_c = \pi/k_c$ break the symmetry; $B > 0$ makes the pitchfork supercritical.

# %%
p = fegran.Parameters(L=12500, f=0.030, delta=1.0)
strip, stab, coef = fegran.strip(p), fegran.stability(p), fegran.wnl(p)
disp = fegran.dispersion(p, cells=100 if tiny else 400, out=out / "study")      # writes dispersion.png
print(f"z(0) = {strip.z0:.6g}, Delta_c = {stab.delta_c:.5g}, B = {coef.B:.4g} ({coef.bifurcation})")

# %% [markdown]
# ## Past the pitchfork: a steady state, the branch, a run

# %%
st = fegran.steady(p, nx=nx, ny=ny, perturb=8.0)                   # Delta = 1 > Delta_c
st.to_vtk(out / "study_steady")                                     # z, n, T, psi for ParaView
br = fegran.continuation(p.replace(delta=0.75), delta_stop=0.95, nx=nx, ny=ny, out=out / "study")  # branch.png
run = fegran.evolve(p.replace(delta=1.1), t_end=200.0, nx=10 if tiny else 24, D=1e4, noise=0.05, seed=1)
s = run.series                                                      # in memory: no output directory
if MPI.COMM_WORLD.rank == 0:
    fig, ax = new_figure()
    ax.semilogy(s["t"][1:], abs(s["Yc"][1:]), label="time-dependent run")
    ax.set(xlabel="t", ylabel="|Yc|", title=f"Delta = 1.1 > Delta_c = {stab.delta_c:.3f}")
    ax.legend()
    save_figure(fig, out / "study_yc.png")
    print("demo result: " + json.dumps({
        "z0": strip.z0, "sigma_min": stab.sigma_min, "delta_c": stab.delta_c, "B": coef.B, "k_c": disp.k_c,
        "Yc": st.Yc, "Yc_mt420": coef.yc_coefficient * (1.0 / stab.delta_c - 1) ** 0.5, "lam": st.lam,
        "delta_bif": br.delta_bif, "Yc_final": run.Yc_final, "mass_drift": run.mass_drift, "png": [disp.png, str(out / "study" / "branch.png"), str(out / "study_yc.png")]}))
