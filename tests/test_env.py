"""PettingZoo env battery (MPE2-style): API, seeding, rendering, max_cycles, state tests on every
registered scenario and a grid of options; plus determinism, input validation, clipping,
divergence and rendering checks."""

from __future__ import annotations

import functools
import os
import types
import warnings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # render_test opens a "human" window

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import setagg_env
from setagg_env.envs.env import PETTINGZOO_ID, SetAggregationEnv, env, parallel_env, raw_env

SCENARIOS = setagg_env.list_scenarios()
MC = 20  # max_cycles for the API battery: short episodes keep the suite fast

# The option grid: (scenario, options). Every entry goes through the PettingZoo API, seed and
# state tests (test_option_grid).
OPTION_GRID = [
    ("fixed", dict(randomize=True)),
    (
        "fixed",
        dict(
            randomize=dict(graph="random_geometric", graph_param=0.6, qd0_range=1.0, set_shift=2.0)
        ),
    ),
    ("collision-star", dict(randomize=dict(graph="erdos_renyi", graph_param=0.3, q0_range=8.0))),
    ("nonconvex-hull", dict(randomize=dict(graph="ring"))),
    ("nonconvex", dict(randomize=dict(graph="star", q0_range=3.0))),
    ("switching", dict(randomize=dict(q0_range=5.0, qd0_range=0.5, set_shift=1.0))),
    ("switching", dict(dt=0.01, substeps=1)),
    ("fixed", dict(dt=0.1, substeps=10, tau_max=5.0)),
    ("collision-complete", dict(tau_max=100.0, dt=0.02, substeps=2)),
    (
        "collision-switching",
        dict(
            reward=dict(
                x0=0.0, own=1.0, nbr=0.0, effort=1.0, collision=0.0, success=5.0, global_mix=0.5
            )
        ),
    ),
    ("fixed", dict(reward=dict(global_mix=1.0, success=1.0), eps=0.5)),
    ("fixed", dict(neighbor_slots=0, sensed_slots=0)),
    ("switching", dict(neighbor_slots=5)),
    ("fixed", dict(sensed_slots=3, sensing_radius=5.0)),
    ("collision-star", dict(sensed_slots=2, neighbor_slots=1)),
    ("collision-complete", dict(terminate_on_collision=True, randomize=dict(q0_range=3.0))),
    ("fixed", dict(terminate_on_collision=True, safety_radius=1.0)),
    ("fixed", dict(max_cycles=1)),
    ("switching", dict(max_cycles=3)),
    ("fixed", dict(state_bound=15.0)),  # random torques diverge quickly: episodes end early
]


def _ids(grid):
    return [f"{sc}-{'-'.join(sorted(o))}-{i}" for i, (sc, o) in enumerate(grid)]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # state space is unbounded
        warnings.filterwarnings("ignore", message=".*non-convex.*")
        yield


# --------------------------------------------------------------------------- battery


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_battery(scenario):
    par = functools.partial(parallel_env, scenario, max_cycles=MC)
    aec = functools.partial(env, scenario, max_cycles=MC)
    parallel_api_test(par(), num_cycles=MC + 5)
    api_test(aec(), num_cycles=MC + 5)
    parallel_seed_test(functools.partial(par, randomize=True), num_cycles=MC)
    seed_test(functools.partial(aec, randomize=True), num_cycles=MC)
    state_test(aec(), par(), num_cycles=5)
    mod = types.SimpleNamespace(
        parallel_env=functools.partial(parallel_env, scenario),
        env=functools.partial(env, scenario),
    )
    max_cycles_test(mod)


@pytest.mark.parametrize("scenario", ["fixed", "collision-switching"])
def test_render_test(scenario):
    render_test(lambda render_mode=None: env(scenario, max_cycles=MC, render_mode=render_mode))


@pytest.mark.parametrize(("scenario", "options"), OPTION_GRID, ids=_ids(OPTION_GRID))
def test_option_grid(scenario, options):
    options = {"max_cycles": MC, **options}
    par = functools.partial(parallel_env, scenario, **options)
    aec = functools.partial(env, scenario, **options)
    parallel_api_test(par(), num_cycles=options["max_cycles"] + 5)
    api_test(aec(), num_cycles=options["max_cycles"] + 5)
    parallel_seed_test(par, num_cycles=options["max_cycles"])
    seed_test(aec, num_cycles=options["max_cycles"])
    state_test(aec(), par(), num_cycles=3)


def test_constructors_and_registry():
    import pettingzoo

    assert isinstance(raw_env(scenario="switching"), SetAggregationEnv)
    assert setagg_env.parallel_env is parallel_env and setagg_env.env is env
    if hasattr(pettingzoo, "register"):
        p = pettingzoo.make("parallel", PETTINGZOO_ID, scenario="switching", max_cycles=4)
        assert isinstance(p, SetAggregationEnv) and p.batch.max_cycles == 4
        a = pettingzoo.make("aec", PETTINGZOO_ID, max_cycles=4)
        assert a.unwrapped.batch.max_cycles == 4


# --------------------------------------------------------------------------- behaviour


def _episode(e, seed, steps=None):
    """Roll an episode with actions from a seeded generator; every output kept."""
    obs, infos = e.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [(obs, infos)]
    k = 0
    while e.agents and (steps is None or k < steps):
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in e.agents}
        out.append(e.step(acts))
        k += 1
    return out


def _same(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, tuple | list):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y))
    if isinstance(x, np.ndarray):
        return x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    return type(x) is type(y) and (x == y or (x != x and y != y))


@pytest.mark.parametrize(
    ("scenario", "rand"),
    [
        ("fixed", dict(graph="random_geometric", graph_param=0.6, qd0_range=1.0, set_shift=2.0)),
        ("collision-switching", dict(q0_range=8.0, qd0_range=0.5)),
    ],
)
def test_determinism_whole_episode(scenario, rand):
    opts = dict(randomize=rand, max_cycles=25, tau_max=2.0)
    a = _episode(parallel_env(scenario, **opts), seed=7)
    b = _episode(parallel_env(scenario, **opts), seed=7)
    assert len(a) == 26 and _same(a, b)  # bit for bit: observations, rewards, infos, flags
    e = parallel_env(scenario, **opts)
    c = _episode(e, seed=8)
    assert not _same(a[0][0], c[0][0]) and not _same(a, c)
    # reseeding the same env object replays the episode
    assert _same(_episode(e, seed=7), a)


def test_bad_actions_raise_naming_agent():
    e = parallel_env("fixed", max_cycles=5)
    e.reset(seed=0)
    good = {a: np.zeros(2, np.float32) for a in e.agents}
    with pytest.raises(ValueError, match="agent_9"):
        e.step({**good, "agent_9": np.zeros(2)})
    with pytest.raises(ValueError, match="agent_3"):
        e.step({a: v for a, v in good.items() if a != "agent_3"})
    with pytest.raises(ValueError, match=r"agent_2.*shape"):
        e.step({**good, "agent_2": np.zeros(3)})
    with pytest.raises(ValueError, match=r"agent_2.*shape"):
        e.step({**good, "agent_2": np.float32(0.0)})
    with pytest.raises(ValueError, match=r"agent_1.*numeric"):
        e.step({**good, "agent_1": np.array(["0.1", "0.2"])})
    with pytest.raises(ValueError, match=r"agent_1.*numeric"):
        e.step({**good, "agent_1": "up"})
    with pytest.raises(ValueError, match=r"agent_1.*numeric"):
        e.step({**good, "agent_1": [None, 1.0]})
    with pytest.raises(ValueError, match=r"agent_5.*finite"):
        e.step({**good, "agent_5": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match=r"agent_6.*finite"):
        e.step({**good, "agent_6": np.array([0.0, np.inf])})
    with pytest.raises(ValueError, match="dict"):
        e.step(np.zeros((8, 2)))
    # nothing above advanced the env
    assert e.batch.steps[0] == 0
    e.step(good)
    assert e.batch.steps[0] == 1


@pytest.mark.parametrize(
    ("options", "name"),
    [
        (dict(max_cycle=3), "max_cycle"),
        (dict(scenario="nope"), "scenario"),
        (dict(dt=-1.0), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(tau_max=0.0), "tau_max"),
        (dict(reward=dict(x0=1.0, bogus=2.0)), "bogus"),
        (dict(reward=dict(global_mix=2.0)), "global_mix"),
        (dict(randomize=dict(graph="hypercube")), "randomize.graph"),
        (dict(randomize=dict(q0_rnage=1.0)), "q0_rnage"),
        (dict(randomize="yes"), "randomize"),
        (dict(scenario="switching", randomize=dict(graph="ring")), "randomize.graph"),
        (dict(sensed_slots=2), "sensing_radius"),
        (dict(terminate_on_collision=True), "safety_radius"),
        (dict(terminate_on_collision=1), "terminate_on_collision"),
        (dict(neighbor_slots=-1), "neighbor_slots"),
    ],
)
def test_bad_options_refused_by_name(options, name):
    with pytest.raises((ValueError, TypeError), match=name):
        parallel_env(**options)


def test_render_mode_checked():
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="ansi")


def test_reset_options_ignored():
    e = parallel_env("fixed", max_cycles=3)
    o1, _ = e.reset(seed=1, options={"anything": 1})
    o2, _ = e.reset(seed=1)
    assert _same(o1, o2)


def test_clipped_actions_flagged():
    e = parallel_env("fixed", max_cycles=5)
    e.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in e.agents}
    acts["agent_0"] = np.array([1.5, 0.0], np.float32)
    acts["agent_1"] = np.array([1.0, -1.0], np.float32)  # on the boundary: not clipped
    _, _, _, _, info = e.step(acts)
    assert info["agent_0"]["clipped"] is True
    assert info["agent_1"]["clipped"] is False and info["agent_2"]["clipped"] is False
    # the clipped action acts as the boundary one
    e2 = parallel_env("fixed", max_cycles=5)
    e2.reset(seed=0)
    acts["agent_0"] = np.array([1.0, 0.0], np.float32)
    e2.step(acts)
    np.testing.assert_array_equal(e.batch.q, e2.batch.q)


def test_divergence_ends_episode_without_nan():
    e = parallel_env("fixed", state_bound=12.0, max_cycles=200)
    obs, _ = e.reset(seed=0)
    acts = {a: np.ones(2, np.float32) for a in e.agents}
    steps = 0
    while e.agents:
        obs, rew, term, trunc, info = e.step(acts)
        steps += 1
        assert all(np.all(np.isfinite(o)) for o in obs.values())
        assert all(np.isfinite(r) for r in rew.values())
    assert steps < 200
    assert all(term.values()) and not any(trunc.values())
    assert all(i["diverged"] is True for i in info.values())
    assert np.all(np.isfinite(e.state()))
    with pytest.raises(RuntimeError, match="reset"):
        e.step(acts)


def test_finished_agents_leave():
    e = parallel_env("switching", max_cycles=3)
    e.reset(seed=0)
    assert e.agents == e.possible_agents
    for k in range(3):
        assert len(e.agents) == 8
        _, _, term, trunc, info = e.step({a: np.zeros(2, np.float32) for a in e.agents})
        assert set(term) == set(e.possible_agents)
        assert all(v is (k == 2) for v in trunc.values())
        assert info["agent_0"]["t"] == pytest.approx(0.05 * (k + 1))
    assert e.agents == []
    e.reset()
    assert e.agents == e.possible_agents


def test_collision_terminates():
    # two agents pushed into each other under terminate_on_collision
    e = parallel_env("collision-complete", terminate_on_collision=True, max_cycles=200)
    e.reset(seed=0)
    q = e.batch.q[0]
    ended = None
    for _ in range(200):
        d = q[1] - q[0]
        acts = {a: np.zeros(2, np.float32) for a in e.agents}
        acts["agent_0"] = (d / np.linalg.norm(d)).astype(np.float32)
        acts["agent_1"] = (-d / np.linalg.norm(d)).astype(np.float32)
        _, _, term, _, info = e.step(acts)
        q = e.batch.q[0]
        if not e.agents:
            ended = info
            break
    assert ended is not None and all(term.values())
    hit = [a for a, i in ended.items() if i["collided"]]
    assert len(hit) >= 2, ended
    # flagged at the step where it happens: the swept (continuous) distance is below r even
    # when the two agents have passed through each other within the control period
    assert all(ended[a]["swept_min_pair_dist"] < 0.2 for a in hit)
    assert not ended["agent_0"]["diverged"]


def test_obs_and_spaces():
    e = parallel_env("collision-star")
    obs, _ = e.reset(seed=0)
    L = e.layout
    assert L.K == 15 and L.S == 15
    for a in e.agents:
        assert obs[a].dtype == np.float32 and obs[a] in e.observation_space(a)
    f = L.decode(obs["agent_0"])
    np.testing.assert_allclose(f["q"], e.batch.q[0, 0], rtol=1e-6)
    assert f["nbr_mask"].sum() == 15  # the star's centre
    f5 = L.decode(obs["agent_5"])
    assert f5["nbr_mask"].sum() == 1 and f5["nbr_weight"][0] == 1.0
    st = e.state()
    assert st.shape == e.state_space.shape and st.dtype == np.float32


def test_rgb_frames(tmp_path):
    e = parallel_env("collision-star", render_mode="rgb_array", max_cycles=40)
    from baselines.policies import ExpertPolicy

    pol = ExpertPolicy(e)
    obs, _ = e.reset(seed=0)
    frames = [e.render()]
    while e.agents:
        obs = e.step(pol.act(obs))[0]
        frames.append(e.render())
    for f in frames:
        assert isinstance(f, np.ndarray) and f.dtype == np.uint8 and f.ndim == 3
        assert f.shape[2] == 3
    assert not np.array_equal(frames[0], frames[-1])
    assert frames[0] is not frames[1]
    from PIL import Image

    Image.fromarray(frames[-1]).save("/tmp/env_frame.png")
    e.close()
    e.close()  # closing twice is fine


def test_render_without_mode_warns():
    e = parallel_env("fixed")
    e.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert e.render() is None
