"""Layer 2: the 1D strip state and its marginal stability.

``L`` in this package is the CR set's own coefficient (``crs.convert_L(L_paper)``, which is
:attr:`fegran.api.Parameters.L_crs`); the top-level API (:mod:`fegran.api`) takes the paper's ``L``.

* :mod:`~fegran.strip.shooting` -- the strip state Z(x) by shooting (``shoot``)
* :mod:`~fegran.strip.fe` -- the same state by dolfinx finite elements (``solve_strip_fe``)
* :mod:`~fegran.strip.fourier` -- Chebyshev collocation and the Fourier-Galerkin check (FG1-FG4)
* :mod:`~fegran.strip.stability` -- the one 1D marginal-stability API (F130-F150)
* :mod:`~fegran.strip.sweep` -- the strip states of one L continued in f (``StripSweep``)
"""
from fegran.strip.shooting import (MassTable, StripState, shoot, check_f, f_max)
from fegran.strip.fe import (FEStripState, solve_strip_fe, errors_against)
from fegran.strip.fourier import (FourierGalerkin, chebyshev_eigen, fit_bifurcation)
from fegran.strip.sweep import StripSweep
from fegran.strip.stability import (METHODS, StabilityResult, MarginalCurve, solve_stability, sigma_min, instability_interval, marginal_curve, delta_c_crossings, robin_beta)

__all__ = ["MassTable", "StripState", "shoot", "check_f", "f_max", "StripSweep", "FEStripState", "solve_strip_fe",
           "errors_against", "FourierGalerkin", "chebyshev_eigen", "fit_bifurcation", "METHODS",
           "StabilityResult", "MarginalCurve", "solve_stability", "sigma_min",
           "instability_interval", "marginal_curve", "delta_c_crossings", "robin_beta"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.strip
