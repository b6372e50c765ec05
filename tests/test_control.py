"""The laws as pure functions: full-state and local forms agree, barrier gradient, V̇ of Theorem 1."""

import warnings

import numpy as np
import pytest

from setagg_env import control as ctl
from setagg_env.model.dynamics import TwoLinkArm


def _setup(seed=0, E=3, n=5, m=2):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-3, 3, (E, n, m))
    qd = rng.normal(size=(E, n, m))
    off = rng.normal(size=(E, n, m))
    A = rng.uniform(0.5, 1.5, (n, n)) * (rng.random((n, n)) < 0.6)
    A = np.triu(A, 1)
    return q, qd, off, A + A.T


def test_disagreement_is_laplacian():
    q, _, _, A = _setup()
    L = np.diag(A.sum(1)) - A
    assert np.allclose(ctl.disagreement(q, A), L @ q)


def test_barrier_gradient_matches_finite_difference():
    R, r = 2.0, 0.2
    rng = np.random.default_rng(1)
    for _ in range(50):
        qi, qj = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        s = np.sum((qi - qj) ** 2)
        if s <= (1.05 * r) ** 2:
            continue
        g = ctl.avoidance((qi - qj)[None], R, r)
        h = 1e-7
        fd = np.array(
            [
                (
                    ctl.barrier_potential(np.sum((qi + h * e - qj) ** 2), R, r)
                    - ctl.barrier_potential(np.sum((qi - h * e - qj) ** 2), R, r)
                )
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        assert np.allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_barrier_continuous_at_R_and_infinite_at_r():
    R, r = 2.0, 0.2
    assert ctl.barrier_potential(np.array(R**2 - 1e-9), R, r) < 1e-15
    assert ctl.barrier_potential(np.array(R**2 + 1.0), R, r) == 0
    assert ctl.barrier_potential(np.array(r**2 * (1 + 1e-12)), R, r) > 1e20
    # the force is repulsive even at or inside r (clamped, never flips sign)
    for d in (0.1, 0.2, 0.2001, 1.0):
        f = ctl.avoidance(np.array([[d, 0.0]]), R, r)
        assert f[0] < 0  # dV/dq_i points towards j: tau = -f pushes i away


@pytest.mark.parametrize(
    "law",
    [
        ctl.SetAggregation(k=1.3),
        ctl.ModelBased(k=5.0),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
        ctl.SpeedTracking(k=2.0, R=2.0, r=0.2, v=1.5),
    ],
    ids=lambda x: x.name,
)
def test_local_form_equals_full_state(law):
    """Decentralization: τ_i from agent i's slots equals the full-state law."""
    q, qd, off, A = _setup(2)
    model = TwoLinkArm()
    full = law(q, qd, off, A, model)
    n = q.shape[1]
    rel = ctl.pair_offsets(q)  # (E, n, n, m) = q_i - q_j
    w = np.broadcast_to(A, rel.shape[:-1])
    s = np.einsum("...m,...m->...", rel, rel)
    mask = (s < 4.0) & ~np.eye(n, dtype=bool)
    M, Cqd = model.M(q), model.Cqd(q, qd)
    loc = law.local(qd, off, rel, w, rel, mask, M=M, Cqd=Cqd)
    assert np.allclose(loc, full)
    # per-agent gains (a GainSchedule's): each agent's torque is the law at its own gains
    rng = np.random.default_rng(0)
    k_i, g_i = rng.uniform(0.5, 4.0, (2,) + q.shape[:-1] + (1,))
    loc = law.local(qd, off, rel, w, rel, mask, M=M, Cqd=Cqd, k=k_i, position_gain=g_i)
    terms = law.terms(q, qd, A, model)
    for i in np.ndindex(q.shape[:-1]):
        one = law.from_terms_gains(k_i[i].item(), g_i[i].item(), qd, off, *terms)
        assert np.allclose(loc[i], one[i])
    assert not np.allclose(loc, full)


def test_control2_cancels_dynamics():
    """control2 makes q̈ = −k q̇ − e − Σ a_ij (q_i − q_j) exactly."""
    q, qd, off, A = _setup(3)
    model = TwoLinkArm()
    law = ctl.ModelBased(k=5.0)
    qdd = model.accel(q, qd, law(q, qd, off, A, model))
    assert np.allclose(qdd, -5.0 * qd - off - ctl.disagreement(q, A))


def test_lyapunov_derivative_theorem1():
    """dV/dt = −k Σ‖q̇_i‖² under control1 (chain rule, with the offset of a ball)."""
    model = TwoLinkArm()
    rng = np.random.default_rng(4)
    n = 4
    q, qd = rng.uniform(-5, 5, (n, 2)), rng.normal(size=(n, 2))
    A = np.ones((n, n)) - np.eye(n)
    c, rad = np.array([0.5, -0.5]), 1.0

    def offset(x):
        d = x - c
        nrm = np.linalg.norm(d, axis=-1, keepdims=True)
        return np.where(nrm > rad, d * (1 - rad / nrm), 0.0)

    law = ctl.SetAggregation(k=1.7)
    h = 1e-6
    qdd = model.accel(q, qd, law(q, qd, offset(q), A, model))
    V = lambda x, v: ctl.lyapunov(x, v, offset(x), A, model)  # noqa: E731
    dV = (V(q + h * qd, qd + h * qdd) - V(q - h * qd, qd - h * qdd)) / (2 * h)
    assert dV == pytest.approx(-1.7 * np.sum(qd**2), rel=1e-5)


def test_gain_warning_and_validation():
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert not ctl.ModelBased(k=5.0).check_gain(8, 1.0)
        assert "Proposition 1" in str(w[-1].message)
    assert ctl.ModelBased(k=6.0).check_gain(8, 1.0)
    with pytest.raises(ValueError, match="R must be > r"):
        ctl.CollisionAvoiding(R=0.2, r=0.2)
    with pytest.raises(ValueError, match="k"):
        ctl.SetAggregation(k=-1)
    with pytest.raises(ValueError, match="r"):
        ctl.CollisionAvoiding(r=0.0)
    assert ctl.law_from_dict(
        {"type": "control3", "k": 2.0, "R": 3.0, "r": 0.5}
    ) == ctl.CollisionAvoiding(2.0, 3.0, 0.5)
    with pytest.raises(ValueError, match="law type"):
        ctl.law_from_dict("control9")


def test_b_star():
    assert ctl.bound_b_star(1.0, 4.0, 9.0) == pytest.approx((np.sqrt(2) + 1.0) * 3.0)


def test_speed_tracking_command_is_proportional_near_the_set_and_capped_beyond():
    """tracking: u_i = −g e_i while g‖e_i‖ ≤ v, else speed v along −e_i; τ = −k(q̇ − u) − avoid;
    e = 0 commands nothing (no warning); NaN in, NaN out."""
    rng = np.random.default_rng(5)
    k, g, v = 1.7, 2.0, 1.5
    qd = rng.normal(size=(400, 2))
    e = rng.normal(size=(400, 2)) * rng.uniform(0.01, 3.0, (400, 1))
    tau = ctl.speed_tracking_torque(k, v, g, qd, e)
    u = qd + tau / k  # the command
    near = g * np.linalg.norm(e, axis=-1) <= v
    assert near.any() and (~near).any()
    assert np.allclose(u[near], -g * e[near])
    assert np.allclose(np.linalg.norm(u[~near], axis=-1), v)
    unit = e[~near] / np.linalg.norm(e[~near], axis=-1, keepdims=True)
    assert np.allclose(u[~near], -v * unit)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.array_equal(
            ctl.speed_tracking_torque(k, v, g, qd[:1], np.zeros((1, 2))), -k * qd[:1]
        )
    assert np.isnan(ctl.speed_tracking_torque(k, v, g, qd[:1], np.array([[np.nan, 0.0]]))).all()
    # the law: the same command minus control3's avoidance, per-agent gains broadcast
    law = ctl.SpeedTracking(k=k, v=v, R=2.0, r=0.2)
    avoid = rng.normal(size=(400, 2))
    g_i = rng.uniform(0.5, 4.0, (400, 1))
    got = law.from_terms_gains(k, g_i, qd, e, None, avoid)
    assert np.allclose(got, ctl.speed_tracking_torque(k, v, g_i, qd, e) - avoid)
    with pytest.raises(ValueError, match="tracking needs the avoidance term"):
        law.from_terms_gains(k, g, qd, e, None, None)


def test_speed_tracking_parameters_are_checked_and_round_trip():
    law = ctl.law_from_dict({"type": "tracking", "k": 2, "v": 2.4, "R": 0.75})
    assert isinstance(law, ctl.SpeedTracking) and law.avoids_collisions and not law.theorem
    assert ctl.law_from_dict(law.to_dict()) == law
    with pytest.raises(ValueError, match="v must be > 0"):
        ctl.SpeedTracking(v=0.0)
    with pytest.raises(ValueError, match="R must be > r"):
        ctl.SpeedTracking(R=0.1, r=0.2)
