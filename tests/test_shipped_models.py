"""Every shipped model (``docs/results/models/NAME``, named in the pages of docs/learning/) is
a complete model folder that loads with its own config and normalization and still does what
its row there says on seeded test episodes."""

from pathlib import Path

import numpy as np
import pytest

from baselines.evaluate import make_policy, run_episodes, split_seeds
from baselines.policies import SB3Policy
from training.config import load_config

MODELS = Path(__file__).resolve().parents[1] / "docs/results/models"
#: shipped to show a failure (the collision-star run's final model, docs/learning/collision.md)
NOT_SUCCESSFUL = {"collision-star-final"}


@pytest.mark.parametrize("name", sorted(p.name for p in MODELS.iterdir() if p.is_dir()))
def test_shipped_model_loads_with_its_config_and_reaches_the_target(name: str) -> None:
    """Folder complete and under 5 MB; the config passes the schema; the policy reads the
    normalization its config says it was trained with and acts in its config's action space with
    finite actions; on 3 test seeds (all but the failure shown on purpose) every episode succeeds,
    behind the filter without a collision."""
    pytest.importorskip("stable_baselines3")
    folder = MODELS / name
    assert {"model.zip", "config.yaml"} <= {p.name for p in folder.iterdir()}
    assert sum(p.stat().st_size for p in folder.iterdir()) < 5 * 2**20
    cfg = load_config(folder / "config.yaml")
    pol = make_policy(str(folder), cfg["env"])
    assert isinstance(pol, SB3Policy)
    assert (pol.normalizer is not None) == bool(cfg["normalize"]["obs"])
    assert pol.env_action == cfg["env"]["action"]
    acts = pol.act_batch(np.zeros((2, 3, pol.model.observation_space.shape[-1]), np.float32))
    assert acts.shape == (2, 3, pol.model.action_space.shape[-1]) and np.isfinite(acts).all()
    s = run_episodes(pol, split_seeds("test", 3), cfg["env"]).summary()
    assert s["collisions_mean"] == 0 or not cfg["env"].get("safety_filter")
    if name not in NOT_SUCCESSFUL:
        assert s["success_rate"] == 1.0, s
