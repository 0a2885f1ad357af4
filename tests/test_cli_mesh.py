"""``fegran mesh``: gmsh .msh -> XDMF, read back by dolfinx; bad input exits 2 and writes nothing.

The .msh files are written by meshio (gmsh format 2.2, as ``gmsh -format msh22``
would), so gmsh is not needed.  Independent checks: the cells, vertices and
area of the mesh written, the triangles themselves, and a steady solve on the
converted mesh (``fegran steady --mesh``) against the strip state by shooting.
"""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from conftest import json_failure


def _square(n: int = 4, height: float = 1.0, beta: float = 0.0):
    """Points and triangles of [0,1] x [0,height], n x n cells, x graded toward 0 by ``beta``."""
    from fegran.base.mesh import grade

    xs = np.linspace(0.0, 1.0, n + 1)
    X, Y = np.meshgrid(grade(xs, beta), xs * height)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    tri = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            tri += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return pts, np.array(tri)


def _square_msh(path, n: int = 4, height: float = 1.0, beta: float = 0.0):
    """:func:`_square` in gmsh 2.2 format, with physical tags; returns ``(path, points, triangles)``."""
    import meshio

    pts, tri = _square(n, height, beta)
    tags = np.ones(len(tri), dtype=int)
    meshio.write(str(path), meshio.Mesh(pts, [("triangle", tri)],
                                        cell_data={"gmsh:physical": [tags], "gmsh:geometrical": [tags]}),
                 file_format="gmsh22", binary=False)
    return path, pts, tri


def test_mesh_json_and_readback(fegran_cmd, tmp_path):
    msh, _, _ = _square_msh(tmp_path / "sq.msh", n=4)
    p = subprocess.run(fegran_cmd + ["mesh", str(msh), "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)                        # exactly one JSON object on stdout
    assert d["xdmf"] == str(tmp_path / "sq.xdmf") and (tmp_path / "sq.h5").is_file()
    assert d["cells"] == 32 and d["vertices"] == 25
    assert d["area"] == pytest.approx(1.0, abs=1e-14) and d["reference_square"] is True


def test_mesh_not_reference_square_is_reported(fegran_cmd, tmp_path):
    msh, _, _ = _square_msh(tmp_path / "tall.msh", n=2, height=2.0)
    out = tmp_path / "sub" / "tall_mesh.xdmf"
    p = subprocess.run(fegran_cmd + ["mesh", str(msh), "-o", str(out), "--json"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["xdmf"] == str(out) and out.is_file()
    assert d["area"] == pytest.approx(2.0, abs=1e-14) and d["reference_square"] is False


@pytest.mark.parametrize("make,args,name", [
    (None, ["nothere.msh"], "msh"),
    ("garbage", ["bad.msh"], "msh"),
    ("square", ["sq.msh", "--cell-type", "quad"], "cell-type"),
    ("square", ["sq.msh", "-o", "sq.h5"], "out"),
])
def test_mesh_bad_input_exits_2_and_writes_nothing(fegran_cmd, tmp_path, make, args, name):
    if make == "garbage":
        (tmp_path / "bad.msh").write_text("this is not a mesh\n")
    elif make == "square":
        _square_msh(tmp_path / "sq.msh")
    before = set(tmp_path.iterdir())
    p = subprocess.run(fegran_cmd + ["mesh"] + [str(tmp_path / a) if a.endswith((".msh", ".h5")) else a
                                                for a in args] + ["--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert f"{name} must be" in p.stderr and f"{name} must be" in json_failure(p.stdout, 2)["error"]
    assert set(tmp_path.iterdir()) == before


def test_triangles_preserved_and_steady_runs_on_the_converted_mesh(fegran_cmd, tmp_path):
    """The README chain: ``fegran mesh box.msh`` then ``fegran steady --mesh box.xdmf``."""
    from mpi4py import MPI

    from fegran.base.dolfinx_compat import geometry_dofmap
    from fegran.base.io import read_mesh
    from fegran.strip.shooting import shoot

    msh, pts, tri = _square_msh(tmp_path / "box.msh", n=12, beta=3.0)
    p = subprocess.run(fegran_cmd + ["mesh", str(msh), "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    # the same triangles (as sets of centroids) as the arrays written into the .msh
    mesh = read_mesh(tmp_path / "box.xdmf", MPI.COMM_SELF)
    got = mesh.geometry.x[:, :2][geometry_dofmap(mesh)].mean(axis=1)
    want = pts[tri].mean(axis=1)[:, :2]
    key = lambda c: c[np.lexsort((c[:, 1], c[:, 0]))]  # noqa: E731
    np.testing.assert_allclose(key(got), key(want), atol=1e-14)
    q = subprocess.run(fegran_cmd + ["steady", "--mesh", str(tmp_path / "box.xdmf"), "--f", "0.030", "--delta",
                                     "0.7", "--json"], capture_output=True, text=True, timeout=120)
    assert q.returncode == 0, q.stderr
    d = json.loads(q.stdout)
    assert d["nx"] == 0 and d["converged"] is True               # nx = 0: an external mesh was used
    assert d["lam"] == pytest.approx(shoot(12500.0, 0.030).lam, rel=2e-3)   # the strip, Delta < Delta_c
