"""Every dolfinx call whose spelling differs between 0.5.2 (Debian 12) and 0.9 (Debian 13).

The rest of fegran imports these names and nothing version-specific from
dolfinx.  Keep this module small: one function per difference.
"""
from __future__ import annotations

import numpy as np
import dolfinx
import dolfinx.fem
import dolfinx.geometry
import dolfinx.mesh

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
OLD = DOLFINX_VERSION < (0, 7)


def function_space(mesh, degree: int = 1, family: str = "Lagrange"):
    """Scalar Lagrange space (0.5: ``FunctionSpace(mesh, ("CG", p))``; 0.9: ``functionspace``)."""
    if OLD:
        return dolfinx.fem.FunctionSpace(mesh, (family, degree))
    return dolfinx.fem.functionspace(mesh, (family, degree))


def petsc_vec(u):
    """The PETSc Vec behind a Function (0.5: ``u.vector``; 0.9: ``u.x.petsc_vec``)."""
    return u.vector if OLD else u.x.petsc_vec


def interpolation_points(V):
    """Reference interpolation points of V's element (a method in 0.5, a property later)."""
    ip = V.element.interpolation_points
    return ip() if callable(ip) else ip


def expression(expr, V):
    """A dolfinx Expression of ``expr`` at V's interpolation points."""
    return dolfinx.fem.Expression(expr, interpolation_points(V))


def eval_at_points(u, points: np.ndarray) -> np.ndarray:
    """Evaluate ``u`` at physical ``points`` (shape (n, 3)) that this rank owns.

    Returns values with NaN where the point is not on this rank; callers
    reduce over ranks (e.g. with ``np.fmax`` after replacing NaN).
    """
    mesh = u.function_space.mesh
    tdim = mesh.topology.dim
    points = np.ascontiguousarray(points, dtype=np.float64)
    if OLD:
        tree = dolfinx.geometry.BoundingBoxTree(mesh, tdim)
        cand = dolfinx.geometry.compute_collisions(tree, points)
    else:
        tree = dolfinx.geometry.bb_tree(mesh, tdim)
        cand = dolfinx.geometry.compute_collisions_points(tree, points)
    cells = dolfinx.geometry.compute_colliding_cells(mesh, cand, points)
    out = np.full(points.shape[0], np.nan)
    size_local = mesh.topology.index_map(tdim).size_local
    for i in range(points.shape[0]):
        c = cells.links(i)
        c = c[c < size_local] if len(c) else c
        if len(c):
            out[i] = u.eval(points[i], c[:1])[0]
    return out


def xdmf_write_function(xdmf, u, t: float = 0.0) -> None:
    """``XDMFFile.write_function`` (same spelling in 0.5 and 0.9; kept here for one place)."""
    xdmf.write_function(u, t)


def locate_dofs_geometrical(V, marker):
    return dolfinx.fem.locate_dofs_geometrical(V, marker)


# -- used by fegran.evolve and fegran.figures.evolution --------------------------
def mixed_lagrange_space(mesh, n: int, degree: int = 1):
    """Mixed space of ``n`` scalar Lagrange fields of one degree."""
    return mixed_space(mesh, [("Lagrange", degree, None)] * n)


def mixed_space(mesh, parts):
    """Mixed space of ``parts = [(family, degree, shape)]`` (``shape`` None: scalar, ``(2,)``: a 2-vector).

    0.5: ``FunctionSpace(mesh, ufl.MixedElement([...]))`` with ``ufl.VectorElement(.., dim=2)``;
    0.9: ``functionspace(mesh, basix.ufl.mixed_element([...]))`` with ``element(.., shape=(2,))``.
    A vector part may have more components than the mesh has dimensions (the
    lateral modes of :mod:`fegran.evolve.dispersion` carry a y-momentum on a 1D mesh).
    """
    if OLD:
        import ufl
        els = [ufl.FiniteElement(fam, mesh.ufl_cell(), deg) if shape is None
               else ufl.VectorElement(fam, mesh.ufl_cell(), deg, dim=shape[0]) for fam, deg, shape in parts]
        return dolfinx.fem.FunctionSpace(mesh, ufl.MixedElement(els))
    import basix.ufl
    els = [basix.ufl.element(fam, mesh.basix_cell(), deg, shape=shape) if shape is not None
           else basix.ufl.element(fam, mesh.basix_cell(), deg) for fam, deg, shape in parts]
    return dolfinx.fem.functionspace(mesh, basix.ufl.mixed_element(els))


def vtk_mesh(V):
    """``(topology, cell_types, geometry)`` of V for pyvista (0.5: ``create_vtk_mesh``; 0.9: ``vtk_mesh``)."""
    import dolfinx.plot
    if OLD:
        return dolfinx.plot.create_vtk_mesh(V)
    return dolfinx.plot.vtk_mesh(V)


# -- used by fegran.steady.systems ---------------------------------------------------
def sparsity_graph(a):
    """Finalised sparsity pattern of the compiled bilinear form ``a``: ``(offsets, columns)``.

    Rows are the local (owned, then ghost) dofs, columns local indices of the
    column index map (``< size_local`` means owned).  0.5: ``sp.assemble()``
    and an AdjacencyList; 0.7+: ``sp.finalize()`` and a tuple ``(edges, offsets)``.
    """
    sp = dolfinx.fem.create_sparsity_pattern(a)
    (sp.finalize if hasattr(sp, "finalize") else sp.assemble)()
    g = sp.graph
    if hasattr(g, "offsets"):
        return np.array(g.offsets), np.array(g.array)
    edges, offsets = g
    return np.array(offsets), np.array(edges)


# -- used by fegran.figures.fields (and any pyvista user) ---------------------
def import_pyvista():
    """``pyvista`` (off-screen, EGL without a display), imported so that VTK does not bind to dolfinx's C++ symbols.

    dolfinx 0.5 sets ``sys.setdlopenflags(RTLD_NOW | RTLD_GLOBAL)`` on import
    and never restores it, so every extension loaded afterwards sees
    dolfinx's C++ template instances (``std::regex`` ...) in the global scope.
    The VTK wheels bind their own weak instances to those and abort with
    ``std::bad_alloc`` in the first text they lay out (colour-bar labels,
    axis ticks, titles).  Loading VTK with ``RTLD_DEEPBIND`` makes it prefer
    its own symbols; dolfinx is unaffected.  A pyvista that was already
    imported (normally) by someone else is returned as it is, and then VTK
    text may still abort: :mod:`fegran.figures.fields` draws no VTK text
    for that reason (matplotlib frames its renderings).
    """
    import os
    import sys

    # Without an X display, render through EGL (Mesa's software rasteriser, Debian's
    # libegl-mesa0) from the start instead of failing over from X with a warning per plot.
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    if "pyvista" not in sys.modules and hasattr(os, "RTLD_DEEPBIND"):
        flags = sys.getdlopenflags()
        sys.setdlopenflags(os.RTLD_NOW | os.RTLD_DEEPBIND)
        try:
            import pyvista  # noqa: F401
            import pyvista.plotting  # noqa: F401
            # loaded lazily by Plotter, add_text, point labels: load them here too
            import vtkmodules.vtkInteractionWidgets  # noqa: F401
            import vtkmodules.vtkRenderingAnnotation  # noqa: F401
            import vtkmodules.vtkViewsContext2D  # noqa: F401
        finally:
            sys.setdlopenflags(flags)
    import pyvista
    pyvista.OFF_SCREEN = True
    return pyvista


# -- used by tests and io (cell geometry) --------------------------------------
def geometry_dofmap(mesh) -> np.ndarray:
    """Geometry dofs of each cell, shape ``(num_cells, nodes_per_cell)``.

    0.5: ``mesh.geometry.dofmap`` is an AdjacencyList (``.array``); 0.9: an ndarray.
    """
    dm = mesh.geometry.dofmap
    if hasattr(dm, "array") and not isinstance(dm, np.ndarray):
        nodes = len(dm.links(0)) if dm.num_nodes else 0
        return np.asarray(dm.array).reshape(-1, max(nodes, 1))
    return np.asarray(dm)


# -- used by fegran.steady.problem / fegran.steady.systems: the multiplier as a real space ---
def has_real_space() -> bool:
    """Whether :func:`real_function_space` can make a space on this stack."""
    if OLD:
        return False
    try:
        import scifem  # noqa: F401
    except ImportError:
        return False
    return True


def real_function_space(mesh):
    """A space of one global real number on ``mesh``, or ``None`` where the stack has none.

    dolfinx 0.5.2 has no real element; on dolfinx >= 0.9 the space comes from
    scifem (``create_real_functionspace``), when it is installed.
    """
    if not has_real_space():
        return None
    import scifem
    return scifem.create_real_functionspace(mesh)


def block_matrix(a):
    """A PETSc matrix for the nested list of compiled bilinear forms ``a`` (blocks of one Mat)."""
    import dolfinx.fem.petsc as fp
    return fp.create_matrix_block(a)


def block_vector(L):
    """A PETSc vector for the list of compiled linear forms ``L`` (owned dofs of each block, rank by rank)."""
    import dolfinx.fem.petsc as fp
    return fp.create_vector_block(L)


def assemble_block_matrix(A, a) -> None:
    """Assemble the block forms ``a`` into ``A`` (no Dirichlet conditions)."""
    import dolfinx.fem.petsc as fp
    fp.assemble_matrix_block(A, a, bcs=[])


def assemble_block_vector(b, L, a) -> None:
    """Assemble the block residual ``L`` into ``b`` (owned entries; no lifting is needed without Dirichlet data)."""
    import dolfinx.fem.petsc as fp
    fp.assemble_vector_block(b, L, a, bcs=[])


def vertex_measure(mesh):
    """``dx`` with the vertex (mass-lumping) rule, exact for the P1 mass.

    On intervals the vertex rule is the 2-point Gauss-Lobatto (trapezoid) rule,
    asked for as basix's ``"GLL"`` rule of degree 1: ffcx 0.5 returns early from
    the interval branch of its own ``"vertex"`` scheme and fails to compile any
    form with it.
    """
    import ufl

    rule = "GLL" if mesh.topology.dim == 1 else "vertex"
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_rule": rule, "quadrature_degree": 1})
