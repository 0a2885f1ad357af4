# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Symmetry breaking in time: a short time-dependent run, animated
#
# This demo integrates the time-dependent, friction-dominated hydrodynamics
# of the driven granular gas ({py:mod}`fegran.evolve`) in a box
# $[0,1]\times[0,\Delta]$ with $\Delta = 1.1$ at $\mathcal{L} = 12500$,
# $f = 0.030$, where $\Delta_c = 0.841$: the strip state is unstable to
# the longest lateral mode.  The run starts from the strip density plus 5 %
# smooth random noise.  The noise's odd lateral component grows
# exponentially, then saturates: the cluster at the far wall $x = 0$ slides
# toward one corner and settles in an asymmetric steady state (the
# paper's Fig. 2, top left, at its $\Delta = 1.3$).  Three checks:
#
# - mass is conserved to round-off;
# - the measured growth rate of $|Y_c|$ is compared with the quasi-static
#   growth rate of the strip from {py:mod}`fegran.steady.stability` (the limit
#   of fast pressure equilibration, $D \to \infty$);
# - the final state is handed to the steady solver at the same
#   $(\mathcal{L}, f, \Delta)$ on the same mesh: the time-dependent
#   model's steady states are those of (F20)-(F60), so Newton accepts it
#   after a few steps.  The two discretisations differ (P1 in the density
#   here, P1 in $z = 1/n$ there), so the states agree to discretisation
#   error, not to round-off.
#
# The run writes its snapshots (fields `density` $= n/n_c$ and
# `temperature` on the physical box) as a VTK time series,
# `evolve/density.pvd`, one `.vtu` per time in `evolve/vtk/` (`.pvtu` + one
# piece per rank under MPI), and as XDMF, `evolve/density.xdmf`.  The
# animation is made from the VTK series read back with pyvista
# (`pyvista.get_reader`, the reader behind `pyvista.read` for a `.pvd`):
# each frame is rendered off-screen into a GIF if `imageio` is installed (the
# `viz` extra), an MP4 if an ffmpeg encoder is, else only the PNG strip of
# snapshots that is always written.
#
#     .venv/bin/python demos/demo_evolve.py [--tiny] [--out DIR] [--movie auto|gif|mp4|png]
#
# ## Equations
#
# Unknowns: the density $\tilde n = n/n_c = 1/z$ and the log-pressure
# $\pi = \log p$ ($T = p\, t(z)$), on the physical box.  Mass and energy
# (docs/model.md; derivation in `docs/evolve.md`):
#
# $$
# \partial_t \tilde n = D\nabla^2 p, \qquad
# \partial_t E + \nabla\cdot\big[\ldots\big] = -\mathcal{L}\,p^{3/2} Q(z),\qquad E = \tilde n T ,
# $$
#
# with the velocity $v = -D\nabla p/\tilde n$ (friction-dominated limit;
# $D$ is the dimensionless friction mobility), zero mass flux through all
# walls and the heat influx $p^{1/2}H(z)$ at the driving wall $x = 1$.  The
# weak form of the mass equation, with test function $\phi$ and the theta
# scheme ($\theta = 1$: backward Euler),
#
# $$
# \int_h (\tilde n^{k+1} - \tilde n^k)\,\phi
#   + \Delta t \int D\,\nabla p^{k+\theta}\cdot\nabla\phi = 0 ,
# $$
#
# conserves $\int\tilde n$ exactly ($\phi = 1$), which the demo checks.
# Steady states do not depend on $D$; the *growth* of the lateral
# instability does: the lateral pressure gradient relaxes at a rate of about
# $D\,p\,k^2/\tilde n$, and the pressure is small in these units
# ($p \approx 5\cdot10^{-5}$), so only $D \gtrsim 10^4$ is fast enough for
# the quasi-static growth rate to apply (at $D = 10^3$ the run grows about
# 40 % slower).  We take $D = 10^4$ (weak friction, as in the paper's
# simulations).
#
# ## Implementation

# +
import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from fegran.base.dolfinx_compat import import_pyvista
from fegran.constitutive.relations import get_crs
from fegran.evolve import EvolveConfig, Evolution, Runner
from fegran.figures.base import crs_label
from fegran.figures.fields import density_animation, density_grid, movie_formats
from fegran.steady.problem import SteadyProblem
from fegran.steady.solver import SteadySolver
from fegran.strip.stability import solve_stability
from fegran.steady.stability import LinearStability

comm = MPI.COMM_WORLD


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


# -

# Settings.

# +
parser = argparse.ArgumentParser(description="short time-dependent run with an animation (demo)")
parser.add_argument("--tiny", action="store_true", help="coarse and fast (seconds)")
parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "output"), help="output directory")
parser.add_argument("--movie", choices=["auto", "gif", "mp4", "png"], default="auto",
                    help="animation format (auto: GIF if imageio is installed, else MP4 if ffmpeg is, else PNG strip)")
args, _ = parser.parse_known_args()
tiny = args.tiny or os.environ.get("FEGRAN_DEMO_TINY") == "1"
out = Path(args.out)

L, f, delta = 12500.0, 0.030, 1.1
crs = get_crs("grossman")
nx = 10 if tiny else 24          # cells in x (graded toward x = 0); ny = ceil(nx * Delta)
t_end = 200.0 if tiny else 200.0  # heat-diffusion time units
snapshot_every = 4 if tiny else 2  # accepted (adaptive) steps between frames
t_start = time.perf_counter()
st = solve_stability(L, f, crs)
say(f"L = {L:g}, f = {f:g} ({crs.name} CRs): Delta_c = {st.delta_c:.4g}; Delta = {delta:g} = "
    f"{delta / st.delta_c:.2f} Delta_c; available movie formats: {movie_formats() or 'none'}")
# -

# ### The run
#
# `EvolveConfig` holds everything that defines the trajectory; `Evolution`
# builds mesh, spaces, forms and the Newton solver; `Runner` does the
# adaptive time stepping (local-error control), diagnostics, snapshots
# (XDMF and the VTK series) and checkpoints.

# +
cfg = EvolveConfig(L=crs.convert_L(L), f=f, delta=delta, crs=crs, nx=nx, D=1.0e4, noise=0.05, seed=1)
evo = Evolution(cfg, comm)
run_dir = out / "evolve"
if comm.rank == 0 and run_dir.exists():
    shutil.rmtree(run_dir)                      # a fresh run each time
comm.barrier()
runner = Runner(evo, out=run_dir, checkpoint_every=0, snapshot_every=snapshot_every, progress=False)
res = runner.run(t_end=t_end)
say(f"snapshots: {len(res.snapshots)} times in {res.vtk} (VTK series) and {res.xdmf}")
say(f"{cfg.nx} x {cfg.ny} P1 x P1, t = {res.t_end:g} in {res.steps} steps ({res.rejected} rejected), "
    f"{res.wall_time:.1f} s")
say(f"final: Yc = {res.Yc_final:+.5f}, clusters = {res.n_clusters_final}, z_min = {res.z_min_final:.4g}, "
    f"relative rate of change {res.rate_final:.1e}; mass drift {res.mass_drift:.1e}")
# -

# ### The growth rate
#
# Fit $\log|Y_c(t)|$ by a line where $|Y_c|$ is between 5 % and 30 % of its
# final value (past the transient of the noise's decaying modes, before
# saturation), and compare with the smallest quasi-static eigenvalue of
# the strip state on the same mesh ($\sigma < 0$: growth at rate $-\sigma$).

# +
t_s = np.array([r["t"] for r in runner.series])
y_s = np.abs(np.array([r["Yc"] for r in runner.series]))
window = (y_s >= 0.05 * y_s[-1]) & (y_s <= 0.3 * y_s[-1])
rate_run = float(np.polyfit(t_s[window], np.log(y_s[window]), 1)[0])
strip2d = SteadyProblem(cfg.L, f, delta, crs=crs, nx=cfg.nx, ny=cfg.ny, beta=cfg.beta, comm=comm)
strip2d.initial_guess()
SteadySolver(strip2d).solve()
rate_qs = -float(LinearStability(strip2d, metric="quasistatic", nev=4).solve().sigma_min)
say(f"growth rate of |Yc|: {rate_run:.4f} (fit over {int(window.sum())} steps); quasi-static rate of the "
    f"strip (D -> inf): {rate_qs:.4f}")
# -

# ### Is the final state a steady state?
#
# The steady solver ({py:class}`~fegran.steady.problem.SteadyProblem`, Newton
# for $(z, \lambda)$ with the bound $z \ge 1$) is started from the run's
# final density, $z = 1/\tilde n$, and $\lambda = 1/(\mathcal{L} P)$ with
# the run's mean pressure $P$.  The meshes are the same graded grid (the
# steady problem's reference square scaled by $\Delta$ is the run's box),
# so the start is a plain copy of nodal values, matched by coordinates.

# +
problem = SteadyProblem(cfg.L, f, delta, crs=crs, nx=cfg.nx, ny=cfg.ny, beta=cfg.beta, comm=comm)
nodal = evo.nodal_fields()                                   # owned dofs of the run: x, y, nt, p, ...
xy_run = np.concatenate(comm.allgather(np.column_stack([nodal["x"], nodal["y"] / delta])))
nt_run = np.concatenate(comm.allgather(nodal["nt"]))
P_run = comm.allreduce(float(np.sum(nodal["p"])), op=MPI.SUM) / comm.allreduce(nodal["p"].size, op=MPI.SUM)
dist, idx = cKDTree(xy_run).query(problem.V.tabulate_dof_coordinates()[:, :2])
assert dist.max() < 1e-10, "the two meshes should have the same vertices"
problem.z.x.array[:] = 1.0 / nt_run[idx]
problem.lam = 1.0 / (cfg.L * P_run)
newton = SteadySolver(problem).solve()
Yc_steady = problem.Yc()
zmin_steady = problem.z_range()[0]
n_diff = comm.allreduce(float(np.max(np.abs(1.0 / problem.z.x.array - nt_run[idx]))), op=MPI.MAX)
say(f"steady solver from the final state: {newton.iterations} Newton steps, Yc = {Yc_steady:+.5f}, "
    f"z_min = {zmin_steady:.4g}; |Yc(run) - Yc(steady)| = {abs(res.Yc_final - Yc_steady):.1e}, "
    f"max |n_run - n_steady| = {n_diff:.1e}")
# -

# ### The animation, from the VTK series
#
# Rank 0 reads `density.pvd` back with pyvista: its times are those of the
# run's snapshots, exactly; each time is one `UnstructuredGrid` with the
# point arrays `density` and `temperature`.  Same colour limits for every
# frame (the range over all frames), so that the colours compare across
# time; the driving wall $x = 1$ is the red line.

# +
movie = None
if comm.rank == 0:
    pv = import_pyvista()
    reader = pv.get_reader(res.vtk)
    Yc_at = {s["t"]: s["Yc"] for s in res.snapshots}
    frames, times = [], []
    for t in reader.time_values:
        reader.set_active_time_value(t)
        frames.append(density_grid(reader.read())[0])        # the density point array of the file
        times.append((t, Yc_at[t]))
    say(f"read back {Path(res.vtk).name} with pyvista: {reader.number_time_points} times, point arrays "
        f"{list(reader.read()[0].point_data.keys())}")
    head = f"L = {L:g}, f = {f:g}, Delta = {delta:g} ({crs_label(crs.name)}, D = {cfg.D:g}, {cfg.nx}x{cfg.ny} P1)"
    titles = [f"{head}: t = {t:.3g}, Yc = {yc:+.3f}" for t, yc in times]
    short = [f"t = {t:.3g}, Yc = {yc:+.3f}" for t, yc in times]
    # the static strip: the start, the frames where |Yc| first passes 10, 50, 90 % of its final value, the end
    yc = np.abs([y for _, y in times])
    pick = [0] + [int(np.argmax(yc >= q * yc[-1])) for q in (0.1, 0.5, 0.9)] + [len(times) - 1]
    movie = density_animation(frames, delta, out / "evolve_density", titles, fmt=args.movie, fps=4.0,
                              strip_titles=short, strip_index=pick,
                              caption=head + "; time in heat-diffusion units")
    say(f"animation: {movie['movie'] or '(none)'} ({movie['format']}, {movie['frames']} frames); "
        f"snapshot strip: {movie['strip']}")
movie = comm.bcast(movie, root=0)
say("demo result:", json.dumps({
    "t_end": res.t_end, "steps": res.steps, "Yc_final": res.Yc_final, "Yc_steady": Yc_steady,
    "z_min_final": res.z_min_final, "z_min_steady": zmin_steady, "n_max_diff": n_diff,
    "newton_steps_steady": newton.iterations, "n_clusters_final": res.n_clusters_final,
    "mass_drift": res.mass_drift, "rate_final": res.rate_final, "delta_c": st.delta_c,
    "growth_rate": rate_run, "growth_rate_quasistatic": rate_qs,
    "movie": movie["movie"], "movie_format": movie["format"], "strip": movie["strip"], "frames": movie["frames"],
    "xdmf": res.xdmf, "vtk": res.vtk, "vtk_times": comm.bcast([t for t, _ in times] if comm.rank == 0 else None),
    "snapshot_times": [s["t"] for s in res.snapshots], "tiny": tiny, "seconds": time.perf_counter() - t_start}))
# -
