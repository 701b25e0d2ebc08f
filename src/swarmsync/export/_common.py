"""Helpers shared by the export formats: output folders, file names, sample times, geodesy.

Nothing here knows a file format; each format module builds its document and writes it with
:func:`write_text` (through :func:`swarmsync._files.write_atomically`: a temporary file
renamed into place, so a crash never leaves half a file behind).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from swarmsync._files import write_atomically
from swarmsync.errors import ScenarioError, SwarmsyncError
from swarmsync.scenario import Origin, Scenario

__all__ = [
    "DEFAULT_ALTITUDE",
    "ExportError",
    "enu_to_geodetic",
    "file_stems",
    "output_dir",
    "require_origin",
    "sample_times",
    "write_text",
]

DEFAULT_ALTITUDE = 30.0  # [m], the scenario format's default flight altitude

#: Runs of characters a file stem does not keep: anything but letters and digits of any script,
#: ``_``, ``.`` and ``-`` (an id ``"无人机 2"`` once became ``"2"``).
_UNSAFE = re.compile(r"[^\w.-]+")


class ExportError(SwarmsyncError, ValueError):
    """A plan cannot be written in the requested format (or not to the requested place)."""


def output_dir(out: str | Path) -> Path:
    """``out`` as a folder path; raises :class:`ExportError` if it names an existing file."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ExportError(f"{path}: is a file; give a folder to write the export into")
    return path


def write_text(path: Path, text: str | Iterable[str]) -> Path:
    """Write ``text`` (or its strings one after the other) to ``path`` atomically and return
    the path."""
    return write_atomically(path, text)


def file_stems(ids: Sequence[str]) -> list[str]:
    """One safe, distinct file stem per drone id (``"UAV 1/a"`` -> ``"UAV_1_a"``,
    ``"无人机 2"`` -> ``"无人机_2"``).

    Ids are free text in the scenario format; a path separator or a leading dot in one must not
    send a file elsewhere, and two ids that clean to the same stem get ``-2``, ``-3`` ...
    """
    stems: list[str] = []
    seen: set[str] = set()
    for ident in ids:
        base = _UNSAFE.sub("_", ident).strip("._") or "drone"
        stem, k = base, 1
        while stem.lower() in seen:  # case-insensitive file systems would merge them
            k += 1
            stem = f"{base}-{k}"
        seen.add(stem.lower())
        stems.append(stem)
    return stems


def sample_times(t_end: float, step: float, *, min_gap: float = 1e-9) -> np.ndarray:
    """Sample times [s]: ``0, step, 2 step, ...`` and ``t_end``, in increasing order.

    A regular sample closer than ``min_gap`` [s] to ``t_end`` is dropped, so the last interval
    is at least ``min_gap`` long.
    """
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"the sample step must be a positive finite number of seconds, got {step}")
    if not (math.isfinite(t_end) and t_end > min_gap):
        raise ValueError(f"the end time must be a finite number above {min_gap} s, got {t_end}")
    last = t_end - min_gap
    regular = step * np.arange(math.floor(last / step) + 1, dtype=float)
    return np.append(regular[regular <= last], float(t_end))


def require_origin(scenario: Scenario | None, feature: str) -> tuple[Scenario, Origin]:
    """The scenario and its geodetic origin, or a :class:`ScenarioError` naming ``origin``."""
    if scenario is None:
        raise ScenarioError(
            f"{feature} needs the scenario (its origin, altitude and zones); pass the scenario",
            field="origin",
        )
    if scenario.origin is None:
        raise ScenarioError(
            f"{feature} needs the geodetic origin of the local frame; add "
            "'origin: {lat: ..., lon: ..., alt: ...}' to the scenario",
            source=f"<scenario {scenario.name}>",
            field="origin",
        )
    return scenario, scenario.origin


def enu_to_geodetic(
    origin: Origin, east: np.ndarray, north: np.ndarray, up: np.ndarray | float, *, feature: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ENU [m] to WGS 84 latitude, longitude [deg] and ellipsoidal height [m].

    ``pymap3d.enu2geodetic(e, n, u, origin.lat, origin.lon, origin.alt)``: the origin's
    ``alt`` is taken as its height [m] and the ENU frame is tangent to the WGS 84 ellipsoid
    there.  Raises :class:`~swarmsync.tracking.OptionalDependencyError` if pymap3d is missing.
    """
    try:
        import pymap3d
    except ImportError:
        from swarmsync.tracking import OptionalDependencyError

        raise OptionalDependencyError("pymap3d", "geo", feature) from None
    e = np.asarray(east, dtype=float)
    n = np.asarray(north, dtype=float)
    u = np.broadcast_to(np.asarray(up, dtype=float), e.shape)
    lat, lon, h = pymap3d.enu2geodetic(e, n, u, origin.lat, origin.lon, origin.alt)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(h, dtype=float)
