"""Named scenario factories (qpsolvers-style) for the tests."""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from typing import Any

import numpy as np

import swarmsync as ss


def open_field(drones: Sequence[tuple[float, float]], goals: Sequence[tuple[float, float]],
               zones: Sequence[tuple[float, float, float]] = (),
               bounds: tuple[float, float, float, float] = (0, 0, 400, 400),
               **extra: Any) -> ss.Scenario:
    """A scenario from plain tuples: drones D1.., goals G1.., zones (x, y, r)."""
    doc: dict[str, Any] = {
        "name": "test",
        "bounds": list(bounds),
        "zones": [{"center": [x, y], "radius": r} for x, y, r in zones],
        "drones": [{"id": f"D{i + 1}", "start": list(p)} for i, p in enumerate(drones)],
        "goals": [{"id": f"G{i + 1}", "position": list(p)} for i, p in enumerate(goals)],
    }
    doc.update(extra)
    return ss.parse_scenario(doc)


def slalom(gap: float = 30.0, cruise_speed: float = 20.0, max_acceleration: float = 3.0,
           **extra: Any) -> ss.Scenario:
    """One 1 m drone from (30, 30) to a goal at (370, 30), through three walls of 6 m zones
    across a 400 x 200 m world, at x = 100, 200 and 300, with a ``gap`` [m] at their top,
    bottom and top ends: three hairpin turns.  ``max_speed`` is 1.1 times ``cruise_speed``
    [m/s]."""
    def wall(x: float, y0: float, y1: float, r: float = 6.0) -> list[dict[str, Any]]:
        n = int((y1 - y0) / r) + 1
        return [{"center": [x, y0 + (y1 - y0) * k / (n - 1)], "radius": r} for k in range(n)]

    doc: dict[str, Any] = {
        "name": "slalom",
        "bounds": [0, 0, 400, 200],
        "zones": wall(100, 0, 200 - gap) + wall(200, gap, 200) + wall(300, 0, 200 - gap),
        "drones": [{"id": "D0", "start": [30, 30], "radius": 1.0}],
        "goals": [{"id": "G0", "position": [370, 30], "arrival_radius": 5.0}],
        "limits": {"cruise_speed": cruise_speed, "max_speed": 1.1 * cruise_speed,
                   "max_acceleration": max_acceleration},
    }
    doc.update(extra)
    return ss.parse_scenario(doc)


def lane_queue() -> list[np.ndarray]:
    """Paths of five drones from one start area through the same 500 m lane
    (200, 0) -> (700, 0)."""
    lane = [[200.0, 0.0], [700.0, 0.0]]
    starts = [[45.0, -106.8], [-7.7, 98.3], [-47.2, 76.1], [28.8, -59.0], [-9.7, -89.0]]
    goals = [[989.7, -56.5], [881.8, 14.9], [907.6, -51.1], [890.7, -109.8], [852.5, 75.1]]
    return [np.array([s, *lane, g]) for s, g in zip(starts, goals, strict=True)]


def as_solves(solve: Callable[..., Any]) -> Callable[..., Any]:
    """A stand-in for ``trajectory_qp_solves`` made from one for ``solve_trajectory_qp``
    (``solve(qp, options) -> ConeSolution``): a step generator that answers at once,
    handing no Clarabel solve over."""

    def steps(qp: Any, options: Any) -> Generator[Any, None, Any]:
        return solve(qp, options)
        yield  # (a generator that never yields)

    return steps
