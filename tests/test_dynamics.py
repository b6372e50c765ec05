"""spec §1 properties of every model: M symmetric positive definite, Ṁ − 2C skew-symmetric."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from setagg_env.model.dynamics import (
    PointMass,
    TwoLinkArm,
    arm_mass_row_norms,
    dynamics_from_dict,
    min_mass_eigenvalue,
)

finite = hs.floats(-10, 10, allow_nan=False)
MODELS = [
    TwoLinkArm(),
    TwoLinkArm(theta=[[1.301, 0.256, 0.096], [2.0, 0.3, 0.2]]),
    PointMass(2, 2.0),
    PointMass(3, [1.0, 2.0]),
]


def _state(model, seed, n=2):
    rng = np.random.default_rng(seed)
    return rng.uniform(-4, 4, (5, n, model.dim)), rng.uniform(-3, 3, (5, n, model.dim))


@pytest.mark.parametrize("model", MODELS, ids=repr)
@given(seed=hs.integers(0, 2**31))
@settings(max_examples=25, deadline=None)
def test_mass_matrix_spd(model, seed):
    q, _ = _state(model, seed)
    M = model.M(q)
    assert np.allclose(M, np.swapaxes(M, -1, -2))
    assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("model", MODELS, ids=repr)
@given(seed=hs.integers(0, 2**31))
@settings(max_examples=25, deadline=None)
def test_mdot_minus_2c_skew(model, seed):
    q, qd = _state(model, seed)
    h = 1e-6
    Mdot = (model.M(q + h * qd) - model.M(q - h * qd)) / (2 * h)
    S = Mdot - 2 * model.C(q, qd)
    assert np.allclose(S, -np.swapaxes(S, -1, -2), atol=1e-7)


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_accel_solves_equation_of_motion(model):
    q, qd = _state(model, 1)
    tau = np.random.default_rng(2).normal(size=q.shape)
    qdd = model.accel(q, qd, tau)
    lhs = np.einsum("...ij,...j->...i", model.M(q), qdd) + np.einsum(
        "...ij,...j->...i", model.C(q, qd), qd
    )
    assert np.allclose(lhs, tau)
    assert np.allclose(model.Cqd(q, qd), np.einsum("...ij,...j->...i", model.C(q, qd), qd))
    assert np.allclose(model.Mv(q, qd), np.einsum("...ij,...j->...i", model.M(q), qd))


def test_coriolis_bound():
    """‖C(q, q̇)‖ ≤ k_C ‖q̇‖ with k_C = θ2·√... (finite ratio over random states)."""
    arm = TwoLinkArm()
    q, qd = _state(arm, 3)
    ratio = np.linalg.norm(arm.C(q, qd), axis=(-1, -2)) / np.linalg.norm(qd, axis=-1)
    assert ratio.max() < 4 * arm.theta[1]


def test_light_second_link_eigenvalue():
    """spec §7: the smallest eigenvalue of the arm's M is about 0.027."""
    assert min_mass_eigenvalue(TwoLinkArm()) == pytest.approx(0.027, abs=0.002)


def test_paper_entries():
    arm = TwoLinkArm()
    q = np.array([0.3, 0.7])
    M = arm.M(q)
    c = np.cos(0.7)
    assert M[0, 0] == pytest.approx(1.301 + 2 * 0.256 * c)
    assert M[0, 1] == pytest.approx(0.096 + 0.256 * c)
    assert M[1, 1] == pytest.approx(0.096)
    C = arm.C(q, np.array([1.0, 2.0]))
    s = 0.256 * np.sin(0.7)
    assert np.allclose(C, [[-s * 2, -s * 3], [s * 1, 0]])


def test_cqd_is_c_times_qd():
    """The Coriolis vector (``Cqd``, the compiled core's) is the matrix ``C`` times ``q̇``."""
    arm = TwoLinkArm(theta=[[1.301, 0.256, 0.096], [2.0, 0.3, 0.2]])
    q, qd = _state(arm, 5)
    assert np.allclose(arm.Cqd(q, qd), np.einsum("...ij,...j->...i", arm.C(q, qd), qd))


@pytest.mark.parametrize("theta", [(1.301, 0.256, 0.096), (2.0, -0.3, 0.2)])
def test_mass_row_norms_are_the_largest_over_q(theta):
    """The bound on ‖M's rows‖ that the safety filter's braking uses is the maximum over q_y."""
    arm = TwoLinkArm(theta)
    qy = np.linspace(-np.pi, np.pi, 4001)
    M = arm.M(np.stack([np.zeros_like(qy), qy], -1))
    rows = np.linalg.norm(M, axis=-1).max(axis=0)
    assert np.allclose(arm_mass_row_norms(*theta), rows, rtol=1e-6)


def test_bad_parameters():
    with pytest.raises(ValueError, match="theta"):
        TwoLinkArm(theta=(1.0, 2.0, 0.1))
    with pytest.raises(ValueError, match="theta"):
        TwoLinkArm(theta=(1.0, np.nan, 0.1))
    with pytest.raises(ValueError, match="mass"):
        PointMass(2, -1.0)
    with pytest.raises(ValueError, match="dim"):
        PointMass(0)
    with pytest.raises(ValueError, match="n=3"):
        TwoLinkArm(theta=[[1.301, 0.256, 0.096]] * 2).check_agents(3)


def test_from_dict_roundtrip():
    for model in MODELS:
        again = dynamics_from_dict(model.to_dict())
        q, qd = _state(model, 4)
        assert np.allclose(again.M(q), model.M(q))
