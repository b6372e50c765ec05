"""Lagrangian agent models  M(q) q̈ + C(q, q̇) q̇ = τ  (spec §1), batched over leading axes.

Shapes: ``q``, ``qd``, ``tau`` are ``(..., n, m)``; ``M`` and ``C`` return ``(..., n, m, m)``.
A user model only needs ``dim``, ``M`` and ``C``; :class:`Lagrangian` supplies ``accel``.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

try:  # the compiled core inlines the arm's entries into its kernels
    from numba.extending import register_jitable
except ImportError:  # pragma: no cover - installs without numba run the numpy path only

    def register_jitable(**_: Any) -> Any:
        return lambda fn: fn


from .._validate import as_array, positive_int

PAPER_THETA = (1.301, 0.256, 0.096)


@runtime_checkable
class LagrangianModel(Protocol):
    """What the simulator needs of an agent model: ``M(q)`` and ``C(q, qd)``, batched."""

    dim: int

    def M(self, q: np.ndarray) -> np.ndarray: ...

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...


class Lagrangian:
    """Base class: forward dynamics ``q̈ = M⁻¹(τ − C q̇)`` by a batched solve."""

    dim: int = 2
    name: str = "lagrangian"

    def M(self, q: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def Cqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The Coriolis/centripetal vector ``C(q, q̇) q̇``."""
        return np.einsum("...ij,...j->...i", self.C(q, qd), qd)

    def Mv(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``M(q) v``."""
        return np.einsum("...ij,...j->...i", self.M(q), v)

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` solving ``M q̈ = τ − C q̇``."""
        rhs = tau - self.Cqd(q, qd)
        return np.linalg.solve(self.M(q), rhs[..., None])[..., 0]

    def params(self, n: int) -> np.ndarray:
        """Model parameters per agent ``(n, p)`` (part of agent i's observation, spec §6)."""
        return np.zeros((n, 0))

    def from_params(self, params: np.ndarray) -> Lagrangian:
        """The same kind of model with per-row parameters ``(..., p)`` (as in observations), so an
        agent can rebuild its own ``M_i``, ``C_i`` from what it observes. Default: ``self``."""
        return self

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic energy ``½ q̇ᵀ M q̇`` per agent ``(..., n)``."""
        return 0.5 * np.einsum("...i,...i->...", qd, self.Mv(q, qd))

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def check_agents(self, n: int) -> None:
        """Raise if per-agent parameters do not match ``n`` agents."""


@register_jitable(inline="always")
def arm_mass_cs(t1, t2, t3, c):
    """The two-link arm's ``M(q)`` entries ``(M11, M12, M22)`` from ``c = cos q_y`` (spec §1),
    elementwise: the one place of the arm's inertia, on arrays (:class:`TwoLinkArm`) and inlined
    into every compiled kernel (``inline="always"``, so a caller's fastmath flags apply)."""
    return t1 + 2 * t2 * c, t3 + t2 * c, t3 + 0 * c


@register_jitable(inline="always")
def arm_cqd_cs(t2, s, vx, vy):
    """The two-link arm's Coriolis/centripetal vector ``C(q, q̇) q̇`` from ``s = sin q_y`` and
    ``q̇ = (vx, vy)`` (spec §1), elementwise: the one place of the arm's ``C q̇``."""
    h = t2 * s
    return -h * (2 * vx * vy + vy * vy), h * vx * vx


def arm_qdd_cs(t1, t2, t3, c, s, vx, vy, tx, ty):
    """The two-link arm's ``q̈ = M⁻¹(τ − C q̇)`` in closed form, elementwise, from ``c = cos q_y``
    and ``s = sin q_y``: the one implementation, called on arrays by :meth:`TwoLinkArm.accel`
    (through :func:`arm_qdd`) and on scalars by the compiled core (:mod:`setagg_env.kernels.rk4`).
    Returns ``(q̈_x, q̈_y)``."""
    m11, m12, m22 = arm_mass_cs(t1, t2, t3, c)
    cx, cy = arm_cqd_cs(t2, s, vx, vy)
    r0 = tx - cx
    r1 = ty - cy
    det = m11 * m22 - m12 * m12
    return (m22 * r0 - m12 * r1) / det, (m11 * r1 - m12 * r0) / det


def arm_control2_cs(t1, t2, t3, c, s, vx, vy, wx, wy):
    """control2's torque ``C q̇ − M w`` of the two-link arm, elementwise, from ``c = cos q_y``,
    ``s = sin q_y``, ``q̇ = (vx, vy)`` and ``w = k q̇ + g(offset + disagreement)`` (on scalars by
    the compiled gains map, :func:`setagg_env.kernels.env_step.gains_control2_arm`, tested equal
    to ``ModelBased.from_terms_gains`` with :meth:`TwoLinkArm.M` and :meth:`TwoLinkArm.Cqd`).
    Returns ``(τ_x, τ_y)``."""
    m11, m12, m22 = arm_mass_cs(t1, t2, t3, c)
    cx, cy = arm_cqd_cs(t2, s, vx, vy)
    return cx - (m11 * wx + m12 * wy), cy - (m12 * wx + m22 * wy)


def arm_mass_row_norms(t1, t2, t3):
    """The largest Euclidean norms of ``M``'s two rows over every ``q_y`` (each squared norm is
    convex in ``cos q_y``, so the largest is at ``cos q_y = ±1``), elementwise."""
    a, b = arm_mass_cs(t1, t2, t3, 1.0), arm_mass_cs(t1, t2, t3, -1.0)
    return (
        np.maximum(np.hypot(a[0], a[1]), np.hypot(b[0], b[1])),
        np.maximum(np.hypot(a[1], a[2]), np.hypot(b[1], b[2])),
    )


def arm_qdd(t1, t2, t3, qy, vx, vy, tx, ty):
    """:func:`arm_qdd_cs` at the joint angle ``q_y`` (arrays or scalars)."""
    return arm_qdd_cs(t1, t2, t3, np.cos(qy), np.sin(qy), vx, vy, tx, ty)


class TwoLinkArm(Lagrangian):
    """The paper's two-link planar arm (spec §1), ``θ`` of shape ``(3,)`` or ``(n, 3)``.

    ``M11 = θ1 + 2θ2 cos q_y``, ``M12 = θ3 + θ2 cos q_y``, ``M22 = θ3``;
    ``C = θ2 sin q_y [[−q̇_y, −(q̇_x + q̇_y)], [q̇_x, 0]]``.
    """

    dim = 2
    name = "two_link_arm"

    def __init__(self, theta: Any = PAPER_THETA) -> None:
        th = as_array("theta", theta)
        if th.shape[-1:] != (3,) or th.ndim > 2:
            raise ValueError(f"theta must have shape (3,) or (n, 3), got {th.shape}")
        t1, t2, t3 = th[..., 0], th[..., 1], th[..., 2]
        # M positive definite for every q_y  <=>  θ3 > 0 and θ1 θ3 − θ3² > θ2²·max(...)
        # det M = θ1θ3 − θ3² − θ2² cos² q_y  (minimum at cos² = 1)
        if np.any(t3 <= 0) or np.any(t1 * t3 - t3**2 - t2**2 <= 0):
            raise ValueError(
                f"theta={th.tolist()} gives a singular or indefinite M(q): need θ3 > 0 and "
                "θ1·θ3 − θ3² > θ2²"
            )
        self.theta = th
        self._t1, self._t2, self._t3 = t1, t2, t3

    def check_agents(self, n: int) -> None:
        if self.theta.ndim == 2 and self.theta.shape[0] != n:
            raise ValueError(
                f"theta has {self.theta.shape[0]} rows but the scenario has n={n} agents"
            )

    def _entries(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return arm_mass_cs(self._t1, self._t2, self._t3, np.cos(q[..., 1]))

    def M(self, q: np.ndarray) -> np.ndarray:
        m11, m12, m22 = self._entries(q)
        out = np.empty(q.shape[:-1] + (2, 2))
        out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = m11, m12, m12, m22
        return out

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        h = self._t2 * np.sin(q[..., 1])
        out = np.empty(np.broadcast_shapes(q.shape, qd.shape)[:-1] + (2, 2))
        out[..., 0, 0] = -h * qd[..., 1]
        out[..., 0, 1] = -h * (qd[..., 0] + qd[..., 1])
        out[..., 1, 0] = h * qd[..., 0]
        out[..., 1, 1] = 0.0
        return out

    def Cqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        out = np.empty(np.broadcast_shapes(q.shape, qd.shape))
        out[..., 0], out[..., 1] = arm_cqd_cs(self._t2, np.sin(q[..., 1]), qd[..., 0], qd[..., 1])
        return out

    def Mv(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        m11, m12, m22 = self._entries(q)
        out = np.empty(np.broadcast_shapes(q.shape, v.shape))
        out[..., 0] = m11 * v[..., 0] + m12 * v[..., 1]
        out[..., 1] = m12 * v[..., 0] + m22 * v[..., 1]
        return out

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Closed-form 2×2 solve of ``M q̈ = τ − C q̇`` (:func:`arm_qdd`, elementwise)."""
        shape = np.broadcast_shapes(q.shape, qd.shape, tau.shape)
        out = np.empty(shape)
        out[..., 0], out[..., 1] = arm_qdd(
            self._t1,
            self._t2,
            self._t3,
            q[..., 1],
            qd[..., 0],
            qd[..., 1],
            tau[..., 0],
            tau[..., 1],
        )
        return out

    def params(self, n: int) -> np.ndarray:
        return np.broadcast_to(self.theta, (n, 3)).copy()

    def from_params(self, params: np.ndarray) -> TwoLinkArm:
        new = object.__new__(TwoLinkArm)
        new.theta = params
        new._t1, new._t2, new._t3 = params[..., 0], params[..., 1], params[..., 2]
        return new

    def to_dict(self) -> dict[str, Any]:
        return {"type": "two_link_arm", "theta": self.theta.tolist()}

    def __repr__(self) -> str:
        return f"TwoLinkArm(theta={self.theta.tolist()})"


class PointMass(Lagrangian):
    """Double integrator ``mass · q̈ = τ`` in any dimension (``M = mass·I``, ``C = 0``)."""

    name = "point_mass"

    def __init__(self, dim: int = 2, mass: Any = 1.0) -> None:
        self.dim = positive_int("dim", dim)
        mass_arr = as_array("mass", mass)
        if mass_arr.ndim > 1 or np.any(mass_arr <= 0):
            raise ValueError(f"mass must be a positive scalar or a (n,) vector, got {mass!r}")
        self.mass = mass_arr
        self._mass = mass_arr[..., None]  # broadcast over dim

    def check_agents(self, n: int) -> None:
        if self.mass.ndim == 1 and self.mass.shape[0] != n:
            raise ValueError(
                f"mass has {self.mass.shape[0]} entries but the scenario has n={n} agents"
            )

    def M(self, q: np.ndarray) -> np.ndarray:
        eye = np.eye(self.dim)
        return np.broadcast_to(
            self._mass[..., None] * eye, q.shape[:-1] + (self.dim, self.dim)
        ).copy()

    def C(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.zeros(np.broadcast_shapes(q.shape, qd.shape)[:-1] + (self.dim, self.dim))

    def Cqd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.zeros(np.broadcast_shapes(q.shape, qd.shape))

    def Mv(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._mass * v

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return tau / self._mass

    def params(self, n: int) -> np.ndarray:
        return np.broadcast_to(self.mass, (n,)).reshape(n, 1).copy()

    def from_params(self, params: np.ndarray) -> PointMass:
        new = object.__new__(PointMass)
        new.dim, new.mass, new._mass = self.dim, params[..., 0], params
        return new

    def to_dict(self) -> dict[str, Any]:
        return {"type": "point_mass", "dim": self.dim, "mass": self.mass.tolist()}

    def __repr__(self) -> str:
        return f"PointMass(dim={self.dim}, mass={self.mass.tolist()})"


def dynamics_from_dict(d: dict[str, Any]) -> Lagrangian:
    """Build a model from ``{"type": "two_link_arm", "theta": [...]}`` or ``point_mass``."""
    kind = d.get("type")
    if kind == "two_link_arm":
        return TwoLinkArm(theta=d.get("theta", PAPER_THETA))
    if kind == "point_mass":
        return PointMass(dim=d.get("dim", 2), mass=d.get("mass", 1.0))
    raise ValueError(f"dynamics type must be 'two_link_arm' or 'point_mass', got {kind!r}")


def min_mass_eigenvalue(model: Lagrangian, n: int = 1) -> float:
    """Smallest eigenvalue of ``M(q)`` over a grid of configurations (spec §7 step-size bound)."""
    if isinstance(model, TwoLinkArm):
        qy = np.linspace(-np.pi, np.pi, 361)
        q = np.zeros((qy.size, n, 2))
        q[..., 1] = qy[:, None]
        return float(np.linalg.eigvalsh(model.M(q)).min())
    if isinstance(model, PointMass):
        return float(np.min(model.mass))
    q = np.zeros((1, n, model.dim))
    return float(np.linalg.eigvalsh(model.M(q)).min())


__all__ = [
    "PAPER_THETA",
    "Lagrangian",
    "LagrangianModel",
    "PointMass",
    "TwoLinkArm",
    "arm_control2_cs",
    "arm_cqd_cs",
    "arm_mass_cs",
    "arm_mass_row_norms",
    "arm_qdd",
    "arm_qdd_cs",
    "dynamics_from_dict",
    "min_mass_eigenvalue",
]
