"""``fegran mesh``: convert a gmsh ``.msh`` to the XDMF mesh that ``fegran steady --mesh`` reads.

Example (``meshes/README.md``)::

    gmsh -2 meshes/box_graded.geo -o box.msh -setnumber nx 128 -setnumber ny 64 -setnumber beta 3
    fegran mesh box.msh                       # writes box.xdmf + box.h5 (atomically)
    fegran steady --mesh box.xdmf --f 0.030 --delta 0.7 --json

The conversion is :func:`fegran.base.io.msh_to_xdmf` (meshio only; gmsh is not
needed): it keeps the cells of ``--cell-type`` and their physical tags and
drops the z coordinate.  The result is then read back with dolfinx
(:func:`fegran.base.io.read_mesh`) and summarised: cells, vertices, bounding box,
area, and whether it is the reference square ``[0,1]^2`` that the 2D solver
expects (``y = Delta*eta`` is applied in the forms, so one reference mesh
serves every aspect ratio).  Bad input exits with code 2 and writes nothing.
"""
from __future__ import annotations

import contextlib
import sys
from pathlib import Path

from fegran.cli import emit


def register(subparsers) -> None:
    p = subparsers.add_parser("mesh", help="convert a gmsh .msh to XDMF for fegran/dolfinx",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("msh", help="gmsh mesh file (.msh, format 2 or 4)")
    p.add_argument("-o", "--out", default=None, metavar="FILE.xdmf",
                   help="output XDMF (default: the .msh name with .xdmf; the .h5 is written next to it)")
    p.add_argument("--cell-type", choices=["triangle", "quad"], default="triangle",
                   help="cells to keep (default triangle: fegran's 2D solver uses triangles)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    p.set_defaults(func=run)


def _validate(args):
    from fegran.base.errors import ParameterError

    msh = Path(args.msh)
    if not msh.is_file():
        raise ParameterError("msh", str(msh), "an existing gmsh .msh file")
    if msh.suffix != ".msh":
        raise ParameterError("msh", str(msh), "a file named *.msh")
    out = Path(args.out) if args.out is not None else msh.with_suffix(".xdmf")
    if out.suffix != ".xdmf":
        raise ParameterError("out", str(out), "a file named *.xdmf")
    if out.parent != Path("") and out.parent.exists() and not out.parent.is_dir():
        raise ParameterError("out", str(out), "a path in a directory")
    from fegran.cli.guard import check_out_file

    check_out_file("out", out)          # its directory exists or can be made, and is writable
    return msh, out


def _summary(xdmf: Path) -> dict:
    """Read the XDMF back with dolfinx (serial) and describe it."""
    import numpy as np
    import ufl
    from mpi4py import MPI

    import dolfinx.fem

    from fegran.base.io import read_mesh

    mesh = read_mesh(xdmf, MPI.COMM_SELF)
    x = mesh.geometry.x[:, :2]
    tdim = mesh.topology.dim
    area = float(dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * ufl.dx(domain=mesh))))
    lo, hi = x.min(axis=0), x.max(axis=0)
    ref = bool(np.allclose(lo, 0.0, atol=1e-12) and np.allclose(hi, 1.0, atol=1e-12))
    return {"cells": int(mesh.topology.index_map(tdim).size_local), "vertices": int(x.shape[0]),
            "bounding_box": [lo.tolist(), hi.tolist()], "area": area, "reference_square": ref}


def _convert(msh: Path, out: Path, cell_type: str):
    """Convert and summarise; returns the summary dict or ``(name, value, allowed)`` of a bad input."""
    import meshio

    from fegran.base.io import msh_to_xdmf

    try:
        meshio.read(str(msh))                # a readable gmsh file? (before anything is written)
    except (Exception, SystemExit) as e:     # meshio 5 calls sys.exit(1) for unreadable files
        return ("msh", str(msh), f"a readable gmsh .msh file ({type(e).__name__}: {e})")
    try:
        xdmf = msh_to_xdmf(msh, out, cell_type=cell_type)
    except ValueError as e:                  # no cells of that type
        return ("cell-type", cell_type, f"a cell type present in the file ({e})")
    return {"msh": str(msh), "xdmf": str(xdmf), "h5": str(xdmf.with_suffix(".h5")), "cell_type": cell_type,
            **_summary(xdmf)}


def run(args) -> int:
    from mpi4py import MPI

    from fegran.base import io  # noqa: F401  (imports dolfinx, i.e. PetscInitialize: collective, so on every rank)
    from fegran.base.errors import ParameterError

    msh, out = _validate(args)
    comm = MPI.COMM_WORLD
    result = None                            # summary dict, or (name, value, allowed) of a ParameterError
    if comm.rank == 0:                       # the conversion is serial; other ranks wait
        with contextlib.redirect_stdout(sys.stderr):     # meshio's gmsh reader prints to stdout
            result = _convert(msh, out, args.cell_type)
    result = comm.bcast(result, root=0)
    if isinstance(result, tuple):            # (name, value, allowed) of a bad input
        raise ParameterError(*result)
    emit(args, result, human=lambda d: (
        f"wrote {d['xdmf']} (+ .h5): {d['cells']} {d['cell_type']}s, {d['vertices']} vertices, "
        f"box {d['bounding_box'][0]} - {d['bounding_box'][1]}, area {d['area']:.6g}"
        + ("" if d["reference_square"] else
           "\nnote: not the reference square [0,1]^2; fegran steady --mesh needs the reference square")))
    return 0
