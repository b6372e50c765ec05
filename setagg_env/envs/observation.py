"""The observation component: what each agent sees, numpy or compiled (``_fast_env.observe``).

Observation of agent i (float32, in this order; ``K`` neighbour slots, ``S`` sensed slots,
``p`` model parameters; spec §6 — only what agent i may know):

=======================  =========  =====================================================
field                    size       meaning
=======================  =========  =====================================================
``q``                    m          own position q_i (absolute, unscaled)
``qd``                   m          own velocity q̇_i
``offset``               m          q_i − P_Xi(q_i)
``nbr[k].rel``           m (×K)     q_i − q_j of the k-th current neighbour (by index j)
``nbr[k].rel_vel``       m (×K)     q̇_i − q̇_j
``nbr[k].weight``        1 (×K)     a_ij(t)
``nbr[k].mask``          1 (×K)     1 if the slot holds a neighbour
``sensed[s].rel``        m (×S)     q_i − q_j of the s-th nearest agent within R
``sensed[s].rel_vel``    m (×S)     q̇_i − q̇_j (``sensed_velocity=True``, the default: beyond
                                    the paper's information structure, spec §8)
``sensed[s].mask``       1 (×S)     1 if the slot holds an agent
``params``               p          own model parameters (θ of the arm, mass, …)
=======================  =========  =====================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kernels import env_step as fe
from ..model import control as ctl

__all__ = ["ObsLayout", "Observation"]


@dataclass(frozen=True)
class ObsLayout:
    """Where each field sits in an agent's observation vector."""

    m: int
    K: int
    S: int
    p: int
    sensed_velocity: bool = True

    @property
    def nbr_width(self) -> int:
        return 2 * self.m + 2

    @property
    def sensed_width(self) -> int:
        return (2 if self.sensed_velocity else 1) * self.m + 1

    @property
    def size(self) -> int:
        return 3 * self.m + self.K * self.nbr_width + self.S * self.sensed_width + self.p

    def slices(self) -> dict[str, slice]:
        m, K, S = self.m, self.K, self.S
        a = 3 * m
        b = a + K * self.nbr_width
        c = b + S * self.sensed_width
        return {
            "q": slice(0, m),
            "qd": slice(m, 2 * m),
            "offset": slice(2 * m, 3 * m),
            "nbr": slice(a, b),
            "sensed": slice(b, c),
            "params": slice(c, c + self.p),
        }

    def decode(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split observations ``(..., size)`` into named fields (float64)."""
        o = np.asarray(obs, dtype=np.float64)
        sl = self.slices()
        m = self.m
        nbr = o[..., sl["nbr"]].reshape(o.shape[:-1] + (self.K, self.nbr_width))
        sen = o[..., sl["sensed"]].reshape(o.shape[:-1] + (self.S, self.sensed_width))
        sv = self.sensed_velocity
        return {
            "q": o[..., sl["q"]],
            "qd": o[..., sl["qd"]],
            "offset": o[..., sl["offset"]],
            "nbr_rel": nbr[..., :m],
            "nbr_rel_vel": nbr[..., m : 2 * m],
            "nbr_weight": nbr[..., 2 * m],
            "nbr_mask": nbr[..., 2 * m + 1] > 0.5,
            "sensed_rel": sen[..., :m],
            "sensed_rel_vel": sen[..., m : 2 * m] if sv else np.zeros_like(sen[..., :m]),
            "sensed_mask": sen[..., -1] > 0.5,
            "params": o[..., sl["params"]],
        }

    @staticmethod
    def schedule_error(f: dict[str, np.ndarray]) -> np.ndarray:
        """:func:`~setagg_env.model.control.schedule_error` from decoded fields (:meth:`decode`):
        the neighbour slots that are filled and weighted count."""
        on = f["nbr_mask"] & (f["nbr_weight"] > 0)
        return ctl.schedule_error(f["offset"], f["nbr_rel"], on)

    def table(self) -> list[tuple[str, int]]:
        return [
            ("q", self.m),
            ("qd", self.m),
            ("offset", self.m),
            (f"nbr x{self.K}: rel, rel_vel, weight, mask", self.K * self.nbr_width),
            (
                f"sensed x{self.S}: rel, {'rel_vel, ' if self.sensed_velocity else ''}mask",
                self.S * self.sensed_width,
            ),
            ("params", self.p),
        ]


class Observation:
    """Observations ``(E, n, size)`` of :class:`ObsLayout` from the state (spec §6, §8): the
    compiled kernel where ``compiled``, else numpy; both give the same values (tested)."""

    def __init__(self, layout: ObsLayout, params: np.ndarray, R: float | None, compiled: bool):
        self.layout = layout
        self.params = params
        self.R = R
        self.R2 = 0.0 if R is None else float(R) ** 2
        self.compiled = compiled

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, off: np.ndarray, A: np.ndarray, dtype: Any = np.float32
    ) -> np.ndarray:
        """Observations from positions, velocities, set offsets ``(E, n, m)`` and the adjacency
        ``(E, n, n)``; ``dtype=np.float64`` gives the same values unrounded."""
        E, n, m = q.shape
        L = self.layout
        dtype = np.dtype(dtype)
        if self.compiled and dtype in (np.float32, np.float64):
            out = np.empty((E, n, L.size), dtype=dtype)
            fe.observe(q, qd, off, A, self.params, L.K, L.S, int(L.sensed_velocity), self.R2, out)
            return out
        out = np.zeros((E, n, L.size), dtype=np.float64)
        sl = L.slices()
        out[..., sl["q"]] = q
        out[..., sl["qd"]] = qd
        out[..., sl["offset"]] = off
        rel = ctl.pair_offsets(q)  # (E, n, n, m)
        if L.K:
            mask = A > 0
            order = np.argsort(~mask, axis=-1, kind="stable")[
                ..., : L.K
            ]  # neighbours first, by index

            def take(a: np.ndarray) -> np.ndarray:
                return np.take_along_axis(a, order[..., None] if a.ndim == 4 else order, axis=2)

            relv = ctl.pair_offsets(qd)
            nb = np.zeros((E, n, L.K, L.nbr_width))  # slots beyond n stay empty (zeros)
            k = order.shape[-1]
            mk = take(mask)
            nb[..., :k, :m] = take(rel) * mk[..., None]
            nb[..., :k, m : 2 * m] = take(relv) * mk[..., None]
            nb[..., :k, 2 * m] = take(A)
            nb[..., :k, 2 * m + 1] = mk
            out[..., sl["nbr"]] = nb.reshape(E, n, -1)
        if L.S:
            d2 = np.einsum("eijm,eijm->eij", rel, rel)
            d2 = np.where(np.eye(n, dtype=bool), np.inf, d2)
            order = np.argsort(d2, axis=-1, kind="stable")[..., : L.S]
            near = np.take_along_axis(d2, order, axis=2) < self.R2
            se = np.zeros((E, n, L.S, L.sensed_width))
            k = order.shape[-1]
            se[..., :k, :m] = np.take_along_axis(rel, order[..., None], axis=2) * near[..., None]
            if L.sensed_velocity:
                relv = ctl.pair_offsets(qd)
                se[..., :k, m : 2 * m] = (
                    np.take_along_axis(relv, order[..., None], axis=2) * near[..., None]
                )
            se[..., :k, -1] = near
            out[..., sl["sensed"]] = se.reshape(E, n, -1)
        if L.p:
            out[..., sl["params"]] = self.params
        return out.astype(dtype)
