"""``<name>.summary.json``: the run's facts, figures and notes, written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_write


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_summary(summary: dict, out_dir: Path, stem: str) -> Path:
    p = out_dir / f"{stem}.summary.json"
    atomic_write(p, json.dumps(summary, indent=2, default=_json_default) + "\n")
    return p
