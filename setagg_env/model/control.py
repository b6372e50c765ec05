"""The paper's control laws as pure batched functions (spec §4).

Every law is one function of four *terms* — own velocity ``qd``, set offset
``e = q − P_X(q)``, disagreement ``Σ_j a_ij (q_i − q_j)`` and avoidance
``Σ_j ∂V_ij/∂q_i`` — so the same code serves the full-state simulator
(:meth:`Law.__call__`) and a decentralized agent that only has its own slots
(:meth:`Law.local`). Shapes: ``(..., n, m)`` for agent arrays, ``(..., n, n)`` for ``A``.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from .._validate import law_args, positive

# ---------------------------------------------------------------------------- terms


def disagreement(q: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``Σ_j a_ij (q_i − q_j) = deg_i q_i − (A q)_i`` (control1, Laplacian term)."""
    return A.sum(-1)[..., None] * q - A @ q


def disagreement_local(rel: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The disagreement of one agent from its neighbour slots: ``rel (..., K, m) = q_i − q_j``,
    ``w (..., K) = a_ij`` (zero in empty slots)."""
    return np.einsum("...k,...km->...m", w, rel)


def _barrier_factor(s: np.ndarray, R: float, r: float) -> np.ndarray:
    """``4(R² − r²)(s − R²)/(s − r²)³`` for ``s < R²``, else 0 (control3's ``∂V_ij/∂q_i / (q_i − q_j)``).

    ``s`` at or below ``r²`` (a collision, excluded by Theorem 3) is clamped just above ``r²`` so
    the force stays repulsive and finite instead of flipping sign.
    """
    R2, r2 = R * R, r * r
    sc = np.maximum(s, r2 * (1.0 + 1e-9) + 1e-300)
    g = sc - r2
    f = 4.0 * (R2 - r2) * (sc - R2) / (g * g * g)
    # f < 0 exactly where s < R² (sc < R²), f ≥ 0 beyond; fmin also maps a NaN (s = inf or NaN:
    # no force) to 0. Elementwise, so it serves arrays and the compiled scalar kernel alike.
    return np.fmin(f, 0.0)


def barrier_potential(s: np.ndarray, R: float, r: float) -> np.ndarray:
    """``V_ij = ((s − R²)/(s − r²))²`` for ``r² < s < R²``, 0 for ``s ≥ R²``, ``inf`` for ``s ≤ r²``."""
    R2, r2 = R * R, r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        v = ((s - R2) / (s - r2)) ** 2
    return np.where(s >= R2, 0.0, np.where(s <= r2, np.inf, v))


def avoidance(rel: np.ndarray, R: float, r: float, mask: np.ndarray | None = None) -> np.ndarray:
    """``Σ_j ∂V_ij/∂q_i`` from relative positions ``rel (..., K, m) = q_i − q_j`` of sensed agents
    (control3). Slots with ``mask == False`` are ignored; only pairs within ``R`` contribute."""
    s = np.einsum("...km,...km->...k", rel, rel)
    f = _barrier_factor(s, R, r)
    if mask is not None:
        f = np.where(mask, f, 0.0)
    return np.einsum("...k,...km->...m", f, rel)


def pair_offsets(q: np.ndarray) -> np.ndarray:
    """All relative positions ``q_i − q_j``: ``(..., n, n, m)``."""
    return q[..., :, None, :] - q[..., None, :, :]


PAIR_SEARCH_MIN_N = 128  # from this many agents on, control3's pairs come from a k-d tree


def avoidance_full(q: np.ndarray, R: float, r: float) -> np.ndarray:
    """``Σ_{j≠i} ∂V_ij/∂q_i`` for every agent from the full state (the diagonal ``rel = 0`` adds 0).
    From :data:`PAIR_SEARCH_MIN_N` agents on, only the pairs within ``R`` are built
    (:func:`avoidance_pairs`); below, all ``n²`` pairs."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-2] >= PAIR_SEARCH_MIN_N:
        return avoidance_pairs(q, R, r)
    return avoidance(pair_offsets(q), R, r)


def avoidance_pairs(q: np.ndarray, R: float, r: float) -> np.ndarray:
    """:func:`avoidance_full` from the pairs within ``R`` only, found by a k-d tree
    (``scipy.spatial.cKDTree``, ``O(n log n)`` instead of ``O(n²)``), with the same
    :func:`_barrier_factor`. Envs of a batch ``(..., n, m)`` share one tree, kept apart by an
    extra coordinate ``3R·env`` (relative positions are taken from ``q`` itself, so exactly)."""
    from scipy.spatial import cKDTree

    q = np.asarray(q, dtype=np.float64)
    n, m = q.shape[-2:]
    flat = q.reshape(-1, m)
    if flat.shape[0] == 0 or not np.all(np.isfinite(flat)):  # NaN/inf: as the all-pairs path
        return avoidance(pair_offsets(q), R, r)
    E = flat.shape[0] // n
    pts = flat
    if E > 1:
        env = np.repeat(np.arange(E, dtype=np.float64) * (3.0 * R), n)
        pts = np.concatenate([flat, env[:, None]], axis=1)
    ij = cKDTree(pts).query_pairs(R * (1.0 + 1e-9), output_type="ndarray")
    i, j = ij[:, 0], ij[:, 1]
    rel = flat[i] - flat[j]
    force = _barrier_factor(np.einsum("km,km->k", rel, rel), R, r)[:, None] * rel
    out = np.empty_like(flat)
    for c in range(m):  # dimensions, not agents: ∂V_ij/∂q_i = −∂V_ij/∂q_j
        out[:, c] = np.bincount(i, force[:, c], flat.shape[0]) - np.bincount(
            j, force[:, c], flat.shape[0]
        )
    return out.reshape(q.shape)


# ---------------------------------------------------------------------------- laws


def set_consensus_torque(k, qd, offset, disagree):
    """control1's ``−k q̇_i − (q_i − P_Xi(q_i)) − Σ_j a_ij (q_i − q_j)`` from its terms, elementwise
    (arrays, or scalars in the compiled core :mod:`setagg_env.kernels.rk4`); control3 subtracts the
    avoidance term from it."""
    return -k * qd - offset - disagree


def _is_one(g: Any) -> bool:
    """Whether a position gain is the scalar 1 (then the law's arithmetic is left untouched,
    bit for bit)."""
    return np.isscalar(g) and g == 1.0


@dataclass(frozen=True)
class Law:
    """A control law: gains plus :meth:`from_terms`, its single implementation."""

    k: float = 1.0
    name: ClassVar[str] = "law"
    #: the result that guarantees the law (spec §4); the one source of the law → theorem map
    theorem: ClassVar[str] = ""
    equation: ClassVar[str] = ""
    needs_model: ClassVar[bool] = False
    avoids_collisions: ClassVar[bool] = False

    def __post_init__(self) -> None:
        positive("k", self.k)

    def from_terms(self, qd, offset, disagree, avoid=None, M=None, Cqd=None) -> np.ndarray:
        return self.from_terms_gains(self.k, 1.0, qd, offset, disagree, avoid, M, Cqd)

    def from_terms_gains(
        self, k, position_gain, qd, offset, disagree, avoid=None, M=None, Cqd=None
    ) -> np.ndarray:
        """The law with damping ``k`` and a gain ``g`` on its position terms (offset and
        disagreement), each a scalar or a per-agent array broadcasting to ``(..., n, 1)``:
        the ``"gains"`` action map (:mod:`setagg_env.envs.actions`) and the tuned expert.
        ``k = self.k, g = 1`` is :meth:`from_terms`."""
        raise NotImplementedError

    def __call__(
        self, q: np.ndarray, qd: np.ndarray, offset: np.ndarray, A: np.ndarray, model: Any = None
    ) -> np.ndarray:
        """``τ`` for every agent from the full state ``(..., n, m)`` (shapes checked, values
        not: NaN in, NaN out, spec §7)."""
        law_args(q, qd, offset, A)
        return self.from_terms(qd, offset, *self.terms(q, qd, A, model))

    def terms(self, q: np.ndarray, qd: np.ndarray, A: np.ndarray, model: Any = None):
        """The law's state terms from the full state: ``(disagreement, avoidance or None, M or
        None, C q̇ or None)``, what :meth:`from_terms` / :meth:`from_terms_gains` take after
        ``qd`` and the offset."""
        avoid = self.avoid_full(q) if self.avoids_collisions else None
        M = Cqd = None
        if self.needs_model:
            if model is None:
                raise ValueError(f"{self.name} needs the agents' model: pass model=")
            M, Cqd = model.M(q), model.Cqd(q, qd)
        return disagreement(q, A), avoid, M, Cqd

    def local(
        self,
        qd: np.ndarray,
        offset: np.ndarray,
        rel_nbr: np.ndarray,
        w_nbr: np.ndarray,
        rel_sensed: np.ndarray | None = None,
        sensed_mask: np.ndarray | None = None,
        M: np.ndarray | None = None,
        Cqd: np.ndarray | None = None,
        k: Any = None,
        position_gain: Any = 1.0,
    ) -> np.ndarray:
        """``τ_i`` from agent i's own data only (spec §6): ``qd, offset (..., m)``, neighbour slots
        ``rel_nbr (..., K, m)``, ``w_nbr (..., K)``, sensed slots ``rel_sensed (..., S, m)``;
        ``k`` (default the law's) and ``position_gain`` as in :meth:`from_terms_gains` (scalars
        or per-agent ``(..., 1)``, e.g. a :class:`GainSchedule`'s)."""
        avoid = None
        if self.avoids_collisions:
            avoid = avoidance(rel_sensed, self.R, self.r, sensed_mask)  # type: ignore[attr-defined]
        dis = disagreement_local(rel_nbr, w_nbr)
        k = self.k if k is None else k
        return self.from_terms_gains(k, position_gain, qd, offset, dis, avoid, M, Cqd)

    def avoid_full(self, q: np.ndarray) -> np.ndarray:
        return avoidance_full(q, self.R, self.r)  # type: ignore[attr-defined]

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.name, **asdict(self)}


@dataclass(frozen=True)
class SetAggregation(Law):
    """control1: ``τ_i = −k q̇_i − (q_i − P_Xi(q_i)) − Σ_j a_ij (q_i − q_j)`` (Theorem 1)."""

    name: ClassVar[str] = "control1"
    theorem: ClassVar[str] = "Theorem 1"
    equation: ClassVar[str] = "tau_i = -k qd_i - (q_i - P_Xi(q_i)) - sum_j a_ij (q_i - q_j)"

    def from_terms_gains(
        self, k, position_gain, qd, offset, disagree, avoid=None, M=None, Cqd=None
    ) -> np.ndarray:
        if _is_one(position_gain):
            return set_consensus_torque(k, qd, offset, disagree)
        return set_consensus_torque(k, qd, position_gain * offset, position_gain * disagree)


@dataclass(frozen=True)
class ModelBased(Law):
    """control2: ``τ_i = C_i q̇_i − M_i [k q̇_i + (q_i − P_Xi(q_i)) + Σ_j a_ij(t)(q_i − q_j)]``
    (Proposition 1 / Theorem 2, switching graphs)."""

    k: float = 5.0
    name: ClassVar[str] = "control2"
    theorem: ClassVar[str] = "Theorem 2"
    equation: ClassVar[str] = (
        "tau_i = C_i qd_i - M_i [k qd_i + (q_i - P_Xi(q_i)) + sum_j a_ij(t)(q_i - q_j)]"
    )
    needs_model: ClassVar[bool] = True

    def from_terms_gains(
        self, k, position_gain, qd, offset, disagree, avoid=None, M=None, Cqd=None
    ) -> np.ndarray:
        if M is None or Cqd is None:
            raise ValueError("control2 needs the agent's own M and C q̇: pass M= and Cqd=")
        if _is_one(position_gain):
            v = k * qd + offset + disagree
        else:
            v = k * qd + position_gain * (offset + disagree)
        return Cqd - np.einsum("...ij,...j->...i", M, v)

    def check_gain(self, n: int, a_max: float) -> bool:
        """Warn when ``k ≤ 2 + (n − 1) a^*/2``, the sufficient condition of Proposition 1."""
        bound = 2.0 + (n - 1) * a_max / 2.0
        if self.k <= bound:
            warnings.warn(
                f"control2 gain k={self.k} is below the sufficient condition of Proposition 1 "
                f"(k > 2 + (n-1)a*/2 = {bound:g} for n={n}, a*={a_max:g}); convergence is not "
                "guaranteed by the theory (the paper's own simulation uses k=5 with n=8)",
                UserWarning,
                stacklevel=2,
            )
            return False
        return True


@dataclass(frozen=True)
class CollisionAvoiding(Law):
    """control3: control1 minus ``Σ_{j≠i} ∂V_ij/∂q_i`` over agents within ``R`` (Theorem 3)."""

    R: float = 2.0
    r: float = 0.2
    name: ClassVar[str] = "control3"
    theorem: ClassVar[str] = "Theorem 3"
    equation: ClassVar[str] = (
        "tau_i = -k qd_i - (q_i - P_Xi(q_i)) - sum_j a_ij (q_i - q_j) - sum_{j!=i} dV_ij/dq_i"
    )
    avoids_collisions: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        positive("r", self.r)
        positive("R", self.R)
        if not self.R > self.r:
            raise ValueError(
                f"R must be > r (sensing radius above safety radius), got R={self.R}, r={self.r}"
            )

    def from_terms_gains(
        self, k, position_gain, qd, offset, disagree, avoid=None, M=None, Cqd=None
    ) -> np.ndarray:
        if avoid is None:
            raise ValueError(f"{self.name} needs the avoidance term: pass avoid=")
        return self.position_torque(k, position_gain, qd, offset, disagree) - avoid

    def position_torque(self, k, position_gain, qd, offset, disagree) -> np.ndarray:
        """The torque less the avoidance term: control1's damping, set and consensus terms."""
        if not _is_one(position_gain):
            offset, disagree = position_gain * offset, position_gain * disagree
        return set_consensus_torque(k, qd, offset, disagree)


def speed_tracking_torque(k, v, position_gain, qd, offset):
    """``tracking``'s ``−k (q̇_i − u_i)``, ``u_i = −g e_i · min(1, v / (g‖e_i‖))`` with
    ``e_i = q_i − P_Xi(q_i)``: a velocity command toward the own set, proportional (gain ``g``)
    near it and of speed ``v`` beyond ``v/g``. Arrays ``(..., m)``; ``k``, ``g`` broadcast."""
    gn = position_gain * np.linalg.norm(offset, axis=-1, keepdims=True)
    with np.errstate(divide="ignore"):
        cap = np.minimum(1.0, v / gn)  # gn = 0: no command (0 · 1)
    return -k * (qd + position_gain * cap * offset)


@dataclass(frozen=True)
class SpeedTracking(CollisionAvoiding):
    """``tracking`` (ours, not the paper's; no theorem): control3 with its set and consensus
    terms replaced by a capped velocity command, ``τ_i = −k (q̇_i − u_i) − Σ_{j≠i} ∂V_ij/∂q_i``,
    ``u_i = −g e_i`` capped at speed ``v`` (:func:`speed_tracking_torque`). No consensus term:
    it is meant behind the safety filter (``safety_filter``), on scenarios whose target asks
    every agent to be near X₀ but not at one point (collision-star, collision-complete); with
    ``v`` at or above the filter's ``v_max`` the agents cross at the speed the filter allows,
    which control3's proportional pull reaches only far from the set (docs/learning/collision.md
    "A speed-tracking law behind the filter")."""

    k: float = 2.0
    R: float = 0.75
    v: float = 2.0
    name: ClassVar[str] = "tracking"
    theorem: ClassVar[str] = ""
    equation: ClassVar[str] = (
        "tau_i = -k (qd_i - u_i) - sum_{j!=i} dV_ij/dq_i, u_i = -g e_i min(1, v / (g |e_i|)), "
        "e_i = q_i - P_Xi(q_i)"
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        positive("v", self.v)

    def position_torque(self, k, position_gain, qd, offset, disagree) -> np.ndarray:
        """The torque less the avoidance term: the capped velocity command tracked with ``k``."""
        return speed_tracking_torque(k, self.v, position_gain, qd, offset)


@dataclass(frozen=True)
class GainSchedule:
    """A two-regime gain schedule for any law (not in the paper; ours): agent i uses the far
    gains ``(far_k, far_gain)`` while its own error ``e_i = max(‖q_i − P_Xi(q_i)‖,
    max_{j: a_ij > 0} ‖q_i − q_j‖)`` exceeds ``threshold``, and the law's own ``(k,
    position_gain)`` once it is within. Decentralized: ``e_i`` is in agent i's observation.
    Low far gains make the large transient cheap; high near gains make the consensus tail,
    which sets the time to ε, fast."""

    far_k: float
    far_gain: float
    threshold: float

    def __post_init__(self) -> None:
        for name in ("far_k", "far_gain", "threshold"):
            positive(name, getattr(self, name))

    def gains(self, error: np.ndarray, k: float, position_gain: float):
        """``(k_i, g_i)``, each ``error.shape + (1,)``, from per-agent errors ``e_i``."""
        far = (np.asarray(error) > self.threshold)[..., None]
        return np.where(far, self.far_k, k), np.where(far, self.far_gain, position_gain)


def schedule_error(offset: np.ndarray, rel_nbr: np.ndarray, on: np.ndarray) -> np.ndarray:
    """:class:`GainSchedule`'s ``e_i = max(‖offset_i‖, max over current neighbours ‖q_i − q_j‖)``
    from one agent's slots: ``offset (..., m)``, ``rel_nbr (..., K, m)``, ``on (..., K)``."""
    nbr = np.where(on, np.linalg.norm(rel_nbr, axis=-1), 0.0)
    own = np.linalg.norm(offset, axis=-1)
    return np.maximum(own, nbr.max(-1)) if nbr.shape[-1] else own


LAWS: dict[str, type[Law]] = {
    "control1": SetAggregation,
    "control2": ModelBased,
    "control3": CollisionAvoiding,
    "tracking": SpeedTracking,
}


def law_from_dict(d: dict[str, Any] | str) -> Law:
    """``{"type": "control3", "k": 1, "R": 2, "r": 0.2}`` (or just the name) -> a law."""
    if isinstance(d, str):
        d = {"type": d}
    d = dict(d)
    kind = d.pop("type", None)
    if kind not in LAWS:
        raise ValueError(f"law type must be one of {list(LAWS)}, got {kind!r}")
    return LAWS[kind](**d)


# ---------------------------------------------------------------------------- Lyapunov, bounds


def lyapunov(
    q: np.ndarray,
    qd: np.ndarray,
    offset: np.ndarray,
    A: np.ndarray,
    model: Any,
    law: Law | None = None,
) -> np.ndarray:
    """Theorem 1's ``V = ½Σ q̇ᵀMq̇ + ¼ΣΣ a_ij‖q_i − q_j‖² + ½Σ‖q_i − P_Xi(q_i)‖²``; with a
    collision-avoiding law, Theorem 3's ``V`` adds ``½ΣΣ V_ij``. Returns shape ``(...)``."""
    kinetic = model.energy(q, qd).sum(-1)
    rel = pair_offsets(q)
    s = np.einsum("...ijm,...ijm->...ij", rel, rel)
    v = kinetic + 0.25 * (A * s).sum((-1, -2)) + 0.5 * np.einsum("...im,...im->...", offset, offset)
    if law is not None and law.avoids_collisions:
        n = q.shape[-2]
        off = ~np.eye(n, dtype=bool)
        pot = np.where(off, barrier_potential(s, law.R, law.r), 0.0)  # type: ignore[attr-defined]
        v = v + 0.5 * pot.sum((-1, -2))
    return v


def bound_b_star(rho: float, lambda2: float, V0: float) -> float:
    """Theorem 3's ultimate bound ``B* = ρ(√2 + 2/√λ₂)√V(t0)`` on ``limsup ‖q_i‖_X0``."""
    return float(rho * (np.sqrt(2.0) + 2.0 / np.sqrt(lambda2)) * np.sqrt(V0))


__all__ = [
    "LAWS",
    "CollisionAvoiding",
    "GainSchedule",
    "Law",
    "ModelBased",
    "SetAggregation",
    "avoidance",
    "avoidance_full",
    "avoidance_pairs",
    "barrier_potential",
    "bound_b_star",
    "disagreement",
    "disagreement_local",
    "law_from_dict",
    "lyapunov",
    "pair_offsets",
    "schedule_error",
]
