"""TorchRL: the ParallelEnv through ``torchrl.envs.PettingZooWrapper`` passes TorchRL's own
checker on every scenario, and the README's MAPPO example trains (the ``torchrl`` extra)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

import setagg_env as sa

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("torchrl") is None,
    reason="needs the torchrl extra: pip install -e '.[torchrl]' (CI installs it)",
)


@pytest.mark.parametrize("name", sa.list_scenarios())
def test_pettingzoo_wrapper_passes_check_env_specs(name):
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(
        sa.parallel_env(scenario=name, max_cycles=4), use_mask=False, return_state=True
    )
    check_env_specs(env, seed=0)
    td = env.rollout(3)
    group = next(iter(env.group_map))
    assert td["next", group, "reward"].shape[-2:] == (len(env.group_map[group]), 1)
    assert td["state"].shape[-1] == env.observation_spec["state"].shape[-1]


def test_mappo_example_trains():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "examples"))
    try:
        import torchrl_mappo
    finally:
        sys.path.pop(0)
    actor = torchrl_mappo.train(iters=1, frames=200, epochs=1, minibatch=100, max_cycles=20)
    assert sum(p.numel() for p in actor.parameters()) > 0
