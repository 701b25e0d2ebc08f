"""Launch pads: drones on grids packed to their radii, to a few goals beyond some zones.

Run: ``.venv/bin/python benchmarks/launch_pads.py [N] [RNG_SEED]`` (BENCHMARKS.md used
``150 7``).  Each scenario has 2-12 drones of one radius (0.5, 1 or 3 m) on a grid of 1-4
columns, spaced ``2 r`` plus 1 mm, 1 cm, 5 cm, 20 cm or 1 m, turned to a random bearing;
1-4 goals and 0-7 zones in a 500 m square.  Prints every failure that is not the
assignment's capacity (more drones than a goal's arrival slots hold), then the counts.
"""

from __future__ import annotations

import collections
import sys

import numpy as np

import swarmsync as ss
from swarmsync.errors import InfeasiblePlanError, NoPathError, ScenarioError
from swarmsync.generate import launch_grid


def pad(rng: np.random.Generator) -> dict[str, object]:
    """One random launch-pad scenario (a document for ``parse_scenario``)."""
    radius = float(rng.choice([0.5, 1.0, 3.0]))
    spacing = 2.0 * radius + float(rng.choice([0.001, 0.01, 0.05, 0.2, 1.0]))
    n_drones, columns = int(rng.integers(2, 13)), int(rng.integers(1, 5))
    bearing = float(rng.uniform(0.0, np.pi))
    starts = launch_grid(n_drones, columns, spacing, bearing, (80.0, 80.0))
    goals = rng.uniform(200.0, 480.0, (int(rng.integers(1, 5)), 2))
    zones = [{"center": rng.uniform(120.0, 450.0, 2).tolist(), "radius": float(rng.uniform(5, 30))}
             for _ in range(int(rng.integers(0, 8)))]
    return {
        "bounds": [0, 0, 500, 500],
        "zones": zones,
        "drones": [{"id": f"D{k}", "start": p.tolist(), "radius": radius}
                   for k, p in enumerate(starts)],
        "goals": [{"id": f"G{k}", "position": g.tolist(),
                   "arrival_radius": float(rng.choice([10.0, 20.0, 40.0]))}
                  for k, g in enumerate(goals)],
        "name": f"pad r={radius} spacing={spacing:.3f} bearing={np.degrees(bearing):.1f}",
    }


def main(n: int, rng_seed: int) -> None:
    rng = np.random.default_rng(rng_seed)
    outcome: collections.Counter[str] = collections.Counter()
    for s in range(n):
        doc = pad(rng)
        try:
            sc = ss.parse_scenario(doc, source=f"pad {s}")
        except ScenarioError:
            outcome["invalid (a start inside a zone)"] += 1
            continue
        try:
            ss.plan(sc)
            outcome["verified"] += 1
        except (InfeasiblePlanError, NoPathError) as e:
            kind = f"{type(e).__name__}: {getattr(e, 'constraint', None) or ''}"
            outcome[kind] += 1
            if getattr(e, "constraint", None) != "capacity":
                print(f"{s} ({doc['name']}, {len(doc['drones'])} drones): {e}", flush=True)  # type: ignore[arg-type]
    print(dict(outcome))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 150,
         int(sys.argv[2]) if len(sys.argv) > 2 else 7)
