"""Layer 4: the weakly nonlinear analysis of the strip (MT420): C, B and the bifurcation's direction.

``L`` in this package is the CR set's own coefficient (``crs.convert_L(L_paper)``, which is
:attr:`fegran.api.Parameters.L_crs`), except in :mod:`fegran.wnl.phase`, whose grid is in the paper's ``L``;
the top-level API (:mod:`fegran.api`) takes the paper's ``L``.
"""
from fegran.wnl.coefficients import (WNLResult, wnl_coefficients, WNLCurve, B_curve, GalerkinCheck, galerkin_check, sign_change_points, require_interval)

__all__ = ["WNLResult", "wnl_coefficients", "WNLCurve", "B_curve", "GalerkinCheck",
           "galerkin_check", "sign_change_points", "require_interval"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.wnl
