"""Safety filter for any policy (the ``safety_filter=`` env option; issue 13, ``docs/safety.md``).

``make_safety_filter(option, ...)`` returns ``None`` for ``False`` and otherwise a
:class:`SafetyFilter`: ``filt(q, qd, tau) -> FilterResult`` over ``(E, n, m)`` arrays. The env's
action pipeline calls it on the clipped proposal and applies ``result.tau`` for ``dt``.

The guarantee (proof in ``docs/safety.md``): with braking reach ``ρ(v) = v²/(2A) + v·dt`` the
admissible set is ``S = {‖q̇_i‖ ≤ v_max, ‖q_i − q_j‖ ≥ r_s + ρ_i + ρ_j for every pair}``,
``r_s = r + margin``. Each agent splits the slack of every pair it senses (``‖q_i − q_j‖ < R``)
into two half-spaces ``r_s`` apart and certifies a held torque by simulating its *own* period
with the env's integrator: every substep point in its half-space (and within ``reach`` of its
start), and its braking ball ``B(q_i(dt), ρ(q̇_i(dt)))`` in the half-space at the end, with
``‖q̇_i(dt)‖ ≤ v_max``. Half-spaces are convex, so the swept segments of a pair stay ``≥ r_s``
apart, and the next state is in ``S`` again. The braking backup certifies from every state of
``S`` where Lemma B holds (proven for the arm by :mod:`setagg_env.envs.braking`, docs/safety.md
§3; also checked at run time, ``braking_lemma_slack``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kernels import cache as _cache
from ..kernels import rk4 as _fast
from ..model import dynamics as dy
from ..model.control import PAIR_SEARCH_MIN_N
from ..simulation import sim


@dataclass
class FilterResult:
    """What :class:`SafetyFilter` returns for one control period (``(E, n)`` flags)."""

    tau: np.ndarray  # (E, n, m) applied torque, inside the torque box
    active: np.ndarray  # (E, n) bool: the filter changed this agent's torque
    correction: np.ndarray  # (E, n): ||tau_filtered - tau_proposed|| / tau_max
    infeasible: np.ndarray  # (E, n) bool: no certified action existed; the backup was applied


@dataclass(frozen=True)
class SafetyParams:
    """The filter's parameters (``safety_filter={...}``); ``None`` means computed from θ.

    - ``v_max``: speed limit ‖q̇_i‖ (rad/s) at the end of every period
    - ``accel``: the braking deceleration A (rad/s²) of ρ(v); default ``accel_fraction`` of the
      deceleration the torque box guarantees in every direction at ``v_max`` (docs/safety.md)
    - ``accel_fraction``: that fraction (0, 1]
    - ``brake_fraction``: the backup brakes at ``brake_fraction·A_box(v_max)`` (≥ A, harder than
      ρ assumes: the slack of Lemma B)
    - ``margin``: added to the safety radius r (absolute, rad): covers integrator round-off
    - ``iters``: false-position steps on the segment from the proposal to its anchor
    """

    v_max: float = 2.0
    accel: float | None = None
    accel_fraction: float = 0.6
    brake_fraction: float = 0.95
    margin: float = 1e-3
    iters: int = 4
    backend: str = "auto"


_VALID = tuple(SafetyParams.__dataclass_fields__)


def _parse(option: Any) -> SafetyParams:
    if option is True:
        return SafetyParams()
    if not isinstance(option, dict):
        raise ValueError(
            f"safety_filter must be False, True or a dict of parameters {list(_VALID)}, "
            f"got {option!r}"
        )
    unknown = sorted(set(option) - set(_VALID))
    if unknown:
        raise ValueError(
            f"unknown option safety_filter.{unknown[0]}; valid keys are "
            + ", ".join(f"safety_filter.{k}" for k in _VALID)
        )
    p = SafetyParams(**option)
    for name in ("v_max", "margin"):
        v = getattr(p, name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ValueError(f"safety_filter.{name} must be a finite number > 0, got {v!r}")
    if p.accel is not None and not (
        isinstance(p.accel, (int, float)) and np.isfinite(p.accel) and p.accel > 0
    ):
        raise ValueError(f"safety_filter.accel must be None or a number > 0, got {p.accel!r}")
    if not (isinstance(p.accel_fraction, (int, float)) and 0 < p.accel_fraction <= 1):
        raise ValueError(
            f"safety_filter.accel_fraction must be in (0, 1], got {p.accel_fraction!r}"
        )
    if not (isinstance(p.brake_fraction, (int, float)) and 0 < p.brake_fraction <= 1):
        raise ValueError(
            f"safety_filter.brake_fraction must be in (0, 1], got {p.brake_fraction!r}"
        )
    if not (isinstance(p.iters, int) and 1 <= p.iters <= 60):
        raise ValueError(f"safety_filter.iters must be an int in [1, 60], got {p.iters!r}")
    if p.backend not in ("auto", "numpy", "numba"):
        raise ValueError(
            f"safety_filter.backend must be 'auto', 'numpy' or 'numba', got {p.backend!r}"
        )
    return p


def box_deceleration(model: Any, tau_max: float, v: float, n: int = 1) -> float:
    """The deceleration ``A_box(v)`` that the torque box guarantees in every direction at speed
    ``‖q̇‖ ≤ v`` for every configuration: ``min_k (τ_max − max|(C q̇)_k|) / max‖M_k‖`` over agents
    (docs/safety.md §2). Two-link arm: ``‖M_k‖`` is largest at ``cos q_y = ±1``;
    ``|(Cq̇)_1| ≤ |θ2|·φ·v²`` (φ = (1+√5)/2, the largest eigenvalue of ``[[0,1],[1,1]]``),
    ``|(Cq̇)_2| ≤ |θ2|·v²``. Point mass: ``τ_max / mass``. ``None`` for other models."""
    if isinstance(model, dy.TwoLinkArm):
        th = np.broadcast_to(model.theta, (max(n, 1), 3)) if model.theta.ndim == 1 else model.theta
        t1, t2, t3 = th[:, 0], th[:, 1], th[:, 2]
        row1, row2 = dy.arm_mass_row_norms(t1, t2, t3)
        phi = 0.5 * (1 + np.sqrt(5.0))
        a1 = (tau_max - np.abs(t2) * phi * v * v) / row1
        a2 = (tau_max - np.abs(t2) * v * v) / row2
        return float(np.min(np.minimum(a1, a2)))
    if isinstance(model, dy.PointMass):
        return float(tau_max / np.max(model.mass))
    return None  # type: ignore[return-value]


class SafetyFilter:
    """The certified-action filter (docs/safety.md). Call it on ``(E, n, m)`` float64 arrays."""

    def __init__(
        self,
        p: SafetyParams,
        *,
        model: Any,
        tau_max: float,
        dt: float,
        substeps: int,
        R: float,
        r: float,
    ) -> None:
        self.p, self.model = p, model
        self.tau_max, self.dt, self.substeps = float(tau_max), float(dt), int(substeps)
        self.R, self.r = float(R), float(r)
        self.r_s = self.r + p.margin
        a_box = box_deceleration(model, self.tau_max, p.v_max, self._n_hint())
        if p.accel is None:
            if a_box is None:
                raise ValueError(
                    f"safety_filter.accel has no default for the model {type(model).__name__}: "
                    "set safety_filter.accel to a deceleration its torque bound guarantees"
                )
            if a_box <= 0:
                raise ValueError(
                    f"tau_max={tau_max} cannot brake the model at safety_filter.v_max={p.v_max} "
                    "(Coriolis terms exceed the torque bound): lower safety_filter.v_max or "
                    "raise tau_max"
                )
            self.A = p.accel_fraction * a_box
            self.A_brake = max(self.A, p.brake_fraction * a_box)
        else:
            self.A = float(p.accel)
            self.A_brake = max(self.A, p.brake_fraction * a_box) if a_box else self.A
        self.a_box = a_box
        self.rho_max = self.rho(p.v_max)
        # the reach δ: how far an agent may move in one period (unsensed pairs, docs/safety.md)
        self.reach = 0.5 * (self.R - self.r_s) - self.rho_max
        if self.reach < p.v_max * self.dt:
            raise ValueError(
                f"sensing_radius R={R} is too small for the filter: need R ≥ r + margin + "
                f"2·(ρ(v_max) + v_max·dt) = {self.r_s + 2 * (self.rho_max + p.v_max * dt):.4g} "
                f"(ρ(v_max)={self.rho_max:.4g} with A={self.A:.4g}); lower "
                "safety_filter.v_max or raise sensing_radius"
            )
        self._theta: np.ndarray | None = None
        use_numba = p.backend != "numpy" and isinstance(model, dy.TwoLinkArm) and _fast.ENABLED
        if p.backend == "numba" and not use_numba:
            raise ValueError(
                "safety_filter.backend='numba' needs numba and the two-link arm: use 'auto'"
            )
        self.numba = use_numba

    def _n_hint(self) -> int:
        th = getattr(self.model, "theta", None)
        return th.shape[0] if th is not None and th.ndim == 2 else 1

    def rho(self, v: Any) -> Any:
        """Braking reach ``ρ(v) = v²/(2A) + v·dt`` (docs/safety.md, Lemma B)."""
        return v * v / (2.0 * self.A) + v * self.dt

    # -- the pieces, batched
    def backup(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Braking torque ``τ_b = clip(M(q)α_b + C(q, q̇)q̇)``,
        ``α_b = −min(A_brake, ‖q̇‖/dt)·q̇/‖q̇‖`` (docs/safety.md, Lemma B)."""
        sp = np.linalg.norm(qd, axis=-1, keepdims=True)
        a = np.minimum(self.A_brake, sp / self.dt)
        with np.errstate(invalid="ignore", divide="ignore"):
            alpha = np.where(sp > 0, -a * qd / np.where(sp > 0, sp, 1.0), 0.0)
        tb = self.model.Mv(q, alpha) + self.model.Cqd(q, qd)
        tb = np.clip(tb, -self.tau_max, self.tau_max)
        return np.where(np.isfinite(tb), tb, 0.0)

    def _constraints(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per pair ``(i, j)`` sensed by i: unit normal ``n_ij`` ``(E, n, k, m)``, bound ``b_ij``
        (i keeps ``n_ij·p ≥ b_ij``) and the mask ``(E, n, k)``. The j axis: every agent
        (``k = n``) below :data:`PAIR_SEARCH_MIN_N` agents; from there on the agents within R
        found by a k-d tree (:meth:`_neighbours`, ``k`` the most any agent senses, padded slots
        masked): the same numbers per pair, and the certificate is a min over the pairs."""
        n = q.shape[-2]
        rho = self.rho(np.linalg.norm(qd, axis=-1))
        if n >= PAIR_SEARCH_MIN_N and q.ndim == 3:
            nb = self._neighbours(q)
            valid = nb >= 0
            nb = np.where(valid, nb, 0)
            env = np.arange(q.shape[0])[:, None, None]
            qj, rho_j = q[env, nb], rho[env, nb]  # (E, n, k, m), (E, n, k)
        else:
            valid = ~np.eye(n, dtype=bool)
            qj, rho_j = q[..., None, :, :], rho[..., None, :]
        dq = q[..., :, None, :] - qj
        d = np.linalg.norm(dq, axis=-1)
        mask = (d < self.R) & valid
        with np.errstate(invalid="ignore", divide="ignore"):
            nv = dq / np.where(mask, d, 1.0)[..., None]
        g = d - self.r_s - rho[..., :, None] - rho_j
        c = d - rho[..., :, None] - 0.5 * g  # i's boundary, measured from q_j along n_ij
        b = np.einsum("...ijm,...ijm->...ij", nv, np.broadcast_to(qj, nv.shape)) + c
        return nv, b, mask

    def _neighbours(self, q: np.ndarray) -> np.ndarray:
        """``(E, n, k)``: the agents within ``R(1 + 10⁻⁹)`` of each agent (a superset of those
        within R; ``-1`` pads), by one ``scipy.spatial.cKDTree`` for the batch, envs kept apart
        by an extra coordinate ``3R·env`` (as ``control.avoidance_pairs``). Agents with a
        non-finite coordinate are left out: all pairs never senses them either (``d`` is NaN or
        inf) and they sense nobody."""
        from scipy.spatial import cKDTree

        E, n, m = q.shape
        pts = q.reshape(-1, m)
        if E > 1:
            env = np.repeat(np.arange(E, dtype=np.float64) * (3.0 * self.R), n)
            pts = np.concatenate([pts, env[:, None]], axis=1)
        keep = np.flatnonzero(np.isfinite(pts).all(-1))
        ij = keep[cKDTree(pts[keep]).query_pairs(self.R * (1.0 + 1e-9), output_type="ndarray")]
        i = np.concatenate([ij[:, 0], ij[:, 1]])  # both orders: i senses j, j senses i
        j = np.concatenate([ij[:, 1], ij[:, 0]])
        order = np.argsort(i, kind="stable")
        i, j = i[order], j[order]
        cnt = np.bincount(i, minlength=E * n)
        nb = np.full((E * n, max(int(cnt.max(initial=0)), 1)), -1, dtype=np.int64)
        nb[i, np.arange(i.size) - (np.cumsum(cnt) - cnt)[i]] = j % n
        return nb.reshape(E, n, -1)

    def admissible(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(E, n)``: agent i's speed ``≤ v_max`` and every sensed pair has
        ``‖q_i − q_j‖ ≥ r_s + ρ_i + ρ_j`` (the admissible set S of docs/safety.md)."""
        q, qd = _as3(q, "q"), _as3(qd, "qd")
        dq = q[..., :, None, :] - q[..., None, :, :]
        d = np.linalg.norm(dq, axis=-1)
        rho = self.rho(np.linalg.norm(qd, axis=-1))
        n = q.shape[-2]
        need = self.r_s + rho[..., :, None] + rho[..., None, :]
        bad = (d < need) & ~np.eye(n, dtype=bool)
        return (np.linalg.norm(qd, axis=-1) <= self.p.v_max) & ~bad.any(-1)

    def __call__(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> FilterResult:
        q, qd, tau = _as3(q, "q"), _as3(qd, "qd"), _as3(tau, "tau")
        if not (q.shape == qd.shape == tau.shape):
            raise ValueError(
                f"q, qd, tau must have one shape (E, n, m), got {q.shape}, {qd.shape}, {tau.shape}"
            )
        if self.numba and q.shape[-1] == 2:
            return self._numba(q, qd, tau)  # clips the proposal itself, as below
        tau = np.clip(tau, -self.tau_max, self.tau_max)  # the contract's box (a no-op there)
        out, active, infeasible = self._numpy(q, qd, tau, self.anchors(q, qd, tau))
        out = np.clip(out, -self.tau_max, self.tau_max)  # round-off of the segment, never NaN
        out[~np.isfinite(out)] = 0.0
        corr = np.linalg.norm(out - tau, axis=-1) / self.tau_max
        return FilterResult(out, active, corr, infeasible)

    def anchors(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``(E, n, 2, m)``: the segment ends searched from the proposal, in order: the
        speed-capped proposal (its acceleration rescaled so that ``‖q̇ + α dt‖ ≤ 0.9 v_max``) and
        the braking backup :meth:`backup` (last: applied when nothing certifies)."""
        tb = self.backup(q, qd)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            alpha = self.model.accel(q, qd, tau)
            v_end = qd + alpha * self.dt
            sp = np.linalg.norm(v_end, axis=-1, keepdims=True)
            cap = 0.9 * self.p.v_max
            v_t = np.where(sp > cap, v_end * (cap / np.where(sp > cap, sp, 1.0)), v_end)
            ts = self.model.Mv(q, (v_t - qd) / self.dt) + self.model.Cqd(q, qd)
        ts = np.clip(np.where(np.isfinite(ts), ts, tb), -self.tau_max, self.tau_max)
        return np.stack([ts, tb], axis=-2)

    def _numba(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> FilterResult:
        E, n, _ = q.shape
        if self._theta is None or self._theta.shape[0] != n:
            self._theta = np.ascontiguousarray(self.model.params(n), dtype=np.float64)
        out = np.empty_like(q)
        active = np.empty((E, n), dtype=bool)
        infeasible = np.empty((E, n), dtype=bool)
        corr = np.empty((E, n))
        kernel = _filter_parallel if _fast.threaded(E, n) else _filter_serial
        kernel(
            np.ascontiguousarray(q), np.ascontiguousarray(qd), np.ascontiguousarray(tau),
            self._theta, self.dt / self.substeps, self.substeps, self.R, self.R * self.R,
            self.r_s, self.A, self.A_brake, self.dt, self.p.v_max, self.reach, self.p.iters,
            self.tau_max, max(1, LANES // n), n >= PAIR_SEARCH_MIN_N, out, active, infeasible, corr,
        )  # fmt: skip
        return FilterResult(out, active, corr, infeasible)

    # -- numpy reference path (any model)
    def slack(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, cons=None) -> np.ndarray:
        """``(E, n)``: the certificate's slack (rad) of agent i's held torque ``tau_i``, the
        smallest margin of (C1)–(C4) (docs/safety.md; the speed margin times ``dt``), simulated
        with the env's RK4 substeps of the model (numpy); certified iff ``≥ 0``, −inf for NaN."""
        nv, b, mask = self._constraints(q, qd) if cons is None else cons
        h = self.dt / self.substeps
        acc = self.model.accel
        x, v = q, qd
        s = np.full(q.shape[:-1], np.inf)
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(self.substeps):
                x, v = sim.rk4(lambda _t, y, w: acc(y, w, tau), 0.0, x, v, h)  # the numpy RK4
                proj = np.einsum("...ijm,...im->...ij", nv, x) - b
                s = np.minimum(s, np.where(mask, proj, np.inf).min(-1))
                s = np.minimum(s, self.reach - np.linalg.norm(x - q, axis=-1))
            sp = np.linalg.norm(v, axis=-1)
            s = np.minimum(s, (self.p.v_max - sp) * self.dt)
            proj = np.einsum("...ijm,...im->...ij", nv, x) - self.rho(sp)[..., None] - b
            s = np.minimum(s, np.where(mask, proj, np.inf).min(-1))
        finite = np.isfinite(x).all(-1) & np.isfinite(v).all(-1) & ~np.isnan(s)
        return np.where(finite, s, -np.inf)

    def certify(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, cons=None) -> np.ndarray:
        """``(E, n)`` bool: agent i's held torque is certified (:meth:`slack` ``≥ 0``)."""
        return self.slack(q, qd, tau, cons) >= 0.0

    def _numpy(self, q, qd, tau, anchors):
        cons = self._constraints(q, qd)
        f0 = self.slack(q, qd, tau, cons)
        ok_p = f0 >= 0.0
        out = anchors[..., -1, :].copy()  # the backup where nothing certifies
        done = ok_p.copy()
        for k in range(anchors.shape[-2]):  # the first certified anchor, then the segment
            ta = anchors[..., k, :]
            f1 = self.slack(q, qd, ta, cons)
            ok_a = (f1 >= 0.0) & ~done
            if not ok_a.any():
                continue
            hi = self._search(q, qd, tau, ta, f0, f1, cons)
            out = np.where(ok_a[..., None], tau + hi[..., None] * (ta - tau), out)
            done |= ok_a
        out = np.where(ok_p[..., None], tau, out)
        return out, ~ok_p, ~done

    def _search(self, q, qd, tau, ta, flo, fhi, cons) -> np.ndarray:
        """The kernel's ``_search`` batched: Illinois false position on the slack along
        ``τ_p + λ(τ_a − τ_p)``; returns the certified end ``hi`` of each bracket."""
        lo = np.zeros(q.shape[:-1])
        hi = np.ones(q.shape[:-1])
        side = np.zeros(q.shape[:-1])
        flo = np.maximum(flo, -1e3)
        for _ in range(self.p.iters):
            run = (hi - lo > 1e-3) & (fhi > 1e-5)
            if not run.any():
                break
            with np.errstate(invalid="ignore", divide="ignore"):
                lam = hi - fhi * (hi - lo) / (fhi - flo)
            w = 0.02 * (hi - lo)
            lam = np.minimum(np.maximum(lam, lo + w), hi - w)
            f = self.slack(q, qd, tau + lam[..., None] * (ta - tau), cons)
            up = run & (f >= 0.0)
            dn = run & ~(f >= 0.0)
            flo = np.where(up & (side == 1), 0.5 * flo, flo)
            fhi = np.where(dn & (side == -1), 0.5 * fhi, fhi)
            hi, fhi = np.where(up, lam, hi), np.where(up, f, fhi)
            lo, flo = np.where(dn, lam, lo), np.where(dn, np.maximum(f, -1e3), flo)
            side = np.where(up, 1, np.where(dn, -1, side))
        return hi

    def braking_lemma_slack(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Lemma B's slack: the smallest of ``ρ(v) − max(max_k ‖p_k − q‖, ‖p_K − q‖ + ρ(v_K))``,
        ``v_max − ‖v_K‖`` and ``reach − max_k ‖p_k − q‖`` for the braking backup held for one
        period, per agent ``(E, n)`` (numpy; ``≥ 0`` where the lemma holds)."""
        q, qd = _as3(q, "q"), _as3(qd, "qd")
        tb = self.backup(q, qd)
        h = self.dt / self.substeps
        acc = self.model.accel
        x, v = q, qd
        far = np.zeros(q.shape[:-1])
        for _ in range(self.substeps):
            x, v = sim.rk4(lambda _t, y, w: acc(y, w, tb), 0.0, x, v, h)
            far = np.maximum(far, np.linalg.norm(x - q, axis=-1))
        sp = np.linalg.norm(v, axis=-1)
        end = np.linalg.norm(x - q, axis=-1) + self.rho(sp)
        rho0 = self.rho(np.linalg.norm(qd, axis=-1))
        return np.minimum(
            np.minimum(rho0 - np.maximum(far, end), self.p.v_max - sp), self.reach - far
        )

    def constants(self) -> dict[str, float]:
        """The constants of docs/safety.md for this configuration."""
        return {
            "tau_max": self.tau_max, "dt": self.dt, "substeps": self.substeps, "R": self.R,
            "r": self.r, "r_s": self.r_s, "v_max": self.p.v_max, "A_box(v_max)": self.a_box,
            "A": self.A, "A_brake": self.A_brake, "rho(v_max)": self.rho_max, "reach": self.reach,
        }  # fmt: skip


# --------------------------------------------------------------------------- compiled kernel
# The numpy reference path above as compiled loops over *lanes*: the agents of a chunk of envs in
# structure-of-arrays rows, so that the agents' simulated periods run side by side in SIMD
# registers (the search runs in lockstep: every round simulates the candidates of the lanes still
# searching). The agent's own period is simulated with the code of ``_fast._hold_agent_v`` (the
# same RK4 step of a held torque, same fastmath flags, that the env's ``hold_steps`` integrates
# with), so the certified substep points are the env's points. Nothing of the model is
# re-implemented: the anchors' inverse dynamics come from the forward model
# ``dynamics.arm_qdd_cs`` (through ``_fast._arm_v``), affine in τ.

# Pair candidates: all pairs below ``PAIR_SEARCH_MIN_N`` agents (control3's k-d tree threshold,
# ``model.control``), the core's cell list (``kernels.rk4._cells``) from there on. Measured for the
# filter's kernel (one thread, process time, uniform positions with 0.4 and 3 agents within R per
# agent): the cell list costs 1.12× all pairs at n = 16, 1.04 / 1.03× at 96, 0.96 / 1.02× at
# 128, 0.86 / 0.90× at 256 and 0.50 / 0.59× at 1024: the crossover is at 96–192, so the
# constant is reused.
LANES = 256  # agents per chunk of the kernel (whole envs, at least one)

if _fast.ENABLED:
    import numba

    _opts = {"cache": True, "nogil": True, "error_model": "numpy"}
    # ``_fast._hold_agent_v`` compiled again, inlined (numba IR) into the lane loop so that LLVM
    # vectorises it: the same code and fastmath flags, so bitwise the same substep points
    _hold = _cache.njit(inline="always", **_fast._vopts)(
        _fast._with_globals(_fast._hold_agent.py_func, "_vi", _arm=_fast._arm_v)
    )

    # rows of the lane table (per agent of the chunk): 0..6 are gathered into the same work rows
    _X0, _Y0, _VX0, _VY0, _T1, _T2, _T3 = 0, 1, 2, 3, 4, 5, 6
    _PX, _PY, _RHO, _F0, _BX, _BY, _KX, _KY = 7, 8, 9, 10, 11, 12, 13, 14
    _LO, _HI, _FLO, _FHI, _SIDE, _LAM, _FOUND = 15, 16, 17, 18, 19, 20, 21
    _NL = 22
    # rows of the work table (per candidate being certified): inputs 0..6, the torque, the end
    # state, the slack, then the substep points (x, y) of substep k at rows _P + 2k, _P + 2k + 1
    _TX, _TY, _X, _Y, _VX, _VY, _S, _P = 7, 8, 9, 10, 11, 12, 13, 14

    @_cache.njit(**_fast._vopts)
    def _simulate(W, m, h, K):
        """Hold ``W[_TX], W[_TY]`` for ``K`` RK4 substeps of ``h`` from ``W[_X0.._VY0]`` (θ
        ``W[_T1.._T3]``) for the work items ``0..m``: the substep points into the rows ``_P..``,
        the end state into ``W[_X.._VY]`` (the env's RK4 of a held torque, vectorised)."""
        x0, y0, vx0, vy0 = W[_X0], W[_Y0], W[_VX0], W[_VY0]
        t1, t2, t3, tx, ty = W[_T1], W[_T2], W[_T3], W[_TX], W[_TY]
        x, y, vx, vy = W[_X], W[_Y], W[_VX], W[_VY]
        for t in range(m):
            x[t] = x0[t]
            y[t] = y0[t]
            vx[t] = vx0[t]
            vy[t] = vy0[t]
        for k in range(K):
            for t in range(m):
                a, b, c, d = _hold(x[t], y[t], vx[t], vy[t], tx[t], ty[t], (t1[t], t2[t], t3[t]), h)
                x[t] = a
                y[t] = b
                vx[t] = c
                vy[t] = d
            px = W[_P + 2 * k]
            py = W[_P + 2 * k + 1]
            for t in range(m):  # its own loop: these stores in the loop above stop LLVM vectorising
                px[t] = x[t]
                py[t] = y[t]

    @_cache.njit(**_opts)
    def _slack(W, idx, m, K, ptr, NX, NY, B, reach, vmax, A, dt):
        """``W[_S, t]``: the certificate's slack (rad) of the simulated work item ``t`` (lane
        ``idx[t]``, its half-spaces ``n·p ≥ b`` at ``ptr[l]..ptr[l+1]``): the smallest of every
        substep point's margin to the half-spaces and to ``reach``, the end speed's margin
        ``(vmax − ‖v_K‖)·dt`` and the end braking ball's margin ``n·p_K − ρ(v_K) − b``;
        certified iff ``≥ 0`` (docs/safety.md (C1)–(C4)); non-finite → −inf. A min over terms
        that never starts from NaN (numba's ``min`` keeps its first argument against NaN): the
        order of the terms and of the half-spaces does not change it."""
        s = W[_S]
        x0, y0 = W[_X0], W[_Y0]
        for t in range(m):
            s[t] = np.inf
        for k in range(K):
            px = W[_P + 2 * k]
            py = W[_P + 2 * k + 1]
            for t in range(m):
                dx = px[t] - x0[t]
                dy = py[t] - y0[t]
                s[t] = min(s[t], reach - np.sqrt(dx * dx + dy * dy))
        for t in range(m):
            x, y, vx, vy = W[_X, t], W[_Y, t], W[_VX, t], W[_VY, t]
            sp = np.sqrt(vx * vx + vy * vy)
            st = min(s[t], (vmax - sp) * dt)
            rho = sp * sp / (2.0 * A) + sp * dt
            lane = idx[t]
            for c in range(ptr[lane], ptr[lane + 1]):
                nx = NX[c]
                ny = NY[c]
                b = B[c]
                for k in range(K):
                    st = min(st, nx * W[_P + 2 * k, t] + ny * W[_P + 2 * k + 1, t] - b)
                st = min(st, nx * x + ny * y - rho - b)
            if not (
                st == st and np.isfinite(x) and np.isfinite(y) and np.isfinite(vx)
                and np.isfinite(vy)
            ):  # fmt: skip
                st = -np.inf
            s[t] = st

    @_cache.njit(**_opts)
    def _certify(Ln, W, idx, m, h, K, ptr, NX, NY, B, reach, vmax, A, dt):
        """The slack ``W[_S, :m]`` of the torques ``W[_TX/_TY, :m]`` of the lanes ``idx[:m]``."""
        for r in range(_TX):  # the lanes' state and θ, gathered
            src = Ln[r]
            dst = W[r]
            for t in range(m):
                dst[t] = src[idx[t]]
        _simulate(W, m, h, K)
        _slack(W, idx, m, K, ptr, NX, NY, B, reach, vmax, A, dt)

    @_cache.njit(**_opts)
    def _pair(Q, i, j, rho_i, rho_j, R2, rs):
        """Agent i's half-space ``n·p ≥ b`` against agent j (the pair split of docs/safety.md
        §2): ``(sensed, n_x, n_y, b)``, sensed iff ``‖q_i − q_j‖ < R``."""
        dx = Q[i, 0] - Q[j, 0]
        dy = Q[i, 1] - Q[j, 1]
        d2 = dx * dx + dy * dy
        if not (d2 < R2):
            return False, 0.0, 0.0, 0.0
        d = np.sqrt(d2)
        ux = dx / d
        uy = dy / d
        g = d - rs - rho_i - rho_j
        return True, ux, uy, ux * Q[j, 0] + uy * Q[j, 1] + d - rho_i - 0.5 * g

    @_cache.njit(**_opts)
    def _half_spaces(q, e0, G, Ln, R, R2, rs, cells, ptr):
        """Every lane's half-spaces (CSR: ``ptr``, and the returned normals and bounds) against
        the agents it senses (``‖q_i − q_j‖ < R``). Candidates: all pairs, or with ``cells`` (and
        a finite env) the 3×3 cells around the agent's own in the core's cell list, its side
        padded to ``R·(1 + 10⁻⁹ + 4·10⁻¹⁵·n)``: the computed cell coordinates ``(x − x_min)/side``
        (at most ``4n + 16``) carry a relative round-off ≤ 2⁻⁵² each, so a pair within R differs
        by < 1 in both coordinates and lies in adjacent cells. The same ``d² < R²`` test then
        keeps the same pairs as all pairs; the certificate is a min over them (any order)."""
        n = q.shape[1]
        NX = np.empty(4 * G * n + 16)
        NY = np.empty_like(NX)
        B = np.empty_like(NX)
        cand = np.empty(n, dtype=np.int64)
        d2 = np.empty(n)
        cnt = 0
        for g in range(G):
            Q = q[e0 + g]
            xs = Ln[_X0, g * n : (g + 1) * n]  # Q's columns, contiguous
            ys = Ln[_Y0, g * n : (g + 1) * n]
            rho = Ln[_RHO, g * n : (g + 1) * n]
            use_cells = cells and np.all(np.isfinite(Q))
            if use_cells:
                head, nxt, cx, cy, ncx, ncy = _fast._cells(Q, R * (1.0 + 1e-9 + 4e-15 * n))
            for i in range(n):
                ptr[g * n + i] = cnt
                nc = 0  # the candidates j ≠ i within R
                if use_cells:
                    for a in range(max(cx[i] - 1, 0), min(cx[i] + 2, ncx)):
                        for b in range(max(cy[i] - 1, 0), min(cy[i] + 2, ncy)):
                            j = head[a * ncy + b]
                            while j >= 0:
                                if j != i:
                                    cand[nc] = j
                                    nc += 1
                                j = nxt[j]
                else:
                    xi = xs[i]
                    yi = ys[i]
                    for j in range(n):  # vectorised: the distances first, then the few within R
                        dx = xi - xs[j]
                        dy = yi - ys[j]
                        d2[j] = dx * dx + dy * dy
                    for j in range(n):
                        if j != i and d2[j] < R2:
                            cand[nc] = j
                            nc += 1
                if cnt + nc > NX.shape[0]:  # room for every candidate
                    grow = max(NX.shape[0], nc)
                    NX = np.concatenate((NX, np.empty(grow)))
                    NY = np.concatenate((NY, np.empty(grow)))
                    B = np.concatenate((B, np.empty(grow)))
                for c in range(nc):
                    j = cand[c]
                    ok, ux, uy, bb = _pair(Q, i, j, rho[i], rho[j], R2, rs)
                    if ok:
                        NX[cnt] = ux
                        NY[cnt] = uy
                        B[cnt] = bb
                        cnt += 1
        ptr[G * n] = cnt
        return NX, NY, B

    @_cache.njit(**_opts)
    def _anchor_torques(qy, vx, vy, px, py, th, A_brake, dt, cap, tau_max):
        """The two anchors of one arm: the speed-capped proposal and the braking backup
        (:meth:`setagg_env.envs.safety.SafetyFilter.anchors`). The inverse
        dynamics ``τ = M(α − q̈(0))`` come from the forward model alone: ``q̈(τ)`` is affine in τ, so
        ``M⁻¹``'s columns are ``q̈(e_k) − q̈(0)``."""
        a0x, a0y = _fast._arm_v(th[0], th[1], th[2], qy, vx, vy, 0.0, 0.0)
        a1x, a1y = _fast._arm_v(th[0], th[1], th[2], qy, vx, vy, 1.0, 0.0)
        a2x, a2y = _fast._arm_v(th[0], th[1], th[2], qy, vx, vy, 0.0, 1.0)
        w00, w10, w01, w11 = a1x - a0x, a1y - a0y, a2x - a0x, a2y - a0y  # M⁻¹
        det = w00 * w11 - w01 * w10
        m00, m01, m10, m11 = w11 / det, -w01 / det, -w10 / det, w00 / det  # M
        # speed-capped proposal
        apx = a0x + w00 * px + w01 * py
        apy = a0y + w10 * px + w11 * py
        ex = vx + apx * dt
        ey = vy + apy * dt
        se = np.sqrt(ex * ex + ey * ey)
        if se > cap:
            ex *= cap / se
            ey *= cap / se
        ax = (ex - vx) / dt - a0x
        ay = (ey - vy) / dt - a0y
        sx = min(max(m00 * ax + m01 * ay, -tau_max), tau_max)
        sy = min(max(m10 * ax + m11 * ay, -tau_max), tau_max)
        # braking backup
        sp = np.sqrt(vx * vx + vy * vy)
        ax = -a0x
        ay = -a0y
        if sp > 0:
            a = min(A_brake, sp / dt) / sp
            ax -= a * vx
            ay -= a * vy
        bx = min(max(m00 * ax + m01 * ay, -tau_max), tau_max)
        by = min(max(m10 * ax + m11 * ay, -tau_max), tau_max)
        if not (np.isfinite(sx) and np.isfinite(sy)):
            sx, sy = bx, by
        if not (np.isfinite(bx) and np.isfinite(by)):
            bx, by = 0.0, 0.0
        return sx, sy, bx, by

    @_cache.njit(inline="always", **_opts)
    def _load_lanes(q, qd, tau, theta, e0, Ge, Ln, A, dt, tau_max):
        """The rows ``_X0.._RHO`` of the lanes of envs ``e0..e0+Ge``: state, θ, clipped proposal, ρ."""
        n = q.shape[1]
        for g in range(Ge):
            e = e0 + g
            for i in range(n):
                l = g * n + i
                Ln[_X0, l] = q[e, i, 0]
                Ln[_Y0, l] = q[e, i, 1]
                Ln[_VX0, l] = qd[e, i, 0]
                Ln[_VY0, l] = qd[e, i, 1]
                Ln[_T1, l] = theta[i, 0]
                Ln[_T2, l] = theta[i, 1]
                Ln[_T3, l] = theta[i, 2]
                Ln[_PX, l] = min(max(tau[e, i, 0], -tau_max), tau_max)  # np.clip's values
                Ln[_PY, l] = min(max(tau[e, i, 1], -tau_max), tau_max)
                sp = np.sqrt(qd[e, i, 0] ** 2 + qd[e, i, 1] ** 2)
                Ln[_RHO, l] = sp * sp / (2.0 * A) + sp * dt

    @_cache.njit(inline="always", **_opts)
    def _certify_proposals(Ln, W, idx, act, L, e0, n, theta, cert, A_brake, dt, cap, tau_max,
                           out, active, infeas, corr):  # fmt: skip
        """Step 1: every proposal; the certified ones are written unchanged, the others get their
        anchors and are listed in ``act[:na]`` and ``idx[:na]``; returns ``na``."""
        for t in range(L):
            idx[t] = t
            W[_TX, t] = Ln[_PX, t]
            W[_TY, t] = Ln[_PY, t]
        _certify(Ln, W, idx, L, *cert)
        na = 0
        for l in range(L):
            e = e0 + l // n
            i = l % n
            corr[e, i] = 0.0
            infeas[e, i] = False
            f0 = W[_S, l]
            if f0 >= 0.0:
                out[e, i, 0] = Ln[_PX, l]
                out[e, i, 1] = Ln[_PY, l]
                active[e, i] = False
                continue
            active[e, i] = True
            Ln[_F0, l] = f0
            Ln[_FOUND, l] = 0.0
            Ln[_BX, l], Ln[_BY, l], Ln[_KX, l], Ln[_KY, l] = _anchor_torques(
                Ln[_Y0, l], Ln[_VX0, l], Ln[_VY0, l], Ln[_PX, l], Ln[_PY, l], theta[i],
                A_brake, dt, cap, tau_max,
            )  # fmt: skip
            act[na] = l
            idx[na] = l
            na += 1
        return na

    @_cache.njit(inline="always", **_opts)
    def _first_anchor(Ln, W, idx, srch, na, cert):
        """Step 2: the first certified anchor of the lanes ``idx[:na]`` (the speed-capped
        proposal, then the backup) opens its bracket; those lanes into ``srch``, returns their
        count."""
        m = na
        ns = 0
        for k in range(2):
            if m == 0:
                break
            for t in range(m):
                l = idx[t]
                W[_TX, t] = Ln[_BX, l] if k == 0 else Ln[_KX, l]
                W[_TY, t] = Ln[_BY, l] if k == 0 else Ln[_KY, l]
            _certify(Ln, W, idx, m, *cert)
            left = 0
            for t in range(m):
                l = idx[t]
                f1 = W[_S, t]
                if f1 >= 0.0:
                    if k == 1:
                        Ln[_BX, l] = Ln[_KX, l]
                        Ln[_BY, l] = Ln[_KY, l]
                    Ln[_FOUND, l] = 1.0
                    Ln[_LO, l] = 0.0
                    Ln[_HI, l] = 1.0
                    Ln[_SIDE, l] = 0.0
                    Ln[_FLO, l] = max(Ln[_F0, l], -1e3)
                    Ln[_FHI, l] = f1
                    srch[ns] = l
                    ns += 1
                else:
                    idx[left] = l  # compacted in place (left ≤ t)
                    left += 1
            m = left
        return ns

    @_cache.njit(inline="always", **_opts)
    def _search_round(Ln, W, idx, srch, ns, cert):
        """Step 3, one round: false position (Illinois) on the slack of the segment proposal →
        anchor for the lanes ``srch[:ns]`` still searching; returns how many were (0: done)."""
        # bracket [lo, hi] with slack(lo) < 0 ≤ slack(hi), a lane stopping once hi − lo ≤ 10⁻³
        # or slack(hi) ≤ 10⁻⁵; hi is always certified
        m = 0
        for u in range(ns):
            l = srch[u]
            lo = Ln[_LO, l]
            hi = Ln[_HI, l]
            fhi = Ln[_FHI, l]
            if hi - lo <= 1e-3 or fhi <= 1e-5:
                continue
            lam = hi - fhi * (hi - lo) / (fhi - Ln[_FLO, l])
            w = 0.02 * (hi - lo)  # keep strictly inside the bracket
            lam = min(max(lam, lo + w), hi - w)
            Ln[_LAM, l] = lam
            px = Ln[_PX, l]
            py = Ln[_PY, l]
            W[_TX, m] = px + lam * (Ln[_BX, l] - px)
            W[_TY, m] = py + lam * (Ln[_BY, l] - py)
            idx[m] = l
            m += 1
        if m == 0:
            return 0
        _certify(Ln, W, idx, m, *cert)
        for t in range(m):
            l = idx[t]
            f = W[_S, t]
            if f >= 0.0:
                Ln[_HI, l] = Ln[_LAM, l]
                Ln[_FHI, l] = f
                if Ln[_SIDE, l] == 1.0:
                    Ln[_FLO, l] *= 0.5
                Ln[_SIDE, l] = 1.0
            else:
                Ln[_LO, l] = Ln[_LAM, l]
                Ln[_FLO, l] = max(f, -1e3)
                if Ln[_SIDE, l] == -1.0:
                    Ln[_FHI, l] *= 0.5
                Ln[_SIDE, l] = -1.0
        return m

    @_cache.njit(inline="always", **_opts)
    def _write_filtered(Ln, act, na, e0, n, tau_max, out, infeas, corr):
        """Step 4: the lanes ``act[:na]`` the filter changed get the certified end of their
        segment, else the backup (flagged infeasible), clipped, and the correction."""
        for u in range(na):
            l = act[u]
            e = e0 + l // n
            i = l % n
            px = Ln[_PX, l]
            py = Ln[_PY, l]
            ox = Ln[_KX, l]  # the backup, if nothing certifies
            oy = Ln[_KY, l]
            found = Ln[_FOUND, l] > 0.0
            if found:
                hi = Ln[_HI, l]
                ox = px + hi * (Ln[_BX, l] - px)
                oy = py + hi * (Ln[_BY, l] - py)
            infeas[e, i] = not found
            if not (np.isfinite(ox) and np.isfinite(oy)):  # a non-finite proposal
                ox, oy = Ln[_KX, l], Ln[_KY, l]
            ox = min(max(ox, -tau_max), tau_max)
            oy = min(max(oy, -tau_max), tau_max)
            out[e, i, 0] = ox
            out[e, i, 1] = oy
            corr[e, i] = np.sqrt((ox - px) ** 2 + (oy - py) ** 2) / tau_max

    def _filter_py(q, qd, tau, theta, h, K, R, R2, rs, A, A_brake, dt, vmax, reach, iters,
                   tau_max, G, cells, out, active, infeas, corr):  # fmt: skip
        """The filter over chunks of ``G`` envs (lanes): load, half-spaces, steps 1–4."""
        E, n, _ = q.shape
        cap = 0.9 * vmax
        for ch in numba.prange((E + G - 1) // G):  # chunks of G envs (threads take whole chunks)
            e0 = ch * G
            Ge = min(G, E - e0)
            L = Ge * n
            Ln = np.empty((_NL, L))
            W = np.empty((_P + 2 * K, L))
            idx = np.empty(L, dtype=np.int64)
            act = np.empty(L, dtype=np.int64)
            srch = np.empty(L, dtype=np.int64)
            ptr = np.empty(L + 1, dtype=np.int64)
            _load_lanes(q, qd, tau, theta, e0, Ge, Ln, A, dt, tau_max)
            NX, NY, B = _half_spaces(q, e0, Ge, Ln, R, R2, rs, cells, ptr)
            cert = (h, K, ptr, NX, NY, B, reach, vmax, A, dt)
            na = _certify_proposals(Ln, W, idx, act, L, e0, n, theta, cert, A_brake, dt, cap,
                                    tau_max, out, active, infeas, corr)  # fmt: skip
            ns = _first_anchor(Ln, W, idx, srch, na, cert)
            for _ in range(iters):
                if _search_round(Ln, W, idx, srch, ns, cert) == 0:
                    break
            _write_filtered(Ln, act, na, e0, n, tau_max, out, infeas, corr)

    _filter_parallel = _cache.njit(parallel=True, **_opts)(_filter_py)
    _filter_serial = _cache.njit(**_opts)(_fast._serial_copy(_filter_py))


def _as3(a: Any, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 3:
        raise ValueError(f"{name} must have shape (E, n, m), got {arr.shape}")
    return arr


def make_safety_filter(
    option: Any,
    *,
    model: Any,
    tau_max: float,
    dt: float,
    substeps: int,
    R: float | None,
    r: float | None,
) -> SafetyFilter | None:
    """The ``safety_filter=`` option: ``False``/``None`` → ``None``; ``True`` → defaults; a dict →
    :class:`SafetyParams` (``ValueError`` naming ``safety_filter.<key>`` otherwise)."""
    if option is False or option is None:
        return None
    p = _parse(option)
    if R is None or r is None:
        raise ValueError(
            "safety_filter needs a safety radius and a sensing radius: the scenario has "
            f"R={R}, r={r}; set sensing_radius and safety_radius"
        )
    if not R > r > 0:
        raise ValueError(f"safety_filter needs R > r > 0, got R={R}, r={r}")
    return SafetyFilter(p, model=model, tau_max=tau_max, dt=dt, substeps=substeps, R=R, r=r)


__all__ = ["FilterResult", "SafetyFilter", "SafetyParams", "box_deceleration", "make_safety_filter"]
