"""Structured meshes graded toward the elastic wall x = 0, where the dense cluster sits.

The map ``x = g(s) = (exp(beta s) - 1)/(exp(beta) - 1)`` of a uniform ``s`` in
[0, 1] puts small cells at x = 0 (``beta = 0`` is uniform).  2D boxes are built
on the reference square ``[0,1] x [0,1]``; the physical ``y = Delta * eta`` is
applied in the forms (see :mod:`fegran.steady.problem`), so continuation in Delta
never remeshes.  gmsh sources of the same boxes are in ``meshes/``.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

import dolfinx.mesh


def grade(s: np.ndarray, beta: float) -> np.ndarray:
    """Graded coordinate in [0, 1]; identity for ``beta = 0``."""
    s = np.asarray(s, dtype=float)
    if abs(beta) < 1e-12:
        return s
    return np.expm1(beta * s) / np.expm1(beta)


def graded_interval(n: int, beta: float = 3.0, comm=MPI.COMM_WORLD):
    """Interval [0, 1] with ``n`` cells, graded toward x = 0."""
    msh = dolfinx.mesh.create_interval(comm, int(n), [0.0, 1.0])
    x = msh.geometry.x
    x[:, 0] = grade(x[:, 0], beta)
    return msh


def graded_box(nx: int, ny: int, beta: float = 3.0, height: float = 1.0, comm=MPI.COMM_WORLD,
               diagonal: str = "crossed"):
    """Rectangle ``[0,1] x [0,height]`` (``height = 1``: the reference square), graded in x.

    ``diagonal="crossed"`` keeps the triangulation mirror-symmetric about the
    mid-line y = height/2, so the discrete problem keeps the pitchfork's
    reflection symmetry exactly.
    """
    dmap = {"crossed": dolfinx.mesh.DiagonalType.crossed, "right": dolfinx.mesh.DiagonalType.right,
            "left": dolfinx.mesh.DiagonalType.left}
    msh = dolfinx.mesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([1.0, height])],
                                        [int(nx), int(ny)], dolfinx.mesh.CellType.triangle,
                                        diagonal=dmap[diagonal])
    x = msh.geometry.x
    x[:, 0] = grade(x[:, 0], beta)
    return msh


#: Facet tag of the driving wall x = 1 (the only wall with a non-natural condition, F40).
DRIVING_WALL = 1


def driving_wall_tags(mesh) -> dolfinx.mesh.MeshTags:
    """Facet tags of the mesh boundary: the driving wall x = 1 tagged :data:`DRIVING_WALL` (1D and 2D)."""
    fdim = mesh.topology.dim - 1
    facets = dolfinx.mesh.locate_entities_boundary(mesh, fdim, lambda x: np.isclose(x[0], 1.0))
    facets = np.sort(facets).astype(np.int32)
    return dolfinx.mesh.meshtags(mesh, fdim, facets, np.full(facets.shape, DRIVING_WALL, dtype=np.int32))


def physical_grad(u, delta):
    """The physical gradient ``(d/dx, d/dy)`` on the reference square, ``y = Delta eta``."""
    import ufl

    return ufl.as_vector((u.dx(0), u.dx(1) / delta))
