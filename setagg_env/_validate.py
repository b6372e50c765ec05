"""Input checks shared by every public constructor: clear ``ValueError`` before any work.

Rules: a number is a real number (an ``int``, a ``float`` or a numpy scalar); ``bool`` and
strings are refused, never coerced (``dt=True`` is not ``dt=1``, ``"0.05"`` is not ``0.05``).
Every error names the parameter, the value and what is expected.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np


def as_array(
    name: str, value: Any, shape: tuple[int | None, ...] | None = None, ndim: int | None = None
) -> np.ndarray:
    """``value`` as a finite float64 array; ``shape`` entries of ``None`` match any size.
    Booleans and strings are refused (no ``True`` -> 1.0, no ``"1"`` -> 1.0)."""
    kind = getattr(value, "dtype", None)
    try:
        kind = np.asarray(value).dtype.kind if kind is None else kind.kind
    except (TypeError, ValueError):  # ragged lists: reported below
        kind = "O"
    if kind in "bUS" or (isinstance(value, list | tuple) and _has_bool_or_str(value)):
        raise ValueError(f"{name} must be numeric (not bool or str), got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def _has_bool_or_str(value: Any) -> bool:
    if isinstance(value, bool | np.bool_ | str | bytes):
        return True
    if isinstance(value, list | tuple):
        return any(_has_bool_or_str(v) for v in value)
    return False


def number(name: str, value: Any) -> float:
    """A real scalar as ``float`` (may be non-finite): refuses ``bool``, strings and arrays
    of more than one element, naming ``name``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ValueError(
            f"{name} must be a number (int or float), got {value!r} of type {type(value).__name__}"
        )
    return float(value)


def positive(name: str, value: Any, strict: bool = True) -> float:
    """A finite scalar ``> 0`` (or ``>= 0`` with ``strict=False``); no bools, no strings."""
    v = number(name, value)
    if not np.isfinite(v) or (v <= 0 if strict else v < 0):
        raise ValueError(f"{name} must be {'> 0' if strict else '>= 0'} and finite, got {value!r}")
    return v


def positive_int(name: str, value: Any, minimum: int = 1) -> int:
    """An integer ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def seed_value(name: str, seed: Any) -> int | None:
    """A seed for ``numpy.random.default_rng``: ``None`` or an integer ``>= 0`` (Python or numpy
    integer); ``bool``, floats, strings and negative integers are refused naming ``name``."""
    if seed is None:
        return None
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer):
        raise ValueError(
            f"{name} must be None or an integer >= 0, got {seed!r} of type {type(seed).__name__}"
        )
    if seed < 0:
        raise ValueError(f"{name} must be None or an integer >= 0, got {seed!r}")
    return int(seed)


def finite_points(name: str, value: Any, dim: int) -> np.ndarray:
    """Points ``(..., dim)`` as a float64 array, refused (naming ``name``) when the shape is
    wrong or an entry is NaN/inf: the rule at the public set entry points (docs/spec.md §7)."""
    try:
        x = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric points (..., {dim}), got {value!r}") from exc
    if x.ndim == 0 or x.shape[-1] != dim:
        raise ValueError(f"{name} must have shape (..., {dim}), got {x.shape}")
    if not np.isfinite(x).all():
        bad = np.argwhere(~np.isfinite(x.reshape(-1, dim)).all(-1))[:4, 0].tolist()
        raise ValueError(
            f"{name} must be finite; non-finite point(s) at flat index {bad} (set methods refuse "
            "NaN/inf; the batched kernels AgentSets/_fast pass NaN through: docs/spec.md §7)"
        )
    return x


def same_shapes(**arrays: Any) -> tuple[int, ...]:
    """The common shape of keyword arrays; a ``ValueError`` naming every array and its shape
    when they differ (instead of numpy's broadcast message)."""
    shapes = {k: np.shape(v) for k, v in arrays.items()}
    first = next(iter(shapes.values()))
    if any(s != first for s in shapes.values()):
        listed = ", ".join(f"{k} {s}" for k, s in shapes.items())
        raise ValueError(f"arrays must have the same shape; got {listed}")
    return first


def law_args(q: Any, qd: Any, offset: Any, A: Any) -> None:
    """Shapes of a full-state law call, checked (values are not: a law is a batched kernel, NaN in
    -> NaN out, docs/spec.md §7): ``q``, ``qd``, ``offset`` all ``(..., n, m)`` and ``A``
    ``(..., n, n)``; a ``ValueError`` naming the arrays and their shapes otherwise."""
    same_shapes(q=q, qd=qd, offset=offset)
    sq, sa = np.shape(q), np.shape(A)
    if len(sq) < 2 or len(sa) < 2 or sa[-2:] != (sq[-2], sq[-2]):
        raise ValueError(f"A must have shape (..., n, n) with n = q.shape[-2]; got q {sq}, A {sa}")


def positive_array(name: str, value: Any) -> np.ndarray:
    """A finite array whose entries are all ``> 0``."""
    arr = as_array(name, value)
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 everywhere, got {arr!r}")
    return arr


def choice(name: str, value: Any, options: tuple[str, ...] | list[str]) -> str:
    """One of ``options``."""
    if value not in options:
        raise ValueError(f"{name} must be one of {list(options)}, got {value!r}")
    return value
