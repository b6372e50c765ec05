"""Safety filter for any policy (the ``safety_filter=`` env option): placeholder interface.

``make_safety_filter(option, ...)`` returns ``None`` for ``False`` and otherwise a callable
``filt(q, qd, tau) -> FilterResult`` over ``(E, n, m)`` arrays; the env's action pipeline calls it
on the clipped proposal and applies ``result.tau``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class FilterResult:
    tau: np.ndarray  # (E, n, m) applied torque, inside the torque box
    active: np.ndarray  # (E, n) bool: the filter changed this agent's torque
    correction: np.ndarray  # (E, n): ||tau_filtered - tau_proposed|| / tau_max
    infeasible: np.ndarray  # (E, n) bool: no certified action existed; the backup was applied


def make_safety_filter(
    option: Any,
    *,
    model: Any,
    tau_max: float,
    dt: float,
    substeps: int,
    R: float | None,
    r: float | None,
) -> Any:
    if option is False or option is None:
        return None
    raise ValueError("safety_filter is not implemented yet")


__all__ = ["FilterResult", "make_safety_filter"]
