"""Lemma B (braking) on the continuum for the two-link arm: a computer-assisted proof.

docs/safety.md §3 states the lemma: from a state ``(q, v)``, ``‖v‖ ≤ v_max``, the braking backup
``τ_b = M(q)α_b + C(q, v)v``, ``α_b = −min(A_brake, ‖v‖/dt)·v/‖v‖``, held for one period and
integrated by the env's ``K`` RK4 substeps (``simulation.sim.rk4``), gives

- (i)   ``max_k ‖p_k − q‖ ≤ min(ρ(‖v‖), δ)``,
- (ii)  ``‖p_K − q‖ + ρ(‖v_K‖) ≤ ρ(‖v‖)``,
- (iii) ``‖v_K‖ ≤ v_max``,

and the torque clip of the backup never binds. This module proves it on every cell of a cover of
the state space by interval arithmetic with outward rounding (:class:`Iv`), in the normalized
variables of docs/safety.md §3 (``v = s·u``; displacement and velocity divided by ``s``), where
the RK4 stages split exactly into ideal straight-line braking (exact under RK4: the ideal
acceleration is constant) plus a deviation ``D`` that the intervals enclose. ``certify(spec)``
bisects cells until every enclosure is positive; ``python -m setagg_env.envs.braking`` prints the
constants and the certified margins of both configs of docs/safety.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model import dynamics as dy
from ..simulation import sim
from . import safety

# ----------------------------------------------------------------------------- interval arithmetic
_TWO_PI = 2.0 * np.pi
# numpy's float64 sin/cos (libm or SIMD) are within a few ulp (≤ 1e-15 on [-1, 1]); widen their
# values by 1e-13 (hundreds of ulp: costs nothing against the margins).
_TRIG_EPS = 1e-13


def _dn(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


class Iv:
    """A batch of closed intervals ``[lo, hi]`` (numpy arrays). Every operation rounds outward
    by one ulp (each IEEE operation is within half an ulp), so the result encloses the exact
    real result for every point of the operands: the inclusion property that the proof needs."""

    __slots__ = ("hi", "lo")

    def __init__(self, lo: Any, hi: Any = None) -> None:
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = self.lo if hi is None else np.asarray(hi, dtype=np.float64)

    @staticmethod
    def _of(x: Any) -> Iv:
        return x if isinstance(x, Iv) else Iv(x)

    def __add__(self, o: Any) -> Iv:
        o = Iv._of(o)
        return Iv(_dn(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __neg__(self) -> Iv:
        return Iv(-self.hi, -self.lo)

    def __sub__(self, o: Any) -> Iv:
        o = Iv._of(o)
        return Iv(_dn(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, o: Any) -> Iv:
        return Iv._of(o) - self

    def __mul__(self, o: Any) -> Iv:
        if not isinstance(o, Iv):  # an exact float
            a, b = self.lo * o, self.hi * o
            return Iv(_dn(np.minimum(a, b)), _up(np.maximum(a, b)))
        p1, p2, p3, p4 = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
        lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
        hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
        return Iv(_dn(lo), _up(hi))

    __rmul__ = __mul__

    def inv(self) -> Iv:
        """``1/x``; the interval must not contain 0 (``ValueError`` otherwise)."""
        if not np.all((self.lo > 0) | (self.hi < 0)):
            raise ValueError("interval division by an interval containing 0")
        return Iv(_dn(1.0 / self.hi), _up(1.0 / self.lo))

    def __truediv__(self, o: Any) -> Iv:
        return self * Iv._of(o).inv()

    def sqr(self) -> Iv:
        a, b = self.lo * self.lo, self.hi * self.hi
        lo = np.where((self.lo > 0) | (self.hi < 0), np.minimum(a, b), 0.0)
        return Iv(_dn(lo), _up(np.maximum(a, b)))

    def sqrt(self) -> Iv:
        return Iv(np.maximum(_dn(np.sqrt(np.maximum(self.lo, 0.0))), 0.0), _up(np.sqrt(self.hi)))

    def _trig(self, fn: Any, peak: float) -> Iv:
        """``fn`` (sin or cos) over the interval: endpoint values, ``±1`` where a peak
        (``peak + 2kπ``) or trough (``peak + π + 2kπ``) may lie inside (tested on a widened
        interval, so round-off in the test only ever widens the result)."""
        a, b = self.lo, self.hi
        fa, fb = fn(a), fn(b)
        lo, hi = np.minimum(fa, fb), np.maximum(fa, fb)
        wa, wb = a - 1e-9 * (1 + np.abs(a)), b + 1e-9 * (1 + np.abs(b))
        top = np.ceil((wa - peak) / _TWO_PI) * _TWO_PI + peak <= wb
        bot = np.ceil((wa - peak - np.pi) / _TWO_PI) * _TWO_PI + peak + np.pi <= wb
        full = (b - a) >= 1.0  # wide intervals: [-1, 1] (cells are far narrower)
        hi = np.where(top | full, 1.0, _up(hi + _TRIG_EPS))
        lo = np.where(bot | full, -1.0, _dn(lo - _TRIG_EPS))
        return Iv(np.maximum(lo, -1.0), np.minimum(hi, 1.0))

    def sin(self) -> Iv:
        return self._trig(np.sin, 0.5 * np.pi)

    def cos(self) -> Iv:
        return self._trig(np.cos, 0.0)

    def mag(self) -> np.ndarray:
        """An upper bound of ``|x|`` over the interval."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def min(self, o: Any) -> Iv:
        """``min(x, y)`` elementwise (monotone: ends taken separately)."""
        o = Iv._of(o)
        return Iv(np.minimum(self.lo, o.lo), np.minimum(self.hi, o.hi))


def _norm(ux: Iv, uy: Iv, a: Iv, ex: Iv, ey: Iv) -> Iv:
    """``‖u·a + e‖`` for a unit vector ``u`` = ``√((a + u·e)² + (u⊥·e)²)``: the ideal part ``a``
    along ``u`` and the deviation ``e`` split into its components along and across ``u``."""
    par = a + (ux * ex + uy * ey)
    perp = ux * ey - uy * ex
    return (par.sqr() + perp.sqr()).sqrt()


# ------------------------------------------------------------------------------------ the spec
@dataclass(frozen=True)
class BrakeSpec:
    """The constants Lemma B depends on (docs/safety.md §1): θ of one arm, the period ``dt``
    with ``K`` RK4 substeps, ``A`` (of ρ), ``A_brake`` (of the backup), ``v_max``, the reach
    ``δ`` and ``τ_max``."""

    theta: tuple[float, float, float]
    dt: float
    K: int
    A: float
    A_brake: float
    v_max: float
    delta: float
    tau_max: float

    @property
    def h(self) -> float:
        """The substep as the env computes it (``dt / K`` in floating point)."""
        return self.dt / self.K

    def rho(self, v: Any) -> Any:
        """``ρ(v) = v²/(2A) + v·dt``."""
        return v * v / (2.0 * self.A) + v * self.dt


def spec_of(filt: safety.SafetyFilter, agent: int = 0) -> BrakeSpec:
    """The :class:`BrakeSpec` of a two-link-arm :class:`~setagg_env.envs.safety.SafetyFilter`
    (agent ``agent``'s θ row where θ is per agent)."""
    if not isinstance(filt.model, dy.TwoLinkArm):
        raise ValueError("the braking proof covers the two-link arm only")
    th = np.atleast_2d(filt.model.theta)[agent]
    return BrakeSpec(
        theta=(float(th[0]), float(th[1]), float(th[2])), dt=filt.dt, K=filt.substeps,
        A=filt.A, A_brake=filt.A_brake, v_max=filt.p.v_max, delta=filt.reach,
        tau_max=filt.tau_max,
    )  # fmt: skip


def make_spec(
    tau_max: float, dt: float, substeps: int, R: float = 2.0, r: float = 0.2, **option: Any
) -> BrakeSpec:
    """The spec of the filter the env builds for the paper's arm (``option``: safety_filter keys)."""
    f = safety.make_safety_filter(
        option or True, model=dy.TwoLinkArm(), tau_max=tau_max, dt=dt, substeps=substeps, R=R, r=r
    )
    assert f is not None
    return spec_of(f)


CONFIGS: dict[str, dict[str, Any]] = {
    "defaults": {"tau_max": 20.0, "dt": 0.05, "substeps": 5},
    "training": {"tau_max": 50.0, "dt": 0.02, "substeps": 2},
}


# ------------------------------------------------------------------------- the cell enclosure
def _deviation(
    th: tuple[float, float, float],
    y0: Iv,
    s: Iv,
    g: Iv,
    u: tuple[Iv, Iv],
    qu: tuple[Iv, Iv],
    ey: Iv,
    xi: Iv,
    lam: Iv,
    ew: tuple[Iv, Iv],
) -> tuple[Iv, Iv]:
    """The normalized stage acceleration minus the ideal ``−g·u`` (docs/safety.md §3):
    ``D = M(y)⁻¹·θ2·[−g(cos y0 − cos y)·B u + s·((sin y0 − sin y)Q(u) + sin y (Q(u) − Q(W)))]``
    at the stage point ``Y = u ξ + e`` (only its ``y`` component enters), ``W = u λ + e_w``,
    ``y = y0 + s·Y_y``, ``B = [[2, 1], [1, 0]]``, ``Q(w) = (−(2w_x w_y + w_y²), w_x²)``."""
    t1, t2, t3 = th
    ux, uy = u
    d = s * (uy * xi + ey)  # y − y0
    half = d * 0.5
    sh = half.sin()
    mid = y0 + half
    dcos = 2.0 * (mid.sin() * sh)  # cos y0 − cos y
    dsin = -2.0 * (mid.cos() * sh)  # sin y0 − sin y
    y = y0 + d
    cy, sy = y.cos(), y.sin()
    ex, ey_ = ew
    oml = 1.0 - lam.sqr()  # Q(u) − Q(λu + e) = (1 − λ²)Q(u) − λ L(u, e) − Q(e)
    l1 = -2.0 * (ux * ey_ + uy * ex + uy * ey_)
    l2 = 2.0 * (ux * ex)
    dq1 = oml * qu[0] - lam * l1 + (2.0 * (ex * ey_) + ey_.sqr())
    dq2 = oml * qu[1] - lam * l2 - ex.sqr()
    gd = g * dcos
    r1 = t2 * (s * (dsin * qu[0] + sy * dq1) - gd * (2.0 * ux + uy))
    r2 = t2 * (s * (dsin * qu[1] + sy * dq2) - gd * ux)
    det = Iv(t1) * t3 - Iv(t3) * t3 - (Iv(t2) * t2) * cy.sqr()
    m12 = t3 + t2 * cy
    m11 = t1 + (2.0 * t2) * cy
    return (t3 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def enclose(spec: BrakeSpec, y0: Iv, s: Iv, phi: Iv) -> dict[str, np.ndarray]:
    """Lower bounds of Lemma B's slacks over each cell ``q_y ∈ y0``, ``‖v‖ ∈ s``, direction
    ``∈ phi`` (arrays of one shape; ``s ≥ 0``, ``s ⊂ [0, v_max]``), docs/safety.md §3:

    - ``"reach"``: ``min_k (ρ(s) − ‖p_k − q‖)/ρ(s)`` (i, relative);
    - ``"end"``: ``(ρ(s) − ‖p_K − q‖ − ρ(‖v_K‖))/ρ(s)`` (ii, relative);
    - ``"delta"``: ``δ − max_k ‖p_k − q‖`` (i, rad);
    - ``"speed"``: ``v_max − ‖v_K‖`` (iii, rad/s);
    - ``"clip"``: ``τ_max − max_j |τ_b,j|`` (N·m; ``≥ 0``: the clip is the identity).

    The RK4 of the env (``sim.rk4``) in the variables ``X = (p − q)/s``, ``W = v/s``: every stage
    is ``u·(ideal scalar) + deviation``; the ideal scalars are exact (constant acceleration
    ``−g u``, ``g = min(A_brake/s, 1/dt)``), the deviations are enclosed by :func:`_deviation`.
    """
    th = spec.theta
    h = Iv(spec.h)
    hh = h * 0.5
    g = _ratio(spec, s).min(Iv(1.0) / Iv(spec.dt))  # min(A_brake/s, 1/dt) = |α_b|/s
    u = (phi.cos(), phi.sin())
    c2, s2 = (phi * 2.0).cos(), (phi * 2.0).sin()
    qu = (-(s2 + (1.0 - c2) * 0.5), (1.0 + c2) * 0.5)  # Q(u)
    zero = Iv(np.zeros_like(s.lo))
    exx, exy, evx, evy = zero, zero, zero, zero
    far = np.zeros_like(s.lo)  # upper bound of max_k ‖X_k‖
    for n in range(spec.K):
        t = h * float(n)
        tt = t.sqr() * 0.5
        stages = (  # (ξ, λ) of each stage as (P, Qc): value P − g·Qc
            ((t, tt), (Iv(1.0), t)),
            ((t + hh, tt + hh * t), (Iv(1.0), t + hh)),
            ((t + hh, tt + hh * t + hh.sqr()), (Iv(1.0), t + hh)),
            ((t + h, tt + h * t + h * hh), (Iv(1.0), t + h)),
        )
        D: list[tuple[Iv, Iv]] = []
        for k, ((px, qx), (pl, ql)) in enumerate(stages):
            xi, lam = px - g * qx, pl - g * ql
            if k == 0:
                e_y, e_w = exy, (evx, evy)
            elif k == 1:
                e_y, e_w = exy + hh * evy, (evx + hh * D[0][0], evy + hh * D[0][1])
            elif k == 2:
                e_y = exy + hh * (evy + hh * D[0][1])
                e_w = (evx + hh * D[1][0], evy + hh * D[1][1])
            else:
                e_y = exy + h * (evy + hh * D[1][1])
                e_w = (evx + h * D[2][0], evy + h * D[2][1])
            D.append(_deviation(th, y0, s, g, u, qu, e_y, xi, lam, e_w))
        h26, h6 = h.sqr() / 6.0, h / 6.0
        exx = exx + h * evx + h26 * (D[0][0] + D[1][0] + D[2][0])
        exy = exy + h * evy + h26 * (D[0][1] + D[1][1] + D[2][1])
        evx = evx + h6 * (D[0][0] + 2.0 * (D[1][0] + D[2][0]) + D[3][0])
        evy = evy + h6 * (D[0][1] + 2.0 * (D[1][1] + D[2][1]) + D[3][1])
        t1_ = h * float(n + 1)
        xin = t1_ - g * (t1_.sqr() * 0.5)
        far = np.maximum(far, _norm(u[0], u[1], xin, exx, exy).hi)
    tK = h * float(spec.K)
    w = _norm(u[0], u[1], 1.0 - g * tK, evx, evy)  # ‖v_K‖/s
    xk = _norm(u[0], u[1], tK - g * (tK.sqr() * 0.5), exx, exy)  # ‖p_K − q‖/s
    inv2a = Iv(0.5) / Iv(spec.A)
    rho_s = s * inv2a + spec.dt  # ρ(s)/s
    reach = rho_s - Iv(far)
    end = (s * (1.0 - w.sqr())) * inv2a + spec.dt * (1.0 - w) - xk
    # the backup torque over the cell: τ_b = s·(M(y0)(−g u) + s θ2 sin y0 Q(u)), so
    # |τ_b,j| ≤ s·(g‖M_j(y0)‖ + s|θ2 sin y0 Q_j(u)|) (Cauchy–Schwarz, ‖u‖ = 1)
    t1, t2, t3 = th
    c0, s0 = y0.cos(), y0.sin()
    m1 = ((t1 + (2.0 * t2) * c0).sqr() + (t3 + t2 * c0).sqr()).sqrt()
    m2 = ((t3 + t2 * c0).sqr() + Iv(t3) * t3).sqrt()
    tau1 = s * (g * m1 + s * Iv((t2 * (s0 * qu[0])).mag()))
    tau2 = s * (g * m2 + s * Iv((t2 * (s0 * qu[1])).mag()))
    return {
        "reach": _rel(reach, rho_s),
        "end": _rel(end, rho_s),
        "delta": _dn(spec.delta - _up(s.hi * far)),
        "speed": (spec.v_max - s * w).lo,
        "clip": _dn(spec.tau_max - np.maximum(tau1.mag(), tau2.mag())),
    }


def _ratio(spec: BrakeSpec, s: Iv) -> Iv:
    """``A_brake/s`` where ``s`` may touch 0 (upper end ``+inf`` there)."""
    with np.errstate(divide="ignore"):
        lo = _dn(spec.A_brake / s.hi)
        hi = np.where(s.lo > 0, _up(spec.A_brake / np.where(s.lo > 0, s.lo, 1.0)), np.inf)
    return Iv(lo, hi)


def _rel(x: Iv, den: Iv) -> np.ndarray:
    """A lower bound of ``x/den`` for ``den > 0``."""
    return np.where(x.lo >= 0, _dn(x.lo / den.hi), _dn(x.lo / den.lo))


# ------------------------------------------------------------------------------ certification
KEYS = ("reach", "end", "delta", "speed", "clip")


@dataclass
class Certificate:
    """The result of :func:`certify`: the cells that cover ``q_y ∈ [0, π]`` (the rest by the
    symmetry ``(q, v) → (−q, −v)``), ``‖v‖ ∈ [0, v_max]``, every direction."""

    spec: BrakeSpec
    proven: bool  # every cell's enclosure is ≥ target
    margins: dict[str, float]  # smallest lower bound per slack over the certified cells
    cells: int  # cells in the final cover
    evaluated: int  # cells evaluated (with the refined ones)
    failed: np.ndarray  # (f, 3, 2) cells left unproven (lo, hi of q_y, speed, direction)
    seconds: float
    worst: dict[str, np.ndarray] = field(default_factory=dict)  # per slack: its worst cell


def initial_cells(spec: BrakeSpec, n: tuple[int, int, int] = (16, 8, 32)) -> np.ndarray:
    """``(N, 3, 2)`` boxes: ``q_y ∈ [0, π]``, ``s ∈ [0, v_max]`` (``A_brake·dt``, where the
    backup switches from stopping within the period to braking at ``A_brake``, is a node when it
    is below ``v_max``), direction ``∈ [0, 2π]``; ``n`` pieces each."""
    ys = np.linspace(0.0, np.pi, n[0] + 1)
    ys[-1] = _up(np.pi)  # the float π is below π: cover up to the next float
    sw = spec.A_brake * spec.dt
    if sw < spec.v_max:
        k = max(1, round(n[1] * sw / spec.v_max))
        ss = np.concatenate(
            [np.linspace(0.0, sw, k + 1), np.linspace(sw, spec.v_max, max(1, n[1] - k) + 1)[1:]]
        )
    else:
        ss = np.linspace(0.0, spec.v_max, n[1] + 1)
    ps = np.linspace(0.0, _TWO_PI, n[2] + 1)
    ps[-1] = _up(_TWO_PI)
    ss[-1] = spec.v_max
    box = [np.stack([e[:-1], e[1:]], -1) for e in (ys, ss, ps)]
    Y, S, P = np.meshgrid(np.arange(n[0]), np.arange(len(ss) - 1), np.arange(n[2]), indexing="ij")
    return np.stack([box[0][Y.ravel()], box[1][S.ravel()], box[2][P.ravel()]], 1)


def bounds(spec: BrakeSpec, cells: np.ndarray, chunk: int = 20000) -> dict[str, np.ndarray]:
    """:func:`enclose` over ``(N, 3, 2)`` boxes, in chunks."""
    out: dict[str, list[np.ndarray]] = {k: [] for k in KEYS}
    for i in range(0, len(cells), chunk):
        c = cells[i : i + chunk]
        r = enclose(spec, Iv(c[:, 0, 0], c[:, 0, 1]), Iv(c[:, 1, 0], c[:, 1, 1]),
                    Iv(c[:, 2, 0], c[:, 2, 1]))  # fmt: skip
        for k in KEYS:
            out[k].append(r[k])
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def _split(cells: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Bisect every box along its widest side in units of ``scale`` (per dimension)."""
    w = (cells[:, :, 1] - cells[:, :, 0]) / scale
    dim = w.argmax(1)
    i = np.arange(len(cells))
    mid = 0.5 * (cells[i, dim, 0] + cells[i, dim, 1])
    a, b = cells.copy(), cells.copy()
    a[i, dim, 1] = mid
    b[i, dim, 0] = mid
    return np.concatenate([a, b])


def certify(
    spec: BrakeSpec,
    n: tuple[int, int, int] = (16, 8, 32),
    target: dict[str, float] | None = None,
    max_rounds: int = 16,
    max_cells: int = 2_000_000,
    scale: tuple[float, float, float] = (1.0, 1.0, 2.0),
) -> Certificate:
    """Prove Lemma B for ``spec``: enclose every cell, bisect the cells whose enclosure of some
    slack of :data:`KEYS` is below its ``target`` (default 0: the lemma itself; a larger target
    proves the lemma with that margin), until none is left (``proven``) or
    ``max_rounds``/``max_cells`` run out (``proven=False``, with the cells that failed). The
    cover is of ``q_y ∈ [0, π]``: the arm's RK4 map is odd under ``(q, v, τ) → (−q, −v, −τ)``
    and the backup is odd in ``(q, v)``, so ``[−π, 0]`` follows (and ``q_y`` is 2π-periodic)."""
    t0 = time.perf_counter()
    cells = initial_cells(spec, n)
    sc = np.asarray(scale, dtype=np.float64)
    tgt = {k: 0.0 for k in KEYS} | (target or {})
    margins = {k: np.inf for k in KEYS}
    worst: dict[str, np.ndarray] = {}
    evaluated, final = 0, 0
    failed = np.zeros((0, 3, 2))
    for rnd in range(max_rounds + 1):
        b = bounds(spec, cells)
        evaluated += len(cells)
        ok = np.ones(len(cells), dtype=bool)
        for k in KEYS:
            ok &= b[k] >= tgt[k]
        for k in KEYS:
            if ok.any():
                j = np.flatnonzero(ok)[np.argmin(b[k][ok])]
                if b[k][j] < margins[k]:
                    margins[k], worst[k] = float(b[k][j]), cells[j]
        final += int(ok.sum())
        cells = cells[~ok]
        if len(cells) == 0:
            break
        if rnd == max_rounds or 2 * len(cells) + evaluated > max_cells:
            failed = cells
            break
        cells = _split(cells, sc)
    return Certificate(
        spec=spec, proven=len(failed) == 0 and len(cells) == 0, margins=margins,
        cells=final, evaluated=evaluated, failed=failed,
        seconds=time.perf_counter() - t0, worst=worst,
    )  # fmt: skip


# ------------------------------------------------------------------------------ the reference
def ideal_slack(spec: BrakeSpec, v: Any) -> Any:
    """Lemma B (ii)'s slack for ideal straight-line braking at ``a = min(A_brake, v/dt)``
    (docs/safety.md §3): ``v·dt·(a/A − 1) + a·dt²·(3 − a/A)/2`` while ``v > A_brake·dt``,
    ``v²/(2A) + v·dt/2`` once it stops within the period."""
    v = np.asarray(v, dtype=np.float64)
    A, a, dt = spec.A, spec.A_brake, spec.dt
    return np.where(
        v > a * dt,
        v * dt * (a / A - 1) + a * dt * dt * (3 - a / A) / 2,
        v * v / (2 * A) + v * dt / 2,
    )


def point_slack(spec: BrakeSpec, qy: Any, v: np.ndarray) -> dict[str, np.ndarray]:
    """The slacks of :func:`enclose` at points (floating point, the numpy RK4 of the env,
    ``sim.rk4``): ``qy`` ``(N,)``, ``v`` ``(N, 2)``. For spot checks and counterexamples."""
    qy = np.asarray(qy, dtype=np.float64)
    model = dy.TwoLinkArm(spec.theta)
    q = np.stack([np.zeros_like(qy), qy], -1)
    v = np.asarray(v, dtype=np.float64)
    sp = np.linalg.norm(v, axis=-1, keepdims=True)
    a = np.minimum(spec.A_brake, sp / spec.dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.where(sp > 0, -a * v / np.where(sp > 0, sp, 1.0), 0.0)
    tau = model.Mv(q, alpha) + model.Cqd(q, v)
    clip = spec.tau_max - np.abs(tau).max(-1)
    tau = np.clip(tau, -spec.tau_max, spec.tau_max)
    x, w = q, v
    far = np.zeros(len(qy))
    for _ in range(spec.K):
        x, w = sim.rk4(lambda _t, y, z: model.accel(y, z, tau), 0.0, x, w, spec.h)
        far = np.maximum(far, np.linalg.norm(x - q, axis=-1))
    s = sp[:, 0]
    end_v = np.linalg.norm(w, axis=-1)
    rho = spec.rho(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        reach = (rho - far) / rho
        end = (rho - np.linalg.norm(x - q, axis=-1) - spec.rho(end_v)) / rho
    return {
        "reach": reach, "end": end, "delta": spec.delta - far, "speed": spec.v_max - end_v,
        "clip": clip,
    }  # fmt: skip


def constants(spec: BrakeSpec) -> dict[str, float]:
    """The model's bounds from θ (docs/safety.md §3; for the text, the proof does not use them):
    ``det M = θ1θ3 − θ3² − θ2² cos² q_y``, the extreme eigenvalues of ``M(q_y)`` (on a grid of
    ``cos q_y``), ``‖∂M/∂q_y‖ ≤ |θ2|·‖[[2, 1], [1, 0]]‖ = |θ2|(1 + √2)``, the Coriolis bounds
    ``|(Cq̇)_1| ≤ |θ2|φ‖q̇‖²``, ``|(Cq̇)_2| ≤ |θ2|‖q̇‖²`` at ``v_max``, the clip margin of
    docs/safety.md §1 (``τ_max − max_j(max‖M_j‖·A_brake + Coriolis_j)``), the ideal slack of (ii)
    at ``v_max`` (relative), the slack in deceleration ``A_brake − A`` that a perturbation bound
    must beat, and the crude bound ``‖M⁻¹‖·‖∂M/∂q_y‖·v_max·dt·A_brake`` on the deviation of
    the stage accelerations from ``α_b`` caused by the displacement alone."""
    t1, t2, t3 = spec.theta
    c = np.linspace(-1.0, 1.0, 20001)
    m11, m12, m22 = dy.arm_mass_cs(t1, t2, t3, c)
    tr, det = m11 + m22, m11 * m22 - m12 * m12
    disc = np.sqrt(tr * tr / 4 - det)
    lam_min, lam_max = float((tr / 2 - disc).min()), float((tr / 2 + disc).max())
    v = spec.v_max
    cor1 = abs(t2) * 0.5 * (1 + np.sqrt(5.0)) * v * v
    cor2 = abs(t2) * v * v
    row1, row2 = (float(x) for x in dy.arm_mass_row_norms(t1, t2, t3))
    dm = abs(t2) * (1 + np.sqrt(2.0))
    out = {
        "det_M_min": t1 * t3 - t3 * t3 - t2 * t2,
        "det_M_max": t1 * t3 - t3 * t3,
        "eig_M_min": lam_min,
        "eig_M_max": lam_max,
        "norm_Minv_max": 1.0 / lam_min,
        "norm_dM_dqy": dm,
        "coriolis_1_at_vmax": cor1,
        "coriolis_2_at_vmax": cor2,
        "clip_margin": spec.tau_max - max(row1 * spec.A_brake + cor1, row2 * spec.A_brake + cor2),
        "A": spec.A,
        "A_brake": spec.A_brake,
        "switch_speed": spec.A_brake * spec.dt,
        "ideal_end_slack_rel_at_vmax": float(ideal_slack(spec, v) / spec.rho(v)),
        "A_brake_minus_A": spec.A_brake - spec.A,
        "crude_deviation_bound": dm / lam_min * v * spec.dt * spec.A_brake,
    }
    return {k: float(val) for k, val in out.items()}


# the margins certified for the two configs of docs/safety.md (``main`` and tests/test_braking.py)
TARGETS: dict[str, dict[str, float]] = {
    "defaults": {"reach": 0.45, "end": 0.11, "delta": 0.35, "speed": 0.35, "clip": 0.5},
    "training": {"reach": 0.45, "end": 0.15, "delta": 0.65, "speed": 0.45, "clip": 2.0},
}

# Lemma B is false at the defaults with brake_fraction = accel_fraction (A_brake = A):
# (q_y, ‖v‖, direction) where (ii) fails by 0.34 % of ρ, 1.5e-3 rad (docs/safety.md §3)
COUNTEREXAMPLE: dict[str, Any] = {
    "config": {**CONFIGS["defaults"], "brake_fraction": 0.6},
    "point": (0.9, 2.0, 2.55),
}


def main() -> None:
    """Print the constants and the certificates of both configs, and the counterexample
    (docs/safety.md §3): ``python -m setagg_env.envs.braking``."""
    for name, cfg in CONFIGS.items():
        spec = make_spec(**cfg)
        print(f"[{name}] {cfg}: {spec}")
        for k, val in constants(spec).items():
            print(f"  {k} = {val:.6g}")
        for label, tgt in (("lemma", None), ("margins", TARGETS[name])):
            cert = certify(spec, target=tgt)
            print(
                f"  certify({label}): proven={cert.proven} cells={cert.cells} "
                f"evaluated={cert.evaluated} in {cert.seconds:.1f} s; lower bounds: "
                + ", ".join(f"{k} {val:.4g}" for k, val in cert.margins.items())
            )
    spec = make_spec(**COUNTEREXAMPLE["config"])
    qy, sp, ph = COUNTEREXAMPLE["point"]
    ps = point_slack(spec, [qy], np.array([[sp * np.cos(ph), sp * np.sin(ph)]]))
    cert = certify(spec, max_rounds=6)
    print(
        f"[counterexample] {COUNTEREXAMPLE['config']} at (q_y, |v|, direction) = {(qy, sp, ph)}: "
        + ", ".join(f"{k} {val[0]:.4g}" for k, val in ps.items())
        + f"; certify: proven={cert.proven}, {len(cert.failed)} cells left"
    )


__all__ = [
    "CONFIGS",
    "COUNTEREXAMPLE",
    "KEYS",
    "TARGETS",
    "BrakeSpec",
    "Certificate",
    "Iv",
    "bounds",
    "certify",
    "constants",
    "enclose",
    "ideal_slack",
    "initial_cells",
    "make_spec",
    "point_slack",
    "spec_of",
]


if __name__ == "__main__":
    main()
