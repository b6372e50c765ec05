"""Imitation warm start: expert demonstrations and behaviour cloning of an SB3 policy (torch),
on normalized actions, with the value head fitted to the demonstrations' returns."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th

from baselines.evaluate import make_core
from baselines.policies import ExpertPolicy


def collect_demos(
    env_options: dict[str, Any], seeds: list[int], gamma: float = 0.99
) -> dict[str, np.ndarray]:
    """Expert rollouts on one env per seed (all at once): flattened ``obs (N, d)``,
    ``act (N, m)`` (normalized) and discounted returns ``ret (N,)`` per agent."""
    b = make_core({**env_options, "action": "torque"}, num_envs=len(seeds))
    b.reset(seeds=list(seeds))
    expert = ExpertPolicy(b)
    obs_l, act_l, rew_l = [], [], []
    obs = b.observe()
    for _ in range(b.max_cycles):
        act = np.clip(expert.act_batch(obs), -1.0, 1.0)  # the raw proposal, clipped as applied
        obs_l.append(obs)
        act_l.append(act)
        obs, rew, term, trunc, _ = b.step(act)
        rew_l.append(rew)
        if np.all(term | trunc):
            break
    rew = np.asarray(rew_l)  # (T, E, n)
    ret = np.zeros_like(rew)
    acc = np.zeros(rew.shape[1:])
    for t in range(rew.shape[0] - 1, -1, -1):
        acc = rew[t] + gamma * acc
        ret[t] = acc
    d = obs_l[0].shape[-1]
    return {
        "obs": np.asarray(obs_l).reshape(-1, d),
        "act": np.asarray(act_l).reshape(-1, b.m),
        "ret": ret.reshape(-1).astype(np.float32),
    }


def _heads(policy: Any, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
    """Mean action and value of an SB3 policy (PPO's ActorCriticPolicy or SAC's actor)."""
    if hasattr(policy, "mlp_extractor"):
        feats = policy.extract_features(obs)
        if isinstance(feats, tuple):
            feats = feats[0]
        lat_pi, lat_vf = policy.mlp_extractor(feats)
        return policy.action_net(lat_pi), policy.value_net(lat_vf).squeeze(-1)
    return policy.actor(obs, deterministic=True), None


def action_error(model: Any, obs: np.ndarray, act: np.ndarray) -> float:
    """Mean squared error between the policy's deterministic (clipped) action and ``act``."""
    with th.no_grad():
        mean, _ = _heads(model.policy, th.as_tensor(obs, dtype=th.float32))
        pred = mean.clamp(-1, 1).numpy()
    return float(np.mean((pred - act) ** 2))


def behaviour_clone(
    model: Any,
    demos: dict[str, np.ndarray],
    epochs: int = 30,
    lr: float = 1e-3,
    batch_size: int = 4096,
    log_std: float | None = -2.0,
    value_weight: float = 0.5,
    seed: int = 0,
    progress: bool = True,
    rel_floor: float = 0.01,
) -> dict[str, float]:
    """Fit the policy's mean action to the expert's (MSE on normalized actions) and, for PPO,
    the value head to the demonstrations' returns; the action error is weighted by
    ``1/(|a_expert| + rel_floor)²`` so that small end-game torques are matched as precisely
    as large transient ones. Then set the exploration noise to
    ``exp(log_std)``. Returns the training loss history ends."""
    policy = model.policy
    policy.set_training_mode(True)
    obs = th.as_tensor(demos["obs"], dtype=th.float32)
    act = th.as_tensor(demos["act"], dtype=th.float32)
    ret = th.as_tensor(demos["ret"], dtype=th.float32)
    params = [p for n, p in policy.named_parameters() if "log_std" not in n and "critic" not in n]
    opt = th.optim.Adam(params, lr=lr)
    gen = th.Generator().manual_seed(seed)
    N = obs.shape[0]
    first = last = float("nan")
    from tqdm.auto import tqdm

    for ep in tqdm(range(epochs), desc="behaviour cloning", disable=not progress, leave=False):
        perm = th.randperm(N, generator=gen)
        tot = 0.0
        for i in range(0, N, batch_size):
            idx = perm[i : i + batch_size]
            mean, value = _heads(policy, obs[idx])
            # relative error: the end game needs precision where the expert's torque is tiny
            wgt = 1.0 / (act[idx].abs() + rel_floor) ** 2
            loss = (wgt * (mean - act[idx]) ** 2).mean() * rel_floor**2
            if value is not None:
                loss = loss + value_weight * ((value - ret[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
        last = tot / N
        if ep == 0:
            first = last
    if log_std is not None and hasattr(policy, "log_std"):
        with th.no_grad():
            policy.log_std.fill_(log_std)
    policy.set_training_mode(False)
    return {"loss_first_epoch": first, "loss_last_epoch": last}


def dagger(
    model: Any,
    teacher: Any,
    env_options: dict[str, Any],
    seeds: list[int],
    demos: dict[str, np.ndarray],
    rounds: int = 3,
    epochs: int = 10,
    lr: float = 1e-3,
    max_samples: int = 600_000,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """DAgger: roll out the current policy on ``seeds``, label the states it visits with
    ``teacher`` (any :class:`~baselines.policies.Policy`; agent-local, so every visited state can
    be labelled), aggregate with ``demos`` and clone again; ``rounds`` times. Fixes the clone's
    compounding error where precision matters, at the end of the episode."""
    from baselines.policies import SB3Policy

    data = {k: v for k, v in demos.items() if k in ("obs", "act")}
    rng = np.random.default_rng(seed)
    for r in range(rounds):
        b = make_core({**env_options, "action": "torque"}, num_envs=len(seeds))
        b.reset(seeds=[s + 7919 * r for s in seeds])
        student = SB3Policy(model)
        obs = b.observe()
        new_o, new_a = [], []
        for _ in range(b.max_cycles):
            new_o.append(obs.reshape(-1, obs.shape[-1]))
            new_a.append(np.clip(teacher.act_batch(obs), -1.0, 1.0).reshape(-1, b.m))
            obs, _, term, trunc, _ = b.step(student.act_batch(obs))
            if np.all(term | trunc):
                break
        data = {
            "obs": np.concatenate([data["obs"], *new_o]),
            "act": np.concatenate([data["act"], *new_a]),
        }
        if len(data["act"]) > max_samples:
            keep = rng.choice(len(data["act"]), max_samples, replace=False)
            data = {k: v[keep] for k, v in data.items()}
        behaviour_clone(
            model,
            {**data, "ret": np.zeros(len(data["act"]), np.float32)},
            epochs=epochs,
            lr=lr,
            log_std=None,
            value_weight=0.0,
            seed=seed + r,
            progress=progress,
        )
    return data
