"""JSON reports on disk (``kgcop bench --out``, ``kgcop campaign --out``): strict JSON, in which a
non-finite float (NaN, an infinite time) is written as ``null`` rather than as the invalid ``NaN``."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def finite(o: Any) -> Any:
    """``o`` with every non-finite float replaced by None (dict keys as strings, tuples as lists)."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {str(k): finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite(v) for v in o]
    return o


def write_json(obj: Any, path: Path | str) -> None:
    """Write ``obj`` as indented strict JSON to ``path`` (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(finite(obj), indent=2, allow_nan=False) + "\n", encoding="utf-8")
