"""A tiny training run writes a model folder (model, normalization, config) that loads and
evaluates; imitation lowers action error; the config schema coerces or refuses at load."""

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from baselines.evaluate import beats_front, evaluate, make_core, make_policy, split_seeds
from baselines.policies import ExpertPolicy
from setagg_env.formatting import json_clean
from training.config import DEFAULT, load_config, schema_defaults
from training.imitation import action_error, behaviour_clone, collect_demos
from training.train import (
    build_model,
    checkpoint_folder,
    checkpoint_folders,
    main,
    make_vec_env,
    train,
)

ENV = dict(scenario="fixed", randomize={"q0_range": 5.0}, max_cycles=40, action="torque")


def _cfg(**kw):
    env = kw.pop("env", ENV)
    cfg = load_config(
        timesteps=2048,
        num_envs=2,
        bc_episodes=2,
        eval_every=1024,
        eval_episodes=2,
        select="time",  # the default's margin would tune a 40-point front per run
        env=env,
        ppo=dict(n_steps=64, batch_size=256, n_epochs=1, compile=False),  # eager: no compile time
        bc_epochs=2,
    )
    cfg.update(kw)
    return cfg


def test_tiny_training_run_writes_model_that_evaluates(tmp_path):
    out = tmp_path / "run"
    path = train(_cfg(), out, seed=0, progress=False)
    assert path.is_file() and (out / "best" / "model.zip").is_file()
    assert (out / "eval.csv").is_file() and (out / "vecnormalize.pkl").is_file()
    info = json.loads((out / "train_info.json").read_text())
    assert info["bc"]["heldout_action_mse_after"] < info["bc"]["heldout_action_mse_before"]
    res = evaluate(["expert", str(path)], ENV, episodes=3, out=tmp_path / "eval", progress=False)
    assert set(res) == {"expert", "run/model"}
    assert (tmp_path / "eval" / "results.md").is_file() and (
        tmp_path / "eval" / "metrics.png"
    ).is_file()
    # resume continues from the checkpoint
    cfg = _cfg(timesteps=3072)
    train(cfg, tmp_path / "resumed", seed=0, resume=str(path), progress=False)


def test_every_validated_model_is_a_model_folder_that_evaluates_and_resumes(tmp_path):
    """checkpoints/model_<steps>_steps/ holds model, statistics and config for each validation
    row; a normalized model without its statistics is refused, not run on raw observations."""
    import shutil

    from baselines.policies import SB3Policy

    out = tmp_path / "run"
    train(_cfg(bc_episodes=0), out, seed=0, progress=False)
    steps = [int(r["timesteps"]) for r in csv.DictReader(open(out / "eval.csv"))]
    assert [st for st, _ in checkpoint_folders(out)] == steps
    last = checkpoint_folder(out, steps[-1])
    assert {p.name for p in last.iterdir()} == {"model.zip", "vecnormalize.pkl", "config.yaml"}
    assert SB3Policy(str(last)).normalizer is not None
    res = evaluate([str(last)], ENV, episodes=2, out=None, progress=False)
    assert len(res) == 1
    train(_cfg(bc_episodes=0, timesteps=3072), tmp_path / "resumed", seed=0, resume=str(last),
          progress=False)  # fmt: skip
    from stable_baselines3 import PPO

    from training.train import _done_slots_only, _resume_model

    assert type(_resume_model(str(last), make_vec_env(_cfg(), 0))) is _done_slots_only(PPO)
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(last / "model.zip", bare / "model.zip")
    shutil.copy(last / "config.yaml", bare / "config.yaml")
    with pytest.raises(ValueError, match="normalized observations.*no vecnormalize.pkl"):
        SB3Policy(str(bare))
    with pytest.raises(ValueError, match="normalized observations.*no vecnormalize.pkl"):
        train(_cfg(bc_episodes=0), tmp_path / "r2", seed=0, resume=str(bare), progress=False)


def test_imitation_lowers_action_error_on_heldout_states():
    cfg = _cfg()
    venv = make_vec_env(cfg, 0)
    model = build_model(cfg, venv, 0, None)
    demos = collect_demos(ENV, split_seeds("train", 6))
    held = collect_demos(ENV, split_seeds("validation", 2))
    before = action_error(model, held["obs"], held["act"])
    behaviour_clone(model, demos, epochs=20, progress=False)
    after = action_error(model, held["obs"], held["act"])
    assert after < 0.5 * before


def test_gains_model_folder_loads_with_its_normalization(tmp_path):
    """A run in the gains space writes best/ = model.zip + vecnormalize.pkl + config.yaml;
    make_policy loads the folder with its statistics and acts in the gains space it was trained
    in (its config's env.action), next to the expert acting in the torque space."""
    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    out = tmp_path / "g"
    train(_cfg(env=env, bc_episodes=0, timesteps=1024), out, seed=0, progress=False)
    folder = out / "best"
    assert {p.name for p in folder.iterdir()} >= {"model.zip", "vecnormalize.pkl", "config.yaml"}
    assert load_config(folder / "config.yaml")["env"]["action"] == env["action"]  # reloadable
    pol = make_policy(str(folder), ENV)
    assert pol.normalizer is not None and pol.env_action == env["action"]
    o = np.ones((3, make_core(ENV, 1).layout.size), np.float32)
    raw = pol.model.predict(o, deterministic=True)[0]
    normed = pol.model.predict(pol.normalizer.normalize_obs(o), deterministic=True)[0]
    np.testing.assert_allclose(pol.act_batch(o), np.clip(normed, -1, 1))
    assert not np.allclose(raw, normed) or np.allclose(pol.normalizer.obs_rms.var, 1)
    res = evaluate(["expert", str(folder)], ENV, episodes=2, out=None, progress=False)
    assert set(res) == {"expert", "g/best"}


def test_log_features_model_folder_acts_on_the_features_it_was_trained_on(tmp_path):
    """normalize.log_features: the training VecEnv's observations are the env's with
    sign(x)·log1p(|x|/scale) appended; the saved folder's SB3Policy applies the same features
    before the statistics, so evaluate acts as in training."""
    from baselines.policies import log_features

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    cfg = _cfg(env=env, bc_episodes=0, timesteps=1024)
    cfg["normalize"] = {**cfg["normalize"], "log_features": 0.01}
    d = make_core(ENV, 1).layout.size
    plain = make_vec_env({**cfg, "normalize": {"obs": False}}, 0, normalize=False).reset()
    feats = make_vec_env(cfg, 0, normalize=False).reset()
    assert feats.shape == (plain.shape[0], 2 * d)
    np.testing.assert_array_equal(feats[:, :d], plain)
    x = np.array([-10.0, -0.01, 0.0, 0.01, 10.0], np.float32)
    np.testing.assert_allclose(log_features(x, 0.01)[5:], np.sign(x) * np.log1p(np.abs(x) / 0.01))
    out = tmp_path / "lf"
    train(cfg, out, seed=0, progress=False)
    with open(out / "eval.csv") as f:  # validation with and without the policy's noise
        rows = list(csv.DictReader(f))
    assert all(r["stoch_energy_mean"] != r["energy_mean"] for r in rows)
    pol = make_policy(str(out / "best"), ENV)
    assert pol.log_features == 0.01 and pol.normalizer.obs_rms.mean.shape == (2 * d,)
    o = np.linspace(-3, 3, 3 * d, dtype=np.float32).reshape(3, d)
    want = pol.model.predict(
        pol.normalizer.normalize_obs(log_features(o, 0.01)), deterministic=True
    )[0]
    np.testing.assert_allclose(pol.act_batch(o), np.clip(want, -1, 1))
    res = evaluate([str(out / "best")], ENV, episodes=2, out=None, progress=False)
    assert np.isfinite(res["lf/best"]["final_dist_mean"])
    with pytest.raises(
        ValueError, match=rf"trained on {2 * d} observation entries but gets {2 * d + 2}"
    ):
        pol.act_batch(np.zeros((3, d + 1), np.float32))  # another env's observation


@pytest.mark.parametrize("use_sde", [False, True])
def test_sigma_schedule_sets_log_std_before_each_rollout_and_does_not_train_it(tmp_path, use_sde):
    """ppo.log_std_final: log σ (the Gaussian's, or gSDE's matrix) is log_std_at the rollout's
    first agent-step, the same in every entry (not trained); the step-0 checkpoint has the
    initial value."""
    from stable_baselines3 import PPO

    from training.train import log_std_at

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    cfg = _cfg(env=env, bc_episodes=0, timesteps=2048)
    cfg["ppo"] = {**cfg["ppo"], "log_std_init": -1.0, "log_std_final": -3.0, "use_sde": use_sde}
    out = tmp_path / "sched"
    train(cfg, out, seed=0, progress=False)
    rollout = cfg["ppo"]["n_steps"] * make_vec_env(cfg, 0, normalize=False).num_envs
    start = PPO.load(checkpoint_folder(out, 0) / "model.zip").policy.log_std.detach().numpy()
    np.testing.assert_allclose(start, -1.0)
    final = PPO.load(out / "model.zip").policy.log_std.detach().numpy()
    want = log_std_at(cfg, cfg["timesteps"] - rollout, 0.0)
    assert -3.0 < want < -1.0
    np.testing.assert_allclose(final, want, rtol=1e-6)
    # the time limit ends the schedule first where it is the shorter
    timed = {**cfg, "time_limit_s": 100.0}
    assert log_std_at(timed, 0, 50.0) == pytest.approx(-2.0)
    assert log_std_at(timed, 2048, 10.0) == pytest.approx(-3.0)
    # ppo.log_std_frac: the schedule ends at that fraction of the run and holds
    half = {**cfg, "ppo": {**cfg["ppo"], "log_std_frac": 0.5}}
    assert log_std_at(half, 512, 0.0) == pytest.approx(-2.0)
    assert log_std_at(half, 1024, 0.0) == pytest.approx(-3.0)
    assert log_std_at(half, 2048, 0.0) == pytest.approx(-3.0)


def test_gains_vec_env_at_zero_action_is_the_base_law():
    """The training VecEnv in the gains space, fed zeros, steps exactly as the torque VecEnv fed
    the base law's raw proposal (the env clips it)."""
    law = {"law": "control2", "k": 2, "position_gain": 2}
    cfg_g = _cfg(env={**ENV, "action": {"type": "gains", **law}})
    cfg_t = _cfg(env=ENV)
    vg, vt = make_vec_env(cfg_g, 0, normalize=False), make_vec_env(cfg_t, 0, normalize=False)
    og, ot = vg.reset(), vt.reset()
    expert = ExpertPolicy(make_core(ENV, 1), law="control2", k=2, position_gain=2)
    for _ in range(5):
        og, rg, _, _ = vg.step(np.zeros((vg.num_envs, 2), np.float32))
        ot, rt, _, _ = vt.step(expert.act_batch(ot))
        np.testing.assert_allclose(og, ot, atol=1e-4)
        np.testing.assert_allclose(rg, rt, atol=1e-4)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"ppo": {"learning_rate": "fast"}}, "ppo.learning_rate must be a finite number"),
        ({"timesteps": 1.5}, "timesteps must be an integer"),
        ({"eval_stochastic": 1}, "eval_stochastic must be true or false"),
        ({"ppo": {"lerning_rate": 1}}, r"unknown config key\(s\) \['ppo.lerning_rate'\]"),
        ({"residual": True}, "action: residual"),
        ({"algo": "dqn"}, "algo must be ppo or sac"),
        ({"ppo": {"net_arch": [64, "x"]}}, r"ppo.net_arch\[1\] must be an integer"),
        ({"threads": 0}, "threads must be >= 1"),
        ({"normalize": {"log_features": 0}}, "log_features must be a positive scale"),
        ({"normalize": {"log_features": 0.01}, "bc_episodes": 4}, "log_features is built for PPO"),
        ({"algo": "sac", "ppo": {"log_std_final": -4}}, "log_std_final .* is built for algo: ppo"),
        ({"ppo": {"log_std_frac": 0.0}}, r"ppo.log_std_frac must be in \(0, 1\]"),
        ({"tries": 11}, "tries must be 1-10"),
        ({"time_limit_s": 0}, "time_limit_s must be a positive number of seconds, or null"),
        ({"time_limit_s": -60}, "time_limit_s must be a positive number of seconds, or null"),
    ],
)
def test_config_schema_refuses_naming_the_key(over, match):
    with pytest.raises(ValueError, match=match):
        load_config(**over)


def test_an_explicit_null_override_is_applied_not_skipped():
    """``--set time_limit_s=null`` (``load_config(time_limit_s=None)``) removes the default's
    time limit, so the σ schedule follows the agent-steps alone (runs repeat bit for bit)."""
    from training.train import log_std_at

    assert load_config()["time_limit_s"] == 840
    cfg = load_config(time_limit_s=None)
    assert cfg["time_limit_s"] is None
    assert log_std_at(cfg, 0, elapsed_s=5.0) == cfg["ppo"]["log_std_init"]
    assert log_std_at(load_config(), 0, elapsed_s=5.0) != cfg["ppo"]["log_std_init"]


def test_config_schema_coerces_yaml_numbers(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("timesteps: 2e6\nppo: {learning_rate: 3e-5, gamma: 1}\nenv: {dt: 0.02}\n")
    cfg = load_config(f)
    assert cfg["timesteps"] == 2_000_000 and isinstance(cfg["timesteps"], int)
    assert cfg["ppo"]["learning_rate"] == 3e-5 and isinstance(cfg["ppo"]["gamma"], float)
    assert cfg["env"]["dt"] == 0.02 and cfg["env"]["scenario"] == "fixed"  # env merged
    assert cfg["ppo"]["n_steps"] == schema_defaults()["ppo"]["n_steps"]


@pytest.mark.parametrize(
    "path", sorted(p.name for p in (DEFAULT.parent).glob("*.yaml")), ids=lambda p: p
)
def test_every_shipped_config_loads_and_builds_its_env(path):
    """Each training/configs/*.yaml passes the schema and its env options build the env."""
    cfg = load_config(DEFAULT.parent / path)
    core = make_core(cfg["env"], 1)
    assert core.layout.size > 0


def test_help_shows_one_default_per_option_the_configs(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    d = schema_defaults()
    assert f"(default: {d['timesteps']})" in text
    assert f"(default: {d['dagger_rounds']})" in text
    for line in text.split("  --")[1:]:
        assert line.count("default") <= 1, line


def test_train_cli_refuses_bad_option(capsys):
    assert main(["--option", "dt=[1,", "--out", "/nonexistent/x"]) == 2
    assert "dt" in capsys.readouterr().out


def test_seed_splits_disjoint():
    a, b, c = (set(split_seeds(s, 1000)) for s in ("train", "validation", "test"))
    assert not (a & b or b & c or a & c)


def test_select_by_margin_against_the_validation_front(tmp_path, monkeypatch):
    import csv

    import baselines.evaluate as ev

    seen = []
    front = ev.analytic_front
    monkeypatch.setattr(ev, "analytic_front", lambda *a, **k: seen.append(k) or front(*a, **k))
    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    out = tmp_path / "m"
    grid = {"k": [1.0, 2.0], "position_gain": [2.0], "law": {}}
    cfg = _cfg(env=env, bc_episodes=0, timesteps=1024, select="margin", select_grid=grid)
    train(cfg, out, progress=False)
    rows = list(csv.DictReader(open(out / "eval.csv")))
    assert all("margin" in r and r["margin"] != "" for r in rows)
    assert seen == [{"k_grid": (1.0, 2.0), "gain_grid": (2.0,)}]  # select_grid's front
    with pytest.raises(ValueError, match="select must be time or margin"):
        load_config(select="energy")


def test_select_grid_sets_the_selection_front_and_refuses_bad_grids(monkeypatch):
    """``select_grid`` is the grid ``select: margin`` hands ``analytic_front``; a bad grid or a
    law parameter no front law has is a ValueError naming the key, before any work."""
    from training import train as tr

    cfg = load_config(
        select="margin", select_grid={"k": [2], "position_gain": [0.5, 1], "law": {"R": [0.5]}}
    )
    assert tr.select_front_args(cfg) == {
        "k_grid": (2.0,), "gain_grid": (0.5, 1.0), "law_grid": {"R": (0.5,)}
    }  # fmt: skip
    assert tr.select_front_args(load_config()) == {}  # the grid
    for bad, match in (
        ({"k": []}, "select_grid.k must be a non-empty"),
        ({"position_gain": [0]}, "select_grid.position_gain must be"),
        ({"law": {"R": 0.5}}, "select_grid.law.R must be a non-empty list"),
        ({"law": {"R": [math.nan]}}, "select_grid.law.R must be"),
    ):
        with pytest.raises(ValueError, match=match):
            load_config(select_grid=bad)
    cfg = load_config(
        "training/configs/collision.yaml", select="margin", select_grid={"law": {"Rx": [1.0]}}
    )
    monkeypatch.setattr(tr, "make_vec_env", lambda *a, **k: pytest.fail("work before the check"))
    with pytest.raises(ValueError, match=r"select_grid.law: .*unknown parameter.*'Rx'"):
        tr.train(cfg, Path("/nonexistent/never-written"), progress=False)


def test_selection_breaks_a_tie_of_margins_by_time():
    """Where no validation grid point has a checkpoint's success its margin is inf: a later,
    faster checkpoint of the same success then wins (the first one used to be kept)."""
    from training.train import selection_key

    early = {"success_rate": 1.0, "time_to_eps_mean": 2.9}
    late = {"success_rate": 1.0, "time_to_eps_mean": 2.7}
    assert selection_key(late, math.inf) > selection_key(early, math.inf)
    assert selection_key(early, 1.3) > selection_key(late, 1.2)  # the margin first
    worse = {"success_rate": 0.97, "time_to_eps_mean": 1.0}
    assert selection_key(early, 1.0) > selection_key(worse, math.inf)  # success before all
    assert selection_key(late) > selection_key(early)  # select: time


def test_an_option_changes_one_reward_weight_and_replaces_action_and_randomize_whole():
    """``--option reward.effort=0.05`` keeps the config's other weights; ``action`` and
    ``randomize`` replace the config's whole (a user's action is never mixed with ours)."""
    base = load_config()["env"]
    cfg = load_config(
        env={"reward": {"effort": 0.05}, "action": "torque", "randomize": {"q0_range": 3.0}}
    )
    assert cfg["env"]["reward"] == {**base["reward"], "effort": 0.05}
    assert cfg["env"]["action"] == "torque" and cfg["env"]["randomize"] == {"q0_range": 3.0}
    # the same rule from the command line (the parser builds the same override)
    from setagg_env.options import merge_env, parse_options

    over = parse_options(["reward.effort=0.05", "action.type=residual"])
    env = merge_env(base, over)
    assert env["reward"]["x0_log"] == base["reward"]["x0_log"] and env["reward"]["effort"] == 0.05
    assert env["action"] == {"type": "residual"}


def test_tanh_activation_matches_torch_tanh_in_value_and_gradient():
    """training.nets.Tanh (2σ(2x) − 1, the config's "tanh") against torch.tanh in float32,
    saturated tails, NaN and the network that build_model makes."""
    import torch

    from training.nets import Tanh

    x = torch.linspace(-30, 30, 200_001, requires_grad=True)
    y = Tanh()(x)
    (g,) = torch.autograd.grad(y.sum(), x)
    ref = torch.tanh(x.detach())
    assert (y.detach() - ref).abs().max() < 3e-7
    assert (g - (1 - ref**2)).abs().max() < 5e-7
    assert y[0] == -1 and y[-1] == 1 and g[0] == 0
    assert torch.isnan(Tanh()(torch.tensor([float("nan")]))).all()
    with torch.no_grad():  # the rollout's path (no autograd node) gives the same values
        assert torch.equal(Tanh()(x), y.detach())
    model = build_model(_cfg(), make_vec_env(_cfg(), 0), seed=0, tb=None)
    acts = [m for m in model.policy.modules() if isinstance(m, (Tanh, torch.nn.Tanh))]
    assert acts and all(isinstance(m, Tanh) for m in acts)


def test_tries_train_independent_runs_and_keep_the_best_on_validation(tmp_path, monkeypatch):
    """``tries: 2``: two tries with their own episodes and torch seed, each with half the time
    limit, the validation front computed once for both; the run's best/, eval.csv and
    checkpoints are the try that ranks first on validation (best_validation), best/config.yaml
    the recipe (tries: 2); --resume of such a
    run is refused before any work."""
    import baselines.evaluate as ev
    from training.train import best_validation

    fronts = []
    front = ev.analytic_front
    monkeypatch.setattr(ev, "analytic_front", lambda *a, **kw: fronts.append(1) or front(*a, **kw))
    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    cfg = _cfg(env=env, bc_episodes=0, timesteps=2048, select="margin", tries=2)
    cfg["time_limit_s"] = 600.0
    out = tmp_path / "t"
    train(cfg, out, seed=3, progress=False)
    assert len(fronts) == 1  # the same validation episodes: one front for both tries
    margins = [list(csv.DictReader(open(out / "tries" / f"try-{i}" / "eval.csv"))) for i in (0, 1)]
    assert all(r["margin"] not in ("", None) for rows in margins for r in rows)
    info = json.loads((out / "tries.json").read_text())
    subs = [out / "tries" / f"try-{i}" for i in range(2)]
    keys = [best_validation(s, cfg)[1] for s in subs]
    assert info["chosen"] == keys.index(max(keys))
    src = subs[info["chosen"]]
    assert (out / "best" / "model.zip").read_bytes() == (src / "best" / "model.zip").read_bytes()
    assert (out / "eval.csv").read_text() == (src / "eval.csv").read_text()
    shipped = load_config(out / "best" / "config.yaml")  # the recipe, not the try's share
    assert (shipped["tries"], shipped["time_limit_s"]) == (2, 600.0)
    assert f"try {info['chosen']} of 2" in (out / "best" / "config.yaml").read_text()
    assert [f.name for _, f in checkpoint_folders(out)] == [
        f.name for _, f in checkpoint_folders(src)
    ]
    for s in subs:  # each try: one run of the recipe with its share of the time limit
        c = json.loads((s / "config.json").read_text())
        assert (c["tries"], c["time_limit_s"], c["seed"]) == (1, 300.0, 3)
    a, b = (s / "checkpoints" / "model_0_steps" / "model.zip" for s in subs)
    assert a.read_bytes() != b.read_bytes()  # their own torch seeds: different start networks
    e0, e1 = (list(csv.DictReader(open(s / "eval.csv")))[-1]["return_mean"] for s in subs)
    assert e0 != e1
    with pytest.raises(ValueError, match="--resume continues one run, and tries is 2"):
        train(cfg, tmp_path / "r", seed=3, resume=str(out / "best"), progress=False)
    assert not (tmp_path / "r").exists()


def test_report_checkpoints_evaluates_every_validated_model_and_marks_the_selected(tmp_path):
    """``training.report --checkpoints``: one row per eval.csv row, its validation margin copied
    from eval.csv, the first best row marked as the run's best/; refused before any work for runs
    without checkpoint folders."""
    from training.report import report

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    run = tmp_path / "m"
    train(_cfg(env=env, bc_episodes=0, timesteps=2048, select="margin"), run, progress=False)
    kw = dict(episodes=2, tune_episodes=2, baselines=["expert"], k_grid=(1, 2), gain_grid=(1, 2))
    res = report(ENV, {"g": [run]}, tmp_path / "rep", checkpoints=True, **kw)
    evals = list(csv.DictReader(open(run / "eval.csv")))
    ck = res["checkpoints"]
    assert [r["steps"] for r in ck] == [int(r["timesteps"]) for r in evals]
    assert [r["validation_margin"] for r in ck] == [float(r["margin"]) for r in evals]
    keys = [(float(r["success_rate"]), float(r["margin"])) for r in evals]
    assert ck[keys.index(max(keys))]["selected"]  # the first best row is best/
    chosen = [r["steps"] for r in ck if r["selected"]]
    assert [res["rows"]["learned: g"][0]["selected_steps"]] == chosen
    from training.report import _target_lines, selected_steps

    shutil.copytree(run / "checkpoints" / "model_0_steps", run / "best", dirs_exist_ok=True)
    assert selected_steps(run) == 0  # a run whose validation never beat its start is flagged
    s0 = {**res["rows"]["learned: g"][0], "selected_steps": 0}
    s0["target"] = res["targets"]["g"][0]
    (line,) = [x for x in _target_lines({"g": [s0]}, {"g": [run]}, {}) if x.startswith("| g |")]
    assert "m (best/ is its 0-step network" in line
    from training.report import run_names  # runs of one folder name read apart by their parents

    assert run_names([Path("r/s1/tries/try-0"), Path("r/s2/tries/try-0")]) == [
        "s1/tries/try-0",
        "s2/tries/try-0",
    ]
    assert run_names([Path("runs/a"), Path("runs/b")]) == ["a", "b"]
    assert (tmp_path / "rep" / "checkpoints.png").is_file()
    from training.report import replot  # redraws both figures from table.json and the runs

    for f in ("front.png", "learning_curve.png"):
        (tmp_path / "rep" / f).unlink()
    replot(tmp_path / "rep")
    assert all((tmp_path / "rep" / f).is_file() for f in ("front.png", "learning_curve.png"))
    bare = tmp_path / "bare"
    (bare / "best").mkdir(parents=True)
    with pytest.raises(ValueError, match="no run has checkpoints"):
        report(ENV, {"g": [bare]}, tmp_path / "rep2", checkpoints=True, **kw)


def test_learning_curve_expert_line_is_the_runs_own_validation(tmp_path, monkeypatch):
    """The curve's expert line is the expert on the runs' validation episodes (their env, e.g. 60 s
    training episodes), not on the report's test env (e.g. 200 s); a baseline given by an expert
    spec with gains gets its own row and margin."""
    import training.report as rep
    from baselines.evaluate import run_episodes

    run = tmp_path / "r"
    train(_cfg(select="time", bc_episodes=0, timesteps=1024), run, progress=False)
    seen = {}
    monkeypatch.setattr(rep, "learning_curves", lambda g, expert, t, p: seen.update(expert))
    report_env = {**ENV, "max_cycles": 80}
    spec = "expert:law=control2,k=3,position_gain=8,far_k=2,far_gain=1,threshold=1"
    kw = dict(episodes=2, tune_episodes=2, baselines=["expert", spec], k_grid=(1,), gain_grid=(1,))
    res = rep.report(report_env, {"g": [run]}, tmp_path / "rep", **kw)
    # an expert spec with gains is its own row (not the paper's expert's) with its own margin
    assert res["rows"]["expert"][0] != res["rows"][spec][0]
    assert {"beats", "factor", "worst"} <= set(res["targets"][spec])
    assert f"| analytic: {spec[len('expert:') :]} |" in (tmp_path / "rep" / "table.md").read_text()
    seeds = split_seeds("validation", 2)
    own = run_episodes(make_policy("expert", ENV), seeds, ENV).summary()
    other = run_episodes(make_policy("expert", report_env), seeds, report_env).summary()
    assert own["energy_mean"] != other["energy_mean"]  # the two envs tell the lines apart
    assert seen["energy_mean"] == own["energy_mean"]


def test_learning_curve_success_band_stays_inside_zero_one(tmp_path, monkeypatch):
    """The success panel's mean ± std band is clipped to [0, 1] (three seeds at 1, 1, 0.4 give
    0.8 ± 0.28); the time panel's band is not clipped."""
    import matplotlib.axes

    from training.report import learning_curves

    runs = []
    for i, s in enumerate((1.0, 1.0, 0.4)):
        run = tmp_path / f"r{i}"
        run.mkdir()
        rows = ["timesteps,success_rate,time_to_eps_mean,energy_mean"]
        rows += [f"{n},{s},{10.0 + 5 * i},{1e3}" for n in (0, 1000)]
        (run / "eval.csv").write_text("\n".join(rows) + "\n")
        runs.append(run)
    bands = []
    real = matplotlib.axes.Axes.fill_between
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "fill_between",
        lambda ax, x, lo, hi, **kw: bands.append((lo, hi)) or real(ax, x, lo, hi, **kw),
    )
    learning_curves({"g": runs}, {"success_rate": 0.5, "time_to_eps_mean": 12.0,
                                  "energy_mean": 1e3}, "t", tmp_path / "c.png")  # fmt: skip
    (slo, shi), (tlo, thi) = bands[0], bands[1]
    assert np.all(shi == 1.0) and np.all(slo == pytest.approx(0.8 - np.std([1, 1, 0.4])))
    sd = np.std([10, 15, 20])
    assert np.all(tlo == pytest.approx(15.0 - sd)) and np.all(thi == pytest.approx(15.0 + sd))


def test_run_config_of_a_run_stopped_before_its_end_is_its_starting_config(tmp_path):
    """A run stopped early has ``config.json`` (written at its start) but no ``config.yaml``
    (written at its end): the report reads the former (its validation size, its env)."""
    import training.report as rep

    run = tmp_path / "r"
    train(_cfg(select="time", bc_episodes=0, timesteps=1024, eval_episodes=3), run, progress=False)
    full = rep._run_config(run)
    (run / "config.yaml").unlink()
    started = rep._run_config(run)
    assert started["eval_episodes"] == full["eval_episodes"] == 3
    assert started["env"]["max_cycles"] == full["env"]["max_cycles"] == ENV["max_cycles"]


def test_gain_profile_of_an_untrained_model_around_a_schedule_is_the_schedule(tmp_path):
    """A fresh model in the gains space around a GainSchedule acts ≈ 0, so its profile shows the
    schedule: far gains (k 2, g 1) for errors above the threshold, near gains (k 3, g 8) below."""
    from training.gain_profile import gain_profile

    sched = {"far_k": 2.0, "far_gain": 1.0, "threshold": 1.0}
    action = {"type": "gains", "law": "control2", "k": 3.0, "position_gain": 8.0, "schedule": sched}
    env = {**ENV, "randomize": {"q0_range": 10.0}, "action": action}
    run = tmp_path / "s"
    train(_cfg(env=env, bc_episodes=0, timesteps=512, eval_every=10**6), run, progress=False)
    rows = gain_profile(str(run / "best"), env, episodes=2)
    far = [r for r in rows if r["lo"] >= 1.0]
    near = [r for r in rows if r["hi"] <= 1.0]
    assert far and near and abs(sum(r["share"] for r in rows) - 1) < 1e-9
    for r, (k, g) in [(r, (2.0, 1.0)) for r in far] + [(r, (3.0, 8.0)) for r in near]:
        assert r["k"] == pytest.approx(k, rel=0.05) and r["position_gain"] == pytest.approx(
            g, rel=0.05
        )


def test_gain_profile_timeline_energy_share_rises_to_one_and_errors_close():
    from training.gain_profile import timeline

    env = {**ENV, "action": "torque", "max_cycles": 400}  # 20 s at dt 0.05
    rows = timeline("expert:law=control2,k=2,position_gain=2", env, episodes=2, times=(1, 5, 20))
    share = [r["energy_share"] for r in rows]
    assert [r["t"] for r in rows] == [1, 5, 20] and share == sorted(share) and share[-1] == 1.0
    assert rows[-1]["spread"] < 0.1 * rows[0]["spread"] and rows[-1]["dist_x0"] < rows[0]["dist_x0"]


def test_front_figure_draws_a_one_run_group_once_and_a_group_with_its_mean():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from training.report import _draw_learned

    row = lambda e, t: {"energy_mean": e, "time_to_eps_mean": t}  # noqa: E731
    fig, ax = plt.subplots()
    _draw_learned(ax, {"a": [row(1.0, 2.0)], "b": [row(1.0, 2.0), row(2.0, 3.0)]})
    handles, labels = ax.get_legend_handles_labels()
    plt.close(fig)
    seeds, mean = handles[1], handles[2].lines[0]  # no seed hides behind the mean's marker
    assert seeds.get_zorder() > mean.get_zorder() and mean.get_markerfacecolor() == "none"
    assert labels == [
        "learned: a (1 seed)",
        "learned: b, each seed",
        "learned: b (mean ± std, 2 seeds)",
    ]


def test_front_figure_zooms_on_a_tight_learned_cluster(tmp_path):
    """A second panel appears where the learned seeds sit in a small part of the axes (the
    window holds every seed, cut to the axes), not for one seed, seeds on one spot, or seeds
    spread over the axes."""
    from matplotlib.image import imread

    from training.report import front_figure, zoom_window

    pt = lambda e, t: {"energy_mean": e, "time_to_eps_mean": t}  # noqa: E731
    tight = {"a": [pt(3000.0, 8.0), pt(3300.0, 8.4), pt(2900.0, 7.9)]}
    win = zoom_window(tight, (100.0, 1e5), (1.0, 100.0))
    assert win is not None and win[0] < 2900 and win[1] > 3300 and win[2] < 7.9 and win[3] > 8.4
    assert zoom_window({"a": [pt(3000.0, 8.0)]}, (100.0, 1e5), (1.0, 100.0)) is None
    blob = {"a": [pt(3000.0, 8.0), pt(3010.0, 8.02)]}  # one marker at any zoom
    assert zoom_window(blob, (100.0, 1e5), (1.0, 100.0)) is None
    edge = zoom_window({"a": [pt(110.0, 8.0), pt(150.0, 9.0)]}, (100.0, 1e5), (1.0, 100.0))
    assert edge is not None and edge[0] == pytest.approx(100.0)  # cut to the axes
    spread = {"a": [pt(200.0, 2.0), pt(5e4, 80.0)]}
    assert zoom_window(spread, (100.0, 1e5), (1.0, 100.0)) is None
    grid = [
        {"law": "control2", "success_rate": 1.0, "energy_mean": e, "time_to_eps_mean": t}
        for e, t in ((150.0, 90.0), (1e3, 30.0), (8e4, 2.0))
    ]
    expert = {"energy_mean": 500.0, "time_to_eps_mean": 50.0, "success_rate": 1.0}
    tuned = {"law": "control2", "k": 2, "position_gain": 2, "test": pt(8e4, 2.0)}
    widths = []
    for name, learned in (("tight", tight), ("spread", spread)):
        front_figure(grid, expert, tuned, learned, "t", tmp_path / f"{name}.png")
        widths.append(imread(tmp_path / f"{name}.png").shape[1])
    assert widths == [1800, 1020]  # 15 in and 8.5 in at 120 dpi


def test_front_line_falls_in_time_as_energy_rises():
    """A grid point that stays on the (success, time, energy) front by its higher success alone
    keeps its marker but is not on the drawn time-energy staircase."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from training.report import _draw_grid

    pt = lambda s, e, t: {"law": "control2", "success_rate": s, "energy_mean": e,  # noqa: E731
                          "time_to_eps_mean": t}  # fmt: skip
    grid = [pt(0.9, 1.0, 5.0), pt(1.0, 2.0, 6.0), pt(0.9, 3.0, 3.0), pt(0.9, 4.0, 4.0)]
    fig, ax = plt.subplots()
    _draw_grid(ax, grid, min_success=0.9)
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("front")]
    plt.close(fig)
    assert list(line.get_xdata()) == [1.0, 3.0]  # (2, 6) and (4, 4) are off the staircase
    assert list(line.get_ydata()) == [5.0, 3.0]


@pytest.mark.parametrize(
    "exploration",
    [
        {"use_sde": False, "sde_sample_freq": -1, "log_std_init": -0.5, "log_std_final": None},
        {"use_sde": True, "sde_sample_freq": 4, "log_std_init": -1.0, "log_std_final": -4.0},
    ],
    ids=["gaussian-learned-sigma", "gsde-sigma-schedule"],
)
def test_validation_does_not_change_what_training_draws(tmp_path, exploration):
    """The stochastic validation samples from torch's generator; training (rollouts,
    minibatches, gSDE's noise matrices) draws the same numbers whether validation runs 1 or 3
    episodes. Without a time limit: with one, a σ schedule follows the clock (README), and
    validation time is on it."""
    import torch as th
    from stable_baselines3 import PPO

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    params = []
    for n in (1, 3):
        out = tmp_path / f"v{n}"
        cfg = _cfg(env=env, bc_episodes=0, timesteps=2048, eval_every=256, eval_episodes=n,
                   time_limit_s=None)  # fmt: skip
        cfg["ppo"] = {**cfg["ppo"], **exploration}
        train(cfg, out, seed=0, progress=False)
        params.append(
            th.nn.utils.parameters_to_vector(PPO.load(out / "model.zip").policy.parameters())
        )
    assert th.equal(params[0], params[1])


def test_validation_episodes_take_eval_max_cycles(tmp_path):
    """``eval_max_cycles`` sets the validation episodes' length (training's stays): the step-0
    row of eval.csv is the checkpoint evaluated on episodes of that length, not the env's 40."""
    from baselines.evaluate import run_episodes

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    cfg = _cfg(env=env, bc_episodes=0, timesteps=1024, eval_every=1024, eval_episodes=2,
               eval_max_cycles=7)  # fmt: skip
    train(cfg, tmp_path, seed=0, progress=False)
    row = next(csv.DictReader(open(tmp_path / "eval.csv")))
    assert int(row["timesteps"]) == 0
    seeds = split_seeds("validation", 2)
    ck = tmp_path / "checkpoints" / "model_0_steps"
    for cycles, equal in ((7, True), (40, False)):
        e = {**env, "max_cycles": cycles}
        s = run_episodes(make_policy(str(ck), e), seeds, e).summary()
        assert math.isclose(s["energy_mean"], float(row["energy_mean"]), rel_tol=1e-9) is equal


def test_done_slots_only_keeps_the_episode_buffers():
    """The model's info buffers after real rollouts (40-step episodes ending inside them) equal
    what SB3's own ``_update_info_buffer`` makes of the same infos."""
    from collections import deque

    from stable_baselines3 import PPO

    cfg = _cfg()
    model = build_model(cfg, make_vec_env(cfg, 0), seed=0, tb=None)
    seen = []
    own = type(model)._update_info_buffer

    def spy(self, infos, dones=None):
        seen.append(([dict(i) for i in infos], None if dones is None else np.array(dones)))
        own(self, infos, dones)

    type(model)._update_info_buffer = spy
    try:
        model.learn(total_timesteps=3 * 64 * model.n_envs)
    finally:
        type(model)._update_info_buffer = own
    ref = PPO.__new__(PPO)
    n = model.ep_info_buffer.maxlen
    ref.ep_info_buffer, ref.ep_success_buffer = deque(maxlen=n), deque(maxlen=n)
    for infos, dones in seen:
        PPO._update_info_buffer(ref, infos, dones)
    assert len(ref.ep_info_buffer) == model.n_envs * 4  # 4 episodes per slot in 192 steps
    assert list(model.ep_info_buffer) == list(ref.ep_info_buffer)
    assert list(model.ep_success_buffer) == list(ref.ep_success_buffer)


def test_report_option_sets_an_env_option_and_names_it(tmp_path, capsys):
    """``training.report --option saturation=scale``: the report's env takes it (its table
    names it); a bad value is refused with the option's message before any work."""
    from training.report import main as report_main

    run = tmp_path / "m"
    train(_cfg(bc_episodes=0, timesteps=1024), run, progress=False)
    args = ["--group", "g", str(run), "--episodes", "2", "--tune-episodes", "2",
            "--baselines", "expert", "--k-grid", "1", "--gain-grid", "1"]  # fmt: skip
    assert report_main([*args, "--option", "saturation=bogus", "--out", str(tmp_path / "b")]) == 2
    assert "saturation must be one of" in capsys.readouterr().out
    assert not (tmp_path / "b").exists()
    assert report_main([*args, "--option", "saturation=scale", "--out", str(tmp_path / "r")]) == 0
    table = json.loads((tmp_path / "r" / "table.json").read_text())
    assert table["config"] == "--option saturation=scale"
    # the command that wrote it, beside the table: shell-quoted, it parses back to the same argv
    import shlex

    cmd = table["command"]
    assert shlex.split(cmd)[3:] == [
        *args,
        "--option",
        "saturation=scale",
        "--out",
        str(tmp_path / "r"),
    ]
    assert f"Written by `{cmd}`" in (tmp_path / "r" / "table.md").read_text()
    # --front-option: the same grid again under clipping, every target against the union
    bad = [*args, "--front-option", "saturation=bogus", "--out", str(tmp_path / "fb")]
    assert report_main(bad) == 2 and not (tmp_path / "fb").exists()
    assert "saturation must be one of" in capsys.readouterr().out
    both = [*args, "--option", "saturation=scale", "--front-option", "saturation=clip"]
    assert report_main([*both, "--out", str(tmp_path / "u")]) == 0
    union = json.loads((tmp_path / "u" / "table.json").read_text())
    grid, n = union["grid"], len(table["grid"])
    assert len(grid) == 2 * n and all(r["spec"].endswith("[saturation=clip]") for r in grid[n:])
    assert [r["spec"] for r in grid[:n]] == [r["spec"] for r in table["grid"]]
    assert any(r["energy_mean"] != q["energy_mean"] for r, q in zip(grid, grid[n:], strict=False))

    def num(r):  # JSON's null back to NaN
        return {k: float("nan") if v is None else v for k, v in r.items()}

    grid = [num(r) for r in grid]
    (row,) = [num(r) for r in union["rows"]["learned: g"]]
    assert union["targets"]["g"][0] == json_clean(beats_front(row, grid))
    assert union["targets"]["g"][0]["factor"] <= beats_front(row, grid[:n])["factor"]
    assert "--front-option saturation=clip" in union["config"]
    from training.report import config_env, replot

    assert config_env(union["config"])["saturation"] == "scale"
    replot(tmp_path / "u")  # redraws front.png and, from the runs, learning_curve.png


def test_compiled_policy_matches_eager_passes_and_refuses_without_a_compiler(monkeypatch):
    """``ppo.compile``: the compiled rollout forward and update ``evaluate_actions`` give the eager
    passes' values and gradients to float32 rounding, through gSDE noise resamples and a changed
    log σ (the σ schedule's writes); without a C++ compiler the model is refused by name."""
    import torch
    from torch._inductor import config as inductor_config

    from training.train import compile_policy

    env = {**ENV, "action": {"type": "gains", "law": "control2", "k": 2, "position_gain": 2}}
    cfg = _cfg(env=env, bc_episodes=0)
    cfg["ppo"] = {**cfg["ppo"], "use_sde": True, "sde_sample_freq": 4}
    model = build_model(cfg, make_vec_env(cfg, 0), seed=0, tb=None)
    model.learn(total_timesteps=64 * model.n_envs)  # a rollout buffer of real observations
    pol = model.policy
    n = pol.observation_space.shape[0]
    obs = torch.as_tensor(model.rollout_buffer.observations.reshape(-1, n)[:128])
    act = torch.as_tensor(model.rollout_buffer.actions.reshape(-1, pol.action_space.shape[0])[:128])
    eager = (pol.forward, pol.evaluate_actions)
    graphs = torch._dynamo.utils.counters["stats"]["unique_graphs"]
    compile_policy(pol)
    params = [p for p in pol.parameters() if p.requires_grad]
    for log_std in (-1.0, -3.0):
        with torch.no_grad():
            pol.log_std.fill_(log_std)
        pol.reset_noise(len(obs))
        with torch.no_grad():
            for x, y in zip(eager[0](obs), pol.forward(obs), strict=True):
                assert (x - y).abs().max() <= 1e-6 * (1 + x.abs().max())
        outs = [eager[1](obs, act), pol.evaluate_actions(obs, act)]
        grads = [torch.autograd.grad(v.sum() + lp.sum(), params) for v, lp, _ in outs]
        (v0, lp0, _), (v1, lp1, _) = outs
        assert (v0 - v1).abs().max() <= 1e-6 * (1 + v0.abs().max())
        assert (lp0 - lp1).abs().max() <= 1e-5 * (1 + lp0.abs().max())
        for g0, g1 in zip(*grads, strict=True):
            assert (g0 - g1).abs().max() <= 1e-5 * (1 + g0.abs().max())
    # both passes ran as captured graphs (not eager: a no-op compile_policy fails here)
    assert torch._dynamo.utils.counters["stats"]["unique_graphs"] >= graphs + 2
    on = {**cfg, "ppo": {**cfg["ppo"], "compile": True}}
    compiled = build_model(on, make_vec_env(cfg, 0), 0, None)
    fns = (compiled.policy.forward, compiled.policy.evaluate_actions)
    assert all(hasattr(f, "_torchdynamo_orig_callable") for f in fns)
    compiled.learn(total_timesteps=2 * 64 * compiled.n_envs)  # rollouts and updates through them
    monkeypatch.setattr(inductor_config.cpp, "cxx", (None, "/nonexistent/c++"))
    with pytest.raises(ValueError, match="ppo.compile"):
        build_model(on, make_vec_env(cfg, 0), 0, None)


def _overlap_cfg(**kw):
    cfg = _cfg(bc_episodes=0, **kw)
    cfg["ppo"] = {**cfg["ppo"], "overlap": True}
    return cfg


def test_overlap_collects_each_rollout_with_the_policy_one_update_behind():
    """ppo.overlap: rollout i + 1 is collected by the learner's parameters from before the
    update on rollout i (the log-probabilities stored with it are theirs, not the updated
    learner's); learn() calls in a row train on every rollout, the last one's update carried
    into the next call; before any update it is the sequential run."""

    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = _overlap_cfg()
    venv = make_vec_env(cfg, 0)
    model = build_model(cfg, venv, 0, None)
    seen, first = [], []

    class Record(BaseCallback):
        def _on_rollout_start(self):
            self.start = {k: v.clone() for k, v in self.model.policy.state_dict().items()}

        def _on_step(self):
            return True

        def _on_rollout_end(self):
            buf = self.model.rollout_buffer
            obs = th.as_tensor(buf.observations.reshape(-1, buf.obs_shape[0]))
            act = th.as_tensor(buf.actions.reshape(-1, buf.action_dim))
            stored = th.as_tensor(buf.log_probs.reshape(-1))
            m = self.model
            then = m.policy_class(m.observation_space, m.action_space, m.lr_schedule,
                                  use_sde=m.use_sde, **m.policy_kwargs)  # fmt: skip
            then.load_state_dict(self.start)
            with th.no_grad():
                lp = [p.evaluate_actions(obs, act)[1] for p in (then, m.policy)]
            seen.append([float((x - stored).abs().max()) for x in lp])
            first.append(buf.observations.copy())

    rollout = cfg["ppo"]["n_steps"] * venv.num_envs
    model.learn(3 * rollout, callback=Record())
    assert len(seen) == 3
    first_overlapped = first[0]
    assert all(then < 1e-5 for then, _ in seen)  # each rollout's log-probs: the acting policy's
    assert seen[0][1] < 1e-5  # rollout 0 has no update beside it
    assert all(now > 1e-3 for _, now in seen[1:])  # the learner moved on during rollouts 1, 2
    n_epochs = cfg["ppo"]["n_epochs"]
    assert model._n_updates == 2 * n_epochs and model._update_due  # rollout 2's update is due
    model.learn(rollout, reset_num_timesteps=False)
    assert model._n_updates == 3 * n_epochs  # ... and ran beside the next call's first rollout
    # before any update the overlapped run is the sequential one: same draws, same rollout
    seq = {**cfg, "ppo": {**cfg["ppo"], "overlap": False}}
    model = build_model(seq, make_vec_env(seq, 0), 0, None)
    first.clear()
    model.learn(rollout, callback=Record())
    np.testing.assert_array_equal(first[0], first_overlapped)


def test_overlap_with_several_torch_threads_warns(tmp_path):
    """ppo.overlap with threads > 1 runs, with a warning naming the fix; threads 1 is silent."""
    import warnings

    import torch as th

    cfg = _overlap_cfg(timesteps=10**6, time_limit_s=1e-3)
    try:
        with pytest.warns(UserWarning, match="ppo.overlap with threads 2.*set threads: 1"):
            train({**cfg, "threads": 2}, tmp_path / "two", seed=0, progress=False)
    finally:
        th.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="ppo.overlap with threads")
        train(cfg, tmp_path / "one", seed=0, progress=False)


def test_overlap_run_is_reproducible_resumes_and_stops_on_the_time_limit(tmp_path):
    """Two overlapped runs of one seed end bit-identical (the threads draw from separate
    generators); the run validates, checkpoints and resumes like a sequential one, and its time
    limit stops it after a rollout, with the update thread joined."""
    import torch as th
    from stable_baselines3 import PPO

    cfg = _overlap_cfg(timesteps=2048, eval_every=512, time_limit_s=None)  # σ follows steps
    params = []
    for name in ("a", "b"):
        train(cfg, tmp_path / name, seed=0, progress=False)
        params.append(
            th.nn.utils.parameters_to_vector(
                PPO.load(tmp_path / name / "model.zip").policy.parameters()
            )
        )
    assert th.equal(params[0], params[1])
    steps = [int(r["timesteps"]) for r in csv.DictReader(open(tmp_path / "a" / "eval.csv"))]
    assert steps == [0, 512, 1024, 1536, 2048]
    last = checkpoint_folder(tmp_path / "a", steps[-1])
    train(_overlap_cfg(timesteps=3072), tmp_path / "resumed", seed=0, resume=str(last),
          progress=False)  # fmt: skip
    assert json.loads((tmp_path / "resumed" / "train_info.json").read_text())["timesteps"] == 3072
    train(_overlap_cfg(timesteps=10**6, time_limit_s=1e-3), tmp_path / "timed", seed=0,
          progress=False)  # fmt: skip
    info = json.loads((tmp_path / "timed" / "train_info.json").read_text())
    assert info["timesteps"] < 10**6


def test_overlap_refuses_a_model_other_than_ppo():
    from stable_baselines3 import SAC

    from training.overlap import overlap_update

    cfg = _cfg(algo="sac", bc_episodes=0)
    model = SAC("MlpPolicy", make_vec_env(cfg, 0), device="cpu")
    with pytest.raises(ValueError, match="ppo.overlap needs a PPO model, got SAC"):
        overlap_update(model)


def test_fixed_sequential_is_the_previous_default_and_configs_pin_the_update():
    """fixed_sequential.yaml is the default with 4 epochs, the update after each rollout and
    40 M agent-steps; switching_overlap.yaml is switching_scale.yaml with the default's update;
    every other shipped config (but fixed_overlap.yaml) updates after each rollout, as trained."""
    new, old = load_config(), load_config(DEFAULT.with_name("fixed_sequential.yaml"))
    assert new["ppo"]["overlap"] and new["ppo"]["n_epochs"] == 2
    assert old == {**new, "timesteps": 40_000_000,
                   "ppo": {**new["ppo"], "n_epochs": 4, "overlap": False}}  # fmt: skip
    sw_new = load_config(DEFAULT.with_name("switching_overlap.yaml"))
    sw_old = load_config(DEFAULT.with_name("switching_scale.yaml"))
    assert sw_new == {**sw_old, "ppo": {**sw_old["ppo"], "n_epochs": 2, "overlap": True}}
    sw_tries = load_config(DEFAULT.with_name("switching_tries.yaml"))
    assert sw_tries == {**sw_new, "tries": 2}  # switching_overlap.yaml, twice in one run
    sw_tries3 = load_config(DEFAULT.with_name("switching_tries3.yaml"))
    assert sw_tries3 == {**sw_new, "tries": 3}  # the same, three times
    # collision_complete.yaml: collision_schedule.yaml's recipe on the complete graph around a
    # constant low-gain control3, its own select_grid; nothing else differs
    cc = load_config(DEFAULT.with_name("collision_complete.yaml"))
    cs = load_config(DEFAULT.with_name("collision_schedule.yaml"))
    env_keys = ("scenario", "action")
    assert {k: v for k, v in cc["env"].items() if k not in env_keys} == {
        k: v for k, v in cs["env"].items() if k not in env_keys
    }
    assert {k: v for k, v in cc.items() if k not in ("env", "select_grid")} == {
        k: v for k, v in cs.items() if k not in ("env", "select_grid")
    }
    assert cc["env"]["scenario"] == "collision-complete"
    # collision_tracking.yaml: the same recipe on collision-star around the tracking law
    ct = load_config(DEFAULT.with_name("collision_tracking.yaml"))
    assert {k: v for k, v in ct["env"].items() if k != "action"} == {
        k: v for k, v in cs["env"].items() if k != "action"
    }
    assert {k: v for k, v in ct.items() if k not in ("env", "select_grid")} == {
        k: v for k, v in cs.items() if k not in ("env", "select_grid")
    }
    assert ct["env"]["action"]["law"]["type"] == "tracking"
    # collision_complete_tracking.yaml: collision_tracking.yaml on the complete graph, its own
    # base-law gains and select_grid
    cct = load_config(DEFAULT.with_name("collision_complete_tracking.yaml"))
    assert {k: v for k, v in cct["env"].items() if k not in env_keys} == {
        k: v for k, v in ct["env"].items() if k not in env_keys
    }
    assert {k: v for k, v in cct.items() if k not in ("env", "select_grid")} == {
        k: v for k, v in ct.items() if k not in ("env", "select_grid")
    }
    assert cct["env"]["scenario"] == "collision-complete"
    assert cct["env"]["action"]["law"]["type"] == "tracking"
    overlapped = (
        "default.yaml",
        "fixed_overlap.yaml",
        "switching_overlap.yaml",
        "switching_tries.yaml",
        "switching_tries3.yaml",
    )
    for path in DEFAULT.parent.glob("*.yaml"):
        if path.name not in overlapped:
            assert not load_config(path)["ppo"]["overlap"], path.name
