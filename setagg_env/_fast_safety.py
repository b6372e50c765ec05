"""Compiled safety filter for the two-link arm (numba): :meth:`setagg_env.safety.SafetyFilter`'s
numpy reference path as loops, one agent at a time, batched over envs.

The agent's own period is simulated with :func:`setagg_env._fast._hold_agent_v`, the same RK4
step of a held torque that the env's ``hold_steps`` kernel integrates with, so the certified
substep points are the env's points. Nothing of the model is re-implemented here: the anchors'
inverse dynamics come from the forward model :func:`setagg_env.dynamics.arm_qdd_cs` (through
``_fast._arm_v``), which is affine in the torque.
"""

from __future__ import annotations

import numba
import numpy as np

from . import _fast

if not _fast.ENABLED:  # SETAGG_NUMBA=0: the numpy path
    raise ImportError("the compiled core is off (SETAGG_NUMBA=0)")

_opts = {"cache": True, "nogil": True, "error_model": "numpy"}
_hold = _fast._hold_agent_v


@numba.njit(**_opts)
def _slack(x0, y0, vx0, vy0, tx, ty, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt):
    """The certificate's slack of the torque ``(tx, ty)`` held for ``K`` substeps (rad): the
    smallest of every substep point's margin to the half-spaces ``n·p ≥ b`` and to ``reach``, the
    end speed's margin ``(vmax − ‖v_K‖)·dt`` and the end braking ball's margin
    ``n·p_K − ρ(v_K) − b``; certified iff ``≥ 0`` (docs/safety.md (C1)–(C4)); NaN → −inf."""
    x, y, vx, vy = x0, y0, vx0, vy0
    s = np.inf
    for _ in range(K):
        x, y, vx, vy = _hold(x, y, vx, vy, tx, ty, th, h)
        dx = x - x0
        dy = y - y0
        s = min(s, reach - np.sqrt(dx * dx + dy * dy))
        for c in range(cnt):
            s = min(s, nx[c] * x + ny[c] * y - b[c])
    sp = np.sqrt(vx * vx + vy * vy)
    s = min(s, (vmax - sp) * dt)
    rho = sp * sp / (2.0 * A) + sp * dt
    for c in range(cnt):
        s = min(s, nx[c] * x + ny[c] * y - rho - b[c])
    if not (s == s and np.isfinite(x) and np.isfinite(y) and np.isfinite(vx) and np.isfinite(vy)):
        return -np.inf
    return s


@numba.njit(**_opts)
def _anchor_torques(qy, vx, vy, px, py, th, A_brake, dt, cap, tau_max):
    """The two anchors of one arm: the speed-capped proposal and the braking backup
    (:meth:`setagg_env.safety.SafetyFilter.anchors`). The inverse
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


@numba.njit(**_opts)
def _search(xi, yi, vx, vy, px, py, bx, by, flo, fhi, th, h, K, nx, ny, b, cnt, reach, vmax, A,
            dt, iters):  # fmt: skip
    """The smallest certified ``λ`` found on ``τ(λ) = τ_p + λ(τ_a − τ_p)``: ``iters`` steps of
    false position (Illinois) on the slack, bracket ``[lo, hi]`` with ``slack(lo) < 0 ≤
    slack(hi)``, stopped early once ``hi − lo ≤ 10⁻³`` or ``slack(hi) ≤ 10⁻⁵``; returns ``hi``
    (always certified)."""
    lo = 0.0
    hi = 1.0
    side = 0
    flo = max(flo, -1e3)
    for _ in range(iters):
        if hi - lo <= 1e-3 or fhi <= 1e-5:  # bracket small, or hi within 1e-5 of the boundary
            break
        lam = hi - fhi * (hi - lo) / (fhi - flo)
        w = 0.02 * (hi - lo)  # keep strictly inside the bracket
        lam = min(max(lam, lo + w), hi - w)
        cx = px + lam * (bx - px)
        cy = py + lam * (by - py)
        f = _slack(xi, yi, vx, vy, cx, cy, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt)
        if f >= 0.0:
            hi, fhi = lam, f
            if side == 1:
                flo *= 0.5
            side = 1
        else:
            lo, flo = lam, max(f, -1e3)
            if side == -1:
                fhi *= 0.5
            side = -1
    return hi


def _filter_py(q, qd, tau, theta, h, K, R2, rs, A, A_brake, dt, vmax, reach, iters, tau_max,
               out, active, infeas, corr):  # fmt: skip
    E, n, _ = q.shape
    cap = 0.9 * vmax
    for e in numba.prange(E):
        nx = np.empty(n)
        ny = np.empty(n)
        b = np.empty(n)
        rho = np.empty(n)
        ax = np.empty(2)
        ay = np.empty(2)
        for i in range(n):
            sp = np.sqrt(qd[e, i, 0] ** 2 + qd[e, i, 1] ** 2)
            rho[i] = sp * sp / (2.0 * A) + sp * dt
        for i in range(n):
            xi, yi = q[e, i, 0], q[e, i, 1]
            cnt = 0
            for j in range(n):
                if j == i:
                    continue
                dx = xi - q[e, j, 0]
                dy = yi - q[e, j, 1]
                d2 = dx * dx + dy * dy
                if not (d2 < R2):
                    continue
                d = np.sqrt(d2)
                ux = dx / d
                uy = dy / d
                g = d - rs - rho[i] - rho[j]
                nx[cnt] = ux
                ny[cnt] = uy
                b[cnt] = ux * q[e, j, 0] + uy * q[e, j, 1] + d - rho[i] - 0.5 * g
                cnt += 1
            th = theta[i]
            vx, vy = qd[e, i, 0], qd[e, i, 1]
            px, py = tau[e, i, 0], tau[e, i, 1]
            corr[e, i] = 0.0
            infeas[e, i] = False
            f0 = _slack(xi, yi, vx, vy, px, py, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt)
            if f0 >= 0.0:
                out[e, i, 0] = px
                out[e, i, 1] = py
                active[e, i] = False
                continue
            active[e, i] = True
            ax[0], ay[0], ax[1], ay[1] = _anchor_torques(
                yi, vx, vy, px, py, th, A_brake, dt, cap, tau_max
            )
            ox = ax[1]  # the backup, if nothing certifies
            oy = ay[1]
            found = False
            for k in range(2):  # the first certified anchor; then the segment proposal -> anchor
                bx, by = ax[k], ay[k]
                f1 = _slack(xi, yi, vx, vy, bx, by, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt)
                if not (f1 >= 0.0):
                    continue
                hi = _search(xi, yi, vx, vy, px, py, bx, by, f0, f1, th, h, K, nx, ny, b, cnt,
                             reach, vmax, A, dt, iters)  # fmt: skip
                ox = px + hi * (bx - px)
                oy = py + hi * (by - py)
                found = True
                break
            infeas[e, i] = not found
            if not (np.isfinite(ox) and np.isfinite(oy)):  # a non-finite proposal
                ox, oy = ax[1], ay[1]
            ox = min(max(ox, -tau_max), tau_max)
            oy = min(max(oy, -tau_max), tau_max)
            out[e, i, 0] = ox
            out[e, i, 1] = oy
            corr[e, i] = np.sqrt((ox - px) ** 2 + (oy - py) ** 2) / tau_max


filter_parallel = numba.njit(parallel=True, **_opts)(_filter_py)
filter_serial = numba.njit(**_opts)(_fast._serial_copy(_filter_py))
