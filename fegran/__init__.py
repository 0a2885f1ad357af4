"""fegran: finite elements for symmetry breaking and coarsening in a driven granular gas.

Layers (each imports only from the ones above it):

* :mod:`fegran.constitutive` -- CR sets (Grossman, Jenkins-Richman), F, Q, H of (energy2)
* :mod:`fegran.strip`, :mod:`fegran.strip_fe`, :mod:`fegran.stability` -- 1D strip state, marginal stability
* :mod:`fegran.problem2d`, :mod:`fegran.solver` -- 2D steady forms and the bordered SNES solver
* :mod:`fegran.continuation`, :mod:`fegran.wnl` -- continuation in Delta, weakly nonlinear analysis
* :mod:`fegran.evolve` -- time-dependent hydrodynamics
* :mod:`fegran.io`, :mod:`fegran.figures` -- XDMF/JSON/PNG output
* :mod:`fegran.cli` -- the ``fegran`` command
"""
__version__ = "0.1.0"
