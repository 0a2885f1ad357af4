"""Strict JSON for fegran's results (no dolfinx import: the CLI uses it at start-up)."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from fegran.base.atomic import write_text


def jsonable(o: Any) -> Any:
    """numpy -> Python, non-finite floats -> None (strict JSON has no NaN), paths -> str."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, Path):
        return str(o)
    return o


def dumps(o: Any, **kw) -> str:
    return json.dumps(jsonable(o), allow_nan=False, **kw)


def write_json_atomic(path, data: Any, comm=None) -> Path:
    """Strict JSON (:func:`jsonable`), written atomically by :func:`fegran.base.atomic.write_text` (rank 0
    writes when ``comm`` is given; collective)."""
    return write_text(path, dumps(data, indent=1) + "\n", comm)
