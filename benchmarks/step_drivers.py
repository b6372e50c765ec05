"""Why ``sim.Core`` keeps two step-size drivers: ``_advance_one`` (one env, bookkeeping in
Python scalars) against ``_advance_batch`` (E envs as arrays) on the same single env.

    python benchmarks/step_drivers.py [--periods 200] [--scenario collision-complete]

Both give bitwise the same path (``tests/test_step_control.py::test_batch_steps_each_env_as_alone``
pins them together); this measures what the scalar driver saves per control period.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import setagg_env as sa


def run(core, law, driver: str, q, qd, periods: int, h: float) -> tuple[float, np.ndarray]:
    barrier = (law.R, law.r)
    adv = core._advance_one if driver == "one" else core._advance_batch
    A = core.adjacency(0.0)
    t0 = time.perf_counter()
    for k in range(periods):
        q, qd, _ = adv(law, k * h, h, q, qd, A, barrier, 1e-7, 40)
    return time.perf_counter() - t0, q


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=200)
    ap.add_argument("--scenario", default="collision-complete")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc = sa.make_scenario(args.scenario)
    core, law = sc.core(), sc.law
    q, qd = sc.q0[None].copy(), sc.qd0[None].copy()
    run(core, law, "one", q, qd, 5, 0.01)  # warm-up (numba compile or cache load)
    run(core, law, "batch", q, qd, 5, 0.01)
    times: dict[str, list[float]] = {"one": [], "batch": []}
    for _ in range(args.repeats):  # interleaved: machine drift hits both alike
        for d in ("one", "batch"):
            dt, qf = run(core, law, d, q, qd, args.periods, 0.01)
            times[d].append(dt)
    one, batch = (float(np.median(times[d])) for d in ("one", "batch"))
    per = 1e3 / args.periods
    print(
        f"{args.scenario}, n={sc.n}, one env, {args.periods} periods of 0.01 s, median of {args.repeats}:"
    )
    print(f"  _advance_one   {one * per:.3f} ms/period")
    print(f"  _advance_batch {batch * per:.3f} ms/period  ({batch / one:.2f}x the scalar driver)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
