"""``setagg`` command line: ``reproduce`` the paper's experiments (metrics + figures), ``list``
the scenarios, ``rollout`` a policy in the PettingZoo env and save a video.

Errors in the input (unknown scenario, bad option, ...) print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .formatting import fmt, json_clean
from .options import parse_options

# speeds/distances used by the expectation checks (see ``check_expectations``)
AGG_TOL = 0.1  # aggregation: max dist to X_0 and pair spread (no avoidance) below this
STILL_SPEED = 0.05  # "q̇ → 0": final max speed below this
MOVING_SPEED = 0.05  # "keeps moving": max speed over the last 10 % of the horizon above this


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


# ------------------------------------------------------------------------------ helpers


def _wrap(msg: str, indent: str = "    ", width: int = 100) -> str:
    """A warning on whole lines (wrapped at word boundaries, never cut mid-word)."""
    import textwrap

    return textwrap.fill(
        " ".join(str(msg).split()), width=width, initial_indent=indent, subsequent_indent=indent
    )


def _cmp(value: float | None, limit: float, below_ok: bool = True) -> str:
    """``"0.47 > 0.05"`` / ``"0.01 <= 0.05"``: the measured value against its limit, with the
    operator that holds (so a line never shows a comparison that is false)."""
    if value is None or not math.isfinite(value):
        return f"- (limit {fmt(limit, 'g')})"
    op = "<=" if value <= limit else ">"
    return f"{fmt(value)} {op} {fmt(limit, 'g')}"


def _resolve_names(names: Sequence[str], all_: bool) -> list[str]:
    from .scenarios.scenario import PAPER_SCENARIOS, list_scenarios, make_scenario

    if all_ and names:
        raise CliError("give scenario names or --all, not both")
    if all_:
        return list(PAPER_SCENARIOS)
    if not names:
        raise CliError("give one or more scenario names (see `setagg list`) or --all")
    for name in names:
        if name in list_scenarios():
            continue
        try:
            make_scenario(name)
        except ValueError as exc:
            raise CliError(f"unknown scenario {name!r}: {exc}") from None
    return list(names)


# ------------------------------------------------------------------------------ checks


def _theorem3_bound(sc: Any, m: dict[str, Any]) -> float | None:
    """Theorem 3's ``B* = ρ(√2 + 2/√λ₂)√V(t0)`` (fixed graph, convex sets), else ``None``."""
    from . import sets as st
    from .model import control as ctl

    if not (getattr(sc.graph, "is_fixed", False) and sc.sets.all_convex):
        return None
    if m.get("lyapunov_V0") is None:
        return None
    try:
        rho = st.regularity_constant(sc.sets)
        return ctl.bound_b_star(rho, sc.graph.lambda2, m["lyapunov_V0"])
    except (ValueError, AttributeError):
        return None


def check_expectations(sc: Any, roll: Any, m: dict[str, Any]) -> list[dict[str, Any]]:
    """PASS/FAIL of each of ``scenario.expect`` (aggregates, no_collision, keeps_moving).

    ``aggregates`` without collision avoidance: max distance to X_0 (to the own set where X_0 is
    undefined) and pair spread at the end ``<= AGG_TOL``. With control3 pairs stay > r apart, so
    the paper's aggregation is approximate: the group settles (final speed ``<= STILL_SPEED``)
    within Theorem 3's bound B* of X_0 (B* only for a fixed graph)."""
    from .model.metrics import speeds

    out: list[dict[str, Any]] = []
    avoid = bool(roll.law.avoids_collisions)
    spread = m["max_pair_dist"]
    speed = m["max_speed_final"]
    d0 = m.get("max_dist_to_X0")
    for key, want in sc.expect.items():
        if key == "aggregates":
            if avoid:  # pairs stay > r apart: approximate aggregation (Theorem 3)
                b_star = _theorem3_bound(sc, m)
                near = d0 is not None and (b_star is None or d0 <= b_star)
                got = near and speed <= STILL_SPEED
                bound = (
                    f" {fmt(d0)} {'<=' if near else '>'} B* = {fmt(b_star)}"
                    if b_star is not None
                    else f" {fmt(d0)}"
                )
                value = (
                    f"{'settled' if got else 'not settled'}: final speed "
                    f"{_cmp(speed, STILL_SPEED)}, dist X0{bound}"
                )
            else:
                dist = d0 if d0 is not None else m["max_dist_to_own_set"]
                got = dist <= AGG_TOL and spread <= AGG_TOL
                which = "X0" if d0 is not None else "own set"
                value = (
                    f"{'met' if got else 'apart'}: dist {which} {_cmp(dist, AGG_TOL)}, "
                    f"spread {_cmp(spread, AGG_TOL)}"
                )
        elif key == "no_collision":
            r = getattr(roll.law, "r", None)
            got = r is not None and m["min_pair_dist"] > r
            value = f"min pair {fmt(m['min_pair_dist'])} {'>' if got else '<='} r = {fmt(r, 'g')}"
        elif key == "keeps_moving":
            late = roll.t >= roll.t[-1] - 0.1 * (roll.t[-1] - roll.t[0])
            v = float(speeds(roll.qd[late]).max())
            got = v > MOVING_SPEED
            value = f"late max speed {_cmp(v, MOVING_SPEED)}"
        else:
            out.append({"check": key, "expected": want, "ok": None, "value": "unknown check"})
            continue
        out.append({"check": key, "expected": want, "ok": bool(got) == bool(want), "value": value})
    return out


_LABELS = {  # (expected True, expected False): what the paper says should happen
    "aggregates": ("aggregates", "does not aggregate"),
    "no_collision": ("no collision", "collides"),
    "keeps_moving": ("keeps moving", "comes to rest"),
}


def _label(check: str, expected: Any) -> str:
    yes, no = _LABELS.get(check, (check, f"not {check}"))
    return yes if expected else no


# ------------------------------------------------------------------------------ reproduce


def _reproduce_one(
    name: str,
    out_dir: str,
    t_final: float | None,
    dt: float | None,
    control_dt: float | None,
    figures: bool,
    progress: bool,
) -> dict[str, Any]:
    """Simulate one scenario, write ``metrics.json`` and the figures; return the summary row."""
    from .model.metrics import rollout_metrics
    from .scenarios.scenario import make_scenario
    from .simulation.sim import simulate

    sc = make_scenario(name)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        roll = simulate(sc, t_final=t_final, dt=dt, control_dt=control_dt, progress=progress)
        m = rollout_metrics(roll)
    sim_s = time.perf_counter() - t0
    checks = check_expectations(sc, roll, m)
    msgs = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    d = Path(out_dir) / sc.name
    d.mkdir(parents=True, exist_ok=True)
    pngs: list[str] = []
    if figures:
        from .rendering.plots import all_figures

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pngs = [p.name for p in all_figures(roll, d)]
    wall = time.perf_counter() - t0
    doc = {**m, "wall_time_s": wall, "simulate_s": sim_s, "checks": checks, "warnings": msgs}
    (d / "metrics.json").write_text(json.dumps(json_clean(doc), indent=2, allow_nan=False))
    return {
        "name": sc.name,
        "dir": str(d),
        "metrics": m,
        "checks": checks,
        "warnings": msgs,
        "wall": wall,
        "figures": pngs,
    }


def _print_summary(rows: list[dict[str, Any]], total: float) -> None:
    head = ["scenario", "max dist X0", "pair spread", "min pair", "final speed", "wall [s]"]
    table = []
    for r in rows:
        m = r["metrics"]
        d0 = m.get("max_dist_to_X0")
        d0s = fmt(d0) if d0 is not None else fmt(m.get("max_dist_to_hull_X0")) + " (hull)"
        table.append(
            [
                r["name"],
                d0s,
                fmt(m["max_pair_dist"]),
                fmt(m["min_pair_dist"]),
                fmt(m["max_speed_final"], ".2g"),
                f"{r['wall']:.1f}",
            ]
        )
    widths = [max(len(h), *(len(row[i]) for row in table)) for i, h in enumerate(head)]
    line = "  ".join(
        h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(head, widths))
    )
    print()
    print(line)
    print("-" * len(line))
    for row in table:
        print(
            "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))
            )
        )
    print(f"total wall time {total:.1f} s")
    print("\nexpectations (docs/spec.md §5; PASS = the run shows what the paper expects):")
    for r in rows:
        for c in r["checks"]:
            status = "????" if c["ok"] is None else "PASS" if c["ok"] else "FAIL"
            want = _label(c["check"], c["expected"])
            print(f"  {status}  {r['name']:<20} {want:<19} {c['value']}")
    seen: dict[str, list[str]] = {}
    for r in rows:
        for w in r["warnings"]:
            seen.setdefault(w, []).append(r["name"])
    if seen:
        print("\ntheory-check warnings (expected for some paper scenarios):")
        for w, names in seen.items():
            print(f"  [{', '.join(names)}]")
            print(_wrap(w))


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``setagg reproduce NAME... | --all``."""
    from tqdm.auto import tqdm

    names = _resolve_names(args.names, args.all)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kw = dict(
        out_dir=str(out),
        t_final=args.t_final,
        dt=args.dt,
        control_dt=args.control_dt,
        figures=not args.no_figures,
    )
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    jobs = max(1, int(args.jobs))
    if jobs == 1 or len(names) == 1:
        bar = tqdm(names, desc="scenarios", unit="scenario", disable=args.quiet)
        for name in bar:
            bar.set_postfix_str(name)
            try:
                rows.append(_reproduce_one(name, progress=not args.quiet, **kw))
            except (ValueError, FloatingPointError) as exc:
                raise CliError(f"{name}: {exc}") from None
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        done: dict[str, dict[str, Any]] = {}
        with ProcessPoolExecutor(max_workers=min(jobs, len(names)), mp_context=ctx) as ex:
            futs = {ex.submit(_reproduce_one, n, progress=False, **kw): n for n in names}
            for f in tqdm(
                as_completed(futs), total=len(futs), desc="scenarios", disable=args.quiet
            ):
                try:
                    done[futs[f]] = f.result()
                except (ValueError, FloatingPointError) as exc:
                    raise CliError(f"{futs[f]}: {exc}") from None
        rows = [done[n] for n in names]
    total = time.perf_counter() - t0
    summary = [
        {k: r[k] for k in ("name", "dir", "checks", "warnings", "wall", "figures")}
        | {"metrics": {k: v for k, v in r["metrics"].items() if k != "q_final"}}
        for r in rows
    ]
    (out / "summary.json").write_text(
        json.dumps(json_clean({"total_wall_s": total, "scenarios": summary}), indent=2)
    )
    _print_summary(rows, total)
    print(f"\nwrote {out}/<scenario>/metrics.json and figures, {out}/summary.json")
    failed = any(c["ok"] is False for r in rows for c in r["checks"])
    return 1 if (failed and args.strict) else 0


# ------------------------------------------------------------------------------ list


def cmd_list(args: argparse.Namespace) -> int:
    """``setagg list``: registered scenarios with law, size, horizon and description."""
    from .scenarios.scenario import PAPER_SCENARIOS, list_scenarios, make_scenario

    names = list_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        sc = make_scenario(name)
        law = sc.law.name if sc.law is not None else "-"
        tag = "" if name in PAPER_SCENARIOS else "  [user]"
        print(
            f"{name:<{width}}  {law:<8}  n={sc.n:<3} {f'T={sc.t_final:g}s':<7} {sc.description}{tag}"
        )
    return 0


# ------------------------------------------------------------------------------ rollout


def cmd_rollout(args: argparse.Namespace) -> int:
    """``setagg rollout NAME --policy P [--video out.gif]``: run one episode in the env."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    from baselines import ExpertPolicy, RandomPolicy, ZeroPolicy

    from .envs.env import parallel_env
    from .model import metrics as mt

    _resolve_names([args.name], False)
    try:
        options = parse_options(args.option)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.video and Path(args.video).suffix.lower() not in (".gif", ".mp4"):
        raise CliError(f"--video must end in .gif or .mp4, got {args.video!r}")
    env = parallel_env(args.name, render_mode="rgb_array" if args.video else None, **options)
    if args.policy == "expert":
        policy: Any = ExpertPolicy(env)
    elif args.policy == "zero":
        policy = ZeroPolicy(env)
    else:
        policy = RandomPolicy(env, seed=args.seed)
    obs, _ = env.reset(seed=args.seed)
    policy.reset(args.seed)
    b = env.batch
    steps = b.max_cycles if args.steps is None else args.steps
    frames: list[np.ndarray] = []
    every = args.frame_every or max(1, steps // 400)
    if args.video:
        frames.append(env.render())
    ret = np.zeros(b.n)
    index = {a: i for i, a in enumerate(env.possible_agents)}
    min_pair = float(mt.min_pair_distance(b.q[0]))
    k = 0
    t0 = time.perf_counter()
    while env.agents and k < steps:
        obs, rew, term, trunc, _ = env.step(policy.act(obs))
        k += 1
        for a, r in rew.items():
            ret[index[a]] += r
        min_pair = min(min_pair, float(mt.min_pair_distance(b.q[0])))
        if args.video and (k % every == 0 or not env.agents or k == steps):
            frames.append(env.render())
    wall = time.perf_counter() - t0
    q, qd = b.q[0], b.qd[0]
    shift = b.shift[0]
    d0 = mt.dist_to_x0(q, b.x0, shift=shift)
    print(f"{args.name}: policy={args.policy} steps={k} t={float(b.t[0]):.3g}s ({wall:.1f} s wall)")
    print(f"  return: mean over agents {ret.mean():.4g}, team sum {ret.sum():.4g}")
    print(
        f"  final: max dist to X0 {d0.max():.4g}, pair spread {float(mt.max_pair_distance(q)):.4g}, "
        f"min pair dist (episode) {min_pair:.4g}, max speed {float(mt.speeds(qd).max()):.4g}"
    )
    if args.video:
        from .rendering.render import save_video

        Path(args.video).parent.mkdir(parents=True, exist_ok=True)
        save_video(frames, args.video, fps=args.fps)
        print(f"  video: {args.video} ({len(frames)} frames)")
    env.close()
    return 0


# ------------------------------------------------------------------------------ main


def build_parser() -> argparse.ArgumentParser:
    """The argparse tree of ``setagg``."""
    p = argparse.ArgumentParser(
        prog="setagg", description="Cooperative set aggregation of Lagrangian robots."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("reproduce", help="simulate scenarios, write metrics.json and figures")
    r.add_argument("names", nargs="*", metavar="NAME", help="scenario names or .yaml/.toml files")
    r.add_argument("--all", action="store_true", help="all of the paper's scenarios")
    r.add_argument("--out", default="reproduce", help="output directory (default: reproduce)")
    r.add_argument("--t-final", type=float, default=None, help="override the horizon [s]")
    r.add_argument("--dt", type=float, default=None, help="override the integration step [s]")
    r.add_argument("--control-dt", type=float, default=None, help="sample-and-hold period [s]")
    r.add_argument("--jobs", "-j", type=int, default=1, help="scenarios in parallel (processes)")
    r.add_argument("--no-figures", action="store_true", help="metrics only")
    r.add_argument("--strict", action="store_true", help="exit 1 if an expectation fails")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    r.set_defaults(func=cmd_reproduce)

    ls = sub.add_parser("list", help="list the scenarios")
    ls.set_defaults(func=cmd_list)

    ro = sub.add_parser("rollout", help="run a policy in the env and save a video")
    ro.add_argument("name", metavar="NAME", help="scenario name")
    ro.add_argument("--policy", choices=("expert", "zero", "random"), default="expert")
    ro.add_argument("--video", default=None, help="output .gif (or .mp4)")
    ro.add_argument("--steps", type=int, default=None, help="env steps (default: max_cycles)")
    ro.add_argument("--seed", type=int, default=0)
    ro.add_argument("--fps", type=int, default=20)
    ro.add_argument("--frame-every", type=int, default=None, help="record every k-th step")
    ro.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="env option (repeat)"
    )
    ro.set_defaults(func=cmd_rollout)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``setagg`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0)
    if getattr(args, "steps", None) is not None and args.steps < 1:
        print(f"setagg: error: --steps must be >= 1, got {args.steps}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except CliError as exc:
        print(f"setagg: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, FileNotFoundError, ImportError) as exc:
        if os.environ.get("SETAGG_DEBUG"):
            raise
        print(f"setagg: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `setagg list | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("setagg: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
