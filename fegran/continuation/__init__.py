"""Layer 4: continuation in Delta through the symmetry-breaking pitchfork (A0-A4).

* :mod:`~fegran.continuation.records` -- ``State`` (x = (z, lam, Delta)), ``BranchPoint``, ``Branch``,
  ``Pitchfork``, ``ContinuationResult``; ``wall_clusters``
* :mod:`~fegran.continuation.equations` -- the extra rows of the bordered system: (A1)-(A2), (A4)
* :mod:`~fegran.continuation.driver` -- ``DeltaContinuation``: strip branch, pitchfork, branch switching
"""
from fegran.continuation.records import (State, BranchPoint, Branch, Pitchfork, ContinuationResult, wall_clusters)
from fegran.continuation.equations import (ArclengthEquation, SymmetryEquation)
from fegran.continuation.driver import (DeltaContinuation, continue_in_delta)

__all__ = ["State", "BranchPoint", "Branch", "Pitchfork", "ContinuationResult", "wall_clusters", "ArclengthEquation",
           "SymmetryEquation", "DeltaContinuation", "continue_in_delta"]
