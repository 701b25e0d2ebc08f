"""Closed-loop tracking of a generated fleet's plan in one process and in several.

Run: ``.venv/bin/python benchmarks/bench_tracking.py DRONES GOALS ZONES [SEED] [WORKERS...]``
(default seed 0, workers 1 and 2).  Plans ``generate_scenario("open", ...)``, then times
``simulate(scenario, plan, workers=W)`` for each ``W``, in turn, and checks that every run
flew the flights of the first bit for bit (solve times aside).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import swarmsync as ss
from swarmsync.generate import generate_scenario

_FLOWN = ("positions", "velocities", "accelerations", "inputs", "iterations",
          "disturbance_estimates")


def main() -> None:
    n, g, z = (int(a) for a in sys.argv[1:4])
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    counts = [int(a) for a in sys.argv[5:]] or [1, 2]
    sc = generate_scenario("open", drones=n, goals=g, zones=z, seed=seed)
    plan = ss.plan(sc)
    first = None
    for workers in counts:
        t0 = time.perf_counter()
        track = ss.simulate(sc, plan, workers=workers)
        seconds = time.perf_counter() - t0
        if first is None:
            first = track
        same = all(np.array_equal(getattr(first, f), getattr(track, f)) for f in _FLOWN)
        print(f"open-{n} seed {seed}: {len(track.times)} steps, {workers} process(es) "
              f"{seconds:.2f} s; the same flights as with {counts[0]}: {same}")


if __name__ == "__main__":
    main()
