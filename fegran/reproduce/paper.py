"""The paper's numbers the reproduction compares with, and fegran's own study point (docs/model.md)."""
from __future__ import annotations

#: the paper's showcase point (Livne, Meerson & Sasorov 2002): L, f and the Delta_c it reports there
L_PAPER = 1.25e4
F_PAPER = 0.0378
DELTA_C_PAPER = 1.28

#: the paper's Fig. 4 snapshot times ("scaled times"; its text gives no unit): first (A) and last (E)
PAPER_T_FIRST, PAPER_T_LAST = 650.0, 7000.0

#: fegran's Grossman study point at the paper's L: the strip is unstable and the bifurcation
#: supercritical there (Delta_c = 0.841), unlike at the paper's f with these CRs (the known gap)
F_STUDY = 0.030

__all__ = ["L_PAPER", "F_PAPER", "DELTA_C_PAPER", "PAPER_T_FIRST", "PAPER_T_LAST", "F_STUDY"]
