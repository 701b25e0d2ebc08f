"""Which RSFC normal choice makes crossings feasible?  (The measurement behind the docstring of
``swarmsync.relative_corridors``.)

For each strategy, plans crossing-prone generated scenarios (families swap and ring, plus
dense) with the recovery ladder switched off, and counts how often the first joint program is
feasible and the plan verified.  Run: ``.venv/bin/python benchmarks/rsfc_strategies.py [N]``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

import swarmsync as ss
from swarmsync.errors import SwarmsyncError
from swarmsync.generate import generate_scenario
from swarmsync.pipeline import PlannerOptions

STRATEGIES = ("relative-position", "max-margin", "stepped")


def main(n: int = 30) -> None:
    base = PlannerOptions(recovery_rungs=1)
    cases = []
    for seed in range(n):
        rng = np.random.default_rng(9000 + seed)
        family = ("swap", "ring", "dense")[seed % 3]
        cases.append(generate_scenario(family, drones=int(rng.integers(6, 17)),
                                       goals=int(rng.integers(3, 7)),
                                       zones=int(rng.integers(10, 35)), seed=9000 + seed))
    print(f"{'strategy':<20} {'verified':>9} {'of':>4} {'median s':>9}")
    for strategy in STRATEGIES:
        opt = replace(base, rsfc=replace(base.rsfc, strategy=strategy))
        ok, times = 0, []
        for sc in cases:
            t0 = time.perf_counter()
            try:
                ss.plan(sc, opt)
                ok += 1
            except SwarmsyncError:
                pass
            times.append(time.perf_counter() - t0)
        print(f"{strategy:<20} {ok:>9} {len(cases):>4} {np.median(times):>9.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)
