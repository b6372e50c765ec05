"""MAPPO on setagg with TorchRL (the shape of TorchRL's multi-agent PPO tutorial).

Decentralized actors with shared parameters act on each agent's own observation; the
centralized critic reads the env's global ``state()`` (all q, q̇ and offsets), which
``PettingZooWrapper(..., return_state=True)`` puts under ``"state"``. Run:

    python docs/examples/torchrl_mappo.py --iters 20

Needs the ``torchrl`` extra (``pip install -e ".[torchrl]"``).
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn

try:  # torchrl >= 0.15 names it Collector
    from torchrl.collectors import Collector
except ImportError:  # older torchrl
    from torchrl.collectors import SyncDataCollector as Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import PettingZooWrapper
from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import setagg_env as sa


class StateCritic(nn.Module):
    """V(state), one copy per agent: the centralized critic of MAPPO."""

    def __init__(self, state_dim: int, n_agents: int, width: int = 64) -> None:
        super().__init__()
        self.n = n_agents
        self.net = MLP(in_features=state_dim, out_features=1, num_cells=[width, width])

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        v = self.net(state)  # (..., 1)
        return v.unsqueeze(-2).expand(*v.shape[:-1], self.n, 1)


def build(scenario: str = "fixed", max_cycles: int = 200, **options):
    env = PettingZooWrapper(
        sa.parallel_env(scenario=scenario, max_cycles=max_cycles, **options),
        use_mask=False,
        return_state=True,
    )
    group = next(iter(env.group_map))  # all agents share one group ("agent")
    n = len(env.group_map[group])
    obs_dim = env.observation_spec[group, "observation"].shape[-1]
    act_spec = env.full_action_spec[group, "action"]
    actor_net = nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=obs_dim,
            n_agent_outputs=2 * act_spec.shape[-1],
            n_agents=n,
            centralized=False,
            share_params=True,
            depth=2,
            num_cells=64,
            activation_class=nn.Tanh,
        ),  # fmt: skip
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(
            actor_net, in_keys=[(group, "observation")], out_keys=[(group, "loc"), (group, "scale")]
        ),
        spec=act_spec,
        in_keys=[(group, "loc"), (group, "scale")],
        out_keys=[(group, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": act_spec.space.low, "high": act_spec.space.high},
        return_log_prob=True,
    )
    critic = TensorDictModule(
        StateCritic(env.observation_spec["state"].shape[-1], n),
        in_keys=["state"],
        out_keys=[(group, "state_value")],
    )
    return env, group, actor, critic


def train(iters: int = 20, frames: int = 4000, epochs: int = 4, minibatch: int = 1000, **kw):
    env, group, actor, critic = build(**kw)
    collector = Collector(env, actor, frames_per_batch=frames, total_frames=frames * iters)
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(), batch_size=minibatch
    )
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2)
    loss.set_keys(
        reward=(group, "reward"), action=(group, "action"), value=(group, "state_value"),
        done=(group, "done"), terminated=(group, "terminated"),
        sample_log_prob=(group, "action_log_prob"),
    )  # fmt: skip
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    opt = torch.optim.Adam(loss.parameters(), lr=3e-4)
    for it, data in enumerate(collector):
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=None)
        buffer.extend(data.reshape(-1))
        for _ in range(epochs * (frames // minibatch)):
            out = loss(buffer.sample())
            total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
            opt.zero_grad()
            total.backward()
            nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
            opt.step()
        collector.update_policy_weights_()
        r = data["next", group, "reward"].mean().item()
        print(f"iter {it + 1}/{iters}: mean agent reward per step {r:.4f}", flush=True)
    collector.shutdown()
    return actor


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--scenario", default="fixed")
    args = ap.parse_args()
    train(iters=args.iters, scenario=args.scenario)
