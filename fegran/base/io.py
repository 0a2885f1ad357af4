"""Output: XDMF and VTK fields on the physical box, gmsh mesh conversion; all writes atomic.

Every file is written through :mod:`fegran.base.atomic`; an XDMF pair (``name.xdmf`` naming its
``name.h5``) is written into a temporary directory and moved into place ``.h5`` first, so the
``.xdmf`` appears when everything it points to exists.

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

The same state as VTK (:func:`write_vtk`, from the same
:func:`state_functions`): ``name.vtu`` serially, ``name.pvtu`` + one piece
``name_p<rank>.vtu`` per rank under MPI; ``pyvista.read`` gives one
``UnstructuredGrid`` with the point arrays ``z``, ``n``, ``T``, ``psi``.  Time
series (the snapshots of ``fegran evolve``): :class:`VTKSeries`, a ``.pvd``
collection of such files, read with ``pyvista.get_reader``.

It imports only base modules (problems are duck-typed), so every layer may
use it, including the solver, which saves its last iterate here when it fails.
"""
from __future__ import annotations

import base64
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

from fegran.base.dolfinx_compat import function_space, xdmf_write_function
from fegran.base.atomic import write_text

PathLike = Union[str, os.PathLike]


# --------------------------------------------------------------------------- JSON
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


def state_functions(problem) -> list:
    """The output fields of ``problem`` as P1 functions named ``z``, ``n``, ``T``, ``psi``.

    What :func:`write_state` (XDMF) and :func:`write_vtk` (VTK) write: z
    interpolated to P1 (the vertex values of a P2 z), the other fields
    computed from the nodal z by ``problem.fields()``.  Collective.
    """
    V1 = function_space(problem.mesh, 1)
    z1 = dolfinx.fem.Function(V1, name="z")
    z1.interpolate(problem.z)
    z1.x.scatter_forward()
    zz = z1.x.array.copy()
    funcs = []
    for name, fn in problem.fields().items():      # collective (wall mean of T)
        u = dolfinx.fem.Function(V1, name=name)
        u.x.array[:] = fn(zz)
        funcs.append(u)
    return funcs


def write_state(path: PathLike, problem, t: float = 0.0, functions: Optional[list] = None) -> Path:
    """Write z, n = 1/z, T and psi of ``problem`` on the physical box to ``path`` (.xdmf + .h5).

    ``problem`` needs ``mesh``, ``z``, ``delta``, ``comm`` and ``fields()``
    (name -> function of nodal z, see :meth:`~fegran.steady.problem.SteadyProblem.fields`).  P2
    fields are written at the mesh vertices (interpolated to P1): the XDMF
    writer of dolfinx >= 0.6 accepts only the mesh's own degree, and ParaView
    draws linear cells anyway.  Values below close packing (only possible
    between P2 nodes) are floored at 1 for n, T, psi.  ``functions``: the
    output of :func:`state_functions` when it is also written elsewhere (VTK:
    :func:`write_vtk`), computed once.  Collective.
    """
    path = Path(path)
    comm = problem.comm
    mesh = problem.mesh
    funcs = state_functions(problem) if functions is None else functions
    with _staged_xdmf(path, comm) as tmp, physical_geometry(mesh, problem.delta):
        with dolfinx.io.XDMFFile(comm, str(tmp), "w") as xdmf:
            xdmf.write_mesh(mesh)
            for u in funcs:
                xdmf_write_function(xdmf, u, t)
    return path


def write_xdmf_functions(path: PathLike, mesh, functions, t: float = 0.0) -> Path:
    """Write functions on ``mesh`` (as it is: no mapping to the physical box) to ``path`` (.xdmf + .h5),
    staged like :func:`write_state`.  Collective."""
    path = Path(path)
    comm = mesh.comm
    with _staged_xdmf(path, comm) as tmp:
        with dolfinx.io.XDMFFile(comm, str(tmp), "w") as xdmf:
            xdmf.write_mesh(mesh)
            for u in functions:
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


# --------------------------------------------------------------------------- VTK
# Written by fegran from dolfinx.plot's mesh data, not by dolfinx.io.VTKFile: that one never writes a
# plain .vtu, writes in place, and stores values as 16-digit text (no round trip of a double); here
# base64 Float64 (bit-exact), a .vtu serially, a .pvtu with one piece per rank, .pvd for series.
_VTK_HEADER = ('<?xml version="1.0"?>\n<VTKFile type="{type}" version="1.0" byte_order="LittleEndian" '
               'header_type="UInt64">\n')
_VTK_TYPES = {np.dtype("float64"): "Float64", np.dtype("int64"): "Int64", np.dtype("uint8"): "UInt8"}


def _vtk_data_array(a: np.ndarray, name: Optional[str] = None, ncomp: int = 1) -> str:
    """One inline binary ``DataArray``: base64 of (UInt64 byte count + little-endian data)."""
    a = np.ascontiguousarray(a)
    a = a.astype(a.dtype.newbyteorder("<"), copy=False)
    payload = np.array([a.nbytes], dtype="<u8").tobytes() + a.tobytes()
    attrs = f'type="{_VTK_TYPES[a.dtype.newbyteorder("=")]}"'
    if name is not None:
        attrs += f' Name="{_xml_attr(name)}"'
    if ncomp != 1:
        attrs += f' NumberOfComponents="{ncomp}"'
    return f'<DataArray {attrs} format="binary">{base64.b64encode(payload).decode("ascii")}</DataArray>\n'


def _xml_attr(text: str) -> str:
    return (str(text).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;"))


def _split_vtk_topology(topo: np.ndarray, ncells: int) -> Tuple[np.ndarray, np.ndarray]:
    """``[k, i_1..i_k, k, ...]`` (dolfinx.plot's layout) -> ``(connectivity, offsets)`` (VTK XML's)."""
    topo = np.asarray(topo, dtype=np.int64)
    if ncells == 0:
        return topo[:0], topo[:0]
    k = int(topo[0])
    if len(topo) == ncells * (k + 1) and np.all(topo[:: k + 1] == k):      # one cell size (always here)
        return topo.reshape(ncells, k + 1)[:, 1:].ravel(), np.arange(1, ncells + 1, dtype=np.int64) * k
    conn, offsets, pos = [], [], 0
    for _ in range(ncells):
        k = int(topo[pos])
        conn.append(topo[pos + 1: pos + 1 + k])
        offsets.append((offsets[-1] if offsets else 0) + k)
        pos += 1 + k
    return np.concatenate(conn), np.asarray(offsets, dtype=np.int64)


def vtk_piece(functions) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, np.ndarray]]:
    """This rank's part of scalar functions on one Lagrange space for VTK.

    Returns ``(points, connectivity, offsets, cell_types, {name: values})``:
    ``points`` (n, 3) are the dof coordinates of the rank's **owned cells**
    (ghost vertices of those cells included, so partition boundaries repeat
    across pieces; points no owned cell uses are dropped); the values are the
    dof values ``u.x.array`` at those points, exactly.  The geometry is the
    mesh's as it is now (wrap in :func:`physical_geometry` for a steady
    problem's reference square).
    """
    from fegran.base.dolfinx_compat import vtk_mesh

    V = functions[0].function_space
    for u in functions[1:]:
        if u.function_space != V:
            raise ValueError("VTK output: all functions must share one function space")
    topo, ctypes, geom = vtk_mesh(V)
    ctypes = np.asarray(ctypes, dtype=np.uint8)
    conn, offsets = _split_vtk_topology(topo, len(ctypes))
    used, conn = np.unique(conn, return_inverse=True)
    geom = np.asarray(geom, dtype=np.float64)
    pts = np.zeros((len(used), 3))
    pts[:, : geom.shape[1]] = geom[used]
    data = {u.name: np.array(u.x.array[used], dtype=np.float64) for u in functions}
    return pts, conn.astype(np.int64).ravel(), offsets, ctypes, data


def _vtu_text(points, conn, offsets, ctypes, data: Dict[str, np.ndarray], t: Optional[float] = None) -> str:
    names = list(data)
    out = [_VTK_HEADER.format(type="UnstructuredGrid"), "<UnstructuredGrid>\n"]
    if t is not None:
        out += ["<FieldData>\n", _vtk_data_array(np.array([t], dtype=np.float64), "TimeValue"), "</FieldData>\n"]
    out.append(f'<Piece NumberOfPoints="{len(points)}" NumberOfCells="{len(ctypes)}">\n')
    scal = f' Scalars="{_xml_attr(names[0])}"' if names else ""
    out.append(f"<PointData{scal}>\n")
    out += [_vtk_data_array(np.asarray(data[n], dtype=np.float64), n) for n in names]
    out += ["</PointData>\n", "<Points>\n", _vtk_data_array(np.asarray(points, dtype=np.float64), "Points", 3),
            "</Points>\n", "<Cells>\n", _vtk_data_array(np.asarray(conn, dtype=np.int64), "connectivity"),
            _vtk_data_array(np.asarray(offsets, dtype=np.int64), "offsets"),
            _vtk_data_array(np.asarray(ctypes, dtype=np.uint8), "types"), "</Cells>\n",
            "</Piece>\n</UnstructuredGrid>\n</VTKFile>\n"]
    return "".join(out)


def _pvtu_text(sources, names) -> str:
    out = [_VTK_HEADER.format(type="PUnstructuredGrid"), '<PUnstructuredGrid GhostLevel="0">\n']
    scal = f' Scalars="{_xml_attr(names[0])}"' if names else ""
    out.append(f"<PPointData{scal}>\n")
    out += [f'<PDataArray type="Float64" Name="{_xml_attr(n)}"/>\n' for n in names]
    out += ["</PPointData>\n", '<PPoints>\n<PDataArray type="Float64" NumberOfComponents="3"/>\n</PPoints>\n']
    out += [f'<Piece Source="{_xml_attr(s)}"/>\n' for s in sources]
    out.append("</PUnstructuredGrid>\n</VTKFile>\n")
    return "".join(out)


def _pvd_text(datasets) -> str:
    out = [_VTK_HEADER.format(type="Collection"), "<Collection>\n"]
    out += [f'<DataSet timestep="{float(t)!r}" group="" part="0" file="{_xml_attr(f)}"/>\n' for t, f in datasets]
    out.append("</Collection>\n</VTKFile>\n")
    return "".join(out)


def _piece_re(stem: str):
    import re
    return re.compile(re.escape(stem) + r"_p(\d+)\.vtu$")


def write_vtk_functions(path: PathLike, functions, comm: MPI.Comm, t: Optional[float] = None) -> Path:
    """Write scalar functions of one Lagrange space as VTK; returns the file to open.

    Serial: ``name.vtu``.  Under MPI: ``name.pvtu`` (written last, by rank 0)
    and one piece ``name_p<rank>.vtu`` per rank.  ``path``'s suffix (``.vtu``,
    ``.pvtu`` or none) is replaced accordingly.  Files of the other layout
    left by an earlier run under the same name (a ``.vtu`` beside a new
    ``.pvtu``, pieces of more ranks) are removed, so that no file describes
    another run.  Every file is written atomically.  ``t``: stored as the
    field ``TimeValue``.  Collective.
    """
    path = Path(path)
    base = path.with_suffix("") if path.suffix in (".vtu", ".pvtu") else path
    piece = vtk_piece(functions)
    names = list(piece[-1])
    if comm.rank == 0:
        base.parent.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    pieces = _piece_re(base.name)
    if comm.size == 1:
        target = base.with_name(base.name + ".vtu")
        write_text(target, _vtu_text(*piece, t=t))
        stale = [base.with_name(base.name + ".pvtu")] + [p for p in base.parent.iterdir() if pieces.match(p.name)]
    else:
        target = base.with_name(base.name + ".pvtu")
        mine = base.with_name(f"{base.name}_p{comm.rank}.vtu")
        write_text(mine, _vtu_text(*piece, t=t))
        comm.barrier()                                  # all pieces exist before the file that names them
        stale = []
        if comm.rank == 0:
            write_text(target, _pvtu_text([f"{base.name}_p{r}.vtu" for r in range(comm.size)], names))
            stale = [base.with_name(base.name + ".vtu")] + [
                p for p in base.parent.iterdir() if (m := pieces.match(p.name)) and int(m.group(1)) >= comm.size]
    if comm.rank == 0:
        for p in stale:
            if p.exists():
                p.unlink()
    comm.barrier()
    return target


def write_vtk(path: PathLike, problem, functions: Optional[list] = None) -> Path:
    """Write z, n = 1/z, T and psi of ``problem`` on the physical box as VTK (the state of :func:`write_state`).

    Serial: ``name.vtu``; under MPI ``name.pvtu`` + pieces ``name_p<r>.vtu``
    (see :func:`write_vtk_functions`); returns that path.  ``pyvista.read``
    gives one ``UnstructuredGrid`` with point arrays ``z``, ``n``, ``T``,
    ``psi`` (the vertex values, P2 z interpolated to P1 as in the XDMF file).
    ``functions``: the output of :func:`state_functions` already computed for
    :func:`write_state` (the fields are most of the cost).  Collective.
    """
    funcs = state_functions(problem) if functions is None else functions
    with physical_geometry(problem.mesh, problem.delta):
        return write_vtk_functions(path, funcs, problem.comm)


def vtk_path(path: PathLike, comm: Optional[MPI.Comm] = None) -> Path:
    """The file :func:`write_vtk` writes for ``path`` on ``comm`` (``.vtu`` serially, ``.pvtu`` under MPI)."""
    path = Path(path)
    base = path.with_suffix("") if path.suffix in (".vtu", ".pvtu") else path
    size = 1 if comm is None else comm.size
    return base.with_name(base.name + (".vtu" if size == 1 else ".pvtu"))


def remove_vtk(path: PathLike, comm: Optional[MPI.Comm] = None) -> None:
    """Remove the VTK files of ``path`` (``.vtu``, ``.pvtu``, pieces), e.g. when a run writes none (rank 0)."""
    if comm is None or comm.rank == 0:
        path = Path(path)
        base = path.with_suffix("") if path.suffix in (".vtu", ".pvtu") else path
        if base.parent.is_dir():
            pieces = _piece_re(base.name)
            for p in base.parent.iterdir():
                if p.name in (base.name + ".vtu", base.name + ".pvtu") or pieces.match(p.name):
                    p.unlink()
    if comm is not None:
        comm.barrier()


def remove_vtk_series(path: PathLike, comm: Optional[MPI.Comm] = None, pieces_dir: Optional[PathLike] = None) -> None:
    """Remove a :class:`VTKSeries` (its ``.pvd`` and its files in ``pieces_dir``); collective if ``comm``."""
    import re

    path = Path(path)
    d = Path(pieces_dir) if pieces_dir is not None else path.parent / (path.stem + "_vtk")
    if comm is None or comm.rank == 0:
        if path.exists():
            path.unlink()
        own = re.compile(re.escape(path.stem) + r"_\d{6}(_p\d+)?\.(vtu|pvtu)$")
        if d.is_dir():
            for p in d.iterdir():
                if own.match(p.name):
                    p.unlink()
    if comm is not None:
        comm.barrier()


class VTKSeries:
    """A ``.pvd`` time series of VTK files: ``name.pvd`` and one ``.vtu``/``.pvtu`` per time in ``pieces_dir``.

    ``write(functions, t)`` writes the state at time ``t`` as
    ``<pieces_dir>/<name>_<k:06d>.vtu`` (serially; ``.pvtu`` + per-rank pieces
    under MPI) and then rewrites the ``.pvd`` (atomically, rank 0) listing
    every time written so far, with ``t`` exact (``repr``).  A reader that
    opens the ``.pvd`` at any moment sees a complete series.  Opening a
    series removes the ``.pvd`` and pieces of an earlier series of the same
    name (it starts from nothing, and the ``.pvd`` appears with the first
    time written; a resumed run rewrites its snapshots).  The geometry
    written is the functions' mesh as it is (the time-dependent solver works
    on the physical box).  ``pyvista.get_reader(path)`` reads it
    (``time_values``, ``set_active_time_value``).  Collective.
    """

    def __init__(self, path: PathLike, comm: MPI.Comm, pieces_dir: Optional[PathLike] = None):
        self.path = Path(path)
        if self.path.suffix != ".pvd":
            raise ValueError(f"a VTK series needs a .pvd name, got {self.path}")
        self.comm = comm
        self.dir = Path(pieces_dir) if pieces_dir is not None else self.path.parent / (self.path.stem + "_vtk")
        self.datasets: list = []            # (t, file relative to the .pvd)
        remove_vtk_series(self.path, comm, self.dir)     # the .pvd appears with the first time written

    def write(self, functions, t: float) -> Path:
        k = len(self.datasets)
        target = write_vtk_functions(self.dir / f"{self.path.stem}_{k:06d}", functions, self.comm, t=float(t))
        self.datasets.append((float(t), os.path.relpath(target, self.path.parent)))
        if self.comm.rank == 0:
            write_text(self.path, _pvd_text(self.datasets))
        self.comm.barrier()
        return target

    @property
    def times(self) -> list:
        return [t for t, _ in self.datasets]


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


__all__ = ["read_json", "write_state", "read_fields", "physical_geometry",
           "state_functions", "write_vtk", "write_vtk_functions", "vtk_piece", "vtk_path", "remove_vtk", "VTKSeries",
           "remove_vtk_series",
           "msh_to_xdmf", "read_mesh"]
