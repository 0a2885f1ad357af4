# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
# ---

# # Strip state and its marginal stability
#
# This demo shows the one-dimensional half of the study of Livne, Meerson &
# Sasorov (2002), a gas of nearly elastic hard disks in the box
# $[0,1]\times[0,\Delta]$ driven by the wall $x = 1$:
#
# - the *strip state* $Z(x)$ (laterally uniform cluster at the far wall
#   $x = 0$) at $\mathcal{L} = 1.25\cdot 10^4$, $f = 0.030$, computed by
#   shooting ({py:func}`fegran.strip.shooting.shoot`) and by dolfinx finite
#   elements ({py:func}`fegran.strip.fe.solve_strip_fe`), which agree;
# - its marginal stability (F130)-(F150) by SLEPc
#   ({py:func}`fegran.strip.stability.solve_stability`): $\sigma_{\min}$,
#   $k_c$ and the critical aspect ratio $\Delta_c = \pi/k_c$;
# - the marginal curve $\Delta_c(f)$ at $\mathcal{L} = 1.25\cdot10^4$ (the
#   left curve of the paper's Fig. 1), as a PNG.
#
# The FE strip state and its critical mode are written as a VTK file,
# `strip_state.vtu` (the P2 nodes of the 1D mesh, point arrays `z`, `n`,
# `Y`); the figure of the state is drawn from that file, read back with
# `pyvista.read`.
#
# Run it with the project's interpreter:
#
#     .venv/bin/python demos/demo_strip_stability.py [--tiny] [--out DIR]
#
# `--tiny` (or `FEGRAN_DEMO_TINY=1`) uses coarse meshes and few points so
# that the demo runs in seconds (it is how `tests/test_demos.py` runs it).
# The 1D problems live on `MPI.COMM_SELF`: under `mpirun` every rank
# computes the same numbers, and rank 0 prints and writes the figures.
#
# ## Equations
#
# The unknown is the scaled inverse density $z = n_c/n \ge 1$ ($z = 1$ is
# hexagonal close packing).  The strip state solves (F20)-(F60) without $y$:
#
# $$
# (F(Z) Z')' = \mathcal{L}\, Q(Z), \qquad Z'(0) = 0, \qquad
# F Z'(1) = \mathcal{L}\lambda H(Z(1)), \qquad \int_0^1 Z^{-1}\,dx = f ,
# $$
#
# with the multiplier $\lambda$ of the wall condition (F40) a global unknown
# whose equation is the mass constraint (F60).  The finite-element weak form:
# find $(z, \lambda)$ such that for all test functions $v$
#
# $$
# \int_0^1 F(z)\, z' v'\,dx + \mathcal{L}\int_0^1 Q(z)\, v\,dx
#  - \mathcal{L}\lambda H(z(1))\, v(1) = 0, \qquad \int_0^1 z^{-1}dx = f .
# $$
#
# Perturbing $\psi = \Psi(x) + \varphi(x) e^{iky}$ gives the eigenproblem
# (F130)-(F150), $-\varphi'' + \mathcal{L} Q_\Psi \varphi = \sigma\varphi$,
# $\varphi'(0) = 0$, $\varphi'(1) = \beta\varphi(1)$, $\sigma = -k^2$; its weak form
#
# $$
# \int_0^1 \varphi' v' + \mathcal{L}\int_0^1 Q_\Psi \varphi v - \beta\varphi(1)v(1)
#  = \sigma \int_0^1 \varphi v .
# $$
#
# A box is unstable when the longest lateral mode $k = \pi/\Delta$ has
# $k < k_c = \sqrt{-\sigma_{\min}}$, i.e. for $\Delta > \Delta_c = \pi/k_c$.
#
# ## Implementation

# +
import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

import dolfinx.fem

from fegran.base.dolfinx_compat import import_pyvista
from fegran.base.atomic import save_figure
from fegran.constitutive.relations import get_crs
from fegran.figures.base import crs_label, marginal_curve_png, new_figure
from fegran.base.io import write_vtk_functions
from fegran.strip.stability import delta_c_crossings, instability_interval, marginal_curve, solve_stability
from fegran.strip.shooting import shoot
from fegran.strip.fe import errors_against, solve_strip_fe

rank0 = MPI.COMM_WORLD.rank == 0


def say(*a):
    """Print on rank 0 only."""
    if rank0:
        print(*a, flush=True)


# -

# Settings: the paper's $\mathcal{L}$, one point inside the instability
# interval ($f = 0.030$, where docs/model.md tabulates $\sigma_{\min} = -13.948$)
# and the paper's showcase $f = 0.0378$.

# +
parser = argparse.ArgumentParser(description="strip state and marginal stability (demo)")
parser.add_argument("--tiny", action="store_true", help="coarse and fast (seconds)")
parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "output"), help="output directory")
args, _ = parser.parse_known_args()
tiny = args.tiny or os.environ.get("FEGRAN_DEMO_TINY") == "1"
out = Path(args.out)

L = 12500.0                  # the paper's script-L
f = 0.030                    # inside the instability interval
f_paper = 0.0378             # the paper's showcase point
crs = get_crs("grossman")    # Grossman et al. CRs, a = 1 - sqrt(3/8)
cells = 40 if tiny else 200  # graded P2 mesh of [0, 1] (cells cluster toward x = 0)
n_curve = 6 if tiny else 40  # points of the marginal curve
n_scan = 12 if tiny else 24  # scan points of the search for (f1, f2)
t_start = time.perf_counter()
# -

# ### The strip state, two ways
#
# Shooting integrates the ODE from $x = 0$ with a root search on $Z(0)$
# so that the mass integral equals $f$ (tolerance $10^{-12}$); the finite
# element solve is a bordered Newton iteration for $(z, \lambda)$ on a
# mesh graded toward the dense wall $x = 0$.

# +
strip = shoot(L, f, crs)
fe = solve_strip_fe(L, f, crs, cells=cells, degree=2)
err = errors_against(fe, strip)
say(f"strip state at L = {L:g}, f = {f:g} ({crs.name} CRs):")
say(f"  shooting        : Z(0) = {strip.z0:.8g}, Z(1) = {strip.z1:.8g}, lambda = {strip.lam:.10g}")
say(f"  FE (P2, {cells} cells): Z(0) = {fe.z0:.8g}, Z(1) = {fe.z1:.8g}, lambda = {fe.lam_h:.10g}")
say(f"  max nodal |z_h - Z| = {err['max']:.2e}, ||z_h - Z||_L2 = {err['L2']:.2e}, "
      f"{len(fe.newton_steps)} Newton steps")
# -

# ### Marginal stability at one point
#
# SLEPc solves the generalised eigenproblem with shift-and-invert at a
# proven lower bound of the spectrum, so the eigenvalues found are the
# smallest ones.

# +
st = solve_stability(L, f, crs, state=fe, cells=cells)
say(f"marginal stability at f = {f:g}: sigma_min = {st.sigma_min:.6g}, k_c = {st.kc:.6g}, "
      f"Delta_c = pi/k_c = {st.delta_c:.6g}")
st_paper = solve_stability(L, f_paper, crs, cells=cells)
say(f"at the paper's f = {f_paper:g}: sigma_min = {st_paper.sigma_min:+.4g} -> "
      + (f"Delta_c = {st_paper.delta_c:.4g}" if st_paper.unstable else
         "the strip is linearly stable (the paper reports Delta_c ~ 1.28: the known fidelity gap, docs/model.md)"))
# -

# ### The fields as VTK
#
# The FE state $z_h$ (P2), the density $n/n_c = 1/z_h$ and the critical
# mode $Y$ at the same nodes, as one VTK file of the 1D mesh (Lagrange
# curve cells) by {py:func}`fegran.base.io.write_vtk_functions`.  The 1D problems
# live on `MPI.COMM_SELF`: rank 0 writes.

# +
V = fe.z_h.function_space
fields = {"z": fe.z_h.x.array, "n": 1.0 / fe.z_h.x.array, "Y": st.Y_at(V.tabulate_dof_coordinates()[:, 0])}
funcs = []
for name, values in fields.items():
    u = dolfinx.fem.Function(V, name=name)
    u.x.array[:] = values
    funcs.append(u)
vtk_strip = write_vtk_functions(out / "strip_state", funcs, MPI.COMM_SELF) if rank0 else None
say(f"strip state and critical mode written to {vtk_strip}")
# -

# A picture of the state and its critical mode, from the VTK file: density
# $n/n_c = 1/Z$ (log scale: it falls by two decades from the cluster to the
# driving wall) and the eigenfunction $Y(x)$, normalised $Y(0) = 1$ (F140),
# against the shooting solution.

# +
png_strip = out / "strip_state.png"
x = np.linspace(0.0, 1.0, 401)
vtk_read = None
if rank0:
    grid = import_pyvista().read(vtk_strip)              # UnstructuredGrid: the nodes, arrays z, n, Y
    order = np.argsort(grid.points[:, 0])
    xv = grid.points[order, 0]
    nv, Yv = (np.asarray(grid.point_data[k])[order] for k in ("n", "Y"))
    vtk_read = {"points": int(grid.n_points), "arrays": list(grid.point_data.keys()),
                "max_n_error": float(np.max(np.abs(nv - 1.0 / strip.Z_at(xv))))}
    say(f"read back {vtk_strip.name} with pyvista.read: {grid.n_points} nodes, arrays {vtk_read['arrays']}; "
        f"max |n_h - 1/Z_shooting| at the nodes = {vtk_read['max_n_error']:.1e}")
    fig, ax = new_figure(figsize=(6.0, 3.8))      # a matplotlib Figure on its own Agg canvas (no pyplot)
    ax.semilogy(x, 1.0 / strip.Z_at(x), "k-", lw=1.5, label="shooting")
    ax.semilogy(xv, nv, "o", ms=2.5, mfc="none", color="C0", label=f"FE, P2, {cells} cells (nodes, {vtk_strip.name})")
    ax.axvline(1.0, color="red", lw=3)
    ax.text(0.985, 0.5, "driving wall x = 1", color="red", rotation=90, ha="right", va="center",
            transform=ax.get_xaxis_transform())
    ax.set_xlabel(r"$x / L_x$  (elastic wall at $x = 0$)")
    ax.set_ylabel(r"density $n/n_c = 1/Z(x)$")
    bx = ax.twinx()
    bx.plot(xv, Yv, "C2--", lw=1.2, label=r"critical mode $Y(x)$, $Y(0)=1$ (nodes)")
    bx.set_ylabel(r"$Y(x)$ (F130-F150)", color="C2")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = bx.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower left")
    ax.set_title(f"Strip state and critical mode, L = {L:g}, f = {f:g} ({crs_label(crs.name)});\n"
                 rf"$\Delta_c = \pi/k_c$ = {st.delta_c:.4g}; scaled, dimensionless units", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, png_strip, dpi=130)          # atomic: written under a temporary name, then renamed
# -

# ### The marginal curve
#
# The instability interval $(f_1, f_2)$, where $\sigma_{\min}(f) < 0$, is
# found by a scan and Brent's method; $\Delta_c(f)$ is sampled inside it.
# The matched points $f^*$ where fegran's own $\Delta_c = 1.28$ (the
# paper's value at its $f = 0.0378$) lie on both sides of the minimum.

# +
f1, f2 = instability_interval(L, crs, n_scan=n_scan, cells=cells)
curve = marginal_curve(L, crs, n=n_curve, interval=(f1, f2), cells=cells)
f_star = delta_c_crossings(L, 1.28, crs, curve=curve, cells=cells)
png_curve = out / "marginal_curve.png"
if rank0:
    marginal_curve_png(curve, png_curve, L_paper=L)
i = int(np.nanargmin(curve.delta_c))
say(f"instability interval at L = {L:g}: f1 = {f1:.6g}, f2 = {f2:.6g}")
say(f"smallest sampled Delta_c = {curve.delta_c[i]:.4g} at f = {curve.f[i]:.4g}; "
      f"Delta_c = 1.28 at f* = {', '.join(f'{v:.6g}' for v in f_star)}")
say(f"figures: {png_strip}, {png_curve}")
# -

# The last line is a JSON summary (checked by `tests/test_demos.py`).

# +
seconds = time.perf_counter() - t_start
say("demo result:", json.dumps({
    "z0_shooting": strip.z0, "z0_fe": fe.z0, "lam_shooting": strip.lam, "lam_fe": fe.lam_h,
    "sigma_min": st.sigma_min, "delta_c": st.delta_c, "sigma_min_paper_f": st_paper.sigma_min,
    "f1": f1, "f2": f2, "f_star": f_star, "png": [str(png_strip), str(png_curve)],
    "vtk": str(vtk_strip) if rank0 else None, "vtk_read": vtk_read,
    "tiny": tiny, "seconds": seconds}))
# -
