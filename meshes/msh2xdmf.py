#!/usr/bin/env python3
"""Convert a gmsh ``.msh`` (made from the ``.geo`` files here) to XDMF for fegran/dolfinx.

    python meshes/msh2xdmf.py box_graded.msh [box_graded.xdmf]

Uses meshio only; gmsh itself is needed just to mesh the ``.geo`` sources, and
fegran never needs it (it builds the same structured graded box itself,
:func:`fegran.base.mesh.graded_box`).  Load the result with
``fegran.base.io.read_mesh(path)`` and pass it as ``SteadyProblem(..., mesh=...)``
or ``fegran steady --mesh box_graded.xdmf``.
"""
import argparse
import sys

from fegran.base.io import msh_to_xdmf


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("msh", help="gmsh mesh file (.msh, format 2 or 4)")
    p.add_argument("xdmf", nargs="?", default=None, help="output (default: same name, .xdmf)")
    p.add_argument("--cell-type", default="triangle", help="cells to keep (default triangle)")
    a = p.parse_args(argv)
    out = msh_to_xdmf(a.msh, a.xdmf, cell_type=a.cell_type)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
