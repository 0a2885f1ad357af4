"""The one format of a comparison row of ``report.md``: :class:`Comparison` of two :class:`Side` s.

Each side names its method and its mesh; the agreement is a finite number; sides on different meshes
need a note saying why (docs/DEVELOPING.md, "Reproduction report").  :func:`comparison_table` writes
rows under :data:`COMPARISON_HEADER`, :func:`comparison_rows` reads them back (tests).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Sequence

#: the header of every comparison table of report.md
COMPARISON_HEADER = ("| quantity | A: method | A: mesh | A: value | B: method | B: mesh | B: value | same mesh "
                     "| agreement | note |")
_COLUMNS = [c.strip() for c in COMPARISON_HEADER.strip("|").split("|")]


@dataclass
class Side:
    """One side of a comparison: the method, the mesh or resolution it ran on, and its value (as text,
    with whatever qualifies it: epsilon from its own threshold, "not steady at t = ...")."""

    method: str
    mesh: str
    value: str


@dataclass
class Comparison:
    """Two computed numbers side by side and their agreement as a number (``measure`` says which)."""

    quantity: str
    a: Side
    b: Side
    agreement: float
    measure: str            #: e.g. ``"rel. diff of |Yc|"``, ``"ratio - 1"``, ``"abs. diff"``
    note: str = ""          #: required when the meshes differ

    def __post_init__(self):
        if not (isinstance(self.agreement, (int, float)) and math.isfinite(self.agreement)):
            raise ValueError(f"comparison {self.quantity!r}: agreement must be a finite number, got {self.agreement!r}")
        for s in (self.a, self.b):
            if not (s.method.strip() and s.mesh.strip()):
                raise ValueError(f"comparison {self.quantity!r}: every side names its method and mesh")
        if not self.same_mesh and not self.note.strip():
            raise ValueError(f"comparison {self.quantity!r}: sides on different meshes ({self.a.mesh} vs "
                             f"{self.b.mesh}) need a note saying why")

    @property
    def same_mesh(self) -> bool:
        return self.a.mesh == self.b.mesh

    def markdown(self) -> str:
        cells = [self.quantity, self.a.method, self.a.mesh, self.a.value, self.b.method, self.b.mesh, self.b.value,
                 "yes" if self.same_mesh else "no", f"{self.agreement:+.3g} ({self.measure})", self.note or "–"]
        return "| " + " | ".join(c.replace("|", "/") for c in cells) + " |"


def comparison_table(rows: Sequence[Comparison]) -> List[str]:
    """The markdown lines of a comparison table (header, rule, one line per row)."""
    return [COMPARISON_HEADER, "|" + "---|" * len(_COLUMNS)] + [r.markdown() for r in rows]


def comparison_rows(text: str) -> List[Dict[str, str]]:
    """Every row of every comparison table in a report's text, as ``{column: cell}`` (for tests)."""
    out, inside = [], False
    for line in text.splitlines():
        if line.strip() == COMPARISON_HEADER:
            inside = True
            continue
        if inside and line.startswith("|---"):
            continue
        if inside and line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            out.append(dict(zip(_COLUMNS, cells)))
            continue
        inside = False
    return out


def fmt(v, spec: str = ".4g") -> str:
    """A value in a report cell: "–" for None, yes/no for a bool, a number in ``spec``."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return format(v, spec)
    return str(v)


def box_mesh(nx, ny) -> str:
    """The mesh column of a 2D run: ``nx x ny graded box (P1)``."""
    return f"{nx} x {ny} graded box (P1)"


__all__ = ["COMPARISON_HEADER", "Side", "Comparison", "comparison_table", "comparison_rows", "fmt", "box_mesh"]
