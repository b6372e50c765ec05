"""Action maps (``action=``): a = 0 is the base law; decentralized (the map from the full state
equals the law from each agent's observation); bad specs name the option."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from baselines.evaluate import make_core, run_episodes, split_seeds
from baselines.policies import ExpertPolicy, expert_from_params, parse_policy_spec
from setagg_env.envs.actions import (
    GainsMap,
    ResidualMap,
    TorqueMap,
    make_action_map,
)
from setagg_env.kernels import env_step as fe

ENV = dict(scenario="fixed", randomize={"q0_range": 5.0}, max_cycles=60)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*sufficient condition of Proposition 1.*")
        yield


def _core(action, scenario="fixed", **kw):
    opts = {**ENV, "scenario": scenario, **kw, "action": action}
    b = make_core(opts, num_envs=3)
    b.reset(seeds=[0, 1, 2])
    return b


@pytest.mark.parametrize(
    "spec, scenario",
    [
        ({"type": "gains", "law": "control2", "k": 2, "position_gain": 2}, "fixed"),
        ({"type": "gains"}, "fixed"),  # the scenario's law (control1, k = 1)
        ({"type": "residual", "law": {"type": "control2", "k": 3}, "scale": 0.5}, "fixed"),
        (
            {
                "type": "gains",
                "law": {"type": "tracking", "R": 0.75, "v": 2.4},
                "k": 2,
                "position_gain": 2,
            },
            "collision-star",
        ),  # fmt: skip
    ],
)
def test_map_is_decentralized_and_zero_action_is_the_base_law(spec, scenario):
    """At several states along a random rollout: the map's torque from the full state equals the
    base law from each agent's observation (``ExpertPolicy.tau_batch``), for a = 0 and for random
    a (then with the gains each agent's own action sets)."""
    b = _core(spec, scenario)
    amap = b.action_map
    rng = np.random.default_rng(0)
    law_kw = {"law": amap.law.to_dict(), "k": amap.k, "position_gain": amap.position_gain}
    for _ in range(5):
        ctx = b.action_context()
        obs = b.observe(dtype=np.float64)
        expert = expert_from_params(b, law_kw, action_map=TorqueMap())
        np.testing.assert_allclose(
            amap.torque(np.zeros(b.q.shape), ctx), expert.tau_batch(obs), rtol=1e-9, atol=1e-9
        )
        a = rng.uniform(-1, 1, b.q.shape)
        if isinstance(amap, GainsMap):
            k, g = amap.gains(a)
            for i in range(b.n):  # agent i's torque uses only agent i's gains and its data
                ei = expert_from_params(
                    b,
                    {**law_kw, "k": float(k[0, i, 0]), "position_gain": float(g[0, i, 0])},
                    action_map=TorqueMap(),
                )
                np.testing.assert_allclose(
                    amap.torque(a, ctx)[0, i], ei.tau_batch(obs[0, i]), rtol=1e-9, atol=1e-9
                )
        else:
            np.testing.assert_allclose(
                amap.torque(a, ctx) - amap.torque(np.zeros_like(a), ctx),
                amap.scale * b.tau_max * a,
                atol=1e-9,
            )
        b.step(a)


@pytest.mark.skipif(not fe.ENABLED, reason="numba not installed")
@pytest.mark.parametrize("scenario", ["fixed", "switching"])
def test_compiled_control2_gains_map_is_the_numpy_path(scenario):
    """The compiled gains map (control2 on the arm) equals the law's numpy arithmetic at the
    same states, actions inside and beyond [-1, 1], other ranges and base gains; the env
    takes it on the numba backend and not on numpy."""
    spec = {"type": "gains", "law": "control2", "k": 1.5, "position_gain": 3.0,
            "k_range": 2.5, "gain_range": 8.0}  # fmt: skip
    b = _core(spec, scenario, randomize={"q0_range": 10.0, "set_shift": 2.0})
    amap, rng = b.action_map, np.random.default_rng(0)
    calls = []
    for _ in range(12):
        a = rng.uniform(-1.5, 1.5, b.q.shape)
        ctx = b.action_context()
        assert ctx.compiled and amap._compiled_control2(ctx)
        got = amap.torque(a, ctx)
        want = amap.law_torque(ctx, *amap.gains(a, *amap.base_gains(ctx)))
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12 * np.abs(want).max())
        calls.append(not np.array_equal(got, amap.law_torque(ctx)))  # the action matters
        b.step(a)
    assert all(calls)
    from dataclasses import replace

    from setagg_env.model.dynamics import TwoLinkArm

    theta = ctx.model.theta * np.linspace(0.8, 1.2, b.n)[:, None]  # one θ per agent (n, 3)
    ctx = replace(b.action_context(), model=TwoLinkArm(theta))
    a = rng.uniform(-1.5, 1.5, b.q.shape)
    want = amap.law_torque(ctx, *amap.gains(a, *amap.base_gains(ctx)))
    np.testing.assert_allclose(
        amap.torque(a, ctx), want, rtol=1e-13, atol=1e-12 * np.abs(want).max()
    )
    plain = _core(spec, scenario, backend="numpy")
    assert not plain.action_context().compiled


def test_gains_range_is_log_scaled_around_the_base():
    m = make_action_map({"type": "gains", "law": "control2", "k": 2, "position_gain": 2}, None)
    k, g = m.gains(np.array([[[-1.0, 1.0], [0.0, 0.0], [1.0, -1.0], [5.0, -5.0]]]))
    np.testing.assert_allclose(k[0, :, 0], [2 / 3, 2, 6, 6])
    np.testing.assert_allclose(g[0, :, 0], [8, 2, 0.5, 0.5])


def test_expert_in_gains_env_acts_zero_and_matches_the_torque_env():
    """The expert in a gains env whose base law it is: action 0, same episodes as in the torque
    env; the expert hands the torque env its raw (unclipped) proposal."""
    law = {"law": "control2", "k": 2, "position_gain": 2}
    seeds = split_seeds("test", 3)
    g_env = {**ENV, "action": {"type": "gains", **law}}
    b = make_core(g_env, 1)
    pol_g = expert_from_params(b, law)
    assert np.all(pol_g.act_batch(np.zeros((4, b.layout.size), np.float32)) == 0)
    r_g = run_episodes(pol_g, seeds, g_env)
    t_env = {**ENV, "action": "torque"}
    pol_t = expert_from_params(make_core(t_env, 1), law)
    r_t = run_episodes(pol_t, seeds, t_env)
    # the same episodes up to float32 rounding (the torque-space expert reads float32 observations
    # and hands over a float32 action; the map reads the float64 state)
    np.testing.assert_allclose(r_g.traj, r_t.traj, atol=1e-4)
    np.testing.assert_allclose(r_g.energy, r_t.energy, rtol=1e-4)
    assert r_g.success.tolist() == r_t.success.tolist()
    bt = _core("torque", tau_max=2.0)
    raw = ExpertPolicy(bt).act_batch(bt.observe())
    assert np.abs(raw).max() > 1.0  # unclipped: the env clips and flags
    info = bt.step(raw)[-1]
    assert info["clipped"].any() and np.abs(info["tau"]).max() <= 2.0


def test_expert_not_expressible_in_another_gains_space_is_refused():
    b = make_core({**ENV, "action": {"type": "gains", "law": "control2"}}, 1)
    with pytest.raises(ValueError, match="action=torque"):
        ExpertPolicy(b)  # control1 (the scenario's) in a control2 gains space


def test_residual_expert_on_another_law_reproduces_it():
    """In a residual space on control1, the control2 expert's correction gives control2's torque."""
    b = _core({"type": "residual", "scale": 2.0}, tau_max=1e6)
    pol = expert_from_params(b, {"law": "control2", "k": 2})
    a = pol.act_batch(b.observe(dtype=np.float64))
    tau = b.action_map.torque(a.astype(np.float64), b.action_context())
    ref = expert_from_params(b, {"law": "control2", "k": 2}, action_map=TorqueMap())
    np.testing.assert_allclose(
        tau, ref.tau_batch(b.observe(dtype=np.float64)), rtol=1e-5, atol=1e-6
    )


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("gain", r"action.type must be one of \['torque', 'gains', 'residual'\]"),
        (3, "action must be one of"),
        ({"gain_range": 8.0}, "has no 'type': an action option replaces the whole action"),
        ({"type": "gains", "kk": 2}, r"action: unknown key\(s\) \['kk'\]"),
        ({"type": "gains", "k": -1}, "action.k must be finite and > 0"),
        ({"type": "gains", "k": "2"}, "action.k must be a number"),
        ({"type": "gains", "k_range": 0.5}, "action.k_range must be finite and >= 1"),
        ({"type": "residual", "scale": 0}, "action.scale must be finite and > 0"),
        ({"type": "gains", "law": "control9"}, "action.law: law type must be one of"),
        ({"type": "torque", "k": 1}, r"unknown key\(s\) \['k'\]"),
    ],
)
def test_bad_action_specs_name_the_option(spec, match):
    with pytest.raises(ValueError, match=match):
        make_action_map(spec, None)


def test_string_names_and_objects():
    assert isinstance(make_action_map("torque"), TorqueMap)
    assert isinstance(make_action_map(None), TorqueMap)
    b = make_core({**ENV, "action": "residual"}, 1)
    assert isinstance(b.action_map, ResidualMap) and b.action_map.law.name == "control1"
    m = GainsMap(b.law)
    assert make_action_map(m) is m


def test_policy_spec_parser():
    assert parse_policy_spec("expert:law=control2,k=2,position_gain=4") == (
        "expert",
        {"law": "control2", "k": 2, "position_gain": 4},
    )
    assert parse_policy_spec("expert:k=1e-1")[1] == {"k": 0.1}  # YAML 1.2 floats
    assert parse_policy_spec("runs/a/model.zip") == ("runs/a/model.zip", {})
    with pytest.raises(ValueError, match="key=value"):
        parse_policy_spec("expert:k=2,oops")
    b = make_core(ENV, 1)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['kd'\]"):
        expert_from_params(b, {"kd": 2})
    with pytest.raises(ValueError, match="k must be a positive number"):
        expert_from_params(b, {"k": -2})
    pol = expert_from_params(b, {"law": "control2", "k": 2, "position_gain": 4})
    assert pol.label() == "expert:law=control2,k=2,position_gain=4"
