"""The one batched core: state arrays ``(E, n, m)``, RK4 with the law evaluated at every
stage (continuous feedback) or sampled and held (digital control), graph switches on step
boundaries, step-size control near control3's barrier, and a ``solve_ivp`` reference mode."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import choice, positive
from ..kernels import rk4 as _fast
from ..model import control as ctl
from ..model.metrics import min_pair_distance

# ------------------------------------------------------------------------------- core


def rk4(f: Any, t: float, q: np.ndarray, qd: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of the second-order system ``q̈ = f(t, q, q̇)`` (the numpy
    integrator; the compiled kernels of :mod:`setagg_env.kernels.rk4` run the same stages in their own
    data layouts — per env, blocks of envs, one arm — pinned to this one by
    ``tests/test_speed_paths.py`` and justified by ``benchmarks/throughput.py``'s core rows)."""
    k1v = f(t, q, qd)
    k2x = qd + 0.5 * h * k1v
    k2v = f(t + 0.5 * h, q + 0.5 * h * qd, k2x)
    k3x = qd + 0.5 * h * k2v
    k3v = f(t + 0.5 * h, q + 0.5 * h * k2x, k3x)
    k4x = qd + h * k3v
    k4v = f(t + h, q + h * k3x, k4x)
    q_new = q + (h / 6.0) * (qd + 2 * k2x + 2 * k3x + k4x)
    qd_new = qd + (h / 6.0) * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q_new, qd_new


class Core:
    """Scenario arrays made once: model, per-agent sets (with an optional per-env ``shift``),
    graph. Every method is array in, array out, batched over ``(E, n, m)``."""

    def __init__(
        self,
        model: Any,
        sets: Any,
        graph: Any,
        shift: np.ndarray | None = None,
        backend: str = "auto",
    ) -> None:
        """``backend``: ``"auto"`` (numba where installed, unless ``SETAGG_NUMBA=0``),
        ``"numba"`` or ``"numpy"`` (the numpy integrator of the same model)."""
        if backend not in ("auto", "numpy", "numba"):
            raise ValueError(f"backend must be 'auto', 'numpy' or 'numba', got {backend!r}")
        if backend == "numba" and not _fast.ENABLED:
            raise ValueError("backend='numba' needs numba installed (and SETAGG_NUMBA unset)")
        self.backend = backend
        self.model = model
        self.sets = sets
        self.graph = graph
        self.shift = shift
        self.n = graph.n
        self.m = model.dim
        self.graph_fixed = bool(getattr(graph, "is_fixed", True))
        self._A0 = graph.adjacency(0.0) if self.graph_fixed else None
        self._time_varying = graph.kind == "time_varying"
        # the compiled step (numba, optional: setagg_env.kernels.rk4) where it covers model and sets
        self._fast = _fast.plan(model, sets) if shift is None and backend != "numpy" else None

    @property
    def compiled(self) -> bool:
        """Whether the compiled kernels (numba, :mod:`setagg_env.kernels.rk4`) step this core:
        not the ``"numpy"`` backend, numba enabled, and a model and sets they cover."""
        return self._fast is not None

    # -- pieces
    def offset(self, q: np.ndarray) -> np.ndarray:
        """``q_i − P_Xi(q_i)`` for every agent (sets translated by ``shift`` if given)."""
        if self.shift is None:
            return self.sets.offset(q)
        return self.sets.offset(q - self.shift)

    def adjacency(self, t: float) -> np.ndarray:
        return self._A0 if self._A0 is not None else self.graph.adjacency(t)

    def tau(
        self, law: ctl.Law, t: float, q: np.ndarray, qd: np.ndarray, A: np.ndarray | None = None
    ):
        """The law's torque at a state (full-state form)."""
        return law(q, qd, self.offset(q), self.adjacency(t) if A is None else A, self.model)

    # -- integrators
    def rk4_hold(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, h: float):
        """One RK4 step of ``M q̈ + C q̇ = τ`` with ``τ`` held constant (compiled for the arm
        when numba is installed: :func:`setagg_env.kernels.rk4.rk4_hold`, same model function)."""
        if self._fast is not None and q.ndim == 3 and np.shape(q) == np.shape(qd):
            return _fast.rk4_hold(self._fast, q, qd, tau, h)
        acc = self.model.accel
        return rk4(lambda _t, x, v: acc(x, v, tau), 0.0, q, qd, h)

    def rk4_law(
        self,
        law: ctl.Law,
        t: float,
        q: np.ndarray,
        qd: np.ndarray,
        h: float,
        A: np.ndarray | None = None,
    ):
        """One RK4 step with the law evaluated at each stage. ``A`` fixed over the step unless
        the graph's weights vary continuously (then evaluated at the stage times).

        With numba installed, a supported law/model/sets (control1/control3, two-link arm,
        balls and boxes) takes the compiled kernel of :mod:`setagg_env.kernels.rk4`, which calls the
        same law, projection and model functions; anything else takes the numpy stages below."""
        if self._fast is not None and not self._time_varying and _fast.supports_law(law):
            a = self.adjacency(t) if A is None else A
            if np.ndim(a) == 2 and q.ndim == 3 and np.shape(q) == np.shape(qd):
                return _fast.rk4_law(self._fast, law, q, qd, h, a, trusted=a is self._A0)

        def f(tt, x, v):
            a = A if (A is not None and not self._time_varying) else self.adjacency(tt)
            tau = law(x, v, self.offset(x), a, self.model)
            return self.model.accel(x, v, tau)

        return rk4(f, t, q, qd, h)

    def segments(self, t0: float, t1: float) -> list[tuple[float, float]]:
        """``[t0, t1]`` split at the graph's switch instants (a switch lands on a step boundary)."""
        if self.graph_fixed:
            return [(t0, t1)]
        tol = 1e-9 * max(1.0, abs(t1))
        cuts = [
            s for s in np.atleast_1d(self.graph.switch_times(t0, t1)) if t0 + tol < s < t1 - tol
        ]
        knots = [t0, *cuts, t1]
        return list(zip(knots[:-1], knots[1:]))

    def step_law(
        self,
        law: ctl.Law,
        t: float,
        q: np.ndarray,
        qd: np.ndarray,
        h: float,
        barrier: tuple[float, float] | None = None,
        tol: float = 1e-7,
        max_halvings: int = 40,
    ):
        """Advance by ``h`` with continuous feedback, splitting at switches.

        With ``barrier=(R, r)`` (control3), step-size control whenever a pair is within ``R``
        (spec §7), per env (:meth:`_advance_batch`): a substep is accepted only if step
        doubling agrees to ``tol``, no pair gap ``‖q_i − q_j‖ − r`` shrinks by more than half
        and no pair can have passed through another (:meth:`_try`), so the barrier cannot be
        jumped. Returns ``(q, qd, n_substeps)``, the largest number of substeps any env took."""
        segs = self.segments(t, t + h)
        if barrier is None:
            for a, b in segs:
                q, qd = self.rk4_law(law, a, q, qd, b - a, self.adjacency(0.5 * (a + b)))
            return q, qd, len(segs)
        if not 0 <= max_halvings <= 60:
            raise ValueError(f"max_halvings must be in [0, 60], got {max_halvings}")
        shape = np.shape(q)
        q = np.asarray(q, dtype=np.float64).reshape((-1,) + shape[-2:])
        qd = np.asarray(qd, dtype=np.float64).reshape(q.shape)
        drive = self._advance_one if q.shape[0] == 1 else self._advance_batch
        n_sub: Any = 0
        for a, b in segs:
            A = self.adjacency(0.5 * (a + b))
            q, qd, ns = drive(law, a, b - a, q, qd, A, barrier, tol, max_halvings)
            n_sub = n_sub + ns
        return q.reshape(shape), qd.reshape(shape), int(np.max(n_sub, initial=0))

    def _try(
        self,
        law: ctl.Law,
        tt: float,
        q0: np.ndarray,
        qd0: np.ndarray,
        hh: float,
        A: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        barrier: tuple[float, float],
    ):
        """One try of a substep ``hh`` for a group of envs (spec §7). Envs with a pair within
        ``R`` take step doubling (the two half steps are the result) and get the error
        ``max|q₁ − q₂| + h·max|q̇₁ − q̇₂|``; the others one RK4 step and error 0.

        The gap test, on the smallest gap ``g = min‖q_i − q_j‖ − r`` before (``g₀``) and after
        (``gₙ``): ``gₙ > g₀/2`` (no pair's gap shrinks by half) and ``2·max_i‖Δq_i‖ < g₀ + gₙ``
        (no pair passed through another within the substep: a relative path that enters the
        ``r``-ball is at least ``g₀ + gₙ`` long). It needs no pair search while
        ``4·max_i‖Δq_i‖ < g₀`` (which implies both, triangle inequality); ``lo``/``hi`` bound
        each env's ``g`` and are made exact in place where they do not decide, so every
        decision is the exact test's. Returns ``(q, qd, err, gap_ok, lo_new, hi_new)``."""
        R, r = barrier
        near = hi + r < R
        amb = (lo + r < R) != near  # lo <= hi: the bounds disagree on "a pair within R"
        if amb.any():
            _exact_where(lo, hi, amb, q0, r)
            near = hi + r < R
        qn, qdn = self.rk4_law(law, tt, q0, qd0, hh, A)
        if near.all():
            qm, qdm = self.rk4_law(law, tt, q0, qd0, 0.5 * hh, A)
            q2, qd2 = self.rk4_law(law, tt + 0.5 * hh, qm, qdm, 0.5 * hh, A)
            err = np.abs(qn - q2).max(axis=(-1, -2)) + hh * np.abs(qdn - qd2).max(axis=(-1, -2))
            qn, qdn = q2, qd2
        else:
            err = np.zeros(q0.shape[0])
            if near.any():
                qm, qdm = self.rk4_law(law, tt, q0[near], qd0[near], 0.5 * hh, A)
                q2, qd2 = self.rk4_law(law, tt + 0.5 * hh, qm, qdm, 0.5 * hh, A)
                err[near] = np.abs(qn[near] - q2).max(axis=(-1, -2)) + hh * np.abs(
                    qdn[near] - qd2
                ).max(axis=(-1, -2))
                qn[near], qdn[near] = q2, qd2
        dq = qn - q0
        dq = 2.000001 * np.sqrt(np.einsum("...im,...im->...i", dq, dq).max(-1))  # >= 2 max‖Δq_i‖
        gap_ok = 2.0 * dq < 0.99 * lo  # sure (NaN: not sure)
        lo_new, hi_new = lo - dq, hi + dq
        chk = ~gap_ok
        if chk.any():
            _exact_where(lo, hi, chk & (lo != hi), q0, r)
            gn = min_pair_distance(qn[chk]) - r
            g0 = lo[chk]  # exact; n = 1: no pair at all (inf)
            gap_ok[chk] = ((gn > 0.5 * g0) & (dq[chk] < g0 + gn)) | (g0 == np.inf)
            lo_new[chk] = hi_new[chk] = gn
        return qn, qdn, err, gap_ok, lo_new, hi_new

    def _advance_one(
        self,
        law: ctl.Law,
        a: float,
        L: float,
        q: np.ndarray,
        qd: np.ndarray,
        A: np.ndarray,
        barrier: tuple[float, float],
        tol: float,
        levels: int,
    ):
        """:meth:`_advance_batch` for one env ``q (1, n, m)``, its bookkeeping in scalars."""
        lo = min_pair_distance(q) - barrier[1]
        hi = lo.copy()
        full, pos, lev, n_sub = 1 << levels, 0, 0, 0
        thresholds = list(zip((tol * _LEVEL_THRESHOLDS).tolist(), _LEVEL_DELTAS.tolist()))
        while pos < full:
            hh = L * 2.0**-lev
            qn, qdn, err, gap_ok, lo_n, hi_n = self._try(
                law, a + pos * (L / full), q, qd, hh, A, lo, hi, barrier
            )
            e = float(err[0])
            d = next((dl for th, dl in thresholds if e <= th), 3)  # _level_delta (NaN: 3)
            acc_ok = e <= tol
            if (acc_ok and bool(gap_ok[0])) or lev >= levels:
                unit = 1 << (levels - lev)
                pos += unit
                j, low = max(0, min(-d, lev)), pos & -pos
                while j and low < unit << j:  # grow on the coarser grid only
                    j -= 1
                lev -= j
                n_sub += 1
                q, qd, lo, hi = qn, qdn, lo_n, hi_n
            else:
                lev = min(lev + (1 if acc_ok else d), levels)
        return q, qd, n_sub

    def _advance_batch(
        self,
        law: ctl.Law,
        a: float,
        L: float,
        q: np.ndarray,
        qd: np.ndarray,
        A: np.ndarray,
        barrier: tuple[float, float],
        tol: float,
        levels: int,
    ):
        """Advance ``q``, ``qd (E, n, m)`` over ``[a, a + L]`` with step-size control, each env
        with its own substep ``L / 2**level`` (spec §7; envs are independent: an env's path
        is the one it takes alone). A try (:meth:`_try`) is accepted if its error is at most
        ``tol`` and the gap test passes (or at ``levels`` halvings); then the level moves by
        the predicted factor ``0.9 (tol/err)^{1/5}`` (:func:`_level_delta`: grow ≤ 4×, on the
        coarser grid only), else it shrinks by it (≤ 8×; the gap test alone halves). Each
        round gathers the envs on one level: a loop over levels, not envs. With a graph whose
        weights vary in time the envs share one step size (the stage times). Returns
        ``(q, qd, substeps per env)``."""
        E = q.shape[0]
        q, qd = q.copy(), qd.copy()
        full = 1 << levels  # positions in units of L / 2**levels (exact dyadic times)
        pos = np.zeros(E, dtype=np.int64)
        lev = np.zeros(E, dtype=np.int64)
        n_sub = np.zeros(E, dtype=np.int64)
        lo = min_pair_distance(q) - barrier[1]  # bounds on each env's smallest gap, exact here
        hi = lo.copy()
        sync = self._time_varying
        while True:
            active = pos < full
            if not active.any():
                return q, qd, n_sub
            if sync:
                lev[active] = lev[active].max()
            for lv in np.unique(lev[active]).tolist():
                sel = (pos < full) & (lev == lv)
                whole = bool(sel.all())
                if whole:
                    q0, qd0, lo0, hi0, p0 = q, qd, lo, hi, pos
                else:
                    idx = np.flatnonzero(sel)
                    if idx.size == 0:
                        continue
                    q0, qd0, lo0, hi0, p0 = q[idx], qd[idx], lo[idx], hi[idx], pos[idx]
                tt = a + float(p0[0]) * (L / full)  # used by time-varying graphs
                qn, qdn, err, gap_ok, lo_n, hi_n = self._try(
                    law, tt, q0, qd0, L * 2.0**-lv, A, lo0, hi0, barrier
                )
                d = _level_delta(err, tol)
                acc_ok = err <= tol
                ok = acc_ok & gap_ok
                if lv >= levels:
                    ok[:] = True
                if sync:  # one shared step: accepted only if every env accepts it
                    ok[:] = ok.all()
                unit = 1 << (levels - lv)
                pn = p0 + unit
                low = pn & -pn  # grow on the coarser grid only: by 2**j where 2**j·unit | pn
                j = np.minimum(
                    np.minimum(np.maximum(-d, 0), lv),
                    np.add(low >= 2 * unit, low >= 4 * unit, dtype=np.int64),
                )
                lv_new = np.where(ok, lv - j, np.minimum(np.where(acc_ok, lv + 1, lv + d), levels))
                p_new = np.where(ok, pn, p0)
                lo_new, hi_new = np.where(ok, lo_n, lo0), np.where(ok, hi_n, hi0)
                if whole:
                    lev, pos, lo, hi = lv_new, p_new, lo_new, hi_new
                    n_sub += ok
                    if ok.all():
                        q, qd = qn, qdn
                    else:
                        q[ok], qd[ok] = qn[ok], qdn[ok]
                else:
                    lev[idx], pos[idx], lo[idx], hi[idx] = lv_new, p_new, lo_new, hi_new
                    n_sub[idx] += ok
                    q[idx[ok]], qd[idx[ok]] = qn[ok], qdn[ok]

    def step_hold(
        self, tau: np.ndarray, q: np.ndarray, qd: np.ndarray, h: float, substeps: int = 1
    ):
        """Advance by ``h`` with ``τ`` held (zero-order hold), ``substeps`` RK4 steps."""
        hh = h / substeps
        for _ in range(substeps):
            q, qd = self.rk4_hold(q, qd, tau, hh)
        return q, qd


def _exact_where(lo: np.ndarray, hi: np.ndarray, mask: np.ndarray, q: np.ndarray, r: float) -> None:
    """Set ``lo``/``hi`` to the exact smallest gap ``min ‖q_i − q_j‖ − r`` where ``mask``."""
    if mask.any():
        lo[mask] = hi[mask] = min_pair_distance(q[mask]) - r


# err <= tol·c⁵ for these c: the level change (−2, −1: grow 4×, 2×; 0 keep; 1, 2, 3 shrink)
_LEVEL_THRESHOLDS = np.array([0.9 / 4, 0.9 / 2, 1.0, 0.9 * 2, 0.9 * 4]) ** 5
_LEVEL_DELTAS = np.array([-2, -1, 0, 1, 2, 3], dtype=np.int64)


def _level_delta(err: np.ndarray, tol: float) -> np.ndarray:
    """Halvings to apply after a try with error ``err`` (RK4: ``err ∝ h⁵``): grow 4× or 2×
    where that step would still give ``0.9⁵ tol``, keep while ``err ≤ tol``, else shrink by the
    least ``2^Δ`` (``Δ ≤ 3``) with ``2^−Δ ≤ 0.9 (tol/err)^{1/5}`` (NaN or inf: 3)."""
    return _LEVEL_DELTAS[np.searchsorted(tol * _LEVEL_THRESHOLDS, err)]


# ------------------------------------------------------------------------------- simulate


@dataclass
class Rollout:
    """A simulated trajectory: ``t (T,)``, ``q``/``qd``/``tau (T, n, m)``, ``A (T, n, n)``."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    A: np.ndarray
    law: Any
    scenario: Any
    dt: float
    control_dt: float | None
    method: str
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def q_final(self) -> np.ndarray:
        return self.q[-1]


def _multiple(name: str, value: float, step_name: str, step: float) -> int:
    """``value / step`` as a whole number ``>= 1`` (within a relative 1e-9, so ``3.0 / 0.1``
    passes); otherwise a ``ValueError`` naming both: ``simulate`` never silently stops short of
    ``t_final`` (``t_final=1.0, dt=0.4``) or runs no step at all (``t_final=0.1, dt=1.0``)."""
    ratio = value / step
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        lo = max(1, int(np.floor(ratio + 1e-9))) * step
        raise ValueError(
            f"{name}={value:g} must be a whole multiple (>= 1) of {step_name}={step:g}: it is "
            f"{ratio:.6g} steps; use {name}={lo:g} or {lo + step:g}, or a {step_name} that "
            f"divides {name}"
        )
    return k


def simulate(
    scenario: Any,
    law: ctl.Law | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    control_dt: float | None = None,
    method: str = "rk4",
    record_dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    progress: bool = False,
) -> Rollout:
    """Simulate ``scenario`` under ``law`` (default: the scenario's).

    ``method="rk4"``: fixed step ``dt``; the law is evaluated at every RK4 stage (continuous
    feedback, the paper's setting) unless ``control_dt`` is given, then it is sampled every
    ``control_dt`` and held (``control_dt`` must be a multiple of ``dt``). Collision-avoiding
    laws get step-size control in continuous mode. ``method="solve_ivp"``: scipy DOP853 at
    ``rtol``/``atol`` (reference). Records every ``record_dt`` (default ``max(dt, control_dt)``);
    ``t_final`` and ``record_dt`` must be whole multiples of the step (``control_dt`` if given,
    else ``dt``), within a relative 1e-9: anything else is a ``ValueError`` naming both;
    row k of ``tau`` is the law at the recorded state ``x(t_k)``: with ``control_dt``, the torque
    held on ``[t_k, t_k + control_dt)``.
    """
    law = _checked_law(scenario, law)
    t_final = positive("t_final", scenario.t_final if t_final is None else t_final)
    dt = positive("dt", scenario.dt if dt is None else dt)
    choice("method", method, ("rk4", "solve_ivp"))
    hold = control_dt is not None
    if hold:
        control_dt = positive("control_dt", control_dt)
        ratio = control_dt / dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"control_dt={control_dt} must be a positive multiple of dt={dt}")
    scenario.validate_for(law)
    period = control_dt if hold else dt
    pname = "control_dt" if hold else "dt"
    record_dt = period if record_dt is None else positive("record_dt", record_dt)
    rec_every = _multiple("record_dt", record_dt, pname, period)
    n_steps = _multiple("t_final", t_final, pname, period)
    core = scenario.core()
    q = scenario.q0[None].astype(np.float64).copy()
    qd = scenario.qd0[None].astype(np.float64).copy()
    if method == "solve_ivp":
        advance = _IvpStepper(core, law, hold, rtol, atol)
    else:
        advance = _Rk4Stepper(core, law, hold, period, int(round(period / dt)))

    def sample(t, q, qd):
        # sample-and-hold: the torque held on [t, t + control_dt), with that interval's graph
        # (graph switches land on control boundaries)
        return core.tau(law, t, q, qd, core.adjacency(t + 0.5 * period))

    record = _Recorder(core)
    bar = _progress(n_steps, progress, getattr(scenario, "name", "simulate"))
    t = 0.0
    tau = sample(t, q, qd) if hold else core.tau(law, t, q, qd)
    record(t, q, qd, tau)
    for step in range(n_steps):
        t1 = (step + 1) * period
        q, qd = advance(t, t1, q, qd, tau)  # with hold, tau is the sample taken at t
        t = t1
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(qd)):
            raise FloatingPointError(
                f"state became non-finite at t={t:.4g}: reduce dt (={dt}) or control_dt "
                f"(={control_dt}); docs/spec.md §7: sample-and-hold of control1 on the arm "
                "needs k·dt·37 < 2"
            )
        if hold:  # the next sample: row k holds the torque applied on [t_k, t_k + control_dt)
            tau = sample(t, q, qd)
        if (step + 1) % rec_every == 0:
            if not hold:  # continuous feedback: the law at x(t_k) with the graph at t_k
                tau = core.tau(law, t, q, qd)
            record(t, q, qd, tau)
        bar.update(1)
    bar.close()
    return record.rollout(
        law=law, scenario=scenario, dt=dt, control_dt=control_dt, method=method,
        info={"substeps": advance.substeps},
    )  # fmt: skip


def _checked_law(scenario: Any, law: ctl.Law | None) -> ctl.Law:
    if not hasattr(scenario, "core") or not hasattr(scenario, "validate_for"):
        raise ValueError(f"scenario must be a setagg_env.Scenario, got {scenario!r}")
    law = scenario.law if law is None else law
    if law is None:
        raise ValueError("law is None and the scenario has no default law: pass law=")
    if not isinstance(law, ctl.Law):
        raise ValueError(
            "law must be a setagg_env.model.control.Law (SetAggregation, ModelBased, CollisionAvoiding), "
            f"got {law!r}"
        )
    return law


class _Recorder:
    """The rows of a :class:`Rollout`, shared by both integrators of :func:`simulate`."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.ts: list[float] = []
        self.qs: list[np.ndarray] = []
        self.qds: list[np.ndarray] = []
        self.taus: list[np.ndarray] = []
        self.As: list[np.ndarray] = []

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        n = self.core.n
        self.ts.append(t)
        self.qs.append(q[0].copy())
        self.qds.append(qd[0].copy())
        self.taus.append(tau[0].copy())
        self.As.append(np.broadcast_to(self.core.adjacency(t), (n, n)).copy())

    def rollout(self, **fields: Any) -> Rollout:
        return Rollout(
            t=np.asarray(self.ts), q=np.asarray(self.qs), qd=np.asarray(self.qds),
            tau=np.asarray(self.taus), A=np.asarray(self.As), **fields,
        )  # fmt: skip


class _Rk4Stepper:
    """:func:`simulate`'s fixed-step RK4 over one period: the held torque in ``substeps`` steps,
    or the law at every stage with the step-size control of collision-avoiding laws."""

    def __init__(self, core: Core, law: ctl.Law, hold: bool, period: float, substeps: int):
        self.core, self.law, self.hold = core, law, hold
        self.period, self.n_sub = period, substeps
        self.barrier = (law.R, law.r) if law.avoids_collisions else None
        self.substeps = 0  # substeps taken by the step-size control (continuous feedback)

    def __call__(self, t, t1, q, qd, tau):
        if self.hold:
            return self.core.step_hold(tau, q, qd, self.period, self.n_sub)
        q, qd, ns = self.core.step_law(self.law, t, q, qd, self.period, self.barrier)
        self.substeps += ns
        return q, qd


class _IvpStepper:
    """:func:`simulate`'s reference: scipy's DOP853 over one period, split at graph switches."""

    def __init__(self, core: Core, law: ctl.Law, hold: bool, rtol: float, atol: float):
        self.core, self.law, self.hold, self.rtol, self.atol = core, law, hold, rtol, atol
        self.substeps = 0

    def _unpack(self, y):
        n, m = self.core.n, self.core.m
        return y[: n * m].reshape(1, n, m), y[n * m :].reshape(1, n, m)

    def _rhs(self, tt, y, A, tau_h):
        core, law = self.core, self.law
        x, v = self._unpack(y)
        if tau_h is None:
            a = core.adjacency(tt) if core._time_varying else A
            tau_h = law(x, v, core.offset(x), a, core.model)
        return np.concatenate([v.ravel(), core.model.accel(x, v, tau_h).ravel()])

    def __call__(self, t, t1, q, qd, tau):
        from scipy.integrate import solve_ivp

        y = np.concatenate([q.ravel(), qd.ravel()])
        tau_h = tau if self.hold else None
        for a, b in self.core.segments(t, t1):
            A = self.core.adjacency(0.5 * (a + b))
            fun = lambda tt, yy, A=A: self._rhs(tt, yy, A, tau_h)  # noqa: E731
            sol = solve_ivp(fun, (a, b), y, method="DOP853", rtol=self.rtol, atol=self.atol)
            if not sol.success:
                raise RuntimeError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
            y = sol.y[:, -1]
        return self._unpack(y)


class _NoBar:
    def update(self, k: int = 1) -> None: ...

    def close(self) -> None: ...


def _progress(total: int, enabled: bool, desc: str):
    if not enabled:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False, mininterval=0.5)


__all__ = ["Core", "Rollout", "simulate"]
