"""Layer 3: 2D steady states: the forms, the bordered Newton solver, the linear stability (docs/steady.md).

``L`` in this package is the CR set's own coefficient (``crs.convert_L(L_paper)``, which is
:attr:`fegran.api.Parameters.L_crs`); the top-level API (:mod:`fegran.api`) takes the paper's ``L``.

* :mod:`~fegran.steady.problem` -- ``SteadyProblem``: the forms of (energy2), (F30)-(F60)
* :mod:`~fegran.steady.systems` -- ``BorderedSystem``, ``BorderScalar``: the assembled ``[z; scalars]`` system
* :mod:`~fegran.steady.scalars` -- ``multiplier_scalar`` (lam, F60), ``amplitude_scalar`` (Delta, A3)
* :mod:`~fegran.steady.presets` -- ``PRESETS``: the linear-solver option sets
* :mod:`~fegran.steady.bordered_amg` -- ``BorderedAMG`` (``-fegran_pc_type python``): the Krylov presets' PC
* :mod:`~fegran.steady.solver` -- ``SteadySolver``: the bordered SNES
* :mod:`~fegran.steady.stability` -- ``LinearStability``: the quasi-static stability pencil
"""
from fegran.steady.problem import (SteadyProblem, Parameter, diff_form, critical_mode_shape)
from fegran.steady.systems import (MULTIPLIERS, BorderScalar, BorderedSystem, check_multiplier)
from fegran.steady.scalars import (amplitude_scalar, multiplier_scalar)
from fegran.steady.presets import (PRESETS)
from fegran.steady.bordered_amg import (BorderedAMG, attach_border_pc)
from fegran.steady.solver import (SteadySolver, SolveResult)
from fegran.steady.stability import (LinearStability, Spectrum, strip_lateral_sigma)

__all__ = ["SteadyProblem", "Parameter", "diff_form", "critical_mode_shape", "PRESETS",
           "MULTIPLIERS", "check_multiplier", "SteadySolver", "SolveResult", "BorderedAMG", "BorderScalar",
           "BorderedSystem", "attach_border_pc", "amplitude_scalar", "multiplier_scalar",
           "LinearStability", "Spectrum", "strip_lateral_sigma"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.steady
