"""QGroundControl ``.plan`` missions: one file per drone.

A ``.plan`` file (QGC's JSON plan format: ``fileType "Plan"``, ``version 1``) holds a
``mission`` (``version 2``) of ``SimpleItem`` MAVLink mission items, a ``geoFence`` and
``rallyPoints``.  Each drone's mission is

1. ``MAV_CMD_NAV_TAKEOFF`` (22) at its start, to the flight altitude;
2. ``MAV_CMD_NAV_WAYPOINT`` (16) items at the trajectory's positions at ``t = interval,
   2 interval, ...`` and at the arrival time ``T`` (a sample closer than ``interval / 2`` to
   ``T`` is dropped), preceded by ``MAV_CMD_DO_CHANGE_SPEED`` (178, ground speed) whenever the
   speed that keeps the schedule on the next leg (leg length / leg time) differs by more than
   ``speed_threshold`` from the one last set (the first leg always sets one);
3. at the arrival point, ``MAV_CMD_NAV_LAND`` (21) or ``MAV_CMD_NAV_LOITER_UNLIM`` (17).

Positions are converted from the local ENU frame with
``pymap3d.enu2geodetic(x, y, altitude, lat0, lon0, alt0)`` from the scenario's ``origin``.
Navigation items use frame 3 (``MAV_FRAME_GLOBAL_RELATIVE_ALT``, QGC altitude mode 1: relative
to home) with ``Altitude`` = the flight altitude; the speed items use frame 2
(``MAV_FRAME_MISSION``) and carry no altitude, as QGC writes them.  Unset yaw is ``null``
(NaN), as QGC writes it.  The geofence holds the world bounds as an inclusion polygon and each
keep-out zone as an exclusion circle.

A waypoint mission is not time-parametrised: the autopilot's own acceleration and cornering
decide the timing, so the common arrival is only as good as the speed items make it; the
plan's time ``t = 0`` is the moment the mission's first waypoint leg starts, after takeoff.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarmsync.export._common import (
    enu_to_geodetic,
    file_stems,
    output_dir,
    require_origin,
    sample_times,
    write_text,
)
from swarmsync.plan import DronePlan, Plan
from swarmsync.scenario import Origin, Scenario

__all__ = [
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_LOITER_UNLIM",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "qgc_mission",
    "qgc_waypoint_times",
    "write_qgc",
]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178

_FRAME_MISSION = 2  # MAV_FRAME_MISSION: items without a position
_FRAME_RELATIVE_ALT = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
_ALT_MODE_RELATIVE = 1  # QGC's AltitudeModeRelative
_SPEED_TYPE_GROUND = 1
_FIRMWARE = {"px4": 12, "ardupilot": 3, "generic": 0}  # MAV_AUTOPILOT
_MAV_TYPE_QUADROTOR = 2

Firmware = Literal["px4", "ardupilot", "generic"]
Arrival = Literal["land", "loiter"]


def qgc_waypoint_times(arrival_time: float, interval: float) -> np.ndarray:
    """Times [s] of the waypoints: ``interval, 2 interval, ...`` and ``arrival_time``.

    A regular time closer than ``interval / 2`` to ``arrival_time`` is dropped; ``t = 0`` is
    the takeoff item, not a waypoint.
    """
    if arrival_time <= 0.5 * interval:
        return np.array([float(arrival_time)])
    return sample_times(arrival_time, interval, min_gap=0.5 * interval)[1:]


def _nav_item(command: int, lat: float, lon: float, alt: float, params4: list[float | None],
              ) -> dict[str, Any]:
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": alt,
        "AltitudeMode": _ALT_MODE_RELATIVE,
        "autoContinue": True,
        "command": command,
        "doJumpId": 0,  # numbered once the list is complete
        "frame": _FRAME_RELATIVE_ALT,
        "params": [*params4, lat, lon, alt],
        "type": "SimpleItem",
    }


def _speed_item(speed: float) -> dict[str, Any]:
    return {
        "autoContinue": True,
        "command": MAV_CMD_DO_CHANGE_SPEED,
        "doJumpId": 0,
        "frame": _FRAME_MISSION,
        # speed type, speed [m/s], throttle (-1: no change), reserved, and three unused
        "params": [_SPEED_TYPE_GROUND, speed, -1, 0, 0, 0, 0],
        "type": "SimpleItem",
    }


def _geofence(scenario: Scenario, origin: Origin, altitude: float) -> dict[str, Any]:
    xmin, ymin, xmax, ymax = scenario.bounds
    # QGC's fence polygons wind clockwise: west side north-bound, then east side south-bound.
    corners = np.array([[xmin, ymin], [xmin, ymax], [xmax, ymax], [xmax, ymin]])
    lat, lon, _ = enu_to_geodetic(origin, corners[:, 0], corners[:, 1], altitude,
                                  feature="the QGroundControl export")
    circles = []
    if len(scenario.zones):
        c = scenario.zone_centers
        zlat, zlon, _ = enu_to_geodetic(origin, c[:, 0], c[:, 1], altitude,
                                        feature="the QGroundControl export")
        circles = [
            {"circle": {"center": [float(a), float(o)], "radius": float(r)},
             "inclusion": False, "version": 1}
            for a, o, r in zip(zlat, zlon, scenario.zone_radii, strict=True)
        ]
    return {
        "circles": circles,
        "polygons": [{"inclusion": True,
                      "polygon": [[float(a), float(o)] for a, o in zip(lat, lon, strict=True)],
                      "version": 1}],
        "version": 2,
    }


def qgc_mission(
    drone: DronePlan,
    scenario: Scenario,
    *,
    interval: float = 2.0,
    speed_threshold: float = 0.5,
    min_speed: float = 0.5,
    arrival: Arrival = "land",
    firmware: Firmware = "px4",
) -> dict[str, Any]:
    """The ``.plan`` document (plain JSON data) of one drone.  See the module docstring.

    Parameters
    ----------
    drone:
        The drone's part of the plan.
    scenario:
        Supplies ``origin`` (required), ``altitude`` [m] and the geofence (bounds, zones).
    interval:
        Time [s] between waypoints along the trajectory.
    speed_threshold:
        Change [m/s] of the scheduled leg speed that earns a ``DO_CHANGE_SPEED`` item.
    min_speed:
        Lower bound [m/s] on commanded speeds (the first and last legs start or end at rest).
    arrival:
        ``"land"`` (``NAV_LAND``) or ``"loiter"`` (``NAV_LOITER_UNLIM`` at the altitude).
    firmware:
        ``"px4"``, ``"ardupilot"`` or ``"generic"`` (the ``MAV_AUTOPILOT`` value).

    Raises
    ------
    ScenarioError
        Naming the field ``origin`` if the scenario has none.
    OptionalDependencyError
        If pymap3d is not installed.
    """
    scenario, origin = require_origin(scenario, "the QGroundControl export")
    if arrival not in ("land", "loiter"):
        raise ValueError(f"arrival must be 'land' or 'loiter', got {arrival!r}")
    if firmware not in _FIRMWARE:
        raise ValueError(f"firmware must be one of {sorted(_FIRMWARE)}, got {firmware!r}")
    if not (math.isfinite(speed_threshold) and speed_threshold >= 0.0):
        raise ValueError(f"speed_threshold must be a finite number >= 0, got {speed_threshold}")
    if not (math.isfinite(min_speed) and min_speed > 0.0):
        raise ValueError(f"min_speed must be a positive finite speed [m/s], got {min_speed}")
    alt = float(scenario.altitude)
    traj = drone.trajectory
    t_wp = qgc_waypoint_times(float(traj.breaks[-1]), interval)
    times = np.concatenate([[float(traj.breaks[0])], t_wp])
    pos = traj.evaluate(times)  # (W + 1, 2): the start, then every waypoint
    lat, lon, _ = enu_to_geodetic(origin, pos[:, 0], pos[:, 1], alt,
                                  feature="the QGroundControl export")
    legs = np.hypot(*np.diff(pos, axis=0).T)
    speeds = np.maximum(legs / np.diff(times), min_speed)  # keeps each leg on schedule
    mean_speed = max(float(legs.sum() / (times[-1] - times[0])), min_speed)

    items: list[dict[str, Any]] = [
        _nav_item(MAV_CMD_NAV_TAKEOFF, float(lat[0]), float(lon[0]), alt, [0, 0, 0, None])
    ]
    current: float | None = None
    for k in range(1, len(times)):
        v = float(speeds[k - 1])
        if current is None or abs(v - current) > speed_threshold:
            items.append(_speed_item(v))
            current = v
        items.append(_nav_item(MAV_CMD_NAV_WAYPOINT, float(lat[k]), float(lon[k]), alt,
                               [0, 0, 0, None]))
    if arrival == "land":
        items.append(_nav_item(MAV_CMD_NAV_LAND, float(lat[-1]), float(lon[-1]), 0.0,
                               [0, 0, 0, None]))
    else:
        items.append(_nav_item(MAV_CMD_NAV_LOITER_UNLIM, float(lat[-1]), float(lon[-1]), alt,
                               [0, 0, 0, None]))
    for k, item in enumerate(items, start=1):
        item["doJumpId"] = k

    return {
        "fileType": "Plan",
        "geoFence": _geofence(scenario, origin, alt),
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": mean_speed,
            "firmwareType": _FIRMWARE[firmware],
            "globalPlanAltitudeMode": _ALT_MODE_RELATIVE,
            "hoverSpeed": mean_speed,
            "items": items,
            # home is the drone's start on the ground, at the origin's altitude (flat world)
            "plannedHomePosition": [float(lat[0]), float(lon[0]), float(origin.alt)],
            "vehicleType": _MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc(
    plan: Plan,
    out: str | Path,
    scenario: Scenario | None = None,
    *,
    interval: float = 2.0,
    speed_threshold: float = 0.5,
    min_speed: float = 0.5,
    arrival: Arrival = "land",
    firmware: Firmware = "px4",
) -> list[Path]:
    """Write one QGroundControl mission per drone: ``OUT/<drone id>.plan``.

    Parameters
    ----------
    plan:
        The plan.
    out:
        Folder to write into (created if missing).
    scenario:
        Required: its ``origin`` anchors the geodetic conversion, its ``altitude`` [m] is the
        flight altitude, its bounds and zones make the geofence.
    interval, speed_threshold, min_speed, arrival, firmware:
        See :func:`qgc_mission`.

    Returns
    -------
    list of Path
        The files written, in plan order.

    Raises
    ------
    ScenarioError
        Naming the field ``origin`` if the scenario is missing or has no origin.
    OptionalDependencyError
        If pymap3d is not installed.
    """
    scenario, _ = require_origin(scenario, "the QGroundControl export")
    folder = output_dir(out)
    docs = [qgc_mission(d, scenario, interval=interval, speed_threshold=speed_threshold,
                        min_speed=min_speed, arrival=arrival, firmware=firmware)
            for d in plan.drones]
    return [
        write_text(folder / f"{stem}.plan", json.dumps(doc, indent=4, allow_nan=False) + "\n")
        for stem, doc in zip(file_stems([d.id for d in plan.drones]), docs, strict=True)
    ]
