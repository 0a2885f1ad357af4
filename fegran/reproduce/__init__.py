"""Layer 7: the one-command reproduction report (``fegran reproduce``).
"""
from fegran.reproduce.stages import (SETTINGS, STAGES, Context, Stage, reproduce, write_report)

__all__ = ["SETTINGS", "STAGES", "Context", "Stage", "reproduce", "write_report"]
