"""Reliability (issue 6): validation, collision safety in discrete time, robust stepping,
reproducibility (same process, fresh process, pickle round-trips), no leaks on reset."""

from __future__ import annotations

import hashlib
import pickle
import subprocess
import sys
import tracemalloc
import warnings

import cloudpickle
import gymnasium
import numpy as np
import pytest

import setagg_env as se
from setagg_env import control as ctl
from setagg_env import dynamics as dy
from setagg_env import graphs as gr
from setagg_env import sets as st
from setagg_env.envs.batch import BatchCore
from setagg_env.envs.gym_env import SetAggregationGymEnv
from setagg_env.envs.vec_env import SetAggVecEnv
from setagg_env.model.metrics import min_pair_distance
from setagg_env.scenarios.scenario import Scenario

# ----------------------------------------------------------------------------- 1. validation

FIXED = se.make_scenario("fixed")
EMPTY = FIXED.with_(sets=[st.Ball([0, 0], 1)] * 7 + [st.Ball([10, 10], 1)])
UNBOUNDED = FIXED.with_(sets=[st.HalfSpace([1, 0], 1)] * 8)
DISCONNECTED = FIXED.with_(graph=gr.from_edges(8, [(0, 1)]))


def _close_pair():
    sc = se.make_scenario("collision-star")
    q0 = sc.q0.copy()
    q0[1] = q0[0] + 0.1
    return sc.with_(q0=q0)


BAD = [
    ("radius", lambda: st.Ball([0, 0], -1.0)),
    ("radius", lambda: st.Ball([0, 0], np.inf)),
    ("center", lambda: st.Ball([np.nan, 0], 1.0)),
    ("lo", lambda: st.Box([1, 1], [0, 0])),
    ("semi_axes", lambda: st.Ellipse([0, 0], [1, -1])),
    ("r_in", lambda: st.Annulus([0, 0], -1, 2)),
    ("k", lambda: ctl.SetAggregation(k=0.0)),
    ("k", lambda: ctl.ModelBased(k=np.nan)),
    ("k", lambda: ctl.SetAggregation(k="a")),
    ("R must be > r", lambda: ctl.CollisionAvoiding(k=1.0, R=0.1, r=0.2)),
    ("r must be > 0", lambda: ctl.CollisionAvoiding(k=1.0, R=2.0, r=-0.2)),
    ("theta", lambda: dy.TwoLinkArm([np.nan, 1, 1])),
    ("mass", lambda: dy.PointMass(2, 0.0)),
    ("dim", lambda: dy.PointMass(0)),
    ("weights", lambda: gr.from_edges(3, [(0, 1)], weights=0.0)),
    ("weights", lambda: gr.from_edges(3, [(0, 1)], weights=np.inf)),
    ("symmetric", lambda: gr.from_adjacency([[0, 1], [2, 0]])),
    ("n must be", lambda: gr.complete(0)),
    ("n must be", lambda: gr.complete(1.5)),
    ("period", lambda: gr.Switching([gr.star(3), gr.complete(3)], period=0.0)),
    ("a_max", lambda: gr.TimeVarying(gr.complete(3), lambda t: 1.0, 2.0, 1.0)),
    ("q0", lambda: FIXED.with_(q0=np.zeros((3, 2)))),
    ("q0", lambda: FIXED.with_(q0=np.full((8, 2), np.nan))),
    ("qd0", lambda: FIXED.with_(qd0=np.full((8, 2), np.inf))),
    ("dt", lambda: FIXED.with_(dt=0.0)),
    ("t_final", lambda: FIXED.with_(t_final=-1.0)),
    ("graph must be", lambda: FIXED.with_(graph="ladder")),
    ("dynamics must be", lambda: FIXED.with_(dynamics="arm")),
    ("law must be", lambda: FIXED.with_(law="control1")),
    ("sets has 3", lambda: FIXED.with_(sets=[st.Ball([0, 0], 1)] * 3)),
    ("dim", lambda: FIXED.with_(sets=[st.Ball([0, 0, 0], 1)] * 8)),
    ("dt", lambda: se.simulate(FIXED, dt=-1.0)),
    ("t_final", lambda: se.simulate(FIXED, t_final=np.nan)),
    ("method", lambda: se.simulate(FIXED, method="euler")),
    ("control_dt", lambda: se.simulate(FIXED, t_final=0.1, control_dt=0.015)),
    ("law must be", lambda: se.simulate(FIXED, law="control1")),
    ("dt", lambda: se.parallel_env(dt=0.0)),
    ("dt", lambda: se.parallel_env(dt=np.nan)),
    ("substeps", lambda: se.parallel_env(substeps=0)),
    ("tau_max", lambda: se.parallel_env(tau_max=-1.0)),
    ("max_cycles", lambda: se.parallel_env(max_cycles=0)),
    ("unknown option", lambda: se.parallel_env(foo=1)),
    ("unknown reward key", lambda: se.parallel_env(reward={"foo": 1})),
    ("reward must be a dict", lambda: se.parallel_env(reward=3)),
    ("reward.x0", lambda: se.parallel_env(reward={"x0": -1.0})),
    ("unknown randomize key", lambda: se.parallel_env(randomize={"foo": 1})),
    ("randomize.q0_range", lambda: se.parallel_env(randomize={"q0_range": np.nan})),
    ("randomize must be", lambda: se.parallel_env(randomize=3)),
    ("sensing_radius", lambda: se.parallel_env(scenario="collision-star", sensing_radius=-1)),
    (
        "sensing_radius must be > safety_radius",
        lambda: se.parallel_env(scenario="collision-star", sensing_radius=0.1),
    ),
    ("state_bound", lambda: se.parallel_env(state_bound=1e300)),
    ("neighbor_slots", lambda: se.parallel_env(neighbor_slots=-1)),
    ("terminate_on_collision", lambda: se.parallel_env(terminate_on_collision="yes")),
    ("scenario must be", lambda: se.parallel_env(scenario="nope")),
    ("num_envs", lambda: SetAggVecEnv(num_envs=0)),
    ("dt", lambda: SetAggregationGymEnv(dt=-1.0)),
    ("render_mode", lambda: se.parallel_env(render_mode="x")),
    # Assumption 1: errors naming the sets, in simulate and in the envs
    (r"X_0 is empty.*sets\[0\].*sets\[7\]", lambda: se.simulate(EMPTY, t_final=0.1)),
    (r"X_0 is empty.*sets\[0\].*sets\[7\]", lambda: se.parallel_env(scenario=EMPTY)),
    ("X_0 must be bounded", lambda: se.simulate(UNBOUNDED, t_final=0.1)),
    ("X_0 must be bounded", lambda: SetAggVecEnv(scenario=UNBOUNDED)),
    # control3: initial pairs within r
    ("agents 0 and 1 .*safety radius", lambda: se.simulate(_close_pair(), t_final=0.1)),
    ("agents 0 and 1 .*safety radius", lambda: se.parallel_env(scenario=_close_pair())),
    (
        "min_separation must be > the safety radius",
        lambda: se.parallel_env(scenario="collision-star", randomize={"min_separation": 0.1}),
    ),
    (
        "randomize.q0_range=1: drawing n=16 agents",  # decided at construction (issue 12)
        lambda: se.parallel_env(scenario="collision-star", randomize={"q0_range": 1.0}),
    ),
]


@pytest.mark.parametrize("match, make", BAD, ids=[f"{i}-{m[:24]}" for i, (m, _) in enumerate(BAD)])
def test_bad_input_raises_value_error_naming_it(match, make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match=match):
            make()


@pytest.mark.parametrize(
    "make",
    [
        lambda: se.simulate(DISCONNECTED, t_final=0.05),
        lambda: se.parallel_env(scenario=DISCONNECTED),
        lambda: BatchCore(scenario=DISCONNECTED, num_envs=2),
    ],
)
def test_disconnected_graph_warns_naming_the_theorem(make):
    with pytest.warns(UserWarning, match="Theorem 1 needs a connected"):
        make()


def test_randomized_placements_are_valid_under_control3():
    b = BatchCore(scenario="collision-complete", randomize={"q0_range": 4.0}, num_envs=8)
    for s in range(25):
        b.reset(seeds=list(range(8 * s, 8 * s + 8)))
        assert np.all(min_pair_distance(b.q) > 2 * b.r)  # default min_separation = 2r
        assert np.all(np.isfinite(b.observe()))


# ----------------------------------------------------------------------------- 2. collisions


def collision_scenario(seed: int) -> Scenario:
    """A random control3 scenario: n in 4..16, star/complete/random graph, boxes or balls
    around a common centre, k in [0.5, 2], agents packed 1.5 r apart and moving inwards."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 17))
    r = float(rng.uniform(0.1, 0.25))
    R = float(rng.uniform(2.0, 3.0)) * r
    k = float(rng.uniform(0.5, 2.0))
    kind = ("star", "complete", "random")[seed % 3]
    if kind == "star":
        g = gr.star(n, center=int(rng.integers(n)))
    elif kind == "complete":
        g = gr.complete(n)
    else:
        g = gr.erdos_renyi(n, 0.4, rng=rng, connected=True)
    c = rng.uniform(-1, 1, 2)
    if seed % 2:
        sets = [st.Box(c - rng.uniform(0.2, 1, 2), c + rng.uniform(0.2, 1, 2)) for _ in range(n)]
    else:
        sets = [st.Ball(c + rng.uniform(-0.3, 0.3, 2), rng.uniform(0.5, 1.2)) for _ in range(n)]
    half = 1.5 * r * np.sqrt(n) + 0.5
    for _ in range(10_000):
        q0 = c + rng.uniform(-half, half, (n, 2))
        if min_pair_distance(q0) > 1.5 * r:
            break
    qd0 = -rng.uniform(0.5, 2.0) * (q0 - c)  # drive them together
    model = dy.TwoLinkArm() if (n <= 6 and seed % 10 == 0) else dy.PointMass(2, rng.uniform(0.5, 2))
    return Scenario(
        model,
        sets,
        g,
        q0,
        qd0,
        ctl.CollisionAvoiding(k=k, R=R, r=r),
        # a whole number of steps (simulate refuses a t_final that is not; same runs as before)
        t_final=0.02 * round(float(rng.uniform(0.8, 1.2)) / 0.02),
        dt=0.02,
        name=f"random-collision-{seed}",
    )


def test_simulate_never_crosses_r_over_200_random_collision_scenarios():
    ratios, closer = [], 0
    with warnings.catch_warnings():
        warnings.simplefilter(
            "ignore", UserWarning
        )  # random graphs may void Theorem 3's hypotheses
        for seed in range(200):
            sc = collision_scenario(seed)
            roll = se.simulate(sc)
            assert np.all(np.isfinite(roll.q)), sc.name
            d = min_pair_distance(roll.q)
            ratios.append(d.min() / sc.law.r)
            closer += d.min() < 0.99 * d[0]
    worst = int(np.argmin(ratios))
    msg = f"smallest distance {ratios[worst]:.4f} r (scenario {worst})"
    print(msg)
    assert ratios[worst] > 1.0, msg
    assert closer >= 100, f"only {closer}/200 scenarios brought a pair closer than it started"


def _head_on(**options):
    sc = Scenario(
        dy.PointMass(),
        [st.Ball([0, 0], 1.0)] * 3,
        gr.complete(3),
        [[-1.0, 0.0], [1.0, 0.0], [0.0, 8.0]],
        qd0=[[40.0, 0.0], [-40.0, 0.0], [0.0, 0.0]],
        law=ctl.CollisionAvoiding(k=1.0, R=0.5, r=0.2),
        name="head-on",
    )
    return se.parallel_env(scenario=sc, dt=0.05, substeps=1, **options)


def test_pass_through_within_one_control_period_is_a_collision():
    e = _head_on(terminate_on_collision=True)
    e.reset()
    acts = {a: np.array([1.0, 0.0] if a == "agent_0" else [-1.0, 0.0]) for a in e.agents}
    _, _, term, _, info = e.step(acts)
    q = e.batch.q[0]
    assert q[0, 0] > q[1, 0] + 0.4  # swapped sides: never within r at a sampled instant
    assert info["agent_0"]["collided"] and info["agent_1"]["collided"]
    assert not info["agent_2"]["collided"]
    assert term["agent_0"]


# ----------------------------------------------------------------------------- 3. stepping


def test_divergence_ends_the_episode_with_a_flag_never_nan():
    e = se.parallel_env(scenario="fixed", state_bound=20.0, tau_max=1e4)
    obs, _ = e.reset(seed=0)
    for _ in range(50):
        obs, _, term, _, info = e.step({a: np.ones(2) for a in e.agents})
        assert all(np.all(np.isfinite(o)) for o in obs.values())
        if any(term.values()):
            break
    assert info["agent_0"]["diverged"] and term["agent_0"] and e.agents == []
    b = BatchCore(scenario="fixed", num_envs=2)
    b.reset()
    b.q[1] = np.nan  # a non-finite state (e.g. from a user model) is caught as well
    obs, _, term, _, info = b.step(np.zeros((2, 8, 2)))
    assert info["diverged"].tolist() == [False, True] and term[1] and not term[0]


def test_divergence_pays_the_rest_of_the_episode_at_reward_diverged():
    """``reward.diverged = w``: the env that diverges on step s pays ``w·dt·(max_cycles − s)`` per
    agent on that step (``info["r_diverged"]``), the other env and ``w = 0`` nothing."""
    rewards, infos = [], []
    for w in (0.0, 7.0):
        b = BatchCore(scenario="fixed", num_envs=2, max_cycles=30, reward={"diverged": w})
        b.reset(seeds=[3, 4])
        b.step(np.zeros((2, 8, 2)))
        b.q[1] = 2 * b.state_bound  # finite, out of bounds: the step diverges
        _, r, term, _, info = b.step(np.zeros((2, 8, 2)))
        assert term.tolist() == [False, True] and np.isfinite(r).all()
        rewards.append(r)
        infos.append(info["r_diverged"])
    np.testing.assert_array_equal(infos[0], 0.0)
    np.testing.assert_array_equal(rewards[1][0], rewards[0][0])
    np.testing.assert_allclose(rewards[1][1] - rewards[0][1], -7.0 * b.dt * (30 - 2), rtol=1e-12)
    np.testing.assert_allclose(infos[1][1], -7.0 * b.dt * 28)
    np.testing.assert_array_equal(infos[1][0], 0.0)


@pytest.mark.parametrize(
    "actions, match",
    [
        ({"agent_0": np.zeros(2)}, "missing action for agent 'agent_1'"),
        ({**{f"agent_{i}": np.zeros(2) for i in range(8)}, "agent_9": np.zeros(2)}, "agent_9"),
        ({**{f"agent_{i}": np.zeros(2) for i in range(7)}, "agent_7": np.zeros(3)}, "agent_7"),
        ({**{f"agent_{i}": np.zeros(2) for i in range(7)}, "agent_7": ["a", "b"]}, "agent_7"),
        ({**{f"agent_{i}": np.zeros(2) for i in range(7)}, "agent_7": [np.nan, 0]}, "agent_7"),
        ([np.zeros(2)] * 8, "dict"),
    ],
)
def test_parallel_env_bad_actions_name_the_agent(actions, match):
    e = se.parallel_env()
    e.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        e.step(actions)


def test_vec_env_bad_actions_name_the_slot_and_clipping_is_flagged():
    v = SetAggVecEnv(num_envs=2, scenario="fixed")
    v.reset()
    a = np.zeros((16, 2))
    a[5, 1] = np.inf
    with pytest.raises(ValueError, match=r"slots \[5\]"):
        v.step(a)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((15, 2)))
    with pytest.raises(ValueError, match="numeric"):
        v.step(np.full((16, 2), "x"))
    a = np.zeros((16, 2))
    a[3] = 5.0
    _, _, _, infos = v.step(a)
    assert infos[3].get("clipped") and not infos[2].get("clipped")
    e = se.parallel_env()
    e.reset(seed=0)
    _, _, _, _, info = e.step(
        {a: np.full(2, 3.0) if a == "agent_2" else np.zeros(2) for a in e.agents}
    )
    assert info["agent_2"]["clipped"] and not info["agent_1"]["clipped"]


# ----------------------------------------------------------------------------- 4. reproducibility

OPTS = {
    "scenario": "collision-star",
    "randomize": {"q0_range": 6.0, "qd0_range": 0.5},
    "max_cycles": 6,
}


def _digest(env, seed=3, steps=6):
    """Hash of all observations and rewards of a random-action episode (actions seeded too)."""
    h = hashlib.sha256()
    rng = np.random.default_rng(seed)
    if isinstance(env, SetAggVecEnv):
        env.seed(seed)
        h.update(env.reset().tobytes())
        for _ in range(steps):
            o, r, _, _ = env.step(rng.uniform(-1.2, 1.2, (env.num_envs, 2)))
            h.update(o.tobytes() + r.tobytes())
        return h.hexdigest()
    if isinstance(env, gymnasium.Env):
        o, _ = env.reset(seed=seed)
        h.update(o.tobytes())
        for _ in range(steps):
            o, r, *_ = env.step(rng.uniform(-1.2, 1.2, env.action_space.shape))
            h.update(o.tobytes() + np.float64(r).tobytes())
        return h.hexdigest()
    if hasattr(env, "agent_iter"):  # AEC
        env.reset(seed=seed)
        for _agent in env.agent_iter(max_iter=steps * env.num_agents):
            o, r, term, trunc, _ = env.last()
            h.update(o.tobytes() + np.float64(r).tobytes())
            env.step(None if term or trunc else rng.uniform(-1.2, 1.2, 2))
        return h.hexdigest()
    obs, _ = env.reset(seed=seed)
    for a in sorted(obs):
        h.update(obs[a].tobytes())
    for _ in range(steps):
        if not env.agents:
            break
        obs, rew, *_ = env.step({a: rng.uniform(-1.2, 1.2, 2) for a in env.agents})
        for a in sorted(obs):
            h.update(obs[a].tobytes() + np.float64(rew[a]).tobytes())
    return h.hexdigest()


MAKERS = {
    "parallel": lambda: se.parallel_env(**OPTS),
    "aec": lambda: se.env(**OPTS),
    "gym": lambda: gymnasium.make("setagg_env/SetAggregation-v0", **OPTS),
    "vec": lambda: SetAggVecEnv(num_envs=3, **OPTS),
}


@pytest.mark.parametrize("kind", list(MAKERS))
def test_same_seed_same_episode_in_process_and_after_pickling(kind):
    env = MAKERS[kind]()
    ref = _digest(env)
    assert _digest(env) == ref  # same env, again
    assert _digest(MAKERS[kind]()) == ref  # a fresh env
    assert _digest(env, seed=4) != ref
    for mod in (pickle, cloudpickle):
        env.reset(seed=11) if not isinstance(env, SetAggVecEnv) else env.reset()
        clone = mod.loads(mod.dumps(env))
        assert _digest(clone) == ref, mod.__name__


def test_same_seed_same_episode_in_a_fresh_process():
    code = (
        "import warnings; warnings.simplefilter('ignore');"
        "import tests.test_reliability as t;"
        "print(*(t._digest(t.MAKERS[k]()) for k in t.MAKERS))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split() == [_digest(MAKERS[k]()) for k in MAKERS]


def test_rendering_env_pickles_and_rebuilds_its_renderer():
    pytest.importorskip("pygame")
    e = se.parallel_env(render_mode="rgb_array")
    e.reset(seed=0)
    frame = e.render()
    clone = cloudpickle.loads(cloudpickle.dumps(e))
    assert np.array_equal(clone.render(), frame)
    clone.close()
    e.close()


def test_reset_many_times_without_close_does_not_leak():
    env = se.parallel_env(scenario="collision-star", randomize=True)
    for s in range(200):  # warm caches
        env.reset(seed=s)
    tracemalloc.start()
    try:
        base = tracemalloc.take_snapshot()
        for s in range(2000):
            env.reset(seed=s)
        grown = sum(d.size_diff for d in tracemalloc.take_snapshot().compare_to(base, "filename"))
    finally:
        tracemalloc.stop()
    assert grown < 256 * 1024, f"memory grew by {grown} bytes over 2000 resets"
