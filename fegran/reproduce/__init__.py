"""Layer 7: the one-command reproduction report (``fegran reproduce``).

* :mod:`~fegran.reproduce.cache` -- ``Context``, ``Stage`` and ``run_stages``: the staged, hashed cache
* :mod:`~fegran.reproduce.paper` -- the paper's numbers (``L_PAPER``, ``F_PAPER``, ...) and fegran's study point
* :mod:`~fegran.reproduce.comparison` -- ``Comparison``, ``Side``, ``comparison_table``: the one format of a row
* one module per stage (``marginal``, ``wnl``, ``steady``, ``evolve``, ``fig3``, ``fig2_compare``, ``coarsening``,
  ``states``, ``phase``, ``selection``, ``dynamics``, ``inertial``), each with its ``STAGE`` and ``SETTINGS``
* :mod:`~fegran.reproduce.stages` -- the registry: ``STAGES`` and ``SETTINGS``
* :mod:`~fegran.reproduce.report` -- ``write_report``: the text of ``report.md``
* :mod:`~fegran.reproduce.durations` -- measured durations: ``OUT/durations.json`` and the shipped ``MEASURED``
* :mod:`~fegran.reproduce.run` -- ``reproduce``: stages through the cache, then ``report.json`` and ``report.md``
"""
from fegran.reproduce.cache import (Context, Stage, run_stages)
from fegran.reproduce.paper import (L_PAPER, F_PAPER, DELTA_C_PAPER)
from fegran.reproduce.stages import (SETTINGS, STAGES)
from fegran.reproduce.durations import (MEASURED)
from fegran.reproduce.comparison import (Comparison, Side, comparison_table)
from fegran.reproduce.report import (write_report)
from fegran.reproduce.run import (reproduce)

__all__ = ["Context", "Stage", "run_stages", "L_PAPER", "F_PAPER", "DELTA_C_PAPER", "SETTINGS", "STAGES",
           "MEASURED", "Comparison", "Side", "comparison_table", "write_report", "reproduce"]
