"""SB3 VecEnv (parameter sharing), Gymnasium VectorEnv and the SuperSuit route."""

import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env  # noqa: F401  (import works)
from stable_baselines3.common.vec_env import VecMonitor

from baselines.policies import ExpertPolicy
from setagg_env.envs.batch import BatchCore
from setagg_env.envs.env import parallel_env
from setagg_env.envs.vec_env import SetAggVecEnv, SetAggVectorEnv

OPTS = dict(scenario="fixed", randomize=True, max_cycles=12)


def test_shapes_and_dtypes():
    v = SetAggVecEnv(num_envs=3, **OPTS)
    n = v.n_agents
    assert v.num_envs == 3 * n
    obs = v.reset()
    assert obs.shape == (3 * n, v.observation_space.shape[0]) and obs.dtype == np.float32
    obs, rew, done, infos = v.step(np.zeros((3 * n, 2), np.float32))
    assert rew.shape == (3 * n,) and rew.dtype == np.float32
    assert done.shape == (3 * n,) and done.dtype == bool
    assert len(infos) == 3 * n and all(isinstance(i, dict) for i in infos)


def test_autoreset_terminal_observation_and_truncation():
    v = SetAggVecEnv(num_envs=2, **OPTS)
    v.seed(5)
    v.reset()
    a = np.full((v.num_envs, 2), 0.3, np.float32)
    for _ in range(12):
        prev = v.batch.q.copy()
        obs, rew, done, infos = v.step(a)
    assert done.all()
    for s, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        e, i = divmod(s, v.n_agents)
        # the terminal observation is the state after the last step, not the reset one
        assert not np.allclose(term, obs[s])
        assert np.isfinite(term).all()
    assert not np.allclose(v.batch.q, prev)
    assert (v.batch.steps == 0).all()


def test_seeding_reproducible():
    def run(seed):
        v = SetAggVecEnv(num_envs=2, **OPTS)
        v.seed(seed)
        out = [v.reset()]
        for _ in range(15):  # crosses an auto-reset
            out.append(v.step(np.full((v.num_envs, 2), -0.2, np.float32))[0])
        return np.asarray(out)

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_batched_step_equals_separate_envs():
    """One batched step of E envs equals E separate single-env steps (same seeds)."""
    E = 3
    seeds = [11, 12, 13]
    big = BatchCore(num_envs=E, **OPTS)
    big.reset(seeds=seeds)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (5, E, big.n, big.m))
    singles = [BatchCore(num_envs=1, **OPTS) for _ in range(E)]
    for s, sd in zip(singles, seeds):
        s.reset(seeds=[sd])
    for a in acts:
        ob, rb, tb, trb, _ = big.step(a)
        for e, s in enumerate(singles):
            o1, r1, t1, tr1, _ = s.step(a[e : e + 1])
            np.testing.assert_allclose(ob[e], o1[0], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(rb[e], r1[0], rtol=1e-9, atol=1e-12)


def test_vecmonitor_and_attr_access():
    v = VecMonitor(SetAggVecEnv(num_envs=2, **OPTS))
    v.reset()
    ep = None
    for _ in range(12):
        _, _, done, infos = v.step(np.zeros((v.num_envs, 2), np.float32))
        if done.any():
            ep = infos[0]["episode"]
    assert ep is not None and ep["l"] == 12
    assert v.get_attr("n_agents") == [8] * v.num_envs
    assert v.env_method("state")[0].shape[0] == 2
    v.set_attr("foo", 3)
    assert v.get_attr("foo", indices=[0]) == [3]


def test_expert_through_vec_env_matches_parallel_env():
    v = SetAggVecEnv(num_envs=1, scenario="fixed", max_cycles=30)
    pe = parallel_env("fixed", max_cycles=30)
    ex = ExpertPolicy(v)
    obs = v.reset()
    po, _ = pe.reset()
    for _ in range(30):
        np.testing.assert_allclose(obs, np.stack([po[a] for a in pe.possible_agents]), atol=1e-6)
        act = ex.act_batch(obs)
        obs, rew, done, _ = v.step(act)
        po, pr, _, _, _ = pe.step(ex.act(po))
        if done.any():
            break


def test_gymnasium_vector_env():
    import gymnasium

    ve = SetAggVectorEnv(num_envs=3, **OPTS)
    assert ve.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, _ = ve.reset(seed=0)
    assert obs.shape == (3, ve.single_observation_space.shape[0])
    for _ in range(12):
        obs, rew, term, trunc, info = ve.step(ve.action_space.sample() * 0)
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert np.isfinite(obs).all()


def test_supersuit_route():
    ss = pytest.importorskip("supersuit")
    env = parallel_env("fixed", max_cycles=10)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    obs = venv.reset()
    assert obs.shape[0] == 16
    for _ in range(10):
        obs, rew, done, infos = venv.step(np.zeros((16, 2), np.float32))
    assert done.all()
    venv.close()
