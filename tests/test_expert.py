"""The expert policy: decentralized (observations only) yet equal to the full-state law; in the
env it reproduces ``sa.simulate`` with sample-and-hold; it aggregates where its theorem says.

Steps (spec §7): sample-and-hold of control1/control3 on the arm needs ``k·dt·37 < 2``
(dt < 0.054 for k = 1); control2 cancels M and needs ``k·dt < 2`` (dt < 0.4 for k = 5).
control3's barrier additionally needs a control period short enough that no pair jumps the
barrier at the transient speeds: dt = 0.01 on collision-star, dt = 0.002 on collision-complete
(whose all-to-all attraction drives the agents together at |q̇| ≈ 100; dt = 0.005 diverges).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import setagg_env as sa
from baselines.policies import ExpertPolicy
from setagg_env.envs.env import parallel_env

ARM_MINV = 37.0  # spec §7: largest eigenvalue of M^-1 of the paper's arm
BIG_TAU = 1e6  # never clips


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*non-convex.*")
        warnings.filterwarnings("ignore", message=".*sufficient condition of Proposition 1.*")
        yield


def _obs_array(e, obs):
    return np.stack([obs[a] for a in e.agents])


def _act_dict(e, act):
    return {a: act[i].astype(np.float32) for i, a in enumerate(e.agents)}


def _run_expert(e, seed=0, each=None):
    """Roll the expert (from observations) to the end; ``each(obs_array)`` before every step.
    Returns the info dicts of every step."""
    pol = ExpertPolicy(e)
    obs, _ = e.reset(seed=seed)
    infos = []
    while e.agents:
        o = _obs_array(e, obs)
        if each is not None:
            each(o)
        obs, _, term, _, info = e.step(_act_dict(e, pol.act_batch(o)))
        infos.append(info)
        assert not any(term.values()), info["agent_0"]
    return infos


def _max(info, key):
    return max(i[key] for i in info.values())


# --------------------------------------------------------------------------- decentralization


@pytest.mark.parametrize(
    ("scenario", "opts"),
    [
        ("fixed", dict(dt=0.02, substeps=2, max_cycles=150)),
        ("switching", dict(dt=0.1, substeps=5, max_cycles=120)),  # graph switches at 5, 10 s
        ("collision-complete", dict(dt=0.002, substeps=1, max_cycles=300)),
        ("collision-star", dict(dt=0.01, substeps=2, max_cycles=150, randomize=dict(q0_range=4))),
    ],
)
@pytest.mark.parametrize("tau_max", [BIG_TAU, 20.0, 2.0])
def test_expert_from_observations_equals_full_state_law(scenario, opts, tau_max):
    """At every step: the expert's action from the observations alone equals the law's action
    from the full state (``BatchCore.expert_action``). Exactly (1e-6, in fact ~1e-12) from the
    observation's values before the float32 rounding; from the float32 observations the agents
    really get, within float32 precision of the torque (relative 1e-5)."""
    e = parallel_env(scenario, tau_max=tau_max, **opts)
    b = e.batch
    pol = ExpertPolicy(e)
    saturated = []

    def each(o):
        ref = b.expert_action()[0]
        o64 = b.observe(dtype=np.float64)[0]
        np.testing.assert_array_equal(o, o64.astype(np.float32))  # o is what the env returned
        a64 = np.clip(pol.tau_batch(o64) / b.tau_max, -1, 1)
        np.testing.assert_allclose(a64, ref, atol=1e-6, rtol=0)
        # the expert hands the env its raw proposal; clipped, it is the law's applied action
        np.testing.assert_allclose(np.clip(pol.act_batch(o64), -1, 1), ref, atol=1e-6, rtol=0)
        tau_full = b.law(b.q, b.qd, b.offset(b.q), b.adjacency(), b.model)[0]
        scale = 1.0 + np.abs(tau_full).max()
        assert (
            np.abs(
                np.clip(pol.tau_batch(o), -b.tau_max, b.tau_max)
                - np.clip(tau_full, -b.tau_max, b.tau_max)
            ).max()
            <= 1e-5 * scale
        )
        saturated.append(np.mean(np.abs(ref) >= 1.0))

    _run_expert(e, each=each)
    if tau_max == BIG_TAU:
        assert max(saturated) == 0.0
    if tau_max == 2.0:
        assert max(saturated) > 0.1  # the clipped regime is really exercised


# --------------------------------------------------------------------------- env == simulate


@pytest.mark.parametrize(
    ("scenario", "dt", "substeps", "T"),
    [("fixed", 0.02, 4, 10.0), ("switching", 0.05, 5, 20.0)],
)
def test_env_expert_matches_simulate(scenario, dt, substeps, T):
    steps = int(round(T / dt))
    e = parallel_env(scenario, dt=dt, substeps=substeps, tau_max=BIG_TAU, max_cycles=steps)
    qs = []
    ts = []
    _run_expert(e, each=lambda o: (qs.append(e.batch.q[0].copy()), ts.append(e.batch.t[0])))
    qs.append(e.batch.q[0].copy())
    ts.append(e.batch.t[0])
    sc = sa.make_scenario(scenario)
    roll = sa.simulate(sc, sc.law, t_final=T, dt=dt / substeps, control_dt=dt)
    # simulate records every control period: roll.t[k] = k·dt, the env's t after k steps
    assert roll.q.shape[0] == steps + 1 == len(qs)
    np.testing.assert_allclose(np.asarray(ts), roll.t, atol=1e-9)
    q_env = np.asarray(qs)
    err = np.abs(q_env - roll.q).max(axis=(1, 2))
    assert err[-1] < 1e-3, err[-1]
    assert err.max() < 1e-3, (err.max(), int(err.argmax()))


# --------------------------------------------------------------------------- reaching X_0


def _stable(law, dt):
    if law.name == "control2":
        return law.k * dt < 2
    return law.k * dt * ARM_MINV < 2


@pytest.mark.parametrize(
    ("scenario", "dt", "substeps", "T", "tau_max"),
    [
        ("fixed", 0.05, 5, 30.0, BIG_TAU),
        ("fixed", 0.05, 5, 30.0, 20.0),  # the default torque limit: saturates early, still reaches
        ("nonconvex-hull", 0.05, 5, 30.0, BIG_TAU),
        ("switching", 0.1, 5, 300.0, BIG_TAU),  # k = 5 overdamps: slow (spec §5)
    ],
)
def test_expert_reaches_x0(scenario, dt, substeps, T, tau_max):
    steps = int(round(T / dt))
    e = parallel_env(scenario, dt=dt, substeps=substeps, tau_max=tau_max, max_cycles=steps)
    assert _stable(e.batch.law, dt)
    infos = _run_expert(e)
    d = np.array([_max(i, "dist_to_x0") for i in infos])
    last = infos[-1]
    assert d[-1] < e.batch.eps, d[-1]
    assert all(i["at_target"] for i in last.values())  # within eps of X_0 and of each other
    assert _max(last, "speed") < 0.05
    # distance to X_0 trends down: each later third of the run ends no farther than the earlier
    marks = d[[steps // 3 - 1, 2 * steps // 3 - 1, steps - 1]]
    assert marks[0] >= marks[1] >= marks[2], marks
    # the expert hands the env its raw proposal: flagged where it leaves the torque box
    # (tau_max = 20 saturates early), never with the unbounded torque
    assert any(_max(i, "clipped") for i in infos) == (tau_max != BIG_TAU)


def test_expert_nonconvex_does_not_aggregate():
    """The paper's negative result: projecting onto annuli, agents neither reach their sets nor
    agree (the env's X_0 there is the hulls' one, used for the reward)."""
    e = parallel_env("nonconvex", tau_max=BIG_TAU, max_cycles=600)
    last = _run_expert(e)[-1]
    assert not all(i["at_target"] for i in last.values())
    assert _max(last, "dist_to_own_set") > 0.1


@pytest.mark.parametrize(
    ("scenario", "dt", "substeps", "T", "bound"),
    [
        ("collision-star", 0.01, 2, 40.0, 2.5),  # continuous reference: 2.25 at 40 s
        ("collision-complete", 0.002, 1, 15.0, 1.6),  # continuous reference: 1.2–1.5
    ],
)
def test_expert_collision_settles_near_x0(scenario, dt, substeps, T, bound):
    """control3 settles *near* X_0 (Theorem 3's ultimate bound), not within eps: the barrier
    keeps 16 agents more than r apart, and pairs within R repel."""
    steps = int(round(T / dt))
    e = parallel_env(scenario, dt=dt, substeps=substeps, tau_max=BIG_TAU, max_cycles=steps)
    assert _stable(e.batch.law, dt)
    infos = _run_expert(e)
    r = e.batch.r
    assert min(min(i["min_pair_dist"] for i in info.values()) for info in infos) > r
    assert not any(_max(i, "collided") for i in infos)
    last = infos[-1]
    assert _max(last, "dist_to_x0") < bound
    assert _max(last, "speed") < 0.3


def _sched_env(**kw):
    from baselines.evaluate import make_core

    return make_core({"scenario": "switching", "randomize": {"q0_range": 10.0, "set_shift": 2.0},
                      "dt": 0.1, "max_cycles": 60, **kw}, num_envs=4)  # fmt: skip


def test_gain_schedule_limits_are_the_constant_laws_and_it_equals_the_gains_map():
    """``GainSchedule``: a threshold no error reaches is the law's own gains, one every error
    exceeds is the far gains (bit for bit); in between, the expert's torque from observations
    equals the ``"gains"`` action map fed the schedule's per-agent gains (the full-state path)."""
    from setagg_env.envs.actions import make_action_map
    from setagg_env.model import control as ctl

    b = _sched_env()
    b.reset(seeds=[0, 1, 2, 3])
    obs = b.observe()
    law = ctl.ModelBased(k=3.0)

    def tau(schedule=None, k=3.0, g=8.0):
        return ExpertPolicy(
            b, law=ctl.ModelBased(k=k), position_gain=g, schedule=schedule
        ).tau_batch(obs)

    assert np.array_equal(tau(ctl.GainSchedule(2.0, 1.0, 1e12)), tau())
    np.testing.assert_allclose(
        tau(ctl.GainSchedule(2.0, 1.0, 1e-12)), tau(k=2.0, g=1.0), rtol=1e-12, atol=1e-12
    )
    f = b.layout.decode(obs)
    e = b.layout.schedule_error(f)
    sched = ctl.GainSchedule(2.0, 1.0, float(np.median(e)))  # both regimes present
    assert 0 < (e > sched.threshold).mean() < 1
    k_i, g_i = sched.gains(e, 3.0, 8.0)
    amap = make_action_map(
        {"type": "gains", "law": law.to_dict(), "k": 3.0, "position_gain": 8.0, "gain_range": 8.0}
    )
    a = np.concatenate(
        [np.log(k_i / 3.0) / np.log(amap.k_range), np.log(g_i / 8.0) / np.log(amap.gain_range)], -1
    )
    ctx = b.action_context()
    np.testing.assert_allclose(tau(sched), amap.torque(a, ctx), rtol=1e-5, atol=1e-4)  # float32 obs
    # a gains map around the scheduled law: a = 0 is that law, and the expert acts 0 in it
    sd = {"far_k": 2.0, "far_gain": 1.0, "threshold": sched.threshold}
    smap = make_action_map({**amap.describe(), "schedule": sd})
    assert smap.describe()["schedule"] == sd
    np.testing.assert_allclose(tau(sched), smap.torque(np.zeros_like(a), ctx), rtol=1e-5, atol=1e-4)
    pol = ExpertPolicy(b, law=law, position_gain=8.0, schedule=sd, action_map=smap)
    assert not pol.act_batch(obs).any()
    with pytest.raises(ValueError, match="action.schedule must be a dict with exactly the keys"):
        make_action_map({"type": "gains", "law": "control2", "schedule": {"far_k": 2.0}})
    with pytest.raises(ValueError, match="schedule.threshold must be finite and > 0"):
        make_action_map({"type": "gains", "law": "control2", "schedule": {**sd, "threshold": 0}})


def test_gain_schedule_spec_refuses_partial_or_bad_parameters():
    from baselines.evaluate import make_policy

    env = {"scenario": "fixed", "randomize": {"q0_range": 5.0}}
    p = make_policy("expert:law=control2,k=3,position_gain=8,far_k=2,far_gain=1,threshold=1", env)
    assert p.label() == "expert:law=control2,k=3,position_gain=8,far_k=2,far_gain=1,threshold=1"
    with pytest.raises(ValueError, match=r"needs all of .*add \['threshold'\]"):
        make_policy("expert:law=control2,far_k=2,far_gain=1", env)
    with pytest.raises(ValueError, match="far_gain must be > 0"):
        make_policy("expert:law=control2,far_k=2,far_gain=-1,threshold=1", env)


def test_gain_schedule_beats_both_its_constant_laws_on_seeded_episodes():
    """On randomized ``fixed`` (16 validation seeds) the schedule far (k 2, gain 1) → near (k 3,
    gain 8) reaches ε sooner than its far law and uses less energy than its near law, both with
    success 1: the transient is cheap at low gains, the consensus tail fast at high gains."""
    from baselines.evaluate import make_policy, run_episodes, split_seeds

    env = {
        "scenario": "fixed",
        "randomize": {"q0_range": 10.0, "set_shift": 2.0},
        "max_cycles": 800,
    }
    seeds = split_seeds("validation", 16)
    s = {name: run_episodes(make_policy(spec, env), seeds, env).summary() for name, spec in {
        "sched": "expert:law=control2,k=3,position_gain=8,far_k=2,far_gain=1,threshold=1",
        "far": "expert:law=control2,k=2,position_gain=1",
        "near": "expert:law=control2,k=3,position_gain=8"}.items()}  # fmt: skip
    assert s["sched"]["success_rate"] == 1.0 and s["far"]["success_rate"] == 1.0
    assert s["sched"]["time_to_eps_mean"] < 0.8 * s["far"]["time_to_eps_mean"]
    assert s["sched"]["energy_mean"] < 0.5 * s["near"]["energy_mean"]
