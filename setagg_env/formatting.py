"""Formatting shared by every report and command line: numbers for tables, values for JSON."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["fmt", "json_clean"]


def fmt(v: Any, spec: str = ".3g") -> str:
    """``format(v, spec)``; ``None``, NaN and inf read as ``-``."""
    if v is None:
        return "-"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return format(x, spec) if math.isfinite(x) else "-"


def json_clean(x: Any) -> Any:
    """Plain JSON types; NaN/inf become ``null``."""
    if isinstance(x, dict):
        return {str(k): json_clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_clean(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        return v if math.isfinite(v) else None
    return x
