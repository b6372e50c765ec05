"""The Gymnasium centralized env: registration, Gymnasium's and SB3's checkers, options."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # check_env also makes a "human" env

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import setagg_env
from setagg_env.envs.gym_env import GYM_ID, SetAggregationGymEnv

KNOWN = ("infinity", "different from the unwrapped", "non-convex", "not having a spec")


def _checked(fn):
    """Run ``fn`` and fail on any warning other than the known, documented ones."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fn()
    other = [str(x.message) for x in w if not any(k in str(x.message) for k in KNOWN)]
    assert not other, other


@pytest.mark.parametrize("scenario", ["fixed", "switching", "collision-star"])
def test_gymnasium_check_env(scenario):
    e = gymnasium.make(GYM_ID, scenario=scenario, max_cycles=10)
    assert e.spec.max_episode_steps is None
    _checked(lambda: check_env(e))
    _checked(lambda: check_env(e.unwrapped))
    _checked(lambda: check_env(SetAggregationGymEnv(scenario=scenario, max_cycles=10)))


@pytest.mark.parametrize(
    "options",
    [
        dict(scenario="fixed", max_cycles=10),
        dict(scenario="collision-complete", max_cycles=10, randomize=dict(q0_range=6.0)),
    ],
)
def test_sb3_check_env(options):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    _checked(lambda: sb3_check_env(SetAggregationGymEnv(**options), warn=True))


def test_make_passes_options():
    e = gymnasium.make(
        GYM_ID,
        scenario="switching",
        dt=0.02,
        substeps=2,
        tau_max=7.0,
        max_cycles=13,
        reward=dict(global_mix=0.5),
        randomize=dict(q0_range=3.0),
    )
    b = e.unwrapped.batch
    assert b.scenario.name == "switching" and b.dt == 0.02 and b.substeps == 2
    assert b.tau_max == 7.0 and b.max_cycles == 13 and b.reward_w.global_mix == 0.5
    assert b.rand.q0_range == 3.0
    obs, _ = e.reset(seed=0)
    assert np.abs(b.q).max() <= 3.0
    steps = 0
    trunc = False
    while not trunc:
        obs, r, term, trunc, info = e.step(e.action_space.sample() * 0)
        steps += 1
        assert not term
    assert steps == 13 and obs[-1] == 1.0
    with pytest.raises(ValueError, match="bogus"):
        gymnasium.make(GYM_ID, bogus=1)


def test_spaces_obs_reward_and_info():
    e = SetAggregationGymEnv(scenario="switching", max_cycles=5)
    n, m = 8, 2
    assert e.action_space.shape == (n * m,) and e.action_space.dtype == np.float32
    obs, info = e.reset(seed=3)
    assert obs.shape == (3 * n * m + n * (n - 1) // 2 + 1,) and obs.dtype == np.float32
    assert obs in e.observation_space
    np.testing.assert_array_equal(obs[e.obs_slices["q"]], e.batch.state()[0][: n * m])
    # the rows graph at t = 0: edges (0,1), (1,2), (2,3), (4,5), (5,6), (6,7) in the triangle
    A = np.zeros((n, n))
    A[np.triu_indices(n, 1)] = obs[e.obs_slices["A"]]
    assert int(A.sum()) == 6 and A[0, 1] == 1 and A[0, 7] == 0
    a = np.zeros(n * m, np.float32)
    a[0] = 2.0  # agent 0 clipped
    obs2, r, term, trunc, info = e.step(a)
    # the shared reward is the mean of the per-agent rewards of the same step
    p = setagg_env.parallel_env("switching", max_cycles=5)
    p.reset(seed=3)
    _, rp, _, _, ip = p.step({f"agent_{i}": a.reshape(n, m)[i] for i in range(n)})
    assert r == pytest.approx(np.mean(list(rp.values())), rel=1e-12)
    np.testing.assert_array_equal(obs2[: 3 * n * m], p.state())
    assert info["clipped"].tolist() == [True] + [False] * 7
    assert info["dist_to_x0"].shape == (n,) and info["diverged"] is False
    assert info["dist_to_x0"][3] == ip["agent_3"]["dist_to_x0"]
    assert isinstance(r, float) and term is False and trunc is False


def test_bad_actions():
    e = SetAggregationGymEnv(scenario="fixed", max_cycles=5)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        e.step(np.zeros(3))
    with pytest.raises(ValueError, match="numeric"):
        e.step(np.array(["1"] * 16))
    a = np.zeros(16)
    a[5] = np.nan
    with pytest.raises(ValueError, match=r"\(env, agent\) \[\(0, 2\)\]"):
        e.step(a)


def test_divergence_terminates():
    e = SetAggregationGymEnv(scenario="fixed", state_bound=12.0, max_cycles=200)
    e.reset(seed=0)
    for _ in range(200):
        obs, r, term, trunc, info = e.step(np.ones(16, np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        if term or trunc:
            break
    assert term and not trunc and info["diverged"] is True


def test_render_rgb_array():
    e = gymnasium.make(GYM_ID, scenario="fixed", render_mode="rgb_array", max_cycles=20)
    e.reset(seed=0)
    f0 = e.render()
    for _ in range(10):
        e.step(np.zeros(16, np.float32))
    f1 = e.render()
    assert f0.dtype == np.uint8 and f0.shape[2] == 3 and f0.ndim == 3
    assert not np.array_equal(f0, f1)
    e.close()
