"""Layer 8: the top-level API, the study in the paper's units (``import fegran``).

The steps of the study are functions of :class:`Parameters` (the paper's ``L`` for every CR set);
each returns a :class:`Result` whose ``as_dict()`` is the ``--json`` answer of the ``fegran``
command of the same name, which is a thin layer over these functions:

=============================  ===========================  =====================================
step                           command                      result
=============================  ===========================  =====================================
:func:`strip`                  ``fegran strip``             :class:`Result` (``raw``: the StripState)
:func:`stability`              ``fegran stability``         :class:`Result`
:func:`stability_curve`        ``fegran stability-curve``   :class:`Result`
:func:`wnl`                    ``fegran wnl``               :class:`Result`
:func:`wnl_curve`              ``fegran wnl-curve``         :class:`Result`
:func:`dispersion`             ``fegran dispersion``        :class:`Result`
:func:`phase_diagram`          ``fegran phase-diagram``     :class:`Result`
:func:`steady`                 ``fegran steady``            :class:`SteadyResult` (fields)
:func:`continuation`           ``fegran continue``          :class:`BranchResult` (end states)
:func:`states`                 ``fegran states``            :class:`StateSetResult` (every state)
:func:`evolve`                 ``fegran evolve``            :class:`EvolveRun` (series, final state)
:func:`selection`              ``fegran selection``         :class:`Result`
=============================  ===========================  =====================================

Every name is also an attribute of :mod:`fegran` itself (``fegran.Parameters``,
``fegran.stability``, ...).  Five steps share their name with a layer package: ``fegran.strip``,
``fegran.steady``, ``fegran.wnl``, ``fegran.continuation`` and ``fegran.evolve`` *are* the
packages (``import fegran.strip.shooting`` and ``from fegran.evolve.forms import FrictionForms``
work as always), and calling one, ``fegran.evolve(p, t_end=...)``, runs the step of this module
(:func:`evolve`).  The subpackages' classes take the CR set's own coefficient
(:attr:`Parameters.L_crs`), not the paper's ``L``.

* :mod:`~fegran.api.parameters` -- ``Parameters``, validated at construction
* :mod:`~fegran.api.results` -- ``Result`` and the results with fields
* :mod:`~fegran.api.output` -- the output directory of a step (``before_writing``)
* :mod:`~fegran.api.onedim` -- strip, stability, C and B, sigma(k), the phase diagram
* :mod:`~fegran.api.twodim` -- steady state, continuation in Delta, every state by deflation
* :mod:`~fegran.api.runs` -- time-dependent runs and the cluster selection
"""
from fegran.base.errors import ConvergenceError, ParameterError
from fegran.api.parameters import Parameters
from fegran.api.results import BranchResult, EvolveRun, Result, StateSetResult, SteadyResult
from fegran.api.onedim import dispersion, phase_diagram, stability, stability_curve, strip, wnl, wnl_curve
from fegran.api.twodim import continuation, states, steady
from fegran.api.runs import evolve, selection

__all__ = ["Parameters", "ParameterError", "ConvergenceError", "Result", "SteadyResult", "BranchResult",
           "StateSetResult", "EvolveRun", "strip", "stability", "stability_curve", "wnl", "wnl_curve", "dispersion",
           "phase_diagram", "steady", "continuation", "states", "evolve", "selection"]
