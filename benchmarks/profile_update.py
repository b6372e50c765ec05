"""Where one PPO update of the shipped config spends its time (cProfile of ``PPO.train``).

``python benchmarks/profile_update.py [--config CFG] [--threads N]``: fills the rollout buffer
once, warms up with one update, then profiles one more and prints the shares of backward (the
autograd engine's own time), the linear layers, tanh (``torch.tanh``'s forward, or the
forward and backward of ``training.nets.Tanh``, the config's ``tanh``) and the rollout
buffer's sampling, and the top functions by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=None, help="training config (default: the shipped one)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    args = ap.parse_args(argv)
    import torch

    from training.config import load_config
    from training.train import build_model, make_vec_env

    torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    venv = make_vec_env(cfg, 0)
    model = build_model(cfg, venv, seed=0, tb=None)
    model.learn(total_timesteps=cfg["ppo"]["n_steps"] * venv.num_envs)  # fills the buffer
    model.train()  # warm-up
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    model.train()
    prof.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(prof)
    own: dict[str, float] = {}
    cum: dict[str, float] = {}
    ours = 0.0  # training.nets.Tanh's forward and backward (the config's "tanh")
    for (file, _, name), (_, _, tt, ct, _) in stats.stats.items():  # type: ignore[attr-defined]
        own[name] = own.get(name, 0.0) + tt
        cum[name] = cum.get(name, 0.0) + ct
        if file.replace("\\", "/").endswith("training/nets.py") and name in ("forward", "backward"):
            ours += ct

    def total_of(table: dict[str, float], key: str) -> float:
        """Built-ins are named like ``<built-in method torch._C._nn.linear>``: match the tail."""
        return sum(v for n, v in table.items() if n == key or n.rstrip(">").endswith(key)
                   or f"'{key}'" in n)  # fmt: skip

    parts = {
        "backward": total_of(own, "run_backward"),
        "linear layers": total_of(own, "linear"),
        "tanh": total_of(own, "tanh") + ours,
        "rollout buffer sampling": total_of(cum, "_get_samples"),
    }
    print(f"one PPO update ({args.threads} torch thread(s)): {total:.3f} s")
    for k, v in parts.items():
        print(f"  {k:24s} {v:.3f} s  {100 * v / total:4.0f} %")
    stats.sort_stats("tottime").print_stats(8)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
