"""Layer 4: continuation in Delta through the symmetry-breaking pitchfork (A0-A4).
"""
from fegran.continuation.driver import (State, BranchPoint, Branch, Pitchfork, ContinuationResult, ArclengthEquation, SymmetryEquation, DeltaContinuation, continue_in_delta, wall_clusters)

__all__ = ["State", "BranchPoint", "Branch", "Pitchfork", "ContinuationResult", "ArclengthEquation",
           "SymmetryEquation", "DeltaContinuation", "continue_in_delta", "wall_clusters"]
