"""Two checkouts timed interleaved: ``benchmarks/throughput.py`` rows of a base tree (e.g. a git
worktree of an earlier commit) and of this tree, alternating run by run, medians compared.

    git worktree add /tmp/setagg-base <commit>
    python benchmarks/interleave.py --base /tmp/setagg-base --runs 5 --only core-fixed vec_env parallel_env

Each run calls each tree's own ``throughput.py --quick --json -`` (its subprocesses import that
tree's code), so the machine's drift hits both trees alike; timings on a shared machine still
swing 20–30 % run to run: read the ratio of medians, not one run; the CPU-time rate
(``cpu_agent_steps_per_s``) is the steadier one on a loaded machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HEAD = Path(__file__).resolve().parents[1]


def run_tree(tree: Path, only: list[str], seconds: float) -> list[dict[str, Any]]:
    cmd = [sys.executable, str(tree / "benchmarks" / "throughput.py"), "--quick", "--json", "-"]
    cmd += ["--seconds", str(seconds), "--only", *only]
    out = subprocess.run(cmd, cwd=tree, check=True, capture_output=True, text=True).stdout
    start = out.index("[")  # the table comes first, then the JSON records
    return json.loads(out[start:])


def key(r: dict[str, Any]) -> tuple:
    return (r["name"], r.get("num_envs"), r.get("threads"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the base checkout (a git worktree)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--only", nargs="+", default=["core-fixed", "vec_env", "parallel_env"])
    ap.add_argument("--json", metavar="PATH", help="write every record as JSON")
    args = ap.parse_args(argv)
    trees = {"base": Path(args.base).resolve(), "head": HEAD}
    rates: dict[str, dict[tuple, list[float]]] = {"base": {}, "head": {}}
    cpu: dict[str, dict[tuple, list[float]]] = {"base": {}, "head": {}}
    records = []
    t0 = time.time()
    for i in range(args.runs):
        for label, tree in trees.items() if i % 2 == 0 else reversed(trees.items()):
            for r in run_tree(tree, args.only, args.seconds):
                if "error" in r:
                    print(f"{label}: {r['name']} error {r['error']}", file=sys.stderr)
                    continue
                rates[label].setdefault(key(r), []).append(r["agent_steps_per_s"])
                cpu[label].setdefault(key(r), []).append(r.get("cpu_agent_steps_per_s", np.nan))
                records.append({"tree": label, "run": i, **r})
        print(f"run {i + 1}/{args.runs} done ({time.time() - t0:.0f} s)", file=sys.stderr)
    print(
        f"{'row (name, E, threads)':<34}{'base median':>14}{'head median':>14}{'head/base':>11}"
        f"{'cpu-time head/base':>20}"
    )
    for k in sorted(rates["head"], key=str):
        b, h = rates["base"].get(k), rates["head"][k]
        if not b:
            continue
        mb, mh = statistics.median(b), statistics.median(h)
        cb, ch = statistics.median(cpu["base"][k]), statistics.median(cpu["head"][k])
        print(f"{str(k):<34}{mb:>14.4g}{mh:>14.4g}{mh / mb:>11.3f}{ch / cb:>20.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
