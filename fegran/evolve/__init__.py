"""Layer 5: the time-dependent hydrodynamics (theta scheme, adaptive steps, checkpoints).
"""
from fegran.evolve.runner import (SCHEMA, SERIES_KEYS, EvolveConfig, Evolution, StepResult, EvolveResult, Runner, evolve, noise_field, snes_reason_name, validate_checkpoint)

__all__ = ["SCHEMA", "SERIES_KEYS", "EvolveConfig", "Evolution", "StepResult", "EvolveResult",
           "Runner", "evolve", "noise_field", "snes_reason_name", "validate_checkpoint"]
