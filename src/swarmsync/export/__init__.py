"""Exports of a plan to the formats flight stacks and map tools read.

One module per format, each a pure function ``write_<format>(plan, out, scenario=None, ...)``
that writes into the folder ``out`` atomically and returns the paths written:

- :func:`write_crazyswarm` — ``<drone>.csv`` per drone, Crazyswarm / uav_trajectories
  polynomials, converted exactly from the Bezier pieces;
- :func:`write_qgc` — ``<drone>.plan`` per drone, QGroundControl waypoint missions (needs the
  scenario's ``origin`` and pymap3d);
- :func:`write_geojson` — ``plan.geojson``, RFC 7946 trajectories, zones and goals (needs the
  scenario's ``origin`` and pymap3d);
- :func:`write_csv` — ``samples.csv``, sampled position, velocity and acceleration.

:func:`export` dispatches by format name (the CLI's ``swarmsync export``).
"""

from __future__ import annotations

from pathlib import Path

from swarmsync.export._common import ExportError
from swarmsync.export.crazyswarm import write_crazyswarm
from swarmsync.export.csv import write_csv
from swarmsync.export.geojson import geojson_document, write_geojson
from swarmsync.export.qgc import qgc_mission, write_qgc
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario

__all__ = [
    "FORMATS",
    "GEODETIC_FORMATS",
    "ExportError",
    "export",
    "geojson_document",
    "qgc_mission",
    "write_crazyswarm",
    "write_csv",
    "write_geojson",
    "write_qgc",
]

FORMATS = ("crazyswarm", "csv", "geojson", "qgc")
GEODETIC_FORMATS = ("geojson", "qgc")  # the formats that need the scenario's origin


def export(
    plan: Plan,
    out: str | Path,
    fmt: str,
    *,
    scenario: Scenario | None = None,
    rate: float | None = None,
) -> list[Path]:
    """Write ``plan`` in format ``fmt`` (one of :data:`FORMATS`) into the folder ``out``.

    Parameters
    ----------
    plan:
        The plan.
    out:
        Output folder (created if missing).
    fmt:
        ``"crazyswarm"``, ``"csv"``, ``"geojson"`` or ``"qgc"``.
    scenario:
        Required for ``geojson`` and ``qgc`` (origin, altitude, zones); gives the altitude of
        ``crazyswarm``; unused by ``csv``.
    rate:
        Samples per second [Hz] where the format samples the trajectory: the rows of ``csv``
        (default 10), the line vertices of ``geojson`` (default 1), the waypoints of ``qgc``
        (default 0.5, one every 2 s).  ``crazyswarm`` is exact and ignores it.

    Returns
    -------
    list of Path
        The files written.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    if rate is not None and not rate > 0.0:
        raise ValueError(f"rate must be a positive number of samples per second, got {rate}")
    if fmt == "crazyswarm":
        return write_crazyswarm(plan, out, scenario)
    if fmt == "csv":
        return write_csv(plan, out, scenario, rate=10.0 if rate is None else rate)
    interval = None if rate is None else 1.0 / rate
    if fmt == "geojson":
        return write_geojson(plan, out, scenario, interval=1.0 if interval is None else interval)
    return write_qgc(plan, out, scenario, interval=2.0 if interval is None else interval)
