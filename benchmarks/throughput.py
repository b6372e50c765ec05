"""Agent-steps per second of the setagg core and environments, and of the peers (MPE2, VMAS).

One agent-step = one agent advanced by one control period. Every measurement runs in its own
subprocess (so its peak RSS is its own and its thread count is set before numpy/numba/torch
load), warms up (numba compiles, or loads its cache), then steps for ``--seconds``.

    python benchmarks/throughput.py                      # full table
    python benchmarks/throughput.py --quick              # E in {1, 1024}, shorter runs
    python benchmarks/throughput.py --json out.json      # also the records as JSON
    python benchmarks/throughput.py --only core-fixed vec_env

Records: ``{"name", "n_agents", "num_envs", "threads", "agent_steps_per_s", ...}`` with names
``core-fixed`` (control1, RK4 with the law at every stage, dt = 0.01: ``Core.step_law``),
``core-collision`` (control3 on 8 agents of collision-complete, with its step-size control),
``parallel_env`` (PettingZoo, one env, dict API, random actions), ``vec_env`` (SB3 VecEnv,
E = 64), ``mpe2`` (simple_spread_v4, or v3 before mpe2 1.2; N = 8, continuous), ``vmas`` (simple_spread, 8 agents, CPU),
``env_step`` / ``env_step_filter`` (``BatchCore.step`` on randomized collision-star with the
same uniform proposals, without / with the safety filter; E = 1, 64, 1024), plus ``train`` (end-to-end SB3
PPO training with the shipped config: agent-steps/s and the env / rest-of-rollout / update
shares).
Extra fields: ``cpu_agent_steps_per_s`` (by process CPU time: less sensitive to a loaded
machine), ``peak_rss_mb``, ``substeps_per_step`` (collision), ``backend`` (``"numpy"`` on the
``--numpy`` rows: the option passed to the core or env, what installs without numba get).

Threads: ``threads = 1`` pins numba, BLAS and torch to one thread; ``threads = all`` gives them
every core. The core splits envs across numba threads (``prange`` over envs, the kernel is
compute-bound per env and envs are independent, so there is no synchronisation inside a step);
below 2048 agents per batch it stays on one thread, where waking threads costs more than it saves.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
THREAD_VARS = (
    "NUMBA_NUM_THREADS",
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "TORCH_NUM_THREADS",
)


def peak_rss_mb() -> float:
    """Peak resident set size of this process (Linux: ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _compile_recorder() -> Any:
    """A context that records numba's compile events (``numba:compile``; loads from the on-disk
    cache are not compiles), or records nothing where numba is not installed."""
    try:
        from numba.core import event
    except ImportError:
        return contextlib.nullcontext(None)
    return event.install_recorder("numba:compile")


def _timed(step, agents_per_step: float, seconds: float, warmup: int = 3) -> dict[str, float]:
    """Run ``step()`` (returns agent-steps done, or None for ``agents_per_step``) for ``seconds``,
    after ``warmup`` calls. A window in which numba compiled (a path the warm-up did not reach,
    on a cold cache) is discarded and timed again, up to twice; ``compile_windows`` counts the
    windows that compiled (3: the reported one did too)."""
    for _ in range(warmup):
        step()
    discarded = 0
    while True:
        done = 0.0
        calls = 0
        with _compile_recorder() as rec:
            t0, c0 = time.perf_counter(), time.process_time()
            while True:
                k = step()
                done += agents_per_step if k is None else k
                calls += 1
                wall = time.perf_counter() - t0
                if wall >= seconds and calls >= 3:
                    break
            cpu = time.process_time() - c0
        compiled = rec is not None and bool(rec.buffer)
        if not compiled or discarded == 2:
            break
        discarded += 1
    return {
        "agent_steps_per_s": done / wall,
        "cpu_agent_steps_per_s": done / max(cpu, 1e-9),
        "calls": calls,
        "wall_s": wall,
        "compile_windows": discarded + compiled,  # > discarded: the reported window compiled
    }


# ----------------------------------------------------------------------------- measurements


def _dict_steps(env: Any, acts: Any):
    """``step()`` for :func:`_timed` on a PettingZoo parallel env: the dict API with pre-drawn
    actions ``acts (k, n, ...)`` in turn, a reset when the episode ends; returns agent-steps."""
    st = {"k": 0}

    def step() -> int:
        if not env.agents:
            env.reset()
        a = acts[st["k"] % len(acts)]
        st["k"] += 1
        agents = env.agents
        env.step({ag: a[i] for i, ag in enumerate(agents)})
        return len(agents)

    return step


def collision8():
    """The first 8 agents of collision-complete: rectangles X1..X8, rows 1-2 of the 4x4 grid
    (spacing 3), complete graph, control3 (k = 1, R = 2, r = 0.2)."""
    import setagg_env as sa

    sc = sa.make_scenario("collision-complete")
    return sc.with_(
        sets=list(sc.sets)[:8],
        graph=sa.graphs.complete(8),
        q0=sc.q0[:8],
        qd0=sc.qd0[:8],
        name="collision-8",
    )


def bench_core(kind: str, E: int, seconds: float, backend: str = "auto") -> dict[str, Any]:
    import numpy as np

    import setagg_env as sa

    sc = sa.make_scenario("fixed") if kind == "fixed" else collision8()
    law = sc.law
    core = sc.core(backend=backend)
    base = peak_rss_mb()  # libraries (numpy, scipy, numba, pettingzoo, ...) before the state
    barrier = (law.R, law.r) if law.avoids_collisions else None
    rng = np.random.default_rng(0)
    q0 = np.broadcast_to(sc.q0, (E, sc.n, sc.m)).copy()
    if kind != "fixed":  # different but valid envs: jitter well below the spacing of 3
        q0 += rng.uniform(-0.3, 0.3, q0.shape)
    qd0 = np.broadcast_to(sc.qd0, q0.shape).copy()
    st = {"q": q0.copy(), "qd": qd0.copy(), "t": 0.0, "k": 0, "sub": 0}
    h = 0.01

    def step():
        q, qd, ns = core.step_law(law, st["t"], st["q"], st["qd"], h, barrier)
        st["sub"] += ns
        st["k"] += 1
        st["t"] += h
        if st["k"] % 2000 == 0:  # restart every 20 s: stay in the transient (pairs within R)
            q, qd, st["t"] = q0.copy(), qd0.copy(), 0.0
        st["q"], st["qd"] = q, qd
        return None

    out = _timed(step, E * sc.n, seconds)
    out["substeps_per_step"] = st["sub"] / max(st["k"], 1)
    out["compiled"] = core.compiled
    out["rss_before_state_mb"] = base
    return {"n_agents": sc.n, "num_envs": E, **out}


def bench_parallel_env(seconds: float, backend: str = "auto") -> dict[str, Any]:
    import numpy as np

    import setagg_env as sa

    env = sa.parallel_env("fixed", backend=backend)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (1024, env.batch.n, env.batch.m)).astype(np.float32)
    return {"n_agents": env.batch.n, "num_envs": 1, **_timed(_dict_steps(env, acts), 0, seconds)}


def bench_env_step(
    E: int, safety_filter: bool, seconds: float, backend: str = "auto"
) -> dict[str, Any]:
    """``BatchCore.step`` on randomized collision-star (16 arms, control3's R and r) with the
    same seeded uniform proposals, with or without the safety filter (the policy costs nothing
    here: the row is the env step's own cost)."""
    import numpy as np

    from setagg_env.envs.batch import BatchCore

    b = BatchCore(
        num_envs=E, scenario="collision-star", randomize=True, safety_filter=safety_filter,
        backend=backend,
    )  # fmt: skip
    b.reset(seeds=list(range(E)))
    acts = np.random.default_rng(0).uniform(-1, 1, (16, E, b.n, b.m))
    st = {"k": 0}

    def step():
        *_, term, trunc, _ = b.step(acts[st["k"] % 16])
        st["k"] += 1
        done = term | trunc
        if done.any():
            b.reset(np.flatnonzero(done))

    return {"n_agents": b.n, "num_envs": E, "safety_filter": safety_filter,
            **_timed(step, E * b.n, seconds)}  # fmt: skip


def bench_vec_env(E: int, seconds: float, backend: str = "auto") -> dict[str, Any]:
    import numpy as np

    from setagg_env.envs.vec_env import SetAggVecEnv

    venv = SetAggVecEnv(num_envs=E, scenario="fixed", backend=backend)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (64, venv.num_envs, venv.batch.m)).astype(np.float32)
    st = {"k": 0}

    def step():
        venv.step(acts[st["k"] % 64])
        st["k"] += 1

    return {"n_agents": venv.n_agents, "num_envs": E, **_timed(step, venv.num_envs, seconds)}


def bench_mpe2(seconds: float) -> dict[str, Any]:
    import numpy as np

    try:  # mpe2 1.2 renamed simple_spread_v3 to simple_spread_v4
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        from mpe2 import simple_spread_v3 as simple_spread

    env = simple_spread.parallel_env(N=8, continuous_actions=True)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space(env.agents[0]).shape
    acts = rng.uniform(0, 1, (1024, 8) + shape).astype(np.float32)
    return {"n_agents": 8, "num_envs": 1, **_timed(_dict_steps(env, acts), 0, seconds)}


def bench_vmas(E: int, seconds: float) -> dict[str, Any]:
    import torch
    import vmas

    env = vmas.make_env(
        "simple_spread",
        num_envs=E,
        device="cpu",
        continuous_actions=True,
        n_agents=8,
        seed=0,
    )
    env.reset()
    gen = torch.Generator().manual_seed(0)
    dims = [env.get_agent_action_size(a) for a in env.agents]

    def step():
        acts = [torch.rand(E, d, generator=gen) * 2 - 1 for d in dims]
        env.step(acts)

    return {"n_agents": 8, "num_envs": E, **_timed(step, E * 8, seconds)}


def bench_train(
    iterations: int, config: str | None = None, backend: str = "auto"
) -> dict[str, Any]:
    """End-to-end SB3 PPO training with a shipped config (default
    ``training/configs/default.yaml``: its env, action map, VecNormalize, nets and PPO shape):
    agent-steps/s over ``iterations`` rollout + update cycles, split into env (the vec env's
    ``step_wait`` and resets, plus the action map), the rest of the rollout (policy forward
    passes, VecNormalize, the buffer) and the update (``train``). Warmed up by one cycle;
    ``backend`` other than ``"auto"`` overrides the config's env option."""
    import torch

    from training.config import load_config
    from training.train import build_model, make_vec_env

    cfg = load_config(config)
    if backend != "auto":
        cfg["env"] = {**cfg["env"], "backend": backend}
    torch.set_num_threads(int(os.environ.get("TORCH_NUM_THREADS", "1")))
    venv = make_vec_env(cfg, 0)
    model = build_model(cfg, venv, seed=0, tb=None)
    clock = {"env": 0.0, "rollout": 0.0, "train": 0.0}

    def timed(obj: Any, meth: str, key: str) -> None:
        orig = getattr(obj, meth)

        def f(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return orig(*a, **k)
            finally:
                clock[key] += time.perf_counter() - t0

        setattr(obj, meth, f)

    e = venv
    while hasattr(e, "venv"):
        if type(e).__name__ == "ActionMapVecEnv":
            timed(e, "step_async", "env")
        e = e.venv
    timed(e, "step_wait", "env")
    timed(e, "reset", "env")
    timed(model, "collect_rollouts", "rollout")
    timed(model, "train", "train")
    per_iter = cfg["ppo"]["n_steps"] * venv.num_envs
    # warm-up: numba loads, torch allocates; two cycles, so an overlapped update has run and
    # the timed cycles run as many updates as rollouts (the last warm-up one's is due)
    model.learn(total_timesteps=2 * per_iter)
    for k in clock:
        clock[k] = 0.0
    for k in getattr(model, "overlap_clock", {}):
        model.overlap_clock[k] = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=iterations * per_iter, reset_num_timesteps=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = iterations * per_iter
    over = getattr(model, "overlap_clock", None)  # ppo.overlap: the update runs in a thread
    if over is not None:
        clock["rollout"] -= over["wait_s"]  # collect_rollouts waits for the update at its end
        clock["train"] = over["update_s"]
    return {
        "n_agents": venv.num_envs // cfg["num_envs"],
        "num_envs": cfg["num_envs"],
        "agent_steps_per_s": steps / total,
        "config": config or "training/configs/default.yaml",
        "overlap": over is not None,
        "env_s": clock["env"],
        "rollout_s": clock["rollout"],
        "train_s": clock["train"],
        "total_s": total,
        "env_share": clock["env"] / total,
        "rollout_share": (clock["rollout"] - clock["env"]) / total,
        "update_share": clock["train"] / total,
        "torch_threads": torch.get_num_threads(),
        "cpu_agent_steps_per_s": steps / max(cpu, 1e-9),
    }


def child(spec: dict[str, Any]) -> dict[str, Any]:
    """One measurement; ``spec["backend"]`` (default ``"auto"``) goes to the setagg core or env
    constructor (``"numpy"``: the path installs without numba get)."""
    name, seconds = spec["name"], spec["seconds"]
    backend = spec.get("backend", "auto")
    if name == "core-fixed":
        rec = bench_core("fixed", spec["num_envs"], seconds, backend)
    elif name == "core-collision":
        rec = bench_core("collision", spec["num_envs"], seconds, backend)
    elif name == "parallel_env":
        rec = bench_parallel_env(seconds, backend)
    elif name == "vec_env":
        rec = bench_vec_env(spec["num_envs"], seconds, backend)
    elif name in ("env_step", "env_step_filter"):
        rec = bench_env_step(spec["num_envs"], name == "env_step_filter", seconds, backend)
    elif name == "mpe2":
        rec = bench_mpe2(seconds)
    elif name == "vmas":
        rec = bench_vmas(spec["num_envs"], seconds)
    elif name == "train":
        rec = bench_train(spec.get("iterations", 3), spec.get("config"), backend)
    else:
        raise ValueError(f"unknown benchmark {name!r}")
    rec = {"name": name, "threads": spec["threads"], **rec, "peak_rss_mb": peak_rss_mb()}
    if backend != "auto":
        rec["backend"] = backend
    return rec


# ----------------------------------------------------------------------------- parent


def run_child(spec: dict[str, Any], script: Path | None = None, timeout: float = 900) -> dict:
    """Run one measurement in a fresh interpreter with its thread count set."""
    env = dict(os.environ)
    threads = spec["threads"]
    for var in THREAD_VARS:
        env[var] = str(threads)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    cmd = [sys.executable, str(script or Path(__file__)), "--child", json.dumps(spec)]
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {**spec, "error": f"timed out after {timeout} s"}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["?"]
        return {**spec, "error": tail[0][:200]}
    rec = json.loads(lines[-1])
    rec.pop("seconds", None)
    return rec


def plan(args) -> list[dict[str, Any]]:
    allc = os.cpu_count() or 1
    threads = [1] if allc == 1 else [1, allc]
    Es = [1, 1024] if args.quick else [1, 64, 1024, 8192]
    s = args.seconds
    specs: list[dict[str, Any]] = []
    for name in ("core-fixed", "core-collision"):
        for E in Es:
            for th in threads:  # below 2048 agents (or with one env) the core stays serial
                specs.append({"name": name, "num_envs": E, "threads": th, "seconds": s})
    specs += [
        {"name": "parallel_env", "num_envs": 1, "threads": 1, "seconds": s},
        {"name": "mpe2", "num_envs": 1, "threads": 1, "seconds": s},
        {"name": "vec_env", "num_envs": 64, "threads": 1, "seconds": s},
    ]
    for E in (1, 1024):
        for th in threads if E > 1 else [1]:
            specs.append({"name": "vmas", "num_envs": E, "threads": th, "seconds": s})
    for E in (1, 64, 1024):  # the safety filter's cost: the same step with and without it
        for name in ("env_step", "env_step_filter"):
            specs.append({"name": name, "num_envs": E, "threads": 1, "seconds": s})
    for th in threads:  # torch's update is the largest share: both thread counts
        for cfg in args.train_config or [None]:
            specs.append(
                {"name": "train", "num_envs": 64, "threads": th, "seconds": s, "iterations": 8,
                 "config": cfg}
            )  # fmt: skip
    if args.numpy:
        for name, E in (("core-fixed", 1), ("core-fixed", 1024), ("core-collision", 64)):
            specs.append({"name": name, "num_envs": E, "threads": 1, "seconds": s})
            specs[-1]["backend"] = "numpy"
        for name in ("parallel_env", "vec_env"):
            specs.append({"name": name, "num_envs": 64 if name == "vec_env" else 1})
            specs[-1].update(threads=1, seconds=s, backend="numpy")
    if args.only:
        specs = [sp for sp in specs if sp["name"] in args.only]
    return specs


def _rate(x: float) -> str:
    """Agent-steps per second with a unit (1.40 M, 91.7 k)."""
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.1f} k"


def table(recs: list[dict[str, Any]]) -> str:
    by = {
        (r["name"], r.get("num_envs"), r.get("threads")): r
        for r in recs
        if "error" not in r and r.get("backend", "auto") == "auto"
    }
    mpe = by.get(("mpe2", 1, 1))
    rows = [
        f"{'name':<15}{'n':>5}{'E':>6}{'thr':>4}{'agent-steps/s':>15}{'(cpu time)':>12}"
        f"{'RSS MB':>8}{'x MPE2':>9}{'x VMAS':>9}  note"
    ]
    for r in recs:
        if "error" in r:
            rows.append(f"{r['name']:<15}{'':>5}{r.get('num_envs', ''):>6}  error: {r['error']}")
            continue
        if r["name"] == "train":
            continue
        rate = r["agent_steps_per_s"]
        x_mpe = f"{rate / mpe['agent_steps_per_s']:.1f}" if mpe else "-"
        vm = by.get(("vmas", r["num_envs"], r["threads"])) or by.get(("vmas", r["num_envs"], 1))
        x_vmas = f"{rate / vm['agent_steps_per_s']:.1f}" if vm and r["name"] != "vmas" else "-"
        note = ""
        if "substeps_per_step" in r:
            note = f"substeps/step {r['substeps_per_step']:.2f}"
        if r.get("backend") == "numpy":
            note += " NUMPY PATH (backend='numpy')"
        if r["name"] == "env_step_filter":
            off = by.get(("env_step", r["num_envs"], r["threads"]))
            if off:
                note += f"filter costs {off['agent_steps_per_s'] / rate:.2f}x the unfiltered step"
        if "rss_before_state_mb" in r:
            note += f"; RSS before the state {r['rss_before_state_mb']:.0f} MB"
        if r.get("compile_windows", 0) >= 3:
            note += "; NUMBA COMPILED IN EVERY WINDOW (cold cache): rerun"
        elif r.get("compile_windows", 0):
            note += f"; {r['compile_windows']} window(s) with a compile discarded"
        rows.append(
            f"{r['name']:<15}{r['n_agents']:>5}{r['num_envs']:>6}{r['threads']:>4}"
            f"{_rate(rate):>15}{_rate(r['cpu_agent_steps_per_s']):>12}{r['peak_rss_mb']:>8.0f}"
            f"{x_mpe:>9}{x_vmas:>9}  {note}"
        )
    for r in recs:
        if r["name"] == "train" and "error" not in r:
            rows.append(
                f"\nend-to-end training ({r['config']}, E={r['num_envs']}, n={r['n_agents']}, "
                f"torch threads {r['torch_threads']}): {_rate(r['agent_steps_per_s'])} agent-steps/s"
                f"; env {100 * r['env_share']:.0f}%, rest of rollout "
                f"{100 * r['rollout_share']:.0f}%, update {100 * r['update_share']:.0f}% of "
                f"{r['total_s']:.1f} s"
            )
    rows.append(
        "\nx MPE2 / x VMAS: ratio of agent-steps/s to MPE2 simple_spread (one env) and to VMAS "
        "simple_spread at the same E (and threads)."
    )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds per measurement")
    ap.add_argument("--quick", action="store_true", help="E in {1, 1024} only")
    ap.add_argument("--only", nargs="*", help="benchmark names to run")
    ap.add_argument("--numpy", action="store_true", help="also the numpy path (backend='numpy')")
    ap.add_argument("--json", metavar="PATH", help="write the records as JSON ('-' = stdout)")
    ap.add_argument(
        "--train-config",
        action="append",
        metavar="PATH",
        help="training config of the train rows (repeatable; default: training/configs/default.yaml)",
    )
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    if args.train_config:  # a bad file is refused before any measurement
        sys.path.insert(0, str(ROOT))
        from training.config import load_config
    for cfg in args.train_config or []:
        try:
            load_config(cfg)
        except (OSError, ValueError) as exc:
            print(f"error: --train-config {cfg}: {exc}")
            return 2
    recs = []
    for spec in plan(args):
        rec = run_child(spec)
        recs.append(rec)
        print(
            f"  {rec['name']} E={rec.get('num_envs')} threads={rec.get('threads')}: "
            + (rec["error"] if "error" in rec else _rate(rec["agent_steps_per_s"])),
            flush=True,
        )
    print(f"\n{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end\n")
    print(table(recs))
    if args.json:
        text = json.dumps(recs, indent=1)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
