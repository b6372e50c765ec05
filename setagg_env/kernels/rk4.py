"""Optional compiled core (numba): one fused RK4 step of continuous feedback, batched over envs.

No law, projection or model is re-implemented here. The kernel is glue (loops, RK4 stage
bookkeeping, the graph's neighbour sums) around the *same* Python functions the numpy path calls
on arrays — :func:`setagg_env.model.dynamics.arm_qdd`, :func:`setagg_env.sets.ball_offset_factor`,
:func:`setagg_env.sets.box_project`, :func:`setagg_env.model.control.set_consensus_torque` and
:func:`setagg_env.model.control._barrier_factor` — compiled by numba for scalars. It covers the
common case (two-link arm, balls and boxes, control1 / control3 with a given adjacency); every
other combination, and every install without numba (``pip install setagg-env[fast]``), takes the
numpy path of :class:`setagg_env.simulation.sim.Core`. ``SETAGG_NUMBA=0`` turns the kernel off.

Threads: envs are split across numba's threads (``prange``); ``numba.set_num_threads`` or
``NUMBA_NUM_THREADS`` choose how many. Pairs for control3's avoidance come from all pairs for
small ``n`` and from a cell list (cells of side ≥ R, rebuilt at every RK4 stage, so the pairs
are exact) for large ``n``.
"""

from __future__ import annotations

import os
import types
from typing import Any

import numpy as np

from .. import sets as st
from ..model import control as ctl
from ..model import dynamics as dy
from . import cache as _cache

try:  # optional accelerator
    import numba
except ImportError:  # pragma: no cover - exercised on installs without the [fast] extra
    numba = None

ENABLED = numba is not None and os.environ.get("SETAGG_NUMBA", "1") not in ("0", "false", "no")

CELL_LIST_MIN_N = 48  # from this many agents on, avoidance pairs come from a cell list
PARALLEL_MIN_AGENTS = 2048  # batches of at least E·n agents are split across threads
BLOCK = 128  # envs per block of the vectorised kernel (its SoA scratch: 20 × n × BLOCK floats)
BLOCK_MIN_E = 16  # batches of at least this many envs (and n ≤ BLOCK_MAX_N) take the block kernel
BLOCK_MAX_N = 256
SINCOS_MAX = 1e6  # |q_y| up to which the vectorised sincos is used (libm beyond)

BALL, BOX = 0, 1


def threaded(E: int, n: int) -> bool:
    """Whether a batch of ``E`` envs × ``n`` agents is split across threads (by env): at least
    ``PARALLEL_MIN_AGENTS`` agents and two envs."""
    return E * n >= PARALLEL_MIN_AGENTS and E > 1


class FastPlan:
    """Per-agent parameter arrays of a (model, sets) pair the kernel supports."""

    def __init__(self, theta: np.ndarray, kind: np.ndarray, p1: np.ndarray, p2: np.ndarray):
        self.theta, self.kind, self.p1, self.p2 = theta, kind, p1, p2
        self.n = kind.shape[0]
        self._csr_key: Any = None
        self._csr: tuple[np.ndarray, ...] | None = None
        self._scratch: np.ndarray | None = None

    def csr(self, A: np.ndarray, trusted: bool = False) -> tuple[np.ndarray, ...]:
        """``(indptr, indices, weights, degree)`` of ``A (n, n)``; cached for a read-only or
        ``trusted`` (never mutated, e.g. a fixed graph's) array."""
        if self._csr_key is not None and self._csr_key[0] is A:
            return self._csr  # type: ignore[return-value]
        nz = A != 0
        ii, jj = np.nonzero(nz)
        ptr = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(nz.sum(-1), out=ptr[1:])
        csr = (ptr, jj.astype(np.int64), np.ascontiguousarray(A[ii, jj], dtype=np.float64))
        csr = (*csr, A.sum(-1).astype(np.float64))
        if trusted or not A.flags.writeable:  # immutable arrays are safe to cache
            self._csr_key, self._csr = (A,), csr
        return csr

    def scratch(self, E: int) -> np.ndarray:
        if self._scratch is None or self._scratch.shape[0] != E:
            self._scratch = np.empty((E, 5, self.n, 2))
        return self._scratch


def plan(model: Any, sets: Any) -> FastPlan | None:
    """A :class:`FastPlan` when numba is available and the kernel covers ``model`` and ``sets``."""
    if not ENABLED or type(model) is not dy.TwoLinkArm or getattr(sets, "dim", None) != 2:
        return None
    n = sets.n
    kind = np.empty(n, dtype=np.int64)
    p1 = np.zeros((n, 2))
    p2 = np.zeros((n, 2))
    for i, s in enumerate(sets.sets):  # construction only
        if type(s) is st.Ball:
            kind[i] = BALL
            p1[i] = s.center
            p2[i, 0] = s.radius
        elif type(s) is st.Box:
            kind[i] = BOX
            p1[i] = s.lo
            p2[i] = s.hi
        else:
            return None
    theta = np.ascontiguousarray(np.broadcast_to(model.theta, (n, 3)), dtype=np.float64)
    return FastPlan(theta, kind, p1, p2)


def supports_law(law: Any) -> bool:
    return type(law) in (ctl.SetAggregation, ctl.CollisionAvoiding)


def rk4_law(
    fp: FastPlan,
    law: Any,
    q: np.ndarray,
    qd: np.ndarray,
    h: float,
    A: np.ndarray,
    trusted: bool = False,
):
    """:meth:`setagg_env.simulation.sim.Core.rk4_law` for a supported law, ``q``/``qd (E, n, 2)``, ``A (n, n)``."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    qd = np.ascontiguousarray(qd, dtype=np.float64)
    ptr, idx, w, deg = fp.csr(A, trusted)
    avoid = law.avoids_collisions
    R = float(law.R) if avoid else 1.0
    r = float(law.r) if avoid else 0.5
    q_out = np.empty_like(q)
    qd_out = np.empty_like(qd)
    E = q.shape[0]
    cell = avoid and fp.n >= CELL_LIST_MIN_N
    if E >= BLOCK_MIN_E and fp.n <= BLOCK_MAX_N and not cell:
        par = E * fp.n >= PARALLEL_MIN_AGENTS and E > BLOCK  # threads take whole blocks
        (_block_parallel if par else _block_serial)(
            q, qd, float(h), fp.theta, fp.kind, fp.p1, fp.p2, ptr, idx, w, deg, float(law.k),
            R, r, avoid, q_out, qd_out,
        )  # fmt: skip
        return q_out, qd_out
    kernel = _rk4_parallel if threaded(E, fp.n) else _rk4_serial
    kernel(
        q,
        qd,
        float(h),
        fp.theta,
        fp.kind,
        fp.p1,
        fp.p2,
        ptr,
        idx,
        w,
        deg,
        float(law.k),
        R,
        r,
        avoid,
        cell,
        q_out,
        qd_out,
        fp.scratch(q.shape[0]),
    )
    return q_out, qd_out


def rk4_hold(fp: FastPlan, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float):
    """:meth:`setagg_env.simulation.sim.Core.rk4_hold` (torque held) for ``q``/``qd``/``tau (E, n, 2)``."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    qd = np.ascontiguousarray(qd, dtype=np.float64)
    tau = np.ascontiguousarray(np.broadcast_to(tau, q.shape), dtype=np.float64)
    q_out = np.empty_like(q)
    qd_out = np.empty_like(qd)
    kernel = _hold_parallel if threaded(q.shape[0], fp.n) else _hold_serial
    kernel(q, qd, tau, float(h), fp.theta, q_out, qd_out)
    return q_out, qd_out


def offset(fp: FastPlan, x: np.ndarray) -> np.ndarray:
    """Compiled ``sets.offset`` (``x − P_Xi(x)``) of the plan's balls and boxes, ``x (E, n, 2)``:
    the same elementwise projection functions, so bitwise the numpy result."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _offset_kernel(x, fp.kind, fp.p1, fp.p2, out)
    return out


def min_pair_distance(q: np.ndarray) -> np.ndarray:
    """Compiled :func:`setagg_env.model.metrics.min_pair_distance` for ``q (E, n, m)`` (all pairs)."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    n = q.shape[-2]
    big = q.shape[0] * n * n >= 16 * PARALLEL_MIN_AGENTS and q.shape[0] > 1
    return (_min_pair_parallel if big else _min_pair_serial)(q)


if ENABLED:
    _opts = {"cache": True, "nogil": True, "error_model": "numpy"}  # x/0 -> inf, as numpy

    def _renamed(fn, suffix):
        """The same code under another name, so numba's on-disk cache (keyed by the qualified
        name and the signature, not by the compile options) keeps two compilations of one
        function apart (serial and parallel; with and without fastmath)."""
        g = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + suffix)
        g.__qualname__ = fn.__qualname__ + suffix
        return g

    def _serial_copy(fn):
        return _renamed(fn, "_serial")

    _arm_cs = _cache.njit(**_opts)(dy.arm_qdd_cs)

    @_cache.njit(**_opts)
    def _arm(t1, t2, t3, qy, vx, vy, tx, ty):  # dynamics.arm_qdd (libm cos/sin)
        return _arm_cs(t1, t2, t3, np.cos(qy), np.sin(qy), vx, vy, tx, ty)

    _ball = _cache.njit(**_opts)(st.ball_offset_factor)
    _box = _cache.njit(**_opts)(st.box_project)
    _law = _cache.njit(**_opts)(ctl.set_consensus_torque)
    _bf = _cache.njit(**_opts)(ctl._barrier_factor)

    @_cache.njit(**_opts)
    def _offset_kernel(x, kind, p1, p2, out):
        for e in range(x.shape[0]):
            for i in range(x.shape[1]):
                x0 = x[e, i, 0]
                x1 = x[e, i, 1]
                if kind[i] == BALL:
                    d0 = x0 - p1[i, 0]
                    d1 = x1 - p1[i, 1]
                    f = _ball(d0 * d0 + d1 * d1, p2[i, 0])
                    out[e, i, 0] = d0 * f
                    out[e, i, 1] = d1 * f
                else:
                    out[e, i, 0] = x0 - _box(x0, p1[i, 0], p2[i, 0])
                    out[e, i, 1] = x1 - _box(x1, p1[i, 1], p2[i, 1])

    @_cache.njit(**_opts)
    def _avoid_all(X, i, R2, R, r):
        a0 = 0.0
        a1 = 0.0
        for j in range(X.shape[0]):
            r0 = X[i, 0] - X[j, 0]
            r1 = X[i, 1] - X[j, 1]
            s = r0 * r0 + r1 * r1
            if j != i and s < R2:
                f = _bf(s, R, r)
                a0 += f * r0
                a1 += f * r1
        return a0, a1

    @_cache.njit(**_opts)
    def _cells(X, R):
        """Cell list of side >= R (grown so there are at most ~4n cells): head, next, geometry."""
        n = X.shape[0]
        x0 = X[0, 0]
        y0 = X[0, 1]
        x1 = x0
        y1 = y0
        for i in range(n):
            x0 = min(x0, X[i, 0])
            x1 = max(x1, X[i, 0])
            y0 = min(y0, X[i, 1])
            y1 = max(y1, X[i, 1])
        side = R * (1.0 + 1e-12)
        while ((x1 - x0) / side + 1.0) * ((y1 - y0) / side + 1.0) > 4.0 * n + 16.0:
            side *= 2.0
        nx = int((x1 - x0) / side) + 1
        ny = int((y1 - y0) / side) + 1
        head = np.full(nx * ny, -1, dtype=np.int64)
        nxt = np.empty(n, dtype=np.int64)
        cx = np.empty(n, dtype=np.int64)
        cy = np.empty(n, dtype=np.int64)
        for i in range(n):
            a = min(int((X[i, 0] - x0) / side), nx - 1)
            b = min(int((X[i, 1] - y0) / side), ny - 1)
            cx[i] = a
            cy[i] = b
            c = a * ny + b
            nxt[i] = head[c]
            head[c] = i
        return head, nxt, cx, cy, nx, ny

    @_cache.njit(**_opts)
    def _stage(X, V, out, theta, kind, p1, p2, ptr, idx, w, deg, k, R, r, avoid, cell):
        """``q̈`` of every agent of one env at the stage state ``(X, V)``."""
        n = X.shape[0]
        R2 = R * R
        use_cells = False
        if avoid and cell:
            use_cells = np.all(np.isfinite(X))  # non-finite states: all pairs (NaN propagates)
        if use_cells:
            head, nxt, cx, cy, nx, ny = _cells(X, R)
        else:
            head = nxt = cx = cy = np.empty(0, dtype=np.int64)
            nx = ny = 0
        for i in range(n):
            x0 = X[i, 0]
            x1 = X[i, 1]
            if kind[i] == BALL:
                d0 = x0 - p1[i, 0]
                d1 = x1 - p1[i, 1]
                fct = _ball(d0 * d0 + d1 * d1, p2[i, 0])
                e0 = d0 * fct
                e1 = d1 * fct
            else:
                e0 = x0 - _box(x0, p1[i, 0], p2[i, 0])
                e1 = x1 - _box(x1, p1[i, 1], p2[i, 1])
            s0 = 0.0
            s1 = 0.0
            for t in range(ptr[i], ptr[i + 1]):
                j = idx[t]
                s0 += w[t] * X[j, 0]
                s1 += w[t] * X[j, 1]
            g0 = deg[i] * x0 - s0
            g1 = deg[i] * x1 - s1
            t0 = _law(k, V[i, 0], e0, g0)
            t1 = _law(k, V[i, 1], e1, g1)
            if avoid:
                if use_cells:
                    a0 = 0.0
                    a1 = 0.0
                    for a in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                        for b in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
                            j = head[a * ny + b]
                            while j >= 0:
                                r0 = x0 - X[j, 0]
                                r1 = x1 - X[j, 1]
                                s = r0 * r0 + r1 * r1
                                if j != i and s < R2:
                                    f = _bf(s, R, r)
                                    a0 += f * r0
                                    a1 += f * r1
                                j = nxt[j]
                else:
                    a0, a1 = _avoid_all(X, i, R2, R, r)
                t0 -= a0
                t1 -= a1
            out[i, 0], out[i, 1] = _arm(
                theta[i, 0], theta[i, 1], theta[i, 2], x1, V[i, 0], V[i, 1], t0, t1
            )

    def _rk4_batch_py(
        q, qd, h, theta, kind, p1, p2, ptr, idx, w, deg, k, R, r, avoid, cell, q_out, qd_out, buf
    ):
        E, n, _ = q.shape
        hh = 0.5 * h
        h6 = h / 6.0
        for e in numba.prange(E):
            X = buf[e, 0]
            V = buf[e, 1]
            Acc = buf[e, 2]
            QS = buf[e, 3]
            VS = buf[e, 4]
            qe = q[e]
            ve = qd[e]
            args = (theta, kind, p1, p2, ptr, idx, w, deg, k, R, r, avoid, cell)
            _stage(qe, ve, Acc, *args)  # k1v
            for i in range(n):
                for c in range(2):
                    QS[i, c] = ve[i, c]
                    VS[i, c] = Acc[i, c]
                    X[i, c] = qe[i, c] + hh * ve[i, c]
                    V[i, c] = ve[i, c] + hh * Acc[i, c]  # k2x
            for stage in range(2):  # k2v, k3v
                _stage(X, V, Acc, *args)
                cs = hh if stage == 0 else h
                for i in range(n):
                    for c in range(2):
                        QS[i, c] = QS[i, c] + 2 * V[i, c]
                        VS[i, c] = VS[i, c] + 2 * Acc[i, c]
                        X[i, c] = qe[i, c] + cs * V[i, c]
                        V[i, c] = ve[i, c] + cs * Acc[i, c]  # k3x, k4x
            _stage(X, V, Acc, *args)  # k4v
            for i in range(n):
                for c in range(2):
                    q_out[e, i, c] = qe[i, c] + h6 * (QS[i, c] + V[i, c])
                    qd_out[e, i, c] = ve[i, c] + h6 * (VS[i, c] + Acc[i, c])

    # one function, compiled twice: envs split across threads, or one thread (small batches,
    # where waking threads costs more than it saves)
    _rk4_parallel = _cache.njit(parallel=True, **_opts)(_rk4_batch_py)
    _rk4_serial = _cache.njit(**_opts)(_serial_copy(_rk4_batch_py))

    # ---- the block kernel: BLOCK envs at a time in structure-of-arrays scratch ``(·, n, B)``,
    # every inner loop over the B envs of a block and free of calls and branches, so LLVM
    # vectorises it (AVX2/AVX-512). Same law, projection and model functions, compiled with FMA
    # contraction and reciprocal division allowed (no nnan/ninf: NaN still propagates).
    _vopts = dict(_opts, fastmath={"contract", "arcp"})
    _arm_cs_v = _cache.njit(**_vopts)(_renamed(dy.arm_qdd_cs, "_v"))
    _ball_v = _cache.njit(**_vopts)(_renamed(st.ball_offset_factor, "_v"))
    _box_v = _cache.njit(**_vopts)(_renamed(st.box_project, "_v"))
    _law_v = _cache.njit(**_vopts)(_renamed(ctl.set_consensus_torque, "_v"))
    _bf_v = _cache.njit(**_vopts)(_renamed(ctl._barrier_factor, "_v"))

    # fdlibm's __kernel_sin / __kernel_cos coefficients and its two-part π/2 (pio2_1 + pio2_1t)
    _S = (
        -1.66666666666666324348e-01,
        8.33333333332248946124e-03,
        -1.98412698298579493134e-04,
        2.75573137070700676789e-06,
        -2.50507602534068634195e-08,
        1.58969099521155010221e-10,
    )
    _C = (
        4.16666666666666019037e-02,
        -1.38888888888741095749e-03,
        2.48015872894767294178e-05,
        -2.75573143513906633035e-07,
        2.08757232129817482790e-09,
        -1.13596475577881948265e-11,
    )
    _PIO2 = (1.57079632673412561417e00, 6.07710050650619224932e-11)  # pio2_1 (33 bits), pio2_1t
    _INV_PIO2 = 6.36619772367581382433e-01  # fmt: skip

    @_cache.njit(**_vopts)
    def sincos(x):
        """``(sin x, cos x)`` without libm: Cody–Waite reduction by π/2 and fdlibm's kernel
        polynomials, branch-free so that loops calling it vectorise. Within 2 ulp of libm for
        ``|x| ≤ SINCOS_MAX`` (tests/test_speed_paths.py); NaN and ±inf give NaN."""
        kq = np.floor(x * _INV_PIO2 + 0.5)
        y = (x - kq * _PIO2[0]) - kq * _PIO2[1]  # k·pio2_1 exact for |k| < 2^20
        z = y * y
        ps = _S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * _S[5])))
        sn = y + y * z * (_S[0] + z * ps)
        pc = _C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * (_C[4] + z * _C[5]))))
        cs = 1.0 - 0.5 * z + z * z * pc
        quad = kq - 4.0 * np.floor(kq * 0.25)  # k mod 4, as a float
        odd = quad == 1.0 or quad == 3.0
        s_out = cs if odd else sn
        c_out = sn if odd else cs
        s_out = -s_out if quad >= 2.0 else s_out
        c_out = -c_out if (quad == 1.0 or quad == 2.0) else c_out
        return s_out, c_out

    @_cache.njit(**_vopts)
    def _bstage(X, Y, VX, VY, AX, AY, SN, CS, B, theta, kind, p1, p2, ptr, idx, w, deg, k, R, r,
                avoid):  # fmt: skip
        """``q̈ (AX, AY)`` of every agent of a block of ``B`` envs at the stage state."""
        n = X.shape[0]
        R2 = R * R
        for i in range(n):
            for b in range(B):
                SN[i, b], CS[i, b] = sincos(Y[i, b])
            for b in range(B):
                if not abs(Y[i, b]) <= SINCOS_MAX and np.isfinite(Y[i, b]):
                    SN[i, b] = np.sin(Y[i, b])
                    CS[i, b] = np.cos(Y[i, b])
        for i in range(n):
            tx = AX[i]  # the torque accumulates here, then q̈ replaces it
            ty = AY[i]
            di = deg[i]
            for b in range(B):
                tx[b] = di * X[i, b]
                ty[b] = di * Y[i, b]
            for t in range(ptr[i], ptr[i + 1]):  # the graph term Σ_j a_ij (q_i − q_j)
                j = idx[t]
                a = w[t]
                for b in range(B):
                    tx[b] -= a * X[j, b]
                    ty[b] -= a * Y[j, b]
            if kind[i] == BALL:
                c0 = p1[i, 0]
                c1 = p1[i, 1]
                rad = p2[i, 0]
                for b in range(B):
                    d0 = X[i, b] - c0
                    d1 = Y[i, b] - c1
                    f = _ball_v(d0 * d0 + d1 * d1, rad)
                    tx[b] = _law_v(k, VX[i, b], d0 * f, tx[b])
                    ty[b] = _law_v(k, VY[i, b], d1 * f, ty[b])
            else:
                lo0 = p1[i, 0]
                lo1 = p1[i, 1]
                hi0 = p2[i, 0]
                hi1 = p2[i, 1]
                for b in range(B):
                    e0 = X[i, b] - _box_v(X[i, b], lo0, hi0)
                    e1 = Y[i, b] - _box_v(Y[i, b], lo1, hi1)
                    tx[b] = _law_v(k, VX[i, b], e0, tx[b])
                    ty[b] = _law_v(k, VY[i, b], e1, ty[b])
            if avoid:  # control3: all pairs (the block kernel serves n < CELL_LIST_MIN_N)
                for j in range(n):
                    if j != i:
                        for b in range(B):
                            r0 = X[i, b] - X[j, b]
                            r1 = Y[i, b] - Y[j, b]
                            sq = r0 * r0 + r1 * r1
                            f = _bf_v(sq, R, r)
                            tx[b] -= f * r0 if sq < R2 else 0.0
                            ty[b] -= f * r1 if sq < R2 else 0.0
            t1 = theta[i, 0]
            t2 = theta[i, 1]
            t3 = theta[i, 2]
            for b in range(B):
                AX[i, b], AY[i, b] = _arm_cs_v(
                    t1, t2, t3, CS[i, b], SN[i, b], VX[i, b], VY[i, b], tx[b], ty[b]
                )

    def _block_py(q, qd, h, theta, kind, p1, p2, ptr, idx, w, deg, k, R, r, avoid, q_out, qd_out):
        E, n, _ = q.shape
        hh = 0.5 * h
        h6 = h / 6.0
        nblk = (E + BLOCK - 1) // BLOCK
        for blk in numba.prange(nblk):
            e0 = blk * BLOCK
            B = min(BLOCK, E - e0)
            buf = np.empty((16, n, B))
            qx, qy, vx, vy = buf[0], buf[1], buf[2], buf[3]
            ax, ay, sn, cs = buf[4], buf[5], buf[6], buf[7]
            X, Y, VX, VY = buf[8], buf[9], buf[10], buf[11]
            QX, QY, WX, WY = buf[12], buf[13], buf[14], buf[15]
            args = (theta, kind, p1, p2, ptr, idx, w, deg, k, R, r, avoid)
            for b in range(B):
                for i in range(n):
                    qx[i, b] = q[e0 + b, i, 0]
                    qy[i, b] = q[e0 + b, i, 1]
                    vx[i, b] = qd[e0 + b, i, 0]
                    vy[i, b] = qd[e0 + b, i, 1]
            _bstage(qx, qy, vx, vy, ax, ay, sn, cs, B, *args)  # k1v
            for i in range(n):
                for b in range(B):
                    QX[i, b] = vx[i, b]
                    QY[i, b] = vy[i, b]
                    WX[i, b] = ax[i, b]
                    WY[i, b] = ay[i, b]
                    X[i, b] = qx[i, b] + hh * vx[i, b]
                    Y[i, b] = qy[i, b] + hh * vy[i, b]
                    VX[i, b] = vx[i, b] + hh * ax[i, b]  # k2x
                    VY[i, b] = vy[i, b] + hh * ay[i, b]
            for stage in range(2):  # k2v, k3v
                _bstage(X, Y, VX, VY, ax, ay, sn, cs, B, *args)
                c = hh if stage == 0 else h
                for i in range(n):
                    for b in range(B):
                        QX[i, b] += 2 * VX[i, b]
                        QY[i, b] += 2 * VY[i, b]
                        WX[i, b] += 2 * ax[i, b]
                        WY[i, b] += 2 * ay[i, b]
                        X[i, b] = qx[i, b] + c * VX[i, b]
                        Y[i, b] = qy[i, b] + c * VY[i, b]
                        VX[i, b] = vx[i, b] + c * ax[i, b]  # k3x, k4x
                        VY[i, b] = vy[i, b] + c * ay[i, b]
            _bstage(X, Y, VX, VY, ax, ay, sn, cs, B, *args)  # k4v
            for b in range(B):
                for i in range(n):
                    q_out[e0 + b, i, 0] = qx[i, b] + h6 * (QX[i, b] + VX[i, b])
                    q_out[e0 + b, i, 1] = qy[i, b] + h6 * (QY[i, b] + VY[i, b])
                    qd_out[e0 + b, i, 0] = vx[i, b] + h6 * (WX[i, b] + ax[i, b])
                    qd_out[e0 + b, i, 1] = vy[i, b] + h6 * (WY[i, b] + ay[i, b])

    _block_parallel = _cache.njit(parallel=True, **_vopts)(_block_py)
    _block_serial = _cache.njit(**_vopts)(_serial_copy(_block_py))

    def _min_pair_py(q):
        E, n, m = q.shape
        out = np.full(E, np.inf)
        for e in numba.prange(E):
            best = np.inf
            for i in range(n):
                for c in range(m):
                    if not np.isfinite(q[e, i, c]):  # as numpy's all pairs (diagonal inf − inf)
                        best = np.nan
                if best != best:
                    break
                for j in range(i + 1, n):
                    s = 0.0
                    for c in range(m):
                        d = q[e, i, c] - q[e, j, c]
                        s += d * d
                    if s < best:
                        best = s
                    elif s != s:  # NaN wins, as in the numpy path's min
                        best = s
                        break
                if best != best:
                    break
            out[e] = np.sqrt(best)
        return out

    _min_pair_parallel = _cache.njit(parallel=True, **_opts)(_min_pair_py)
    _min_pair_serial = _cache.njit(**_opts)(_serial_copy(_min_pair_py))

    @_cache.njit(**_opts)
    def _hold_agent(x, y, vx, vy, tx, ty, th, h):
        """One RK4 step of one arm under a held torque, in the order of the numpy path."""
        hh = 0.5 * h
        a1x, a1y = _arm(th[0], th[1], th[2], y, vx, vy, tx, ty)
        k2xx = vx + hh * a1x
        k2xy = vy + hh * a1y
        a2x, a2y = _arm(th[0], th[1], th[2], y + hh * vy, k2xx, k2xy, tx, ty)
        k3xx = vx + hh * a2x
        k3xy = vy + hh * a2y
        a3x, a3y = _arm(th[0], th[1], th[2], y + hh * k2xy, k3xx, k3xy, tx, ty)
        k4xx = vx + h * a3x
        k4xy = vy + h * a3y
        a4x, a4y = _arm(th[0], th[1], th[2], y + h * k3xy, k4xx, k4xy, tx, ty)
        h6 = h / 6.0
        return (
            x + h6 * (vx + 2 * k2xx + 2 * k3xx + k4xx),
            y + h6 * (vy + 2 * k2xy + 2 * k3xy + k4xy),
            vx + h6 * (a1x + 2 * a2x + 2 * a3x + a4x),
            vy + h6 * (a1y + 2 * a2y + 2 * a3y + a4y),
        )

    @_cache.njit(**_vopts)
    def _arm_v(t1, t2, t3, qy, vx, vy, tx, ty):  # dynamics.arm_qdd with the vectorised sincos
        s, c = sincos(qy)
        return _arm_cs_v(t1, t2, t3, c, s, vx, vy, tx, ty)

    def _with_globals(fn, suffix, **names):
        """``fn``'s code under another name with some globals replaced (a variant to compile)."""
        g = types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__ + suffix)
        g.__qualname__ = fn.__qualname__ + suffix
        return g

    # the same RK4 of a held torque with the vectorisable arm (sincos, FMA): for loops over many
    # arms (the env's substeps, _fast_env.hold_steps); within ~1e-15 of _hold_agent
    _hold_agent_v = _cache.njit(**_vopts)(_with_globals(_hold_agent.py_func, "_v", _arm=_arm_v))

    def _hold_batch_py(q, qd, tau, h, theta, q_out, qd_out):
        E, n, _ = q.shape
        for e in numba.prange(E):
            for i in range(n):
                a, b, c, d = _hold_agent(
                    q[e, i, 0],
                    q[e, i, 1],
                    qd[e, i, 0],
                    qd[e, i, 1],
                    tau[e, i, 0],
                    tau[e, i, 1],
                    theta[i],
                    h,
                )
                q_out[e, i, 0] = a
                q_out[e, i, 1] = b
                qd_out[e, i, 0] = c
                qd_out[e, i, 1] = d

    _hold_parallel = _cache.njit(parallel=True, **_opts)(_hold_batch_py)
    _hold_serial = _cache.njit(**_opts)(_serial_copy(_hold_batch_py))
