"""fegran: finite elements for symmetry breaking and coarsening in a driven granular gas.

Layers (each imports only from the ones above it):

* :mod:`fegran.constitutive.relations` -- CR sets (Grossman, Jenkins-Richman), F, Q, H of (energy2)
* :mod:`fegran.strip.shooting`, :mod:`fegran.strip.fe`, :mod:`fegran.strip.stability` -- 1D strip state, marginal stability
* :mod:`fegran.steady.problem`, :mod:`fegran.steady.solver` -- 2D steady forms and the bordered SNES solver
* :mod:`fegran.continuation.driver`, :mod:`fegran.wnl.coefficients` -- continuation in Delta, weakly nonlinear analysis
* :mod:`fegran.evolve` -- time-dependent hydrodynamics
* :mod:`fegran.base.io`, :mod:`fegran.figures.base` -- XDMF/JSON/PNG output
* :mod:`fegran.cli` -- the ``fegran`` command
"""
__version__ = "0.1.0"
