"""Layer 4: the weakly nonlinear analysis of the strip (MT420): C, B and the bifurcation's direction.
"""
from fegran.wnl.coefficients import (WNLResult, wnl_coefficients, WNLCurve, B_curve, GalerkinCheck, galerkin_check, sign_change_points, require_interval)

__all__ = ["WNLResult", "wnl_coefficients", "WNLCurve", "B_curve", "GalerkinCheck",
           "galerkin_check", "sign_change_points", "require_interval"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.wnl
