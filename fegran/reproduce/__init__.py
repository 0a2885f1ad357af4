"""Layer 7: the one-command reproduction report (``fegran reproduce``).

* :mod:`~fegran.reproduce.cache` -- ``Context``, ``Stage`` and ``run_stages``: the staged, hashed cache
* :mod:`~fegran.reproduce.stages` -- the paper's parameters, ``SETTINGS`` and the stages (``STAGES``)
* :mod:`~fegran.reproduce.report` -- ``write_report``: the text of ``report.md``
* :mod:`~fegran.reproduce.states` -- the stage ``states``: every steady state and the selection claim (issue 15)
* :mod:`~fegran.reproduce.report` -- ``write_report``: the text of ``report.md``; ``Comparison``, ``Side``,
  ``comparison_table``: the one format of a comparison row
* :mod:`~fegran.reproduce.durations` -- measured durations: ``OUT/durations.json`` and the shipped ``MEASURED``
* :mod:`~fegran.reproduce.run` -- ``reproduce``: stages through the cache, then ``report.json`` and ``report.md``
"""
from fegran.reproduce.cache import (Context, Stage, run_stages)
from fegran.reproduce.stages import (L_PAPER, F_PAPER, DELTA_C_PAPER, SETTINGS, STAGES)
from fegran.reproduce.durations import (MEASURED)
from fegran.reproduce.report import (Comparison, Side, comparison_table, write_report)
from fegran.reproduce.run import (reproduce)

__all__ = ["Context", "Stage", "run_stages", "L_PAPER", "F_PAPER", "DELTA_C_PAPER", "SETTINGS", "STAGES",
           "MEASURED", "Comparison", "Side", "comparison_table", "write_report", "reproduce"]
