"""``AgentSets``: one set per agent, projected in one batched call per set type."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from setagg_env._validate import as_array

from .convex import Set
from .intersection import Intersection
from .io import set_from_dict
from .kernels import _Kernel, _norm

# --------------------------------------------------------------------------------------------
# per-agent sets
# --------------------------------------------------------------------------------------------


class AgentSets:
    """One set per agent (types may differ, common ``dim``), projected in one batched call.

    Agents are grouped by set type at construction and each group's parameters are stacked,
    so ``offset(q)`` loops over set types, never over agents or envs. A batched kernel: shapes
    are checked, NaN entries pass through to NaN rows (docs/spec.md §7).
    """

    def __init__(self, sets: Iterable[Set] | Mapping[str, Any]):
        sets = [set_from_dict(s) if isinstance(s, Mapping) else s for s in sets]
        if not sets:
            raise ValueError("sets must be a non-empty sequence of sets, got []")
        for i, s in enumerate(sets):
            if not isinstance(s, Set):
                raise ValueError(f"sets[{i}] must be a Set (or a set dict), got {s!r}")
            if s.dim != sets[0].dim:
                raise ValueError(f"sets[{i}] must have dim {sets[0].dim}, got {s.dim} ({s!r})")
        self.sets: tuple[Set, ...] = tuple(sets)
        self.n = len(sets)
        self.dim = sets[0].dim
        by_kind: dict[type[_Kernel], list[int]] = {}
        for i, s in enumerate(sets):
            by_kind.setdefault(s._kernel_cls, []).append(i)
        self._groups = [
            (np.array(idx), kind([sets[i] for i in idx])) for kind, idx in by_kind.items()
        ]
        self._single = len(self._groups) == 1

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int | slice) -> Set | AgentSets:
        if isinstance(i, slice):
            return AgentSets(self.sets[i])
        return self.sets[i]

    def __iter__(self):
        return iter(self.sets)

    def __repr__(self) -> str:
        return "AgentSets([" + ", ".join(repr(s) for s in self.sets) + "])"

    @property
    def all_convex(self) -> bool:
        """Whether every agent's set is convex (Assumption 1, first half)."""
        return all(s.is_convex for s in self.sets)

    def _q(self, q: ArrayLike, shift: ArrayLike | None) -> np.ndarray:
        # a batched kernel inside every integrator stage: shape checked, NaN in -> NaN out
        # (the integrators detect divergence themselves; docs/spec.md §7)
        q = np.asarray(q, dtype=np.float64)
        if q.ndim < 2 or q.shape[-2:] != (self.n, self.dim):
            raise ValueError(f"q must have shape (..., {self.n}, {self.dim}), got {q.shape}")
        if shift is not None:
            q = q - shift
        return q

    def _apply(self, op: str, q: np.ndarray) -> np.ndarray:
        if self._single:
            return getattr(self._groups[0][1], op)(q)
        out = np.empty_like(q)
        for idx, ker in self._groups:
            out[..., idx, :] = getattr(ker, op)(q[..., idx, :])
        return out

    def offset(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """Row i is ``q_i - P_{X_i + shift_i}(q_i)``; ``q (..., n, m)``, ``shift`` broadcastable."""
        return self._apply("offset", self._q(q, shift))

    def project(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """Row i is ``P_{X_i + shift_i}(q_i)`` (``P_{X+c}(x) = P_X(x - c) + c``)."""
        y = self._apply("project", self._q(q, shift))
        return y if shift is None else y + shift

    def distance(self, q: ArrayLike, shift: ArrayLike | None = None) -> np.ndarray:
        """``||q_i||_{X_i}``, shape ``(..., n)``."""
        return _norm(self.offset(q, shift))

    def contains(
        self, q: ArrayLike, tol: float = 1e-9, shift: ArrayLike | None = None
    ) -> np.ndarray:
        """Whether ``q_i`` is in ``X_i`` (within ``tol``), bool ``(..., n)``."""
        q = self._q(q, shift)
        if self._single:
            return self._groups[0][1].contains(q, tol)
        out = np.empty(q.shape[:-1], dtype=bool)
        for idx, ker in self._groups:
            out[..., idx] = ker.contains(q[..., idx, :], tol)
        return out

    def translate(self, shift: ArrayLike) -> AgentSets:
        """Each set moved by ``shift (n, m)`` (row per agent) or ``(m,)`` (all alike)."""
        s = as_array("shift", shift)
        if s.shape == (self.dim,):
            s = np.broadcast_to(s, (self.n, self.dim))
        if s.shape != (self.n, self.dim):
            raise ValueError(
                f"shift must have shape ({self.n}, {self.dim}) or ({self.dim},), got {s.shape}"
            )
        return AgentSets([x.translate(d) for x, d in zip(self.sets, s, strict=True)])

    def convex_hulls(self) -> AgentSets:
        """Each non-convex set replaced by its convex hull."""
        return AgentSets([s if s.is_convex else s.convex_hull() for s in self.sets])  # type: ignore[attr-defined]

    def intersection(self) -> Intersection:
        """``X_0`` (no Assumption 1 check; see :func:`check_assumption1`)."""
        return Intersection(self.sets)

    def to_dicts(self) -> list[dict[str, Any]]:
        """``[s.to_dict() for s in sets]``."""
        return [s.to_dict() for s in self.sets]
