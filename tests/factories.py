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
