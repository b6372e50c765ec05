"""Compiled observation and reward pieces of :class:`setagg_env.envs.batch.BatchCore` (numba).

Loops over envs, agents and pairs that replace the per-step numpy glue (slot ordering, pair
distances, the X₀ polygon distance, swept pair distances) when ``setagg_env.kernels.rk4.ENABLED``
(``SETAGG_NUMBA=0`` turns them off, and the numpy path of ``envs/batch.py`` runs instead). Every
formula is an elementwise function below, called on scalars by the kernels and on arrays by
the numpy path, so each stays one implementation.
"""

from __future__ import annotations

import numpy as np

from ..model import dynamics as _dy
from ..sets import edge_cross, segment_param  # the polygon primitives (one implementation)
from . import cache as _cache
from . import rk4 as _fast

ENABLED = _fast.ENABLED
SORT_INSERTION_MAX_N = 64  # sensed slots: insertion sort up to this many agents, merge sort above


# ------------------------------------------------------------------ elementwise (arrays or scalars)


def swept_param(a, b):
    """Clipped time ``s ∈ [0, 1]`` of the smallest ``‖d0 + s·dd‖`` (``a = dd·dd``, ``b = d0·dd``);
    0 for a pair that does not move relative to each other (``a = 0`` implies ``b = 0``)."""
    return np.minimum(np.maximum(-b / np.maximum(a, 5e-324), 0.0), 1.0)


def reward_terms(d0, own, nbr, effort, n_col, success, dt, eps5, w):
    """The seven ``dt``-scaled reward terms (``r_x0 … r_success``) and their sum, before
    ``global_mix`` (``w``: the :class:`~setagg_env.envs.batch.RewardWeights` values x0, x0_log, own,
    nbr, effort, collision, success; ``eps5 = ε/5``)."""
    t0 = -w[0] * d0
    t1 = -w[1] * np.log1p(d0 / eps5)
    t2 = -w[2] * own
    t3 = -w[3] * nbr
    t4 = -w[4] * effort
    t5 = -w[5] * n_col
    t6 = w[6] * success
    r = dt * (t0 + t1 + t2 + t3 + t4 + t5 + t6)
    return dt * t0, dt * t1, dt * t2, dt * t3, dt * t4, dt * t5, dt * t6, r


def polygon_rings(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P0, E, L2s)`` of a closed CCW ring: edge starts ``(2, K)``, edge vectors ``(2, K)``
    (coordinate-major) and squared lengths ``(K,)`` (1 where an edge is degenerate)."""
    v = np.asarray(vertices, dtype=np.float64)
    E = np.roll(v, -1, axis=0) - v
    L2 = E[:, 0] * E[:, 0] + E[:, 1] * E[:, 1]
    return np.ascontiguousarray(v.T), np.ascontiguousarray(E.T), np.where(L2 > 0, L2, 1.0)


def polygon_distance_np(x: np.ndarray, rings: tuple[np.ndarray, ...]) -> np.ndarray:
    """``‖x‖_P`` of a convex polygon ``(P0, E, L2s)`` for points ``x (..., 2)`` (numpy path)."""
    (ax, ay), (ex, ey), L2s = rings
    wx = x[..., 0, None] - ax
    wy = x[..., 1, None] - ay
    inside = np.all(edge_cross(wx, wy, ex, ey) >= 0.0, axis=-1)
    t = segment_param(wx, wy, ex, ey, L2s)
    dx = x[..., 0, None] - (ax + t * ex)
    dy = x[..., 1, None] - (ay + t * ey)
    d2 = dx * dx + dy * dy
    return np.where(inside, 0.0, np.sqrt(d2.min(-1)))


if ENABLED:
    import numba

    _opts = {"cache": True, "nogil": True, "error_model": "numpy"}
    _seg = _cache.njit(**_opts)(segment_param)
    _cross = _cache.njit(**_opts)(edge_cross)
    _swept = _cache.njit(**_opts)(swept_param)

    @_cache.njit(**_opts)
    def polygon_distance(x, P0, Ed, L2s, out):
        """Compiled :func:`polygon_distance_np` for ``x (N, 2)`` into ``out (N,)``; ``P0``,
        ``Ed`` as ``(2, K)`` (coordinate-major, so the edge loops vectorise). A NaN point gives
        NaN; an infinite one inf (edges whose distance is NaN there are skipped)."""
        K = P0.shape[1]
        ax, ay, ex, ey = P0[0], P0[1], Ed[0], Ed[1]
        d2 = np.empty(K)
        acc = np.empty(8)  # 8 running minima: independent chains (min is exact in any order)
        K8 = K - K % 8
        for p in range(x.shape[0]):
            px = x[p, 0]
            py = x[p, 1]
            if not (px == px and py == py):  # NaN point: NaN, as the numpy path
                out[p] = np.nan
                continue
            neg = 0
            for k in range(K):
                neg += not (_cross(px - ax[k], py - ay[k], ex[k], ey[k]) >= 0.0)
            if neg == 0:
                out[p] = 0.0
                continue
            for k in range(K):
                t = _seg(px - ax[k], py - ay[k], ex[k], ey[k], L2s[k])
                dx = px - (ax[k] + t * ex[k])
                dy = py - (ay[k] + t * ey[k])
                d2[k] = dx * dx + dy * dy
            acc[:] = np.inf
            for k0 in range(0, K8, 8):
                for u in range(8):
                    v = d2[k0 + u]
                    acc[u] = v if v < acc[u] else acc[u]
            best = np.inf
            for u in range(8):
                best = acc[u] if acc[u] < best else best
            for k in range(K8, K):
                best = d2[k] if d2[k] < best else best
            out[p] = np.sqrt(best)

    @_cache.njit(**_opts)
    def observe(q, qd, off, A, params, K, S, SV, R2, out):
        """Observations ``out (E, n, size)`` (layout of :mod:`setagg_env.envs.batch`; any float
        dtype): neighbours first by index, then the other agents by index (masked); sensed
        slots by distance, stable, with relative velocities when ``SV`` is 1."""
        E, n, m = q.shape
        p = params.shape[1]
        nw = 2 * m + 2
        sw = (2 if SV else 1) * m + 1
        b0 = 3 * m
        s0 = b0 + K * nw
        c0 = s0 + S * sw
        d2 = np.empty(n)
        order = np.empty(n, dtype=np.int64)
        for e in range(E):
            for i in range(n):
                o = out[e, i]
                for d in range(m):
                    o[d] = q[e, i, d]
                    o[m + d] = qd[e, i, d]
                    o[2 * m + d] = off[e, i, d]
                k = 0
                for pas in range(2):  # neighbours first, then the rest (as a stable argsort)
                    for j in range(n):
                        if k >= K:
                            break
                        a = A[e, i, j]
                        mk = 1.0 if a > 0 else 0.0
                        if (pas == 0) != (mk == 1.0):
                            continue
                        base = b0 + k * nw
                        for d in range(m):
                            o[base + d] = (q[e, i, d] - q[e, j, d]) * mk
                            o[base + m + d] = (qd[e, i, d] - qd[e, j, d]) * mk
                        o[base + 2 * m] = a
                        o[base + 2 * m + 1] = mk
                        k += 1
                for kk in range(k, K):
                    for d in range(nw):
                        o[b0 + kk * nw + d] = 0.0
                if S > 0:
                    for j in range(n):
                        s = 0.0
                        for d in range(m):
                            r = q[e, i, d] - q[e, j, d]
                            s += r * r
                        d2[j] = np.inf if j == i else s
                    if n <= SORT_INSERTION_MAX_N:
                        for j in range(n):  # stable insertion sort
                            v = d2[j]
                            t = j
                            while t > 0 and d2[order[t - 1]] > v:
                                order[t] = order[t - 1]
                                t -= 1
                            order[t] = j
                    else:
                        order[:] = np.argsort(d2, kind="mergesort")
                    for s_ in range(S):
                        base = s0 + s_ * sw
                        if s_ >= n:
                            for d in range(sw):
                                o[base + d] = 0.0
                            continue
                        j = order[s_]
                        near = 1.0 if d2[j] < R2 else 0.0
                        for d in range(m):
                            o[base + d] = (q[e, i, d] - q[e, j, d]) * near
                        if SV:
                            for d in range(m):
                                o[base + m + d] = (qd[e, i, d] - qd[e, j, d]) * near
                        o[base + sw - 1] = near
                for d in range(p):
                    o[c0 + d] = params[i, d]

    _terms = _cache.njit(**_opts)(reward_terms)

    @_cache.njit(**_opts)
    def reward(q, qd, off, a, A, d0, r, eps, spread_too, dt, eps5, w, out, n_col, success):
        """Per agent into ``out (12, E, n)``: the seven reward terms, the reward (before
        ``global_mix``), ``d0``, distance to the own set, nearest other agent, speed; agents
        within ``r`` into ``n_col`` (``r < 0``: none), ``at_target`` into ``success``."""
        E, n, m = q.shape
        for e in range(E):
            for i in range(n):
                s = 0.0
                deg = 0
                mn = np.inf
                mx = -np.inf
                cnt = 0
                for j in range(n):
                    d2 = 0.0
                    for d in range(m):
                        x = q[e, i, d] - q[e, j, d]
                        d2 += x * x
                    dist = np.sqrt(d2)
                    if A[e, i, j] > 0:
                        s += dist
                        deg += 1
                    if j != i:
                        mn = min(mn, dist)
                        if dist < r:
                            cnt += 1
                    mx = max(mx, dist)
                o2 = 0.0
                a2 = 0.0
                v2 = 0.0
                for d in range(m):
                    o2 += off[e, i, d] * off[e, i, d]
                    a2 += a[e, i, d] * a[e, i, d]
                    v2 += qd[e, i, d] * qd[e, i, d]
                own = np.sqrt(o2)
                dz = d0[e, i]
                ok = dz < eps and (mx < eps or not spread_too)
                terms = _terms(dz, own, s / deg if deg > 0 else 0.0, a2, cnt, ok, dt, eps5, w)
                for k in range(8):
                    out[k, e, i] = terms[k]
                out[8, e, i] = dz
                out[9, e, i] = own
                out[10, e, i] = mn
                out[11, e, i] = np.sqrt(v2)
                n_col[e, i] = cnt
                success[e, i] = ok

    @_cache.njit(**_opts)
    def clip_action(a, tau_max, a_out, tau, clipped):
        """``a_out = clip(a, -1, 1)``, ``tau = tau_max·a_out``, ``clipped = any(|a| > 1)`` per
        agent (finite ``a``)."""
        E, n, m = a.shape
        for e in range(E):
            for i in range(n):
                c = False
                for d in range(m):
                    x = a[e, i, d]
                    c = c or abs(x) > 1.0
                    y = min(max(x, -1.0), 1.0)
                    a_out[e, i, d] = y
                    tau[e, i, d] = tau_max * y
                clipped[e, i] = c

    _control2_arm = _cache.njit(**_opts)(_dy.arm_control2_cs)

    @_cache.njit(**_opts)
    def gains_control2_arm(a, q, qd, off, A, theta, k0, g0, k_range, gain_range, out):
        """The ``"gains"`` map around control2 on the two-link arm in one pass:
        ``k = k0·k_range^a₀``, ``g = g0·gain_range^a₁`` (``a`` clipped to [−1, 1]; ``g0`` with
        ``m = 1``), ``w = k q̇ + g(offset + deg·q_i − Σ_j a_ij q_j)`` and
        ``out = C q̇ − M w`` (:func:`~setagg_env.model.dynamics.arm_control2_cs`); ``theta``
        ``(n, 3)`` or ``(1, 3)`` (every agent alike).
        The numpy path (``GainsMap.gains``, ``ModelBased.from_terms_gains``) to rounding."""
        E, n, m = q.shape
        for e in range(E):
            for i in range(n):
                k = k0 * k_range ** min(max(a[e, i, 0], -1.0), 1.0)
                g = g0
                if a.shape[2] > 1:
                    g = g0 * gain_range ** min(max(a[e, i, 1], -1.0), 1.0)
                deg = 0.0
                sx = 0.0
                sy = 0.0
                for j in range(n):
                    w = A[e, i, j]
                    deg += w
                    sx += w * q[e, j, 0]
                    sy += w * q[e, j, 1]
                vx, vy = qd[e, i, 0], qd[e, i, 1]
                wx = k * vx + g * (off[e, i, 0] + (deg * q[e, i, 0] - sx))
                wy = k * vy + g * (off[e, i, 1] + (deg * q[e, i, 1] - sy))
                qy = q[e, i, 1]
                th = theta[i if theta.shape[0] > 1 else 0]
                out[e, i, 0], out[e, i, 1] = _control2_arm(
                    th[0], th[1], th[2], np.cos(qy), np.sin(qy), vx, vy, wx, wy
                )

    @_cache.njit(**_opts)
    def out_of_bounds(q, qd, bound, bad):
        """``bad[e]``: some coordinate of env e is NaN, infinite or beyond ``bound``; returns
        whether any env is bad."""
        E, n, m = q.shape
        anybad = False
        for e in range(E):
            b = False
            for i in range(n):
                for d in range(m):
                    b = b or not (abs(q[e, i, d]) <= bound and abs(qd[e, i, d]) <= bound)
            bad[e] = b
            anybad = anybad or b
        return anybad

    @_cache.njit(**_opts)
    def post_step(state, spec, out):
        """What :meth:`BatchCore.step` computes after the substeps, in one call (no Python glue
        between the kernels): the set offsets (``_fast.offset`` of ``q − shift``), the X₀
        polygon distance ``d0``, :func:`observe` and :func:`reward`.

        ``state = (q, qd, u, A_obs, A_rew, shift)``: positions, velocities, the applied torque
        over τ_max ``(E, n, m)``, the adjacency observed (the new state's) and rewarded (the
        step's) ``(E, n, n)``, each env's set shift ``(E, 1, m)``. ``spec`` (built once, see
        :func:`post_step_spec`): ``(layout, sets, x0, rew)`` = ``(params, K, S, SV, R2)`` of
        :func:`observe`, ``(kind, p1, p2)`` of the sets' ``FastPlan``, ``(P0, Ed, L2s)`` of
        :func:`polygon_rings` and ``(r, eps, spread_too, dt, eps5, w)`` of :func:`reward`.
        ``out = (obs, rows, n_col, success)``: :func:`observe`'s and :func:`reward`'s outputs."""
        q, qd, u, A_obs, A_rew, shift = state
        (params, K, S, SV, R2), (kind, p1, p2), (P0, Ed, L2s), rew = spec
        r, eps, spread_too, dt, eps5, w = rew
        obs, rows, n_col, success = out
        E, n, m = q.shape
        x = q - shift  # sets and X0 moved by each env's shift (zeros without randomization)
        off = np.empty((E, n, m))
        d0 = np.empty((E, n))
        _fast._offset_kernel(x, kind, p1, p2, off)
        polygon_distance(x.reshape((E * n, m)), P0, Ed, L2s, d0.reshape(E * n))
        observe(q, qd, off, A_obs, params, K, S, SV, R2, obs)
        reward(q, qd, off, u, A_rew, d0, r, eps, spread_too, dt, eps5, w, rows, n_col, success)

    @_cache.njit(**_opts)
    def _swept_env(q0, q1, out):
        """:func:`swept_min` of one env: ``q0``/``q1 (n, m)``, ``out (n,)``."""
        n, m = q0.shape
        for i in range(n):
            best = np.inf
            nan = False
            for j in range(n):
                if j == i:
                    continue
                a = 0.0
                b = 0.0
                for d in range(m):
                    d0 = q0[i, d] - q0[j, d]
                    dd = (q1[i, d] - q1[j, d]) - d0
                    a += dd * dd
                    b += d0 * dd
                s = _swept(a, b)
                c2 = 0.0
                for d in range(m):
                    d0 = q0[i, d] - q0[j, d]
                    dd = (q1[i, d] - q1[j, d]) - d0
                    c = d0 + s * dd
                    c2 += c * c
                if c2 != c2:
                    nan = True
                elif c2 < best:
                    best = c2
            if not nan:  # numpy: fmin(out, nan) keeps out
                v = np.sqrt(best)
                if v < out[i]:
                    out[i] = v

    @_cache.njit(**_opts)
    def swept_min(q0, q1, out):
        """``out (E, n) = fmin(out, smallest distance to another agent over the substep)`` with
        positions moving linearly from ``q0`` to ``q1`` (NaN where a pair is NaN: ignored)."""
        for e in range(q0.shape[0]):
            _swept_env(q0[e], q1[e], out[e])

    def _hold_steps_py(q, qd, tau, h, substeps, theta, ccd, q_out, qd_out, min_d):
        E, n, _ = q.shape
        for e in numba.prange(E):
            x = q[e].copy()
            v = qd[e].copy()
            xn = np.empty_like(x)
            for _ in range(substeps):
                for i in range(n):
                    a, b, c, d = _fast._hold_agent_v(
                        x[i, 0], x[i, 1], v[i, 0], v[i, 1], tau[e, i, 0], tau[e, i, 1], theta[i], h
                    )
                    xn[i, 0] = a
                    xn[i, 1] = b
                    v[i, 0] = c
                    v[i, 1] = d
                if ccd:
                    _swept_env(x, xn, min_d[e])
                x, xn = xn, x
            q_out[e] = x
            qd_out[e] = v

    # BatchCore.step's substep loop in one call: ``substeps`` RK4 steps of each arm under its
    # held torque (`_fast._hold_agent` with the vectorised sincos: Core.rk4_hold's step to
    # ~1e-15) and, with ``ccd``, the swept pair distances of every substep (swept_min) folded
    # into ``min_d``
    hold_steps_parallel = _cache.njit(parallel=True, **_opts)(_hold_steps_py)
    hold_steps_serial = _cache.njit(**_opts)(_fast._serial_copy(_hold_steps_py))
