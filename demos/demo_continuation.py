# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Continuation through the symmetry-breaking pitchfork
#
# This demo follows the steady states of the driven granular gas as the
# aspect ratio $\Delta$ of the box grows, at $\mathcal{L} = 12500$,
# $f = 0.030$ (a supercritical point by the weakly nonlinear analysis):
#
# - the strip branch (laterally uniform, $Y_c = 0$) from $\Delta = 0.75$
#   by pseudo-arclength continuation in $\Delta$;
# - the pitchfork on it, where the lowest mirror-odd eigenvalue of the
#   linearised problem crosses zero, compared with the 1D critical aspect
#   ratio $\Delta_c = \pi/k_c$ of (F130)-(F150);
# - both broken branches ($\pm Y_c$, mirror images) from the pitchfork, by
#   amplitude steps in $Y_c$ and then pseudo-arclength;
# - the bifurcation curve $|Y_c|(\Delta)$ against the weakly nonlinear
#   prediction (MT420) of {py:mod}`fegran.wnl.coefficients`: the paper's Fig. 3;
# - the end states of the two branches as VTK files
#   (`continuation_end_plus.vtu`, `continuation_end_minus.vtu`; `.pvtu` +
#   one piece per rank under MPI) with the fields `z`, `n`, `T`, `psi` on
#   the physical box, read back with `pyvista.read`: the density picture of
#   the + end state is drawn from its file, and the mirror symmetry of the
#   two branches is checked on the files.
#
# The driver is {py:class}`fegran.continuation.driver.DeltaContinuation`; it takes
# the {py:class}`~fegran.steady.problem.SteadyProblem` and solves its bordered
# Newton system with {py:class}`~fegran.steady.solver.SteadySolver`, with one
# extra scalar unknown, $\Delta$.
#
#     .venv/bin/python demos/demo_continuation.py [--tiny] [--out DIR]
#
# ## Equations
#
# The steady problem (F20)-(F60) in weak form on the reference square
# ($y = \Delta\eta$, so $\Delta$ is a constant in the forms and never
# changes the mesh), unknowns $x = (z, \lambda, \Delta)$:
#
# $$
# R(z,\lambda,\Delta; v) = \int F(z)\nabla z\cdot\nabla v + \mathcal{L}\int Q(z) v
#   - \mathcal{L}\lambda\int_{x=1} H(z) v = 0,\qquad
# G(z) = \frac{1}{\Delta}\int z^{-1} - f = 0 ,
# $$
#
# closed by the pseudo-arclength equation
# $\langle t_k, x - x_k\rangle_W = \delta s$ (tangent $t_k$, weighted inner
# product: relative density change) along a branch, or by the amplitude
# equation $Y_c(z) = Y_c^*$ next to the pitchfork, where $\Delta$ is a bad
# parameter ($\Delta - \Delta_{bif} \propto Y_c^2$).  The weakly nonlinear
# curve is
#
# $$
# |Y_c| = \frac{2}{\pi^2 B^{1/2}}\left(\frac{\Delta}{\Delta_c} - 1\right)^{1/2}
# \qquad (\mathrm{MT420}),\qquad B > 0 \text{ (supercritical)} .
# $$
#
# ## Implementation

# +
import argparse
import json
import math
import os
import time
from pathlib import Path

from mpi4py import MPI

from fegran.constitutive.relations import get_crs
from fegran.base.dolfinx_compat import import_pyvista
from fegran.continuation.driver import DeltaContinuation
from fegran.figures.base import crs_label, plot_bifurcation_curve
from fegran.figures.fields import density_png
from fegran.base.io import write_vtk
from fegran.steady.problem import SteadyProblem
from fegran.wnl.coefficients import wnl_coefficients

comm = MPI.COMM_WORLD


def say(*a):
    if comm.rank == 0:
        print(*a, flush=True)


# -

# Settings.  P2 elements put the discrete pitchfork within $10^{-5}$ of the
# 1D $\Delta_c$ already on a 32 x 12 mesh; the tiny setting (P1, 16 x 8) is
# about 1 % off, enough to see the picture.

# +
parser = argparse.ArgumentParser(description="continuation through the pitchfork (demo)")
parser.add_argument("--tiny", action="store_true", help="coarse and fast (seconds)")
parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "output"), help="output directory")
args, _ = parser.parse_known_args()
tiny = args.tiny or os.environ.get("FEGRAN_DEMO_TINY") == "1"
out = Path(args.out)

L, f = 12500.0, 0.030
crs = get_crs("grossman")
delta_start, delta_stop = (0.75, 0.95) if tiny else (0.75, 1.3)
nx, ny, degree = (16, 8, 1) if tiny else (32, 12, 2)
# growth rates (fegran.steady.stability) at every point: filled = stable in the figure; skipped when tiny
stability = None if tiny else "quasistatic"
t_start = time.perf_counter()
# -

# The weakly nonlinear coefficients at $(\mathcal{L}, f)$: $\Delta_c$, $B$
# and the MT420 prefactor.

# +
w = wnl_coefficients(L, f, crs)
say(f"L = {L:g}, f = {f:g} ({crs.name} CRs): Delta_c = {w.delta_c:.6g}, B = {w.B:.4g} ({w.bifurcation}), "
    f"MT420: |Yc| = {w.yc_coefficient:.4g} (Delta/Delta_c - 1)^(1/2)")
# -

# ### The continuation
#
# One call runs the strip branch, locates the pitchfork (Brent's method on
# the lowest odd eigenvalue, a strip solve per trial $\Delta$) and traces
# the two broken branches to `delta_stop`.

# +
problem = SteadyProblem(L, f, delta_start, crs=crs, nx=nx, ny=ny, degree=degree, comm=comm)
driver = DeltaContinuation(problem, max_delta_step=0.05, stability=stability)
result = driver.run(delta_start, delta_stop, branches=(+1, -1))
say(f"mesh {nx} x {ny} P{degree}, {problem.ndofs} unknowns; {result.seconds:.1f} s")
say(f"pitchfork: Delta_bif = {result.delta_bif:.6g} (1D Delta_c = {w.delta_c:.6g}, "
    f"{100 * (result.delta_bif / w.delta_c - 1):+.3f} %)")
for b in result.branches:
    say(f"branch {b.name}: {len(b.points)} points, {b.status}, folds: {len(b.folds)}")
# -

# The table of the + branch against MT420 (the weakly nonlinear curve is an
# expansion in $\Delta/\Delta_c - 1$: it should agree close to the
# pitchfork and drift away from it).

# +
plus = next(b for b in result.branches if b.sign > 0)
minus = next(b for b in result.branches if b.sign < 0)
say(f"{'Delta':>8s} {'Yc (2D FE)':>11s} {'MT420':>8s} {'stable':>7s}")
rows = sorted(set(range(0, len(plus.points), max(1, len(plus.points) // 8))) | {len(plus.points) - 1})
for p in (plus.points[i] for i in rows):
    mt = w.yc_coefficient * math.sqrt(max(p.delta / w.delta_c - 1.0, 0.0))
    say(f"{p.delta:8.4f} {p.Yc:+11.5f} {mt:8.5f} {str(p.stable):>7s}")
end = plus.points[-1]
mt_end = w.yc_coefficient * math.sqrt(end.delta / w.delta_c - 1.0)
mirror = abs(minus.points[-1].Yc + end.Yc)
say(f"mirror symmetry: Yc(+) + Yc(-) at Delta = {end.delta:g}: {mirror:.1e}")
# -

# ### The figure (the paper's Fig. 3 with fegran's continuation)

# +
series = [(plus.column("delta"), plus.column("Yc"), "2D continuation, branch +", [p.stable for p in plus.points]),
          (minus.column("delta"), minus.column("Yc"), "2D continuation, branch - (mirror)",
           [p.stable for p in minus.points]),
          (result.strip.column("delta"), result.strip.column("Yc"), "strip branch (Yc = 0)",
           [p.stable for p in result.strip.points])]
if stability is None:
    series = [s[:3] for s in series]
png = None
if comm.rank == 0:
    png = plot_bifurcation_curve(w.delta_c, w.yc_coefficient, out / "continuation_yc.png", series=series,
                                 delta_bif=result.delta_bif, L=L, f=f, crs=crs.name,
                                 title=rf"Fig. 3: $Y_c(\Delta)$ at L = {L:g}, f = {f:g} ({crs_label(crs.name)}): "
                                       f"MT420 and 2D continuation ({nx}x{ny} P{degree})")
say(f"figure: {png}")
# -

# ### The end states as VTK, read back with pyvista
#
# {py:func}`fegran.base.io.write_vtk` writes the last state of each branch.  From
# the files: the density of the + end state (the figure), and the mirror
# symmetry, $n_+(x, y) = n_-(x, \Delta - y)$ at every point.

# +
vtk = {}
for b in result.branches:
    driver.set_state(b.end_state)
    vtk[b.name] = write_vtk(out / f"continuation_end_{'plus' if b.sign > 0 else 'minus'}", problem)
say("end states written to " + ", ".join(str(v) for v in vtk.values()))
png_end = mirror_vtk = None
if comm.rank == 0:
    import numpy as np
    from scipy.spatial import cKDTree

    pv = import_pyvista()
    g_plus, g_minus = (pv.read(vtk[b.name]) for b in (plus, minus))
    pm = np.asarray(g_minus.points)
    dist, idx = cKDTree(np.asarray(g_plus.points)[:, :2]).query(np.column_stack([pm[:, 0], end.delta - pm[:, 1]]))
    mirror_vtk = float(np.max(np.abs(np.asarray(g_minus.point_data["n"]) - np.asarray(g_plus.point_data["n"])[idx])))
    say(f"read back with pyvista.read: {g_plus.n_points} points, arrays {list(g_plus.point_data.keys())}; "
        f"mirror symmetry max |n_-(x, y) - n_+(x, Delta - y)| = {mirror_vtk:.1e} "
        f"(points matched to {dist.max():.0e})")
    png_end = density_png(g_plus, out / "continuation_end_plus.png",
                          f"L = {L:g}, f = {f:g}, Delta = {end.delta:.4g} ({crs_label(crs.name)}; {nx}x{ny} "
                          f"P{degree}): end of branch +, Yc = {end.Yc:+.4f}")
    say(f"figure (from {vtk[plus.name].name}): {png_end}")
say("demo result:", json.dumps({
    "delta_bif": result.delta_bif, "delta_c": w.delta_c, "B": w.B, "yc_coefficient": w.yc_coefficient,
    "delta_end": end.delta, "Yc_end": end.Yc, "Yc_mt420_end": mt_end, "mirror_error": mirror,
    "branch_status": [b.status for b in result.branches], "n_points": [len(b.points) for b in result.branches],
    "png": str(png), "png_end": str(png_end), "vtk": {k: str(v) for k, v in vtk.items()},
    "mirror_error_vtk": mirror_vtk, "tiny": tiny, "seconds": time.perf_counter() - t_start}))
# -
