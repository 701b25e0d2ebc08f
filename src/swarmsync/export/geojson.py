"""GeoJSON (RFC 7946) of a plan: trajectories, keep-out zones and goals on the map.

One ``FeatureCollection`` in WGS 84 (RFC 7946 has no ``crs`` member: longitude, latitude in
decimal degrees, optional height in metres above the ellipsoid), written to
``OUT/plan.geojson``:

- per drone, a ``LineString`` of its trajectory sampled every ``interval`` seconds and at the
  arrival time, positions ``[lon, lat, height]`` at the flight altitude; properties ``kind``
  ``"trajectory"``, ``id``, ``goal``, ``arrival_time`` [s], ``radius`` [m];
- per keep-out zone, a ``Polygon``: a regular ``vertices``-gon *circumscribing* the circle (the
  polygon contains the whole zone), one closed counter-clockwise exterior ring of
  ``[lon, lat]``; properties ``kind`` ``"keep-out zone"``, ``id`` (``Z1``...), ``radius`` [m];
- per goal, a ``Point`` ``[lon, lat]``; properties ``kind`` ``"goal"``, ``id``,
  ``arrival_radius`` [m].

Local ENU positions are converted with ``pymap3d.enu2geodetic`` from the scenario's
``origin``.  Coordinates are rounded to 1e-9 degree (0.1 mm) and heights to 1 mm.  A world
that straddles the antimeridian is not cut into pieces as RFC 7946 asks.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from swarmsync.export._common import (
    enu_to_geodetic,
    output_dir,
    require_origin,
    sample_times,
    write_text,
)
from swarmsync.plan import Plan
from swarmsync.scenario import Origin, Scenario

__all__ = ["geojson_document", "write_geojson"]

_FEATURE = "the GeoJSON export"
_DEG_DIGITS = 9
_HEIGHT_DIGITS = 3


def _positions(lat: np.ndarray, lon: np.ndarray, h: np.ndarray | None = None,
               ) -> list[list[float]]:
    lons = np.round(lon, _DEG_DIGITS).tolist()
    lats = np.round(lat, _DEG_DIGITS).tolist()
    if h is None:
        return [[a, b] for a, b in zip(lons, lats, strict=True)]
    hs = np.round(h, _HEIGHT_DIGITS).tolist()
    return [[a, b, c] for a, b, c in zip(lons, lats, hs, strict=True)]


def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _zone_ring(origin: Origin, center: np.ndarray, radius: float, vertices: int,
               ) -> list[list[float]]:
    # Counter-clockwise in east-north, which stays counter-clockwise in lon-lat; the vertex
    # radius R / cos(pi / m) puts every edge tangent to the circle, outside it.
    theta = 2.0 * math.pi * np.arange(vertices) / vertices
    rv = radius / math.cos(math.pi / vertices)
    lat, lon, _ = enu_to_geodetic(origin, center[0] + rv * np.cos(theta),
                                  center[1] + rv * np.sin(theta), 0.0, feature=_FEATURE)
    ring = _positions(lat, lon)
    return [*ring, list(ring[0])]  # closed: the last position repeats the first exactly


def geojson_document(
    plan: Plan,
    scenario: Scenario | None,
    *,
    interval: float = 1.0,
    vertices: int = 64,
) -> dict[str, Any]:
    """The GeoJSON ``FeatureCollection`` (plain JSON data) of a plan; see the module docstring.

    Parameters
    ----------
    plan:
        The plan.
    scenario:
        Required: ``origin``, ``altitude`` [m], zones and goals.
    interval:
        Time [s] between trajectory samples.
    vertices:
        Vertices of each zone polygon (>= 8).

    Raises
    ------
    ScenarioError
        Naming the field ``origin`` if the scenario is missing or has no origin.
    OptionalDependencyError
        If pymap3d is not installed.
    """
    scenario, origin = require_origin(scenario, _FEATURE)
    if vertices < 8:
        raise ValueError(f"zone polygons need at least 8 vertices, got {vertices}")
    alt = float(scenario.altitude)
    features: list[dict[str, Any]] = []
    for d in plan.drones:
        t_end = float(d.trajectory.breaks[-1])
        # (an interval longer than the flight: its ends alone)
        gap = 1e-3 * min(interval, t_end)
        p = d.trajectory.evaluate(sample_times(t_end, interval, min_gap=gap))
        lat, lon, h = enu_to_geodetic(origin, p[:, 0], p[:, 1], alt, feature=_FEATURE)
        features.append(_feature(
            {"type": "LineString", "coordinates": _positions(lat, lon, h)},
            {"kind": "trajectory", "id": d.id, "goal": d.goal, "arrival_time": t_end,
             "radius": float(d.radius)},
        ))
    for k, (c, r) in enumerate(zip(scenario.zone_centers, scenario.zone_radii, strict=True)):
        features.append(_feature(
            {"type": "Polygon", "coordinates": [_zone_ring(origin, c, float(r), vertices)]},
            {"kind": "keep-out zone", "id": scenario.zone_id(k), "radius": float(r)},
        ))
    g = scenario.goal_positions
    glat, glon, _ = enu_to_geodetic(origin, g[:, 0], g[:, 1], 0.0, feature=_FEATURE)
    for goal, position in zip(scenario.goals, _positions(glat, glon), strict=True):
        features.append(_feature(
            {"type": "Point", "coordinates": position},
            {"kind": "goal", "id": goal.id, "arrival_radius": float(goal.arrival_radius)},
        ))
    return {"type": "FeatureCollection", "features": features}


def write_geojson(
    plan: Plan,
    out: str | Path,
    scenario: Scenario | None = None,
    *,
    interval: float = 1.0,
    vertices: int = 64,
) -> list[Path]:
    """Write ``OUT/plan.geojson`` (see :func:`geojson_document`).

    Returns
    -------
    list of Path
        The one file written.

    Raises
    ------
    ScenarioError
        Naming the field ``origin`` if the scenario is missing or has no origin.
    OptionalDependencyError
        If pymap3d is not installed.
    """
    doc = geojson_document(plan, scenario, interval=interval, vertices=vertices)
    folder = output_dir(out)
    return [write_text(folder / "plan.geojson", json.dumps(doc, allow_nan=False) + "\n")]
