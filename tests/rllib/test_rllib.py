"""RLlib extra: env check, one PPO iteration through the CLI code, the checkpoint as a Policy.

Runs in the venv of ``.ci/rllib.sh`` (``pip install -e ".[rllib,dev]"``); skipped where ray's
RLlib is not installed.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no report to Ray's makers

_OWN_VENV = (
    "needs the rllib extra, which lives in its own venv (ray pins gymnasium): bash .ci/rllib.sh"
)
pytest.importorskip("ray", reason=_OWN_VENV)
pytest.importorskip("ray.rllib", reason=_OWN_VENV)
pytest.importorskip("torch", reason="needs torch (pip install torch==2.13.0)")

import ray  # noqa: E402
from ray.rllib.env.multi_agent_env import MultiAgentEnv  # noqa: E402
from ray.rllib.utils.pre_checks.env import check_multiagent_environments  # noqa: E402

from baselines.policies import ExpertPolicy  # noqa: E402
from baselines.rllib_policy import RLlibPolicy, is_rllib_checkpoint, resolve_module_dir  # noqa: E402
from setagg_env.envs.env import parallel_env  # noqa: E402
from training import rllib_train  # noqa: E402

pytestmark = [pytest.mark.rllib, pytest.mark.timeout(600)]

ROOT = Path(__file__).resolve().parents[2]
MAX_CYCLES = 50


# --------------------------------------------------------------------------- env + CLI
@pytest.mark.parametrize(
    "options",
    [
        {"scenario": "fixed", "max_cycles": MAX_CYCLES},
        {"scenario": "switching", "max_cycles": MAX_CYCLES},
        {"scenario": "collision-star", "max_cycles": MAX_CYCLES},
        {"scenario": "fixed", "max_cycles": MAX_CYCLES, "randomize": True},
    ],
    ids=lambda o: "-".join(f"{v}" for v in o.values()),
)
def test_env_passes_rllib_multiagent_check(options):
    env = rllib_train.env_creator(options)
    assert isinstance(env, MultiAgentEnv)
    check_multiagent_environments(env)  # raises on any problem
    assert set(env.possible_agents) == set(env.par_env.possible_agents)
    env.close()


def test_wrapped_episode_truncates_all_agents():
    env = rllib_train.env_creator({"scenario": "fixed", "max_cycles": 5})
    obs, _ = env.reset(seed=3)
    assert set(obs) == set(env.possible_agents)
    for t in range(5):
        act = {a: env.action_space[a].sample() for a in obs}
        obs, rew, term, trunc, _ = env.step(act)
        assert all(math.isfinite(r) for r in rew.values())
        assert trunc["__all__"] == (t == 4) and not term["__all__"]


def test_parse_options():
    opts = rllib_train.parse_options(
        ["randomize=true", "reward.x0=2", "reward.nbr=0.25", "sensed_slots=3", "dt=0.1"]
    )
    assert opts == {
        "randomize": True,
        "reward": {"x0": 2, "nbr": 0.25},
        "sensed_slots": 3,
        "dt": 0.1,
    }
    assert rllib_train.parse_options(["randomize={q0_range: 5}"]) == {"randomize": {"q0_range": 5}}
    with pytest.raises(ValueError, match="key=value"):
        rllib_train.parse_options(["oops"])


def test_help_lists_every_option_with_its_default():
    out = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout
    flat = " ".join(out.split())
    for opt in [
        "--scenario",
        "--iterations",
        "--num-env-runners",
        "--address",
        "--out",
        "--seed",
        "--train-batch-size",
        "--minibatch-size",
        "--num-epochs",
        "--lr",
        "--max-cycles",
        "--option",
    ]:
        assert opt in flat, opt
    n_options = len([a for a in rllib_train.build_parser()._actions if a.dest != "help"])
    assert flat.count("(default:") == n_options  # every option shows its default


def test_bad_option_is_a_clear_cli_error():
    r = subprocess.run(
        [sys.executable, "-m", "training.rllib_train", "--option", "nonsense"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "key=value" in r.stderr


# --------------------------------------------------------------------------- training
@pytest.fixture(scope="module")
def local_ray():
    started = not ray.is_initialized()
    if started:
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    if started:
        ray.shutdown()


@pytest.fixture(scope="module")
def trained_run(local_ray, tmp_path_factory):
    out = tmp_path_factory.mktemp("rllib") / "run"
    args = rllib_train.build_parser().parse_args(
        [
            "--scenario",
            "fixed",
            "--iterations",
            "1",
            "--num-env-runners",
            "1",
            "--train-batch-size",
            "200",
            "--minibatch-size",
            "50",
            "--num-epochs",
            "1",
            "--max-cycles",
            str(MAX_CYCLES),
            "--hidden",
            "32,32",
            "--seed",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    info = rllib_train.train(args)
    return out, info


def test_one_iteration_writes_config_metrics_checkpoint(trained_run):
    out, info = trained_run
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["policy_id"] == "shared" and cfg["algo"] == "ppo"
    assert cfg["env_options"] == {"scenario": "fixed", "max_cycles": MAX_CYCLES}
    assert cfg["args"]["train_batch_size"] == 200 and cfg["obs_dim"] > 0 and cfg["act_dim"] == 2
    lines = (out / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 1
    m = json.loads(lines[0])
    assert m["iteration"] == 1 and m["env_steps"] >= 200
    # 200 env steps of 50-step episodes: episodes finished, so a finite return was logged
    assert m["episode_return_mean"] is not None and math.isfinite(m["episode_return_mean"])
    ckpt = out / "checkpoint"
    assert (ckpt / "rllib_checkpoint.json").is_file()
    assert (ckpt / "learner_group" / "learner" / "rl_module" / "shared").is_dir()
    assert not (out / "checkpoint.tmp").exists()


def test_checkpoint_detection(trained_run, tmp_path):
    out, _ = trained_run
    module = out / "checkpoint" / "learner_group" / "learner" / "rl_module" / "shared"
    for p in [out, out / "checkpoint", module.parent, module]:
        assert is_rllib_checkpoint(p), p
        assert resolve_module_dir(p) == module.resolve()
    (tmp_path / "model.zip").write_bytes(b"PK")
    for p in [
        tmp_path,
        tmp_path / "model.zip",
        tmp_path / "missing",
        out / "checkpoint" / "learner_group",
    ]:
        assert not is_rllib_checkpoint(p), p
    with pytest.raises(ValueError, match="no RLModule 'other'"):
        resolve_module_dir(out, module_id="other")


def test_policy_acts_in_range_and_row_wise(trained_run):
    out, info = trained_run
    pol = RLlibPolicy(out)
    d, m = info["obs_dim"], info["act_dim"]
    assert (pol.obs_dim, pol.act_dim) == (d, m)
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(3, 8, d)) * 50).astype(np.float32)  # large: actions saturate
    a = pol.act_batch(obs)
    assert a.shape == (3, 8, m) and a.dtype == np.float32
    assert np.all(np.isfinite(a)) and a.min() >= -1.0 and a.max() <= 1.0
    np.testing.assert_array_equal(a, pol.act_batch(obs))  # deterministic
    np.testing.assert_allclose(pol.act_batch(obs[1, 2]), a[1, 2], rtol=1e-5, atol=1e-6)
    assert pol.act_batch(np.zeros((0, d))).shape == (0, m)
    with pytest.raises(ValueError, match="shape"):
        pol.act_batch(np.zeros((4, d + 1)))


def _episode_return(policy, seed: int) -> float:
    env = parallel_env("fixed", max_cycles=MAX_CYCLES)
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    total = 0.0
    while env.agents:
        act = policy.act(obs)
        for a, x in act.items():  # the expert hands its raw proposal (the env clips, flags)
            assert x.shape == env.action_space(a).shape and np.all(np.isfinite(x))
            if not isinstance(policy, ExpertPolicy):
                assert np.all(np.abs(x) <= 1.0)
        obs, rew, _, _, _ = env.step(act)
        total += float(sum(rew.values()))
    env.close()
    return total


def test_evaluates_next_to_the_expert(trained_run):
    out, _ = trained_run
    env = parallel_env("fixed", max_cycles=MAX_CYCLES)
    learned = RLlibPolicy(out, env=env)
    expert = ExpertPolicy(env)
    returns = {
        name: _episode_return(p, seed=7) for name, p in [("rllib", learned), ("expert", expert)]
    }
    assert all(math.isfinite(r) for r in returns.values()), returns
    print(f"episode returns over {MAX_CYCLES} steps, seed 7: {returns}")


def test_policy_rejects_an_env_of_another_size(trained_run):
    out, _ = trained_run
    other = parallel_env("collision-star", max_cycles=MAX_CYCLES)
    with pytest.raises(ValueError, match="observations of size"):
        RLlibPolicy(out, env=other)


def test_gains_space_run_is_evaluated_in_its_own_space(local_ray, tmp_path):
    """``--option action=...`` reaches the env RLlib trains on, is written to ``config.json`` and
    is the space ``baselines.evaluate`` rolls the checkpoint out in (issue 14, item 1)."""
    from baselines.evaluate import make_policy, policy_env_options, run_episodes

    out = tmp_path / "gains"
    args = rllib_train.build_parser().parse_args(
        ["--scenario", "fixed", "--iterations", "1", "--num-env-runners", "1"]
        + ["--train-batch-size", "200", "--minibatch-size", "50", "--num-epochs", "1"]
        + ["--max-cycles", str(MAX_CYCLES), "--hidden", "16,16", "--seed", "2", "--no-progress"]
        + ["--option", "action={type: gains, law: control2, k: 2, position_gain: 2}"]
        + ["--out", str(out)]
    )
    rllib_train.train(args)
    action = {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["env_options"]["action"] == action
    opts = {"scenario": "fixed", "max_cycles": MAX_CYCLES}
    pol = make_policy(str(out), opts)
    assert policy_env_options(pol, opts)["action"] == action
    s = run_episodes(pol, [3, 4], opts).summary()
    # a gains policy's torque is control2's with bounded gains: finite, no divergence
    assert s["diverged_rate"] == 0.0 and math.isfinite(s["energy_mean"]) and s["energy_mean"] > 0
