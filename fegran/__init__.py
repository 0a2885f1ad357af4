"""fegran: finite elements for symmetry breaking and coarsening in a driven granular gas.

One subpackage per layer, bottom to top; each imports only from the layers below it
(docs/DEVELOPING.md, checked by tests/test_layers.py):

0. :mod:`fegran.base` -- leaves: dolfinx compatibility, errors, atomic files, JSON, PETSc options, meshes,
   clusters, field io
1. :mod:`fegran.constitutive` -- CR sets (Grossman, Jenkins-Richman), F, Q, H of (energy2)
2. :mod:`fegran.strip` -- the 1D strip state (shooting, FE), its marginal stability, Chebyshev collocation
3. :mod:`fegran.steady` -- 2D steady forms, the bordered SNES solver, the 2D linear stability
4. :mod:`fegran.continuation`, :mod:`fegran.wnl` -- continuation in Delta; weakly nonlinear analysis
5. :mod:`fegran.evolve` -- time-dependent hydrodynamics
6. :mod:`fegran.figures` -- curves and density pictures
7. :mod:`fegran.reproduce` -- the reproduction report
8. :mod:`fegran.cli` -- the ``fegran`` command
"""
__version__ = "0.1.0"
