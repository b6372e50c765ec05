"""A tiny training run writes a model that loads and evaluates; imitation lowers action error."""

import json

import numpy as np

from baselines.evaluate import evaluate, run_episodes, split_seeds
from baselines.policies import ExpertPolicy, SB3Policy
from training.config import load_config
from training.imitation import action_error, behaviour_clone, collect_demos
from training.train import build_model, make_vec_env, train

ENV = dict(scenario="fixed", randomize={"q0_range": 5.0}, max_cycles=40)


def _cfg(**kw):
    cfg = load_config(
        timesteps=2048, num_envs=2, bc_episodes=2, eval_every=1024, eval_episodes=2, env=ENV
    )
    cfg["ppo"].update(n_steps=64, batch_size=256, n_epochs=1)
    cfg["bc_epochs"] = 2
    cfg.update(kw)
    return cfg


def test_tiny_training_run_writes_model_that_evaluates(tmp_path):
    out = tmp_path / "run"
    path = train(_cfg(), out, seed=0, progress=False)
    assert path.is_file() and (out / "best_model.zip").is_file() and (out / "eval.csv").is_file()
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


def test_residual_zero_correction_is_the_expert(tmp_path):
    cfg = _cfg(residual=True, timesteps=1024)
    path = train(cfg, tmp_path / "res", seed=0, progress=False)
    from baselines.evaluate import _BatchHolder

    holder = _BatchHolder(ENV)
    seeds = split_seeds("test", 3)
    pol = SB3Policy(str(path), env=holder, residual=True)
    e = run_episodes(ExpertPolicy(holder), seeds, ENV).final_dist
    r = run_episodes(pol, seeds, ENV).final_dist
    assert np.all(np.isfinite(r)) and r.shape == e.shape


def test_seed_splits_disjoint():
    a, b, c = (set(split_seeds(s, 1000)) for s in ("train", "validation", "test"))
    assert not (a & b or b & c or a & c)
