"""Output: XDMF fields on the physical box, JSON tables, gmsh mesh conversion; all writes atomic.

*Atomic* means a reader never sees a half-written file: every file is written
under a temporary name in the target directory and renamed into place
(``os.replace`` is atomic on POSIX) only when complete.  An XDMF file is a pair
(``name.xdmf`` + ``name.h5``) and the ``.xdmf`` names its ``.h5``, so the pair
is written into a temporary *directory* under its final names and the two
files are moved, ``.h5`` first: the ``.xdmf`` appears last, when everything it
points to exists.

Fields are written with dolfinx's ``XDMFFile`` (the writer common to dolfinx
0.5 and 0.9; Debian 12's dolfinx has no ADIOS2).  The solver works on the
reference square ``(x, eta)``; the file holds the **physical** box, ``y =
Delta*eta``.  Readers:

* ParaView: open the ``.xdmf`` (Xdmf3 reader); each field is one block.
* pyvista: ``pyvista.read(path)`` (VTK's XDMF reader) gives a ``MultiBlock``
  with one block per field (``"z"``, ``"n"``, ``"T"``, ``"psi"``), each
  carrying its array as point data.
* meshio: ``meshio.read`` refuses dolfinx files ("Only supports one grid");
  :func:`read_fields` uses ``meshio.xdmf.TimeSeriesReader``, which works.

This module depends on no other fegran module (it only needs duck-typed
problem objects), so every layer may use it, including the solver, which
saves its last iterate here when it fails.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Dict, Iterator, Optional, Tuple, Union

import numpy as np
from mpi4py import MPI

import dolfinx.fem
import dolfinx.io

from ._dolfinx_compat import function_space, xdmf_write_function
from .jsonutil import jsonable as _jsonable

PathLike = Union[str, os.PathLike]


# --------------------------------------------------------------------------- atomic files
@contextmanager
def atomic_path(path: PathLike, comm: Optional[MPI.Comm] = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` only on success.

    Collective over ``comm`` (default: serial): rank 0 owns the file system
    operations, every rank gets the same temporary name.
    """
    path = Path(path)
    rank = comm.rank if comm is not None else 0
    tmp = None
    if rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp makes 0600; give the final file the usual mode
    if comm is not None:
        tmp = comm.bcast(tmp, root=0)
    ok = False
    try:
        yield Path(tmp)
        ok = True
    finally:
        if comm is not None:
            ok = comm.allreduce(ok, op=MPI.LAND)
        if rank == 0:
            if ok:
                os.replace(tmp, path)
            elif os.path.exists(tmp):
                os.remove(tmp)


def write_json(path: PathLike, obj: Any, comm: Optional[MPI.Comm] = None) -> Path:
    """Write ``obj`` as strict JSON (NaN/inf become null), atomically; rank 0 writes."""
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n"
    with atomic_path(path, comm) as tmp:
        if comm is None or comm.rank == 0:
            tmp.write_text(text)
    return Path(path)


def read_json(path: PathLike) -> Any:
    return json.loads(Path(path).read_text())


# --------------------------------------------------------------------------- XDMF
@contextmanager
def _staged_xdmf(path: Path, comm: MPI.Comm) -> Iterator[Path]:
    """Stage ``name.xdmf``/``name.h5`` in a temporary directory; move both into place on success."""
    if path.suffix != ".xdmf":
        raise ValueError(f"XDMF output needs a .xdmf name, got {path}")
    tmpdir = None
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmpdir = tempfile.mkdtemp(prefix=f".{path.stem}.", dir=path.parent)
    tmpdir = Path(comm.bcast(tmpdir, root=0))
    ok = False
    try:
        yield tmpdir / path.name
        ok = True
    finally:
        ok = comm.allreduce(ok, op=MPI.LAND)
        if comm.rank == 0:
            try:
                if ok:
                    h5 = path.with_suffix(".h5")
                    os.replace(tmpdir / h5.name, h5)          # data first ...
                    os.replace(tmpdir / path.name, path)      # ... then the file that points to it
            finally:                                          # no staging directory is ever left behind
                shutil.rmtree(tmpdir, ignore_errors=True)
        comm.barrier()


@contextmanager
def physical_geometry(mesh, delta: float) -> Iterator[None]:
    """Temporarily map the reference square to the physical box (``y = Delta eta``).

    Used only while a file is written.  The original coordinates are copied
    and restored bit for bit afterwards (multiplying back would not be exact),
    so the forms, which assume the reference square, are unaffected.
    """
    x = mesh.geometry.x
    saved = x[:, 1].copy()
    try:
        x[:, 1] *= float(delta)
        yield
    finally:
        x[:, 1] = saved


def write_state(path: PathLike, problem, t: float = 0.0) -> Path:
    """Write z, n = 1/z, T and psi of ``problem`` on the physical box to ``path`` (.xdmf + .h5).

    ``problem`` needs ``mesh``, ``z``, ``delta``, ``comm`` and ``fields()``
    (name -> function of nodal z, see :meth:`SteadyProblem.fields`).  P2
    fields are written at the mesh vertices (interpolated to P1): the XDMF
    writer of dolfinx >= 0.6 accepts only the mesh's own degree, and ParaView
    draws linear cells anyway.  Values below close packing (only possible
    between P2 nodes) are floored at 1 for n, T, psi.  Collective.
    """
    path = Path(path)
    comm = problem.comm
    mesh = problem.mesh
    V1 = function_space(mesh, 1)
    z1 = dolfinx.fem.Function(V1, name="z")
    z1.interpolate(problem.z)
    z1.x.scatter_forward()
    zz = z1.x.array.copy()
    funcs = []
    for name, fn in problem.fields().items():      # collective (wall mean of T)
        u = dolfinx.fem.Function(V1, name=name)
        u.x.array[:] = fn(zz)
        funcs.append(u)
    with _staged_xdmf(path, comm) as tmp, physical_geometry(mesh, problem.delta):
        with dolfinx.io.XDMFFile(comm, str(tmp), "w") as xdmf:
            xdmf.write_mesh(mesh)
            for u in funcs:
                xdmf_write_function(xdmf, u, t)
    return path


def read_fields(path: PathLike) -> Tuple[np.ndarray, np.ndarray, Dict[str, np.ndarray]]:
    """Read a file of :func:`write_state` with meshio: ``(points, triangles, {name: values})``.

    dolfinx writes one temporal collection per field; meshio's
    ``TimeSeriesReader`` reads the first collection, so the other fields are
    read from the HDF5 file directly (same vertex order).
    """
    import h5py
    import meshio

    path = Path(path)
    with meshio.xdmf.TimeSeriesReader(str(path)) as r:
        points, cells = r.read_points_cells()
    tri = [c.data for c in cells if c.type == "triangle"][0]
    data = {}
    with h5py.File(path.with_suffix(".h5"), "r") as h5:
        for name in h5["Function"]:
            steps = sorted(h5["Function"][name].keys(), key=float)
            data[name] = np.asarray(h5["Function"][name][steps[-1]]).ravel()
    return points, tri, data


# --------------------------------------------------------------------------- gmsh meshes
def msh_to_xdmf(msh: PathLike, xdmf: Optional[PathLike] = None, cell_type: str = "triangle") -> Path:
    """Convert a gmsh ``.msh`` (from ``meshes/*.geo``) to an XDMF mesh dolfinx can read.

    Keeps the cells of ``cell_type`` (and their physical tags, if any, as
    cell data ``"tags"``); drops the z coordinate of 2D meshes.  Uses meshio
    only (no gmsh).  Read back with :func:`read_mesh`.  Serial; atomic.
    """
    import meshio

    msh = Path(msh)
    xdmf = Path(xdmf) if xdmf is not None else msh.with_suffix(".xdmf")
    m = meshio.read(str(msh))
    blocks = [c for c in m.cells if c.type == cell_type]
    if not blocks:
        raise ValueError(f"{msh}: no {cell_type} cells (found {[c.type for c in m.cells]})")
    cells = np.concatenate([c.data for c in blocks])
    pts = m.points[:, :2] if cell_type in ("triangle", "quad") else m.points
    cell_data = {}
    phys = m.cell_data_dict.get("gmsh:physical", {})
    if cell_type in phys:
        cell_data["tags"] = [np.asarray(phys[cell_type], dtype=np.int32)]
    out = meshio.Mesh(points=pts, cells=[(cell_type, cells)], cell_data=cell_data)
    with _staged_xdmf(xdmf, MPI.COMM_SELF) as tmp:
        meshio.write(str(tmp), out, file_format="xdmf")
    return xdmf


def read_mesh(path: PathLike, comm: MPI.Comm = MPI.COMM_WORLD, name: str = "Grid"):
    """A dolfinx mesh from an XDMF file of :func:`msh_to_xdmf` (meshio names the grid ``"Grid"``)."""
    with dolfinx.io.XDMFFile(comm, str(path), "r") as f:
        return f.read_mesh(name=name)


__all__ = ["atomic_path", "write_json", "read_json", "write_state", "read_fields", "physical_geometry",
           "msh_to_xdmf", "read_mesh"]
