"""Layer 4: continuation in Delta through the symmetry-breaking pitchfork (A0-A4).

``L`` in this package is the CR set's own coefficient (``crs.convert_L(L_paper)``, which is
:attr:`fegran.api.Parameters.L_crs`); the top-level API (:mod:`fegran.api`) takes the paper's ``L``.

* :mod:`~fegran.continuation.records` -- ``State`` (x = (z, lam, Delta)), ``BranchPoint``, ``Branch``,
  ``Pitchfork``, ``ContinuationResult``; ``wall_clusters``
* :mod:`~fegran.continuation.equations` -- the extra rows of the bordered system: (A1)-(A2), (A4)
* :mod:`~fegran.continuation.driver` -- ``DeltaContinuation``: strip branch, pitchfork, branch switching
* :mod:`~fegran.continuation.pitchforks` -- every pitchfork m = 1, 2, ... (1D m pi/k_c, 2D crossing), (A3m)
* :mod:`~fegran.continuation.diagram` -- ``bifurcation_diagram``: all pitchforks and their branches
* :mod:`~fegran.continuation.deflation` -- deflated Newton (D1)-(D3) on the bordered SNES
* :mod:`~fegran.continuation.states` -- ``StateSearch``: every steady state at one point (``fegran states``)
"""
from fegran.continuation.records import (State, BranchPoint, Branch, Pitchfork, ContinuationResult, wall_clusters)
from fegran.continuation.equations import (ArclengthEquation, SymmetryEquation)
from fegran.continuation.driver import (DeltaContinuation, continue_in_delta)
from fegran.continuation.pitchforks import (LateralPitchfork, PitchforkFinder, locate_pitchforks, lateral_amplitude,
                                           lateral_amplitude_scalar)
from fegran.continuation.diagram import (Diagram, bifurcation_diagram)
from fegran.continuation.deflation import (DeflationOperator, DeflatedSolver)
from fegran.continuation.states import (FoundState, StatesResult, StateSearch, find_states)

__all__ = ["State", "BranchPoint", "Branch", "Pitchfork", "ContinuationResult", "wall_clusters", "ArclengthEquation",
           "SymmetryEquation", "DeltaContinuation", "continue_in_delta", "LateralPitchfork", "PitchforkFinder",
           "locate_pitchforks", "lateral_amplitude", "lateral_amplitude_scalar", "Diagram", "bifurcation_diagram",
           "DeflationOperator", "DeflatedSolver", "FoundState", "StatesResult", "StateSearch", "find_states"]

from fegran import _step_package  # noqa: E402

_step_package(__name__)      # calling the package runs the step fegran.api.continuation
