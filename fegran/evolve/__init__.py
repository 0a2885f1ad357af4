"""Layer 5: the time-dependent hydrodynamics (theta scheme, adaptive steps, checkpoints).

``L`` in this package is the CR set's own coefficient (``crs.convert_L(L_paper)``, which is
:attr:`fegran.api.Parameters.L_crs`); the top-level API (:mod:`fegran.api`) takes the paper's ``L``.

* :mod:`~fegran.evolve.config` -- ``EvolveConfig``: the parameters of a run, validated
* :mod:`~fegran.evolve.model` -- ``Evolution``: the model, its forms and one theta step (SNES)
* :mod:`~fegran.evolve.control` -- step control, rejection and the steady test
* :mod:`~fegran.evolve.output` -- the series, snapshots and their cadence; ``EvolveResult``
* :mod:`~fegran.evolve.checkpoint` -- checkpoints: write, ``validate_checkpoint``, restore
* :mod:`~fegran.evolve.runner` -- ``Runner``: the loop; ``evolve``
* :mod:`~fegran.evolve.selection` -- ``SelectionStudy``: runs over (Delta, seed), nucleated counts, final corners
* :mod:`~fegran.evolve.forms` -- ``FrictionForms``, ``InertialForms``: the two models' weak forms, written once for any gradient
* :mod:`~fegran.evolve.dispersion` -- ``Dispersion``: the model linearised about the strip, sigma(k)
* :mod:`~fegran.evolve.growth` -- ``fit_growth_rate``, ``mode_growth``: rates measured in runs
"""
from fegran.evolve.config import (EvolveConfig, MODELS)
from fegran.evolve.model import (Evolution, StepResult, noise_field, snes_reason_name, SNES_RAISED)
from fegran.evolve.output import (SERIES_KEYS, EvolveResult)
from fegran.evolve.checkpoint import (SCHEMA, validate_checkpoint)
from fegran.evolve.runner import (Runner, evolve)
from fegran.evolve.forms import (FrictionForms, InertialForms, with_grad)
from fegran.evolve.dispersion import (Dispersion, friction_model, inertial_model, sigma_reduced_mobility, tau_scan)
from fegran.evolve.growth import (fit_growth_rate, mode_growth)
from fegran.evolve.selection import (SelectionStudy, clusters_of_mode, collect, predictions, run_statistics)

__all__ = ["EvolveConfig", "MODELS", "Evolution", "StepResult", "noise_field", "snes_reason_name", "SNES_RAISED", "SERIES_KEYS",
           "EvolveResult", "SCHEMA", "validate_checkpoint", "Runner", "evolve",
           "FrictionForms", "InertialForms", "with_grad", "Dispersion", "friction_model", "inertial_model",
           "sigma_reduced_mobility", "tau_scan", "fit_growth_rate", "mode_growth",
           "SelectionStudy", "clusters_of_mode", "collect", "predictions", "run_statistics"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.evolve
