"""2D steady states (F20)-(F60): forms, bordered SNES, output, command line.

Each check compares with something computed independently: the 1D shooting
solution (below threshold the 2D state *is* the strip), finite differences
(Jacobian), the mirror symmetry of the box, a different unknown set
(amplitude-parametrised solve), a different number of MPI ranks, and a
different reader (pyvista/meshio) of the files written.
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx.fem

from fegran.base.dolfinx_compat import function_space, has_real_space
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.base.io import msh_to_xdmf, read_fields, read_json, read_mesh, write_state
from fegran.base.mesh import grade
from fegran.steady.problem import SteadyProblem
from fegran.steady.scalars import amplitude_scalar
from fegran.steady.solver import SteadySolver
from conftest import json_failure

#: the checks of the real-space multiplier run where the stack has one (dolfinx >= 0.9 with scifem)
needs_real_space = pytest.mark.skipif(not has_real_space(), reason="this stack has no real function space "
                                      "(dolfinx 0.5, or no scifem)")

L, F_AREA = 12500.0, 0.030
DELTA_BELOW = 0.7      # below Delta_c = 0.8412 (docs/model.md): the strip is the only state
DELTA_ABOVE = 1.0      # above: a broken state is reachable from strip + mode at fixed Delta
A_BROKEN = 8.0         # amplitude of the start that reaches it (see test_perturbed_start_breaks_symmetry)


def _errors_against_strip(p: SteadyProblem):
    """L2 and H1-seminorm errors of z against the shooting Z(x) (interpolated at degree p+3)."""
    W = function_space(p.mesh, p.degree + 3)
    Z = dolfinx.fem.Function(W)
    Z.interpolate(lambda x: p.strip.Z_at(x[0]))
    e = p.z - Z
    D = p.delta
    comm = p.comm

    def integral(expr):
        return comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(expr * D * ufl.dx)), op=MPI.SUM)

    l2 = math.sqrt(integral(e * e))
    h1 = math.sqrt(integral(e.dx(0) ** 2 + e.dx(1) ** 2 / D**2))
    return l2, h1


def _solve(delta, nx, degree=1, perturb=0.0, **kw):
    p = SteadyProblem(L, F_AREA, delta, nx=nx, ny=max(nx // 4, 2), degree=degree)
    p.initial_guess(perturb=perturb)
    res = SteadySolver(p, **kw).solve()
    return p, res


# --------------------------------------------------------------------------- below threshold
@pytest.mark.parametrize("degree,cells", [(1, (16, 32, 64)), (2, (8, 16, 32))])
def test_below_threshold_equals_strip_at_element_order(degree, cells):
    """Delta = 0.7 < Delta_c: the 2D solution is the strip; errors fall as h^(p+1) (L2), h^p (H1)."""
    rows = []
    for nx in cells:
        p, res = _solve(DELTA_BELOW, nx, degree)
        assert res.converged
        assert p.mass_error() < 1e-10                                  # (F60)
        assert abs(p.Yc()) < 1e-12                                     # no lateral structure
        l2, h1 = _errors_against_strip(p)
        rows.append((l2, h1, abs(p.lam / p.strip.lam - 1.0)))
    rows = np.array(rows)
    rates = np.log2(rows[:-1] / rows[1:])
    # measured: P1 (2.00, 1.00), P2 (2.99, 2.00); lam superconverges at 2p (2.00, 4.00)
    assert rates[-1, 0] == pytest.approx(degree + 1, abs=0.1)
    assert rates[-1, 1] == pytest.approx(degree, abs=0.1)
    assert rates[-1, 2] == pytest.approx(2 * degree, abs=0.2)
    # and the error is small in absolute terms, relative to z ~ 6..139
    assert rows[-1, 0] < (1e-3 if degree == 1 else 3e-5)


def test_start_perturbation_is_the_critical_mode():
    """``z = Z + A cos(pi eta) Y(x)/F(Z)``: linear in A, mirror-antisymmetric, Y(0) = 1 (F140)."""
    p = SteadyProblem(L, F_AREA, DELTA_ABOVE, nx=16, ny=8)
    Z = dolfinx.fem.Function(p.V)
    Z.interpolate(lambda x: p.strip.Z_at(x[0]))
    dz = {}
    for A in (1.0, 2.0, -2.0):
        p.initial_guess(perturb=A)
        dz[A] = p.z.x.array - Z.x.array
        assert p.lam == p.strip.lam
    assert np.allclose(dz[2.0], 2.0 * dz[1.0], rtol=1e-12, atol=1e-12)
    assert np.allclose(dz[-2.0], -dz[2.0], rtol=1e-12, atol=1e-12)
    X = p.V.tabulate_dof_coordinates()
    corner = np.argmin(X[:, 0] ** 2 + X[:, 1] ** 2)             # x = 0, eta = 0: cos = 1, Y = 1
    assert dz[1.0][corner] == pytest.approx(1.0 / p.crs.F(p.strip.z0), rel=1e-6)


# --------------------------------------------------------------------------- Jacobian, matrix
def test_bordered_jacobian_matches_finite_differences_and_is_exactly_preallocated():
    p = SteadyProblem(L, F_AREA, 1.1, nx=8, ny=4, degree=2)
    p.initial_guess(perturb=3.0)
    s = SteadySolver(p)
    sysm = s.system
    x = sysm.x.duplicate()
    sysm.state_to_vec(x)
    sysm.jacobian(None, x, sysm.A, sysm.A)
    info = sysm.A.getInfo(PETSc.Mat.InfoType.GLOBAL_SUM)
    assert info["nz_unneeded"] == 0 and info["nz_used"] == info["nz_allocated"]

    rng = np.random.default_rng(1)
    d = x.duplicate()
    with d as a:
        a[:] = rng.standard_normal(a.shape)
    Jd = x.duplicate()
    sysm.A.mult(d, Jd)
    eps = 1e-6
    Fp, Fm, xp = x.duplicate(), x.duplicate(), x.duplicate()
    for sgn, out in ((1.0, Fp), (-1.0, Fm)):
        x.copy(xp)
        xp.axpy(sgn * eps, d)
        sysm.residual(None, xp, out)
    fd = (Fp - Fm) / (2 * eps)
    # the border rows/columns are included: the mass row and the dR/dlam column
    assert (fd - Jd).norm() < 1e-6 * Jd.norm()


# --------------------------------------------------------------------------- above threshold
def test_perturbed_start_breaks_symmetry_and_mirror():
    """Delta = 1.0 > Delta_c: strip + A * mode converges to a broken state; -A gives its mirror.

    At Delta = 1.0 the starts with A >= 6 reach the broken state (A <= 5 fall back
    to the strip, as the issue warns); at Delta = 1.2 the broken state touches close
    packing and the basin is ragged, which is why this check runs at 1.0.
    """
    out = {}
    for A in (A_BROKEN, -A_BROKEN):
        p, res = _solve(DELTA_ABOVE, 32, perturb=A)
        assert res.converged
        out[A] = (p.Yc(), p.lam, p.mass_error(), p.z_range()[0])
    (yp, lp, mp, zp), (ym, lm, mm, zm) = out[A_BROKEN], out[-A_BROKEN]
    assert abs(yp) > 0.02                                    # measured 0.0526
    assert ym == pytest.approx(-yp, rel=1e-9)
    assert lm == pytest.approx(lp, rel=1e-12)
    assert lp < p.strip.lam - 1e-3                           # a different state from the strip
    assert max(mp, mm) < 1e-10
    assert 1.0 < zp < p.strip.z0                             # denser cluster than the strip
    assert zm == pytest.approx(zp, rel=1e-9)


def test_broken_state_lies_on_the_amplitude_parametrised_branch():
    """Independent route: fix Yc (cmass) and solve for Delta, from a different start.

    The bordered system then has two scalars (lam, Delta): the extension path a
    continuation driver uses.  It must return the Delta of the fixed-Delta solve.
    """
    p, _ = _solve(DELTA_ABOVE, 32, perturb=A_BROKEN)
    yc, lam = p.Yc(), p.lam
    q = SteadyProblem(L, F_AREA, 0.9, nx=32, ny=8)
    q.initial_guess(perturb=2.0)
    res = SteadySolver(q, extra_scalars=[amplitude_scalar(q, yc)]).solve()
    assert res.converged
    assert q.delta == pytest.approx(DELTA_ABOVE, rel=1e-8)
    assert q.lam == pytest.approx(lam, rel=1e-8)
    assert q.Yc() == pytest.approx(yc, rel=1e-10) and q.mass_error() < 1e-10


@needs_real_space
@pytest.mark.parametrize("degree", [1, 2])
def test_real_space_multiplier_gives_the_bordered_state(degree):
    """lam as a real-space unknown (dolfinx block forms) against the hand-bordered system.

    Two independent assemblies of the same equations (dolfinx assembles the
    border from the real space's dofmap; the bordered system adds a column
    and a row by hand): the broken state at Delta = 1.0 must agree to 1e-10.
    """
    states = {}
    for mult in ("border", "real"):
        p = SteadyProblem(L, F_AREA, DELTA_ABOVE, nx=24 // degree, ny=12 // degree, degree=degree)
        p.initial_guess(perturb=A_BROKEN)
        res = SteadySolver(p, multiplier=mult).solve()
        assert res.converged
        states[mult] = (p.z.x.array.copy(), p.lam, p.Yc(), res.iterations, p.mass_error())
    (zb, lb, yb, ib, mb), (zr, lr, yr, ir, mr) = states["border"], states["real"]
    assert abs(yb) > 0.02                                     # a broken state, not the strip
    assert np.max(np.abs(zr - zb)) < 1e-10 * np.max(np.abs(zb))
    assert lr == pytest.approx(lb, rel=1e-10) and yr == pytest.approx(yb, rel=1e-9, abs=1e-12)
    assert max(mb, mr) < 1e-10 and ir == ib                  # same Newton iterates, same count


@pytest.mark.skipif(has_real_space(), reason="this stack has a real function space")
def test_real_space_multiplier_is_refused_where_the_stack_has_none():
    p = SteadyProblem(L, F_AREA, DELTA_BELOW, nx=8, ny=4)
    with pytest.raises(ParameterError, match="multiplier"):
        SteadySolver(p, multiplier="real")


def test_close_packing_is_a_bound_with_complementarity(tmp_path):
    """Delta = 1.2: the broken state touches close packing; z >= 1 is an active bound, not a clip.

    Variational-inequality conditions at the solution: where z = 1 the residual
    pushes toward z < 1 (R_i > 0, "the gas would be denser than close packing"),
    elsewhere R_i = 0.  Plain Newton (no bound) fails from the same start.
    """
    p, res = _solve(1.2, 32, perturb=A_BROKEN)
    s = SteadySolver(p)
    r = s.system.owned_vector(p.residual_form)
    z = p.z.x.array[: s.system.n]
    active = z <= 1.0
    assert p.comm.allreduce(int(active.sum())) >= 1 and p.z_range()[0] == 1.0
    assert p.close_packed_dofs() == p.comm.allreduce(int(active.sum()))
    assert r[active].min() > 1e-4                                  # measured 0.017
    assert np.abs(r[~active]).max() < 1e-9 and p.mass_error() < 1e-10
    assert abs(p.Yc()) > 0.05
    q = SteadyProblem(L, F_AREA, 1.2, nx=32, ny=8)
    q.initial_guess(perturb=A_BROKEN)
    with pytest.raises(ConvergenceError):
        SteadySolver(q, options={"snes_type": "newtonls"}, bounds=False, failure_dir=str(tmp_path)).solve()


@pytest.mark.parametrize("preset", ["gmres-hypre", "gmres-gamg"])
def test_krylov_presets_on_the_reduced_system_of_an_active_bound(preset):
    """At Delta = 1.2 the bound z >= 1 is active: SNES-VI hands the Krylov solver reduced matrices.

    The border preconditioner must find the scalar rows inside them (their
    indices shift with the active set); the state must be LU's.
    """
    ref, _ = _solve(1.2, 32, perturb=A_BROKEN)
    p, r = _solve(1.2, 32, perturb=A_BROKEN, preset=preset)
    assert r.converged and p.close_packed_dofs() == ref.close_packed_dofs() >= 1
    assert p.lam == pytest.approx(ref.lam, rel=1e-9) and p.Yc() == pytest.approx(ref.Yc(), rel=1e-8)
    assert r.linear_iterations < 60 * r.iterations                 # a working preconditioner, not GMRES alone


def test_small_amplitude_branch_matches_the_weakly_nonlinear_curve():
    """Near the pitchfork the 2D branch follows (MT420): Delta = Delta_c (1 + B (pi^2 Yc/2)^2).

    Independent methods: the 2D nonlinear solve at fixed Yc (P2) against the
    1D weakly nonlinear coefficient B of :mod:`fegran.wnl.coefficients` and Delta_c of
    :mod:`fegran.strip.stability`.  Measured: supercriticality Delta - Delta_c
    agrees to 0.3 % at Yc = 0.005 (B = 2.6695; the 2D points give 2.677).
    """
    from fegran.wnl.coefficients import wnl_coefficients

    w = wnl_coefficients(L, F_AREA)
    yc = 0.005
    predicted = w.delta_c * (1.0 + w.B * (math.pi**2 * yc / 2.0) ** 2)
    p = SteadyProblem(L, F_AREA, 0.85, nx=32, ny=16, degree=2)
    p.initial_guess(perturb=0.5)
    res = SteadySolver(p, extra_scalars=[amplitude_scalar(p, yc)]).solve()
    assert res.converged and p.Yc() == pytest.approx(yc, rel=1e-10)
    assert w.B > 0                                                  # supercritical at f = 0.030
    assert p.delta - w.delta_c == pytest.approx(predicted - w.delta_c, rel=0.02)


# --------------------------------------------------------------------------- solvers, options
def test_krylov_amg_preset_and_user_options_agree_with_lu():
    ref, r_lu = _solve(DELTA_BELOW, 32)
    p, r = _solve(DELTA_BELOW, 32, preset="gmres-hypre")
    assert r.converged and r.linear_iterations > r.iterations     # really iterative
    assert p.lam == pytest.approx(ref.lam, rel=1e-9)
    # options in the PETSc database under the prefix beat the preset, without code changes
    db = PETSc.Options()
    db["fegran_test_ksp_type"] = "gmres"
    db["fegran_test_ksp_rtol"] = "1e-10"
    db["fegran_test_pc_type"] = "python"                          # fegran's border preconditioner
    db["fegran_test_border_pc_type"] = "gamg"
    try:
        q = SteadyProblem(L, F_AREA, DELTA_BELOW, nx=32, ny=8)
        q.initial_guess()
        s = SteadySolver(q, preset="lu", prefix="fegran_test_")
        assert (s.ksp_type, s.pc_type) == ("gmres", "python")
        r2 = s.solve()
        assert s.snes.getKSP().getPC().getPythonContext().pc0.getType() == "gamg"
        assert r2.linear_iterations > r2.iterations
        assert q.lam == pytest.approx(ref.lam, rel=1e-9)
    finally:
        for k in list(db.getAll()):
            if k.startswith("fegran_test_"):
                db.delValue(k)


def test_fegran_leaves_no_default_in_the_options_database():
    """fegran.base.petsc_options: defaults are in PETSc's database only while fegran configures or solves."""
    before = {k: v for k, v in PETSc.Options().getAll().items() if k.startswith("fegran_")}
    p, r = _solve(DELTA_BELOW, 16, preset="gmres-hypre")
    s = SteadySolver(p)                                   # a second solver: LU, its own defaults
    assert (s.ksp_type, s.pc_type) == ("preonly", "lu") and r.linear_iterations > r.iterations
    s.solve()
    after = {k: v for k, v in PETSc.Options().getAll().items() if k.startswith("fegran_")}
    assert after == before
    assert s.options["mat_mumps_icntl_7"] == "6" and s.options["snes_type"] == "vinewtonrsls"


def test_nonconvergence_raises_and_saves_a_finite_iterate(tmp_path):
    p = SteadyProblem(L, F_AREA, DELTA_ABOVE, nx=16, ny=8)
    p.initial_guess(perturb=A_BROKEN)
    s = SteadySolver(p, options={"snes_max_it": 1}, failure_dir=str(tmp_path))
    with pytest.raises(ConvergenceError) as e:
        s.solve()
    err = e.value
    assert len(err.history) == 2 and err.history[1] > 1e-6     # one step, far from converged
    assert err.path and err.path.endswith(".xdmf")
    pts, tri, data = read_fields(err.path)
    assert set(data) == {"z", "n", "T", "psi"}
    assert all(np.all(np.isfinite(v)) for v in data.values())
    assert data["z"].min() >= 1.0
    assert np.all(np.isfinite(p.z.x.array))                   # the problem is left finite too


# --------------------------------------------------------------------------- functionals
def test_functionals_on_prescribed_fields():
    """Yc (cmass) and the close-packed area on fields with known values."""
    p = SteadyProblem(L, F_AREA, 1.7, nx=16, ny=16, degree=2)
    c = 0.6      # n = 1/z = 1 + c (eta - 1/2): Yc = c/12 exactly (y from the box middle, /Delta)
    p.z.interpolate(lambda x: 1.0 / (1.0 + c * (x[1] - 0.5)))
    assert p.Yc() == pytest.approx(c / 12.0, rel=1e-5)
    p.z.interpolate(lambda x: 1.0 / (1.0 - c * (x[1] - 0.5)))      # mirror image
    assert p.Yc() == pytest.approx(-c / 12.0, rel=1e-5)
    xk = float(grade(np.array([4 / 16]), 3.0)[0])                   # a mesh line
    p.z.interpolate(lambda x: 1.0 + 50.0 * np.maximum(x[0] - xk, 0.0))
    assert p.close_packed_area() == pytest.approx(xk * 1.7, rel=1e-12)


# --------------------------------------------------------------------------- output
def test_xdmf_on_the_physical_box_read_by_meshio_and_pyvista(tmp_path):
    p, _ = _solve(DELTA_BELOW, 16)
    ref = p.mesh.geometry.x.copy()
    path = write_state(tmp_path / "s.xdmf", p)
    assert np.array_equal(p.mesh.geometry.x, ref)                   # reference mesh restored exactly
    assert sorted(q.name for q in tmp_path.iterdir()) == ["s.h5", "s.xdmf"]   # no temporary left
    pts, tri, d = read_fields(path)
    assert pts[:, 1].max() == pytest.approx(DELTA_BELOW)            # physical y = Delta eta
    # below threshold the written z is the strip at the written x (P1 error ~1e-2 here)
    assert np.max(np.abs(d["z"] / p.strip.Z_at(pts[:, 0]) - 1.0)) < 1e-2
    assert np.allclose(d["n"], 1.0 / d["z"])
    assert np.allclose(d["psi"], p.crs.psi(d["z"]), rtol=1e-12)
    wall = np.isclose(pts[:, 0], 1.0)
    assert d["T"][wall].mean() == pytest.approx(1.0, rel=1e-2)      # T scaled to the driving wall
    pytest.importorskip("pyvista")
    # VTK's XDMF reader runs in a child process: the PyPI VTK (Xdmf2 reader, bundled HDF5)
    # crashes on the HDF5 1.14 files of Debian 13 and must not take the test run with it.
    code = ("import sys, json, numpy as np, pyvista as pv; mb = pv.read(sys.argv[1]); "
            "print(json.dumps({'keys': list(mb.keys()), 'ymax': mb['z'].bounds[3], "
            "'z': np.sort(mb['z'].point_data['z']).tolist()}))")
    pr = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    if pr.returncode < 0:
        pytest.xfail(f"VTK's XDMF reader died with signal {-pr.returncode} (known on Debian 13); "
                     "pyvista reads fegran's VTK files instead")
    assert pr.returncode == 0, pr.stderr[-2000:]
    mb = json.loads(pr.stdout.strip().splitlines()[-1])
    assert {"z", "n", "T", "psi"} <= set(mb["keys"])
    assert mb["ymax"] == pytest.approx(DELTA_BELOW, rel=1e-6)
    assert np.allclose(mb["z"], np.sort(d["z"]), rtol=1e-6)


@pytest.mark.parametrize("fmt", ["gmsh22", "gmsh"])
def test_gmsh_msh_to_xdmf_and_solve_on_it(tmp_path, fmt):
    """A .msh (written by meshio here, as gmsh would from meshes/box_graded.geo) -> XDMF -> solve."""
    meshio = pytest.importorskip("meshio")
    nx, ny = 12, 6
    xs, ys = grade(np.linspace(0, 1, nx + 1), 3.0), np.linspace(0, 1, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    idx = lambda i, j: i * (ny + 1) + j  # noqa: E731
    tri = [t for i in range(nx) for j in range(ny)
           for t in ([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], [idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)])]
    lines = [[idx(nx, j), idx(nx, j + 1)] for j in range(ny)]
    if fmt == "gmsh22":     # with the driving-wall line elements, as gmsh writes them
        m = meshio.Mesh(pts, [("line", np.array(lines)), ("triangle", np.array(tri))],
                        cell_data={"gmsh:physical": [np.ones(len(lines), int), np.ones(len(tri), int)],
                                   "gmsh:geometrical": [np.full(len(lines), 2), np.ones(len(tri), int)]})
    else:                   # meshio's gmsh-4 writer needs entity data for mixed cells; triangles only
        m = meshio.Mesh(pts, [("triangle", np.array(tri))],
                        cell_data={"gmsh:physical": [np.ones(len(tri), int)],
                                   "gmsh:geometrical": [np.ones(len(tri), int)]})
    msh = tmp_path / "box.msh"
    meshio.write(str(msh), m, file_format=fmt, binary=False)
    xdmf = msh_to_xdmf(msh)
    mesh = read_mesh(xdmf, MPI.COMM_WORLD)
    assert mesh.topology.index_map(2).size_global == len(tri)
    p = SteadyProblem(L, F_AREA, DELTA_BELOW, mesh=mesh)
    p.initial_guess()
    SteadySolver(p).solve()
    assert p.lam == pytest.approx(p.strip.lam, rel=1e-3) and p.mass_error() < 1e-10


def test_bad_mesh_and_parameters_are_rejected():
    with pytest.raises(ParameterError, match="delta"):
        SteadyProblem(L, F_AREA, -1.0, nx=4, ny=4)
    with pytest.raises(ParameterError, match="degree"):
        SteadyProblem(L, F_AREA, 1.0, nx=4, ny=4, degree=3)
    p = SteadyProblem(L, F_AREA, 1.0, nx=8, ny=4)
    with pytest.raises(ParameterError, match="perturb"):
        p.initial_guess(perturb=100.0)                              # would put z below close packing


# --------------------------------------------------------------------------- command line
REQUIRED = {"Yc", "lam", "converged", "snes_iterations", "mass_error", "z_min", "z_max", "ndofs",
            "close_packed_area", "seconds"}


def _cli(argv, n=1, timeout=300):
    cmd = [sys.executable, "-m", "fegran", "steady", *argv]
    if n > 1:
        cmd = ["mpirun", "-n", str(n), *cmd]
    # env: os.environ, not the C-level environment, which carries the PMIx variables of this
    # process's own MPI singleton; an mpirun that inherits them exits 1 without a word.
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


@pytest.mark.mpi
@pytest.mark.parametrize("multiplier", ["border", pytest.param("real", marks=needs_real_space)])
def test_cli_json_serial_and_two_ranks_agree(tmp_path, multiplier):
    argv = ["--f", str(F_AREA), "--delta", str(DELTA_ABOVE), "--perturb", str(A_BROKEN), "--nx", "32",
            "--ny", "16", "--multiplier", multiplier, "--json"]
    runs = {}
    for n in (1, 2):
        pr = _cli(argv + ["--out", str(tmp_path / f"n{n}")], n=n)
        assert pr.returncode == 0, pr.stderr[-2000:]
        lines = pr.stdout.strip().splitlines()
        assert len(lines) == 1, "one JSON object, from rank 0 only"
        runs[n] = json.loads(lines[0])
        assert REQUIRED <= set(runs[n]) and runs[n]["converged"] and runs[n]["ranks"] == n
        assert read_json(tmp_path / f"n{n}" / "steady.json")["lam"] == runs[n]["lam"]
        assert (tmp_path / f"n{n}" / "steady.xdmf").exists() and (tmp_path / f"n{n}" / "steady.h5").exists()
    assert abs(runs[1]["Yc"]) > 0.02
    assert runs[2]["Yc"] == pytest.approx(runs[1]["Yc"], rel=1e-8)
    assert runs[2]["lam"] == pytest.approx(runs[1]["lam"], rel=1e-8)
    assert runs[2]["mass_error"] < 1e-10


@pytest.mark.parametrize("argv,name", [(["--delta", "-1"], "delta"), (["--delta", "1", "--f", "0.9"], "f"),
                                       (["--delta", "1", "--nx", "1"], "nx"),
                                       (["--delta", "1.2", "--perturb", "100"], "perturb")])
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, argv, name):
    out = tmp_path / "out"
    pr = _cli(argv + ["--out", str(out), "--json"])
    assert pr.returncode == 2
    assert name in pr.stderr and name in json_failure(pr.stdout, 2)["error"]
    assert not out.exists()


def test_cli_nonconvergence_reports_json_and_exit_3(tmp_path):
    pr = _cli(["--f", str(F_AREA), "--delta", str(DELTA_ABOVE), "--perturb", str(A_BROKEN), "--nx", "16",
               "--ny", "8", "--max-it", "1", "--out", str(tmp_path), "--json"])
    assert pr.returncode == 3
    d = json.loads(pr.stdout)
    assert d["converged"] is False and d["failed_iterate"].endswith("failed_iterate.xdmf")
    assert all(math.isfinite(v) for v in (d["Yc"], d["lam"], d["z_min"]))
    assert not (tmp_path / "steady.xdmf").exists()
