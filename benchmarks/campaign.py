"""Feasibility campaign: plan N random scenarios (5-16 drones, 3-6 goals, 10-40 zones) over the
four generator families and report the success rate, recoveries, times and every failure.

Run: ``.venv/bin/python benchmarks/campaign.py [N] [RNG_SEED]`` (the figures in BENCHMARKS.md
used ``120 7``).
"""

from __future__ import annotations

import collections
import sys
import time

import numpy as np

import swarmsync as ss
from swarmsync.errors import SwarmsyncError
from swarmsync.generate import FAMILIES, generate_scenario


def main(n: int, rng_seed: int) -> None:
    rng = np.random.default_rng(rng_seed)
    outcome: collections.Counter[str] = collections.Counter()
    failures, times = [], []
    for s in range(n):
        family = FAMILIES[s % len(FAMILIES)]
        nd, ng, nz = int(rng.integers(5, 17)), int(rng.integers(3, 7)), int(rng.integers(10, 41))
        sc = generate_scenario(family, drones=nd, goals=ng, zones=nz, seed=s)
        t0 = time.perf_counter()
        try:
            plan = ss.plan(sc)
            outcome["verified"] += 1
            if plan.stats["recovery"]:
                outcome["after recovery"] += 1
        except SwarmsyncError as e:
            outcome[f"{type(e).__name__}:{getattr(e, 'stage', '')}"] += 1
            failures.append(f"{family} seed {s} ({nd} drones, {ng} goals, {nz} zones): {e}")
        times.append(time.perf_counter() - t0)
        print(f"{family} {s} {nd} {ng} {nz} {times[-1]:.2f} s", flush=True)
    print(dict(outcome))
    print(f"median {np.median(times):.2f} s, max {np.max(times):.1f} s")
    for f in failures:
        print("failed:", f)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 120,
         int(sys.argv[2]) if len(sys.argv) > 2 else 7)
