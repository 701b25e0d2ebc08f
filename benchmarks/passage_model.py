"""How far the deconfliction's least-jerk passage model is from the flights the planner flies.

Run: ``.venv/bin/python benchmarks/passage_model.py DRONES GOALS ZONES [FAMILY] [SEED]``.
Plans one generated scenario and, at four points of every segment of every path, compares the
time the model of ``timing._smooth_passage_times`` gives on the plan's grid with the time the
plan's per-drone flights (``PlanResult.initial``, before any relative constraint) pass it
(``timing.flown_passage_times``, what ``deconflict_waypoints(flown=...)`` reschedules from).
Prints the quantiles of the difference, for every segment and for the middle ones alone (the
first leg starts at rest and the last one, the approach leg, ends with the arrival manoeuvre).
"""

from __future__ import annotations

import sys

import numpy as np

import swarmsync as ss
from swarmsync.generate import generate_scenario
from swarmsync.timing import _smooth_passage_times, flown_passage_times


def main(argv: list[str]) -> None:
    drones, goals, zones = (int(a) for a in argv[:3])
    family = argv[3] if len(argv) > 3 else "open"
    seed = int(argv[4]) if len(argv) > 4 else 0
    sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=seed)
    res = ss.plan_detailed(sc)
    grid, h = res.grid, res.grid.piece_duration
    every, middle = [], []
    for d, path in enumerate(res.paths):
        lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
        counts = np.bincount(grid.segment[d], minlength=len(lengths))
        seg = np.repeat(np.arange(len(lengths)), 4)
        frac = np.tile([0.125, 0.375, 0.625, 0.875], len(lengths))
        model = _smooth_passage_times(counts, lengths, seg, frac, h)
        flown = flown_passage_times(res.initial[d], path, grid.segment[d], seg, frac, h)
        gap = np.abs(flown - model)
        every.append(gap)
        middle.append(gap[(seg > 0) & (seg < len(lengths) - 1)])
    for name, part in (("every segment", every), ("middle segments", middle)):
        gap = np.concatenate(part)
        q = np.percentile(gap, [50, 90, 99]) if len(gap) else np.zeros(3)
        print(f"{family}-{drones} seed {seed}, {name} ({len(gap)} points): |flown - model| "
              f"median {q[0]:.2f} s, 90th percentile {q[1]:.2f} s, 99th {q[2]:.2f} s "
              f"(pieces of {h:.2f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
