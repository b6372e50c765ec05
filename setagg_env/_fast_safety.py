"""Compiled safety filter for the two-link arm (numba): :meth:`setagg_env.safety.SafetyFilter`'s
numpy reference path as loops, one agent at a time, batched over envs.

The agent's own period is simulated with :func:`setagg_env._fast._hold_agent_v`, the same RK4
step of a held torque that the env's ``hold_steps`` kernel integrates with, so the certified
substep points are the env's points. Nothing of the model is re-implemented here; the backup
torque comes in from numpy (``TwoLinkArm.Mv`` / ``Cqd``).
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
def _certified(x0, y0, vx0, vy0, tx, ty, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt):
    """Whether the torque ``(tx, ty)`` held for ``K`` substeps is certified: every substep point
    in the half-spaces ``n·p ≥ b`` and within ``reach``, end speed ``≤ vmax`` and the end braking
    ball ``B(p_K, ρ(v_K))`` in every half-space (docs/safety.md (C1)–(C4))."""
    x, y, vx, vy = x0, y0, vx0, vy0
    r2 = reach * reach
    for _ in range(K):
        x, y, vx, vy = _hold(x, y, vx, vy, tx, ty, th, h)
        dx = x - x0
        dy = y - y0
        if not (dx * dx + dy * dy <= r2):
            return False
        for c in range(cnt):
            if not (nx[c] * x + ny[c] * y >= b[c]):
                return False
    sp = np.sqrt(vx * vx + vy * vy)
    if not (sp <= vmax):
        return False
    rho = sp * sp / (2.0 * A) + sp * dt
    for c in range(cnt):
        if not (nx[c] * x + ny[c] * y - rho >= b[c]):
            return False
    return True


def _filter_py(q, qd, tau, anchors, minv, theta, h, K, R2, rs, A, dt, vmax, reach, iters, out,
               active, infeas):  # fmt: skip
    E, n, _ = q.shape
    na = anchors.shape[2]
    for e in numba.prange(E):
        nx = np.empty(n)
        ny = np.empty(n)
        b = np.empty(n)
        rho = np.empty(n)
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
            if _certified(xi, yi, vx, vy, px, py, th, h, K, nx, ny, b, cnt, reach, vmax, A, dt):
                out[e, i, 0] = px
                out[e, i, 1] = py
                active[e, i] = False
                infeas[e, i] = False
                continue
            active[e, i] = True
            best = np.inf
            ox = anchors[e, i, na - 1, 0]  # the backup, if nothing certifies
            oy = anchors[e, i, na - 1, 1]
            m00, m01, m11 = minv[e, i, 0], minv[e, i, 1], minv[e, i, 2]
            for k in range(na):  # bisection on each segment proposal -> certified anchor
                bx, by = anchors[e, i, k, 0], anchors[e, i, k, 1]
                if not _certified(xi, yi, vx, vy, bx, by, th, h, K, nx, ny, b, cnt, reach, vmax,
                                  A, dt):  # fmt: skip
                    continue
                lo = 0.0
                hi = 1.0
                for _ in range(iters):
                    mid = 0.5 * (lo + hi)
                    cx = px + mid * (bx - px)
                    cy = py + mid * (by - py)
                    if _certified(xi, yi, vx, vy, cx, cy, th, h, K, nx, ny, b, cnt, reach, vmax,
                                  A, dt):  # fmt: skip
                        hi = mid
                    else:
                        lo = mid
                ex = hi * (bx - px)
                ey = hi * (by - py)
                dist = m00 * ex * ex + 2.0 * m01 * ex * ey + m11 * ey * ey  # ‖Δτ‖²_{M⁻¹}
                if dist < best:
                    best = dist
                    ox = px + ex
                    oy = py + ey
            infeas[e, i] = best == np.inf
            out[e, i, 0] = ox
            out[e, i, 1] = oy


filter_parallel = numba.njit(parallel=True, **_opts)(_filter_py)
filter_serial = numba.njit(**_opts)(_fast._serial_copy(_filter_py))
