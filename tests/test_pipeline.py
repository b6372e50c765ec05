"""The action pipeline's contract (setagg_env.envs.pipeline), one for every shell: validation,
clip flag before any correction, applied torque in info, effort on the applied torque, backends,
seeds, registry ids and the sensed relative-velocity field."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest

import setagg_env as sa
from setagg_env.envs.batch import BatchCore
from setagg_env.envs.env import PETTINGZOO_ID, PETTINGZOO_ID_V0
from setagg_env.envs.gym_env import GYM_ID, GYM_ID_V0
from setagg_env.envs.pipeline import check_action
from setagg_env.kernels import rk4 as _fast

needs_numba = pytest.mark.skipif(not _fast.ENABLED, reason="numba not installed")


def _core(**kw):
    b = BatchCore(num_envs=2, **{"scenario": "fixed", "randomize": True, **kw})
    b.reset(seeds=[0, 1])
    return b


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_clip_flag_applied_torque_and_effort(backend):
    b = _core(backend=backend)
    a = np.zeros((2, b.n, b.m))
    a[0, 0] = [3.0, -0.5]  # outside the box on one joint
    a[1, 2] = [0.25, 1.0]  # on the boundary: not clipped
    _, _, _, _, info = b.step(a)
    assert info["clipped"][0, 0] and info["clipped"].sum() == 1
    np.testing.assert_allclose(info["tau"][0, 0], [b.tau_max, -0.5 * b.tau_max])
    np.testing.assert_allclose(info["tau"][1, 2], [0.25 * b.tau_max, b.tau_max])
    u = info["tau"] / b.tau_max
    want = -b.dt * b.reward_w.effort * np.einsum("...m,...m->...", u, u)
    np.testing.assert_allclose(info["r_effort"], want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_scale_saturation_keeps_the_direction_and_flags_as_clip(backend):
    """``saturation="scale"``: a proposal outside the box is scaled onto it (direction kept,
    largest joint at τ_max), one inside is untouched, and the flag is the clip mode's."""
    b, c = _core(backend=backend, saturation="scale"), _core(backend=backend)
    a = np.zeros((2, b.n, b.m))
    a[0, 0] = [3.0, -0.5]
    a[1, 2] = [0.25, 1.0]
    a[1, 1] = [-0.3, 0.2]
    _, _, _, _, info = b.step(a)
    _, _, _, _, ref = c.step(a)
    np.testing.assert_array_equal(info["clipped"], ref["clipped"])
    np.testing.assert_allclose(info["tau"][0, 0], [b.tau_max, -b.tau_max / 6.0], rtol=1e-15)
    np.testing.assert_array_equal(info["tau"][1], ref["tau"][1])  # inside the box: the same
    # the gains map at its highest gains: the applied torque is a positive multiple of the law's
    g = _core(backend=backend, saturation="scale", action={"type": "gains", "law": "control2"})
    a = np.ones((2, g.n, g.m))
    prop = g.action_map.torque(a, g.action_context(g.adjacency()))
    _, _, _, _, info = g.step(a)
    peak = np.abs(prop).max(-1, keepdims=True)
    assert (peak > g.tau_max).any() and (peak < g.tau_max).any()
    np.testing.assert_allclose(info["tau"], prop * np.minimum(1.0, g.tau_max / peak), rtol=1e-14)
    assert np.abs(info["tau"]).max() <= g.tau_max * (1 + 1e-15)


def test_saturation_option_refused():
    with pytest.raises(ValueError, match="saturation must be one of"):
        BatchCore(scenario="fixed", saturation="tanh")


@needs_numba
def test_backends_agree():
    fast, plain = _core(backend="numba"), _core(backend="numpy")
    assert fast.backend == "numba" and plain.backend == "numpy"
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.uniform(-1.5, 1.5, fast.q.shape)
        o1, r1, *_ = fast.step(a)
        o2, r2, *_ = plain.step(a)
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)  # float32 observations
        np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-12)


def test_backend_option_refused():
    with pytest.raises(ValueError, match="backend"):
        BatchCore(scenario="fixed", backend="cuda")


@pytest.mark.parametrize(
    "action, match",
    [
        (np.zeros((2, 8, 2), dtype=bool), "boolean"),
        (np.zeros((16, 2)), "shape"),
        (np.full((2, 8, 2), np.nan), "finite"),
        (np.array([["a"] * 2] * 8), "numeric"),
    ],
)
def test_check_action_refuses(action, match):
    with pytest.raises(ValueError, match=match):
        check_action(action, (2, 8, 2))


def test_step_before_reset_refused():
    b = BatchCore(scenario="fixed")
    with pytest.raises(RuntimeError, match="reset"):
        b.step(np.zeros((1, b.n, b.m)))


def test_vector_env_actions_and_seeds():
    v = gymnasium.make_vec(GYM_ID, num_envs=3, vectorization_mode="vector_entry_point")
    u = v.unwrapped if hasattr(v, "unwrapped") else v
    with pytest.raises(ValueError, match="seed"):
        u.reset(seed=[1, 2])
    o1, _ = u.reset(seed=np.int64(7))
    o2, _ = u.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    with pytest.raises(ValueError, match="actions"):
        u.step(np.zeros((16, 3)))  # the right element count, the wrong shape
    with pytest.raises(ValueError, match="actions"):
        u.step(np.zeros((3, 16), dtype=bool))
    u.step(np.zeros((3, 16)))


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True])
def test_bad_seeds_name_seed(seed):
    e = sa.parallel_env(scenario="fixed", randomize=True)
    with pytest.raises(ValueError, match="seed"):
        e.reset(seed=seed)
    g = gymnasium.make(GYM_ID, scenario="fixed", randomize=True)
    with pytest.raises(ValueError, match="seed"):
        g.reset(seed=seed)


def test_registry_ids_distinct_and_v0_deprecated():
    assert PETTINGZOO_ID != GYM_ID
    p = pettingzoo.make("parallel", PETTINGZOO_ID, scenario="collision-star")
    g = gymnasium.make(GYM_ID, scenario="collision-star")
    assert p.metadata["name"] == "setagg_v1" and g.unwrapped.n == p.batch.n
    with pytest.warns(DeprecationWarning, match="SetAggregation-v1"):
        old = pettingzoo.make("parallel", PETTINGZOO_ID_V0, scenario="collision-star")
    L0, L1 = old.batch.layout, p.batch.layout
    assert L1.size - L0.size == L1.S * L1.m  # v0 has no sensed relative velocities
    with pytest.warns(DeprecationWarning, match="SetAggregationCentral-v1"):
        gymnasium.make(GYM_ID_V0, scenario="fixed")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        pettingzoo.make("parallel", PETTINGZOO_ID, scenario="fixed")


@pytest.mark.parametrize("backend", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_sensed_relative_velocity(backend):
    b = BatchCore(
        num_envs=2, scenario="collision-star", randomize={"q0_range": 3.0, "qd0_range": 2.0},
        backend=backend,
    )  # fmt: skip
    b.reset(seeds=[4, 5])
    f = b.layout.decode(b.observe(dtype=np.float64))
    rel = b.q[:, :, None] - b.q[:, None]  # (E, i, j, m): q_i - q_j
    relv = b.qd[:, :, None] - b.qd[:, None]
    d2 = np.einsum("eijm,eijm->eij", rel, rel) + np.where(np.eye(b.n, dtype=bool), np.inf, 0.0)
    order = np.argsort(d2, axis=-1, kind="stable")[..., : b.layout.S]
    near = np.take_along_axis(d2, order, axis=-1) < b.R**2
    want = np.take_along_axis(relv, order[..., None], axis=2) * near[..., None]
    assert near.any() and (~near).any()
    np.testing.assert_allclose(f["sensed_rel_vel"], want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(f["sensed_mask"], near)


def test_state_view_is_read_only_and_current():
    b = _core()
    v = b.state_view()
    with pytest.raises(ValueError, match="read-only"):
        v.q[0, 0, 0] = 1.0
    np.testing.assert_array_equal(v.q, b.q)
    b.step(np.zeros(b.q.shape))
    assert b.state_view().steps.tolist() == [1, 1]


def test_episode_scenario_replays_the_sampled_start():
    """The sampled episode as a Scenario: the same start, sets and graph, so an env built on it
    (and sa.simulate) starts exactly where the randomized env did."""
    b = BatchCore(
        num_envs=2, scenario="fixed",
        randomize={"set_shift": 2.0, "graph": "erdos_renyi", "graph_param": 0.6},
    )  # fmt: skip
    b.reset(seeds=[5, 6])
    start_q = b.q[1].copy()
    b.step(np.zeros(b.q.shape))
    sc = b.episode_scenario(1)
    np.testing.assert_array_equal(sc.q0, start_q)
    r = BatchCore(num_envs=1, scenario=sc)
    r.reset()
    np.testing.assert_array_equal(r.adjacency()[0], b.adjacency()[1])
    b2 = BatchCore(
        num_envs=2,
        scenario="fixed",
        randomize={"set_shift": 2.0, "graph": "erdos_renyi", "graph_param": 0.6},
    )
    b2.reset(seeds=[5, 6])
    np.testing.assert_allclose(r.offset(r.q)[0], b2.offset(b2.q)[1], atol=1e-12)
    a = np.random.default_rng(0).uniform(-1, 1, (2, b.n, b.m))
    _, r1, *_ = r.step(a[1:])
    _, r2, *_ = b2.step(a)
    np.testing.assert_allclose(r.q[0], b2.q[1], atol=1e-12)
    np.testing.assert_allclose(r1[0], r2[1], atol=1e-9)  # the same reward: sets, X0, graph


def test_components_are_injected():
    """The core takes its components in the constructor; an injected reward is called (the
    fused compiled path is only for the stock components)."""
    from setagg_env.envs.batch import Reward, Termination

    base = BatchCore(scenario="fixed", randomize=True)

    class Doubled(Reward):
        def __call__(self, *args, **kw):
            r, info = super().__call__(*args, **kw)
            return 2 * r, info

    rw = base.reward_fn
    doubled = Doubled(
        rw.weights, x0=rw.x0, r=rw.r, eps=rw.eps, dt=rw.dt, needs_spread=rw.needs_spread,
        compiled=rw.compiled,
    )  # fmt: skip
    b = BatchCore(
        scenario="fixed", randomize=True, reward_fn=doubled, termination=Termination(False, 3)
    )
    for x in (base, b):
        x.reset(seeds=[0])
    a = np.full((1, b.n, b.m), 0.3)
    _, r0, *_ = base.step(a)
    _, r1, _, trunc, _ = b.step(a)
    np.testing.assert_allclose(r1, 2 * r0, rtol=1e-12)
    b.step(a)
    assert b.step(a)[3].all() and not trunc.any()  # truncated after 3 steps, not max_cycles


def test_safety_filter_option_in_every_shell():
    """``safety_filter=True`` reaches the pipeline of every shell and reports per agent."""
    from setagg_env.envs.vec_env import SetAggVecEnv

    opts = {"scenario": "collision-star", "randomize": True, "safety_filter": True}
    p = sa.parallel_env(**opts)
    obs, infos = p.reset(seed=0)
    assert all(isinstance(i["filter_admissible"], bool) for i in infos.values())
    _, _, _, _, infos = p.step({a: p.action_space(a).sample() for a in p.agents})
    assert {"filter_active", "filter_correction", "filter_infeasible", "tau"} <= set(
        infos["agent_0"]
    )
    aec = sa.env(**opts)
    aec.reset(seed=0)
    for agent in aec.agent_iter(2 * aec.num_agents):
        *_, term, trunc, info = aec.last()
        aec.step(None if term or trunc else aec.action_space(agent).sample())
    g = gymnasium.make(GYM_ID, **opts)
    _, info = g.reset(seed=0)
    _, _, _, _, info = g.step(g.action_space.sample())
    assert info["filter_active"].shape == (g.unwrapped.n,)
    v = gymnasium.make_vec(GYM_ID, num_envs=2, vectorization_mode="vector_entry_point", **opts)
    v.reset(seed=1)
    v.step(v.action_space.sample())
    sb3 = SetAggVecEnv(num_envs=2, **opts)
    sb3.reset()
    sb3.step_async(np.zeros((sb3.num_envs, 2)))
    *_, infos = sb3.step_wait()
    assert all("filter_active" in i for i in infos)
