"""Layer 1: constitutive relations (Grossman, Jenkins-Richman): F, Q, H of (energy2) and their derivatives.
"""
from fegran.constitutive.relations import (A_GROSSMAN, GAMMA_PAPER, NU_C, CLOSE_PACKED_TOL, CRSet, Grossman, JenkinsRichman, Jet, get_crs, L_from_physical, L_paper_to_jr)

__all__ = ["A_GROSSMAN", "GAMMA_PAPER", "NU_C", "CLOSE_PACKED_TOL", "CRSet", "Grossman",
           "JenkinsRichman", "Jet", "get_crs", "L_from_physical", "L_paper_to_jr"]
