"""Random worlds: what the generator's families never make, to find what the planner refuses.

Run: ``.venv/bin/python benchmarks/random_worlds.py [N] [RNG_SEED] [--pads] [--drones LO-HI]
[--goals LO-HI]`` (BENCHMARKS.md used ``600 104`` and ``150 7 --pads``).  Each scenario has a
world of 60-900 m (a third of them long and thin), 0-24 zones of which about a third overlap
an earlier one, 1-12 drones of mixed radii (0.2-6 m) and 1-5 goals of arrival radii 0.5-40 m
(``--drones`` and ``--goals`` set other counts, LO to HI), starts and goals at least 7 m
outside every zone; half have their own limits, and some a forced arrival time.  Prints
every scenario that plans but fails verification, raises anything but the planner's named
errors, or fails for a reason other than the assignment's capacity, a missing approach
direction or the limits, then the counts by outcome.

With ``--pads``, launch pads instead: 2-12 drones of one radius (0.5, 1 or 3 m) on a grid
of 1-4 columns, spaced ``2 r`` plus 1 mm, 1 cm, 5 cm, 20 cm or 1 m, turned to a random
bearing; 1-4 goals and 0-7 zones in a 500 m square.
"""

from __future__ import annotations

import collections
import sys

import numpy as np

import swarmsync as ss
from swarmsync.errors import InfeasiblePlanError, NoPathError, ScenarioError
from swarmsync.generate import launch_grid

#: Outcomes that random worlds often and rightly end in: too many drones for a goal's
#: arrival slots, goals with no approach direction (arrival radii large for the world),
#: limits that the arrival time cannot meet.
EXPECTED = ("capacity", "limits", "arrival_time", "no approach direction")


def world(rng: np.random.Generator, drones: tuple[int, int] = (1, 12),
          goals: tuple[int, int] = (1, 5)) -> dict[str, object]:
    """One random scenario (a document for ``parse_scenario``) of ``drones[0]`` to
    ``drones[1]`` drones and ``goals[0]`` to ``goals[1]`` goals."""
    w = float(rng.uniform(60, 900))
    h = float(w * rng.choice([1.0, rng.uniform(0.15, 1.0)]))
    x0, y0 = float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500))
    centers: list[np.ndarray] = []
    radii: list[float] = []
    for _ in range(int(rng.integers(0, 25))):
        if centers and rng.random() < 0.3:  # overlapping an earlier zone
            centers.append(centers[int(rng.integers(len(centers)))] + rng.normal(0, 10, 2))
        else:
            centers.append(np.array([rng.uniform(x0, x0 + w), rng.uniform(y0, y0 + h)]))
        radii.append(float(rng.uniform(2, max(3, min(w, h) / 5))))

    def spot() -> list[float]:
        for _ in range(50):
            p = np.array([rng.uniform(x0, x0 + w), rng.uniform(y0, y0 + h)])
            if all(np.linalg.norm(p - c) > r + 7 for c, r in zip(centers, radii, strict=True)):
                break
        return p.tolist()

    doc: dict[str, object] = {
        "bounds": [x0, y0, x0 + w, y0 + h],
        "zones": [{"center": c.tolist(), "radius": r} for c, r in zip(centers, radii, strict=True)],
        "drones": [{"id": f"D{i}", "start": spot(),
                    "radius": float(rng.choice([0.3, 1.0, 3.0, rng.uniform(0.2, 6)]))}
                   for i in range(int(rng.integers(drones[0], drones[1] + 1)))],
        "goals": [{"id": f"G{i}", "position": spot(),
                   "arrival_radius": float(rng.choice([10.0, rng.uniform(0.5, 40)]))}
                  for i in range(int(rng.integers(goals[0], goals[1] + 1)))],
    }
    if rng.random() < 0.5:
        v_max = float(rng.uniform(2, 30))
        doc["limits"] = {"cruise_speed": float(v_max * rng.uniform(0.2, 0.95)),
                         "max_speed": v_max, "max_acceleration": float(rng.uniform(0.5, 10))}
    if rng.random() < 0.15:
        doc["arrival_time"] = float(rng.uniform(5, 400))
    return doc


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


def main(n: int, rng_seed: int, pads: bool = False, drones: tuple[int, int] = (1, 12),
         goals: tuple[int, int] = (1, 5)) -> None:
    rng = np.random.default_rng(rng_seed)
    outcome: collections.Counter[str] = collections.Counter()
    for s in range(n):
        doc = pad(rng) if pads else world(rng, drones, goals)
        try:
            sc = ss.parse_scenario(doc, source=f"world {s}")
        except ScenarioError:
            outcome["invalid (drones that overlap, or a start inside a zone)"] += 1
            continue
        try:
            plan = ss.plan(sc)
        except (InfeasiblePlanError, NoPathError) as e:
            kind = f"{type(e).__name__}: {getattr(e, 'constraint', None) or ''}"
            if isinstance(e, NoPathError):
                kind += ("no approach direction" if "no approach direction" in str(e)
                         else "walled in" if "walled in" in str(e) else "enclosed")
            outcome[kind] += 1
            if not any(word in kind for word in EXPECTED):
                print(f"{s}: {e}", flush=True)
            continue
        except Exception as e:  # what the planner must never raise
            outcome["CRASH"] += 1
            print(f"{s}: CRASH {type(e).__name__}: {e}", flush=True)
            continue
        if ss.verify_plan(sc, plan).ok:
            outcome["verified"] += 1
        else:
            outcome["UNVERIFIED"] += 1
            print(f"{s}: the plan fails verification", flush=True)
    print(dict(sorted(outcome.items())))


if __name__ == "__main__":
    argv = sys.argv[1:]
    ranges = {"--drones": (1, 12), "--goals": (1, 5)}
    for flag in ranges:
        if flag in argv:
            at = argv.index(flag)
            lo, hi = argv[at + 1].split("-")
            ranges[flag] = (int(lo), int(hi))
            del argv[at : at + 2]
    args = [a for a in argv if a != "--pads"]
    main(int(args[0]) if args else 600, int(args[1]) if len(args) > 1 else 104,
         pads="--pads" in argv, drones=ranges["--drones"], goals=ranges["--goals"])
