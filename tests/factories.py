"""Named scenario factories (qpsolvers-style) for the tests."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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
