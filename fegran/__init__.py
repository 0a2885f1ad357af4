"""fegran: finite elements for symmetry breaking and coarsening in a driven granular gas.

The study in the paper's units is the top-level API (:mod:`fegran.api`)::

    import fegran
    p = fegran.Parameters(L=12500, f=0.030, delta=1.0)
    fegran.stability(p).delta_c
    run = fegran.evolve(p, t_end=5e4)

Its names are loaded on first use, so ``import fegran.base.errors`` stays light.  The parts are one
subpackage per layer, bottom to top; each imports only from the layers below it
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
8. :mod:`fegran.api` -- the study in the paper's units
9. :mod:`fegran.cli` -- the ``fegran`` command

``fegran.strip``, ``fegran.steady``, ``fegran.wnl``, ``fegran.continuation`` and ``fegran.evolve``
are the layer packages; each is also callable, and calling it runs the step of the same name of
:mod:`fegran.api` (``fegran.evolve(p, t_end=...)`` is :func:`fegran.api.evolve`).
"""
import importlib
import sys
import types

__version__ = "0.1.0"

#: the names of the top-level API (:mod:`fegran.api`)
_API = ("Parameters", "Result", "SteadyResult", "BranchResult", "StateSetResult", "EvolveRun",
        "stability", "stability_curve", "wnl_curve", "dispersion", "phase_diagram", "states", "selection")
#: the steps that share their name with a layer package
STEP_PACKAGES = ("strip", "steady", "wnl", "continuation", "evolve")
#: the errors, from the light :mod:`fegran.base.errors`
_ERRORS = ("ParameterError", "ConvergenceError")

__all__ = ["__version__", *_API, *STEP_PACKAGES, *_ERRORS]


class StepPackage(types.ModuleType):
    """A layer package that is also a step of the study: calling it runs the function of the same name
    in :mod:`fegran.api` (``fegran.strip(p)`` is ``fegran.api.strip(p)``)."""

    def __call__(self, *args, **kwargs):
        step = getattr(importlib.import_module("fegran.api"), self.__name__.rpartition(".")[2])
        return step(*args, **kwargs)


def _step_package(name: str) -> None:
    """Called by the five packages of :data:`STEP_PACKAGES` at the end of their ``__init__``."""
    sys.modules[name].__class__ = StepPackage


def __getattr__(name: str):
    if name in _ERRORS:
        return getattr(importlib.import_module("fegran.base.errors"), name)
    if name in _API:
        return getattr(importlib.import_module("fegran.api"), name)
    if name in STEP_PACKAGES:            # not imported yet
        return importlib.import_module(f"fegran.{name}")
    raise AttributeError(f"module 'fegran' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
