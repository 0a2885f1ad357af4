# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # A symmetry-broken 2D steady state, exported for ParaView
#
# This demo computes one steady state of the driven granular gas in the box
# $[0,1]\times[0,\Delta]$ with the 2D solver
# ({py:class}`fegran.steady.problem.SteadyProblem`,
# {py:class}`fegran.steady.solver.SteadySolver`), at $\mathcal{L} = 12500$,
# $f = 0.030$, $\Delta = 1.0$.  There the strip state is unstable
# ($\Delta_c = 0.841$) and a second, laterally asymmetric state exists: the
# cluster at the far wall $x = 0$ slides toward one corner.
#
# Newton is started from the strip state plus a *finite* amount of the
# critical lateral mode, $z = Z(x) + A\cos(\pi\eta)\,Y(x)/F(Z)$.  The start
# matters: from a *small* perturbation (or from the strip itself) Newton
# falls back to the strip state, which is also a solution at every
# $\Delta$ (unstable above $\Delta_c$, but Newton does not care).  The demo
# shows both.  The broken state's centre of mass is compared with the weakly
# nonlinear prediction (MT420) of {py:mod}`fegran.wnl.coefficients`.
#
# The state is written twice, with the fields `z`, `n = 1/z` (the density
# $n/n_c$), `T`, `psi` on the physical box: as XDMF (`steady2d.xdmf` + `.h5`,
# for ParaView's Xdmf3 reader) and as VTK (`steady2d.vtu`; under MPI
# `steady2d.pvtu` with one piece `steady2d_p<rank>.vtu` per rank), which
# `pyvista.read` opens as one `UnstructuredGrid` with those point arrays.
# The figure is drawn from the VTK file read back with `pyvista.read`: the
# density $n/n_c$, rendered off-screen, with the driving wall marked.
#
#     .venv/bin/python demos/demo_steady2d.py [--tiny] [--out DIR]
#     mpirun -n 2 .venv/bin/python demos/demo_steady2d.py --tiny
#
# ## Equations
#
# Unknowns: the inverse density $z = n_c/n$ on the reference square
# $(x, \eta)$, $y = \Delta\eta$, and the global multiplier $\lambda$ of the
# driving-wall condition (F40).  With a test function $v$ and the physical
# gradient $\nabla = (\partial_x, \Delta^{-1}\partial_\eta)$:
#
# $$
# \int F(z)\,\nabla z\cdot\nabla v\;dx\,dy + \mathcal{L}\int Q(z)\,v\;dx\,dy
#   - \mathcal{L}\lambda\int_{x=1} H(z)\,v\;dy = 0,\qquad
# \frac{1}{\Delta}\int z^{-1}\,dx\,dy = f ,
# $$
#
# (F20)-(F60); the elastic walls $x = 0$, $y = 0, \Delta$ are natural
# (zero flux).  Newton's matrix is bordered by the $\lambda$ column and the
# mass row, solved by MUMPS; the bound $z \ge 1$ (close packing) is
# enforced by PETSc's active-set SNES (`vinewtonrsls`).  The order
# parameter is the lateral centre of mass (cmass)
#
# $$
# Y_c = \frac{\int y'\, z^{-1}\,dx\,dy}{\Delta\int z^{-1}\,dx\,dy},\qquad y' = y - \Delta/2 .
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
from fegran.figures.base import crs_label
from fegran.figures.fields import density_png
from fegran.base.dolfinx_compat import import_pyvista
from fegran.base.io import read_fields, state_functions, write_state, write_vtk
from fegran.steady.problem import SteadyProblem
from fegran.steady.solver import SteadySolver
from fegran.strip.stability import solve_stability
from fegran.wnl.coefficients import wnl_coefficients

comm = MPI.COMM_WORLD


def say(*a):
    """Print on rank 0 only."""
    if comm.rank == 0:
        print(*a, flush=True)


# -

# Settings.  The mesh is graded toward $x = 0$, where the density varies
# fastest; crossed diagonals keep it mirror-symmetric about $y = \Delta/2$,
# so the discrete problem has the pitchfork's symmetry exactly.

# +
parser = argparse.ArgumentParser(description="one 2D steady state, XDMF + VTK + PNG (demo)")
parser.add_argument("--tiny", action="store_true", help="coarse and fast (seconds)")
parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "output"), help="output directory")
args, _ = parser.parse_known_args()
tiny = args.tiny or os.environ.get("FEGRAN_DEMO_TINY") == "1"
out = Path(args.out)

L, f, delta = 12500.0, 0.030, 1.0
crs = get_crs("grossman")
nx, ny = (24, 12) if tiny else (128, 64)
A_small, A_large = 0.5, 8.0      # amplitudes of the critical mode in the start (psi units, Y(0) = 1)
t_start = time.perf_counter()
# -

# The 1D marginal stability at $(\mathcal{L}, f)$: the box is unstable if
# $\Delta > \Delta_c$.

# +
st = solve_stability(L, f, crs)
say(f"L = {L:g}, f = {f:g} ({crs.name} CRs): Delta_c = {st.delta_c:.5g}; this box Delta = {delta:g} "
    f"= {delta / st.delta_c:.3f} Delta_c")
# -

# ### The problem and the solver
#
# `SteadyProblem` holds mesh, space, forms and functionals; `SteadySolver`
# wraps PETSc SNES around the bordered system (its options are a plain
# dictionary; `preset="lu"` is MUMPS).

# +
problem = SteadyProblem(L, f, delta, crs=crs, nx=nx, ny=ny, degree=1, comm=comm)
solver = SteadySolver(problem, preset="lu")
say(f"mesh {nx} x {ny} (P1), {problem.ndofs} unknowns on {comm.size} rank(s)")
# -

# ### A small perturbation falls back to the strip

# +
problem.initial_guess(perturb=A_small)
res = solver.solve()
Yc_small = problem.Yc()
say(f"start strip + {A_small:g} x mode: {res.iterations} Newton steps -> Yc = {Yc_small:+.2e} (the strip)")
# -

# ### A finite perturbation finds the broken state

# +
problem.initial_guess(perturb=A_large)
res = solver.solve()
d = problem.diagnostics()
say(f"start strip + {A_large:g} x mode: {res.iterations} Newton steps -> Yc = {d['Yc']:+.5f}, "
    f"z in [{d['z_min']:.4g}, {d['z_max']:.4g}], mass error {d['mass_error']:.1e}")
# -

# The weakly nonlinear prediction (MT420),
# $|Y_c| = 2\pi^{-2}B^{-1/2}(\Delta/\Delta_c - 1)^{1/2}$, from the 1D
# ODEs of the second-order theory (an independent computation):

# +
w = wnl_coefficients(L, f, crs)
Yc_wnl = w.yc_coefficient * math.sqrt(delta / w.delta_c - 1.0)
say(f"MT420: B = {w.B:.4g} ({w.bifurcation}), |Yc| = {Yc_wnl:.5f}; 2D FE |Yc| = {abs(d['Yc']):.5f} "
    f"({100 * (abs(d['Yc']) / Yc_wnl - 1):+.1f} %)")
# -

# ### Output: XDMF and VTK files, and a PNG drawn from the VTK file
#
# {py:func}`fegran.base.io.state_functions` evaluates the output fields once;
# {py:func}`fegran.base.io.write_state` writes them as XDMF (atomically: the
# `.xdmf` appears only when its `.h5` is complete) and
# {py:func}`fegran.base.io.write_vtk` as VTK (each piece atomically, the `.pvtu`
# after its pieces).  Both hold the physical box $y = \Delta\eta$.

# +
fields = state_functions(problem)
xdmf = write_state(out / "steady2d.xdmf", problem, functions=fields)
vtk = write_vtk(out / "steady2d", problem, functions=fields)
say(f"fields written to {xdmf} (+ .h5, XDMF) and {vtk} (VTK{', one piece per rank' if comm.size > 1 else ''})")
# -

# The figure: rank 0 reads the VTK file back with pyvista and draws its
# `n` array ({py:func}`~fegran.figures.fields.density_png` takes the pyvista grid).

# +
png = vtk_info = None
if comm.rank == 0:
    pv = import_pyvista()
    grid = pv.read(vtk)                      # one UnstructuredGrid, point arrays z, n, T, psi
    vtk_info = {"type": type(grid).__name__, "points": grid.n_points, "cells": grid.n_cells,
                "arrays": list(grid.point_data.keys()), "n_max": float(grid.point_data["n"].max()),
                "height": float(grid.bounds[3])}
    say(f"read back {vtk.name} with pyvista.read: {vtk_info['type']}, {grid.n_points} points, {grid.n_cells} "
        f"cells, point arrays {vtk_info['arrays']}, max n/n_c = {vtk_info['n_max']:.4g}, "
        f"box height {vtk_info['height']:g}")
    png = density_png(grid, out / "steady2d_density.png",
                      f"L = {L:g}, f = {f:g}, Delta = {delta:g} ({crs_label(crs.name)}; {nx}x{ny} P1): "
                      f"broken steady state, Yc = {d['Yc']:+.4f}")
    say(f"figure (from {vtk.name}): {png}")
# -

# Reading the XDMF file back (meshio) gives the same density:

# +
if comm.rank == 0:
    pts, tri, data = read_fields(xdmf)
    say(f"read back: {len(pts)} vertices, {len(tri)} triangles, fields {sorted(data)}, "
        f"max n/n_c = {data['n'].max():.4g} (1/z_min = {1 / d['z_min']:.4g}), box height {pts[:, 1].max():g}")

say("demo result:", json.dumps({
    "Yc": d["Yc"], "Yc_small_start": Yc_small, "Yc_mt420": Yc_wnl, "delta_c": st.delta_c, "z_min": d["z_min"],
    "mass_error": d["mass_error"], "lam": d["lam"], "ndofs": d["ndofs"], "ranks": comm.size,
    "xdmf": str(xdmf), "vtk": str(vtk), "vtk_read": vtk_info, "png": str(png), "tiny": tiny,
    "seconds": time.perf_counter() - t_start}))
# -
