"""The planner's result and its file format ``swarmsync.plan/1``.

A :class:`Plan` holds, per drone, its goal, arrival point, roadmap path and piecewise Bezier
trajectory; plus the common arrival time and statistics.  ``save_plan`` writes it atomically
(a temporary file renamed into place, so a crash never leaves half a plan behind) and
``load_plan`` reads and checks it.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmsync.bezier import BezierTrajectory
from swarmsync.errors import PlanFileError

__all__ = ["PLAN_FORMAT", "DronePlan", "Plan", "load_plan", "plan_from_dict", "save_plan"]

PLAN_FORMAT = "swarmsync.plan/1"


@dataclass(frozen=True)
class DronePlan:
    """One drone's part of a plan.

    Attributes
    ----------
    id, goal:
        Drone and goal ids.
    radius:
        Safety radius r_i [m].
    arrival_point:
        (2,) point [m] where the drone comes to rest at the arrival time.
    path:
        (P, 2) roadmap path [m] from start to arrival point (the corridors follow it).
    trajectory:
        The piecewise Bezier trajectory from t = 0 to the arrival time.
    """

    id: str
    goal: str
    radius: float
    arrival_point: np.ndarray
    path: np.ndarray
    trajectory: BezierTrajectory


@dataclass(frozen=True)
class Plan:
    """A multi-drone plan: every drone's trajectory ends at rest at ``arrival_time`` [s]."""

    scenario: str
    arrival_time: float
    drones: tuple[DronePlan, ...]
    stats: dict[str, Any] = field(default_factory=dict)

    def drone(self, drone_id: str) -> DronePlan:
        for d in self.drones:
            if d.id == drone_id:
                return d
        raise KeyError(drone_id)

    def to_dict(self) -> dict[str, Any]:
        """The ``swarmsync.plan/1`` document as plain Python data."""
        return {
            "format": PLAN_FORMAT,
            "scenario": self.scenario,
            "arrival_time": float(self.arrival_time),
            "drones": [
                {
                    "id": d.id,
                    "goal": d.goal,
                    "radius": float(d.radius),
                    "arrival_point": [float(v) for v in d.arrival_point],
                    "path": np.asarray(d.path, dtype=float).tolist(),
                    "pieces": [
                        {
                            "t0": float(d.trajectory.breaks[k]),
                            "t1": float(d.trajectory.breaks[k + 1]),
                            "control_points": d.trajectory.control_points[k].tolist(),
                        }
                        for k in range(d.trajectory.n_pieces)
                    ],
                }
                for d in self.drones
            ],
            "stats": self.stats,
        }


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


TIMING_KEYS = ("stage_seconds",)
"""Statistics that measure the machine rather than the plan (left out of reproducible files)."""


def save_plan(plan: Plan, path: str | Path, *, reproducible: bool = False) -> Path:
    """Write ``plan`` as ``swarmsync.plan/1`` JSON, atomically. Returns the path.

    With ``reproducible=True`` the wall-clock timings (``stats.stage_seconds``) are left
    out, so the same scenario gives a byte-identical file on every run and in every process.
    """
    doc = plan.to_dict()
    if reproducible:
        doc["stats"] = {k: v for k, v in doc["stats"].items() if k not in TIMING_KEYS}
    p = Path(path)
    _atomic_write(p, json.dumps(doc, indent=1, sort_keys=False, allow_nan=False) + "\n")
    return p


def _need(obj: Any, key: str, kind: type | tuple[type, ...], source: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise PlanFileError("required field is missing", source=source, field=f"{where}{key}")
    val = obj[key]
    if not isinstance(val, kind) or isinstance(val, bool):
        raise PlanFileError(f"has the wrong type ({type(val).__name__})", source=source,
                            field=f"{where}{key}")
    return val


def _array(val: Any, shape_tail: tuple[int, ...], source: str, fld: str) -> np.ndarray:
    try:
        arr = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        raise PlanFileError("is not an array of numbers", source=source, field=fld) from None
    if arr.ndim != len(shape_tail) + 1 or arr.shape[1:] != shape_tail or not np.all(
        np.isfinite(arr)
    ):
        raise PlanFileError(f"must be a finite array of shape (*, {shape_tail})", source=source,
                            field=fld)
    return arr


def plan_from_dict(doc: Any, *, source: str = "<plan>") -> Plan:
    """Check a decoded ``swarmsync.plan/1`` document and build a :class:`Plan`."""
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise PlanFileError(f"not a {PLAN_FORMAT} document (field 'format')", source=source,
                            field="format")
    scenario = _need(doc, "scenario", str, source, "")
    arrival = float(_need(doc, "arrival_time", (int, float), source, ""))
    drones = []
    for i, dd in enumerate(_need(doc, "drones", list, source, "")):
        w = f"drones[{i}]."
        pieces = _need(dd, "pieces", list, source, w)
        if not pieces:
            raise PlanFileError("needs at least one piece", source=source, field=f"{w}pieces")
        breaks = [float(_need(pieces[0], "t0", (int, float), source, f"{w}pieces[0]."))]
        cps = []
        for k, pc in enumerate(pieces):
            breaks.append(float(_need(pc, "t1", (int, float), source, f"{w}pieces[{k}].")))
            cps.append(_array(_need(pc, "control_points", list, source, f"{w}pieces[{k}]."),
                              (2,), source, f"{w}pieces[{k}].control_points"))
        if len({c.shape for c in cps}) != 1:
            raise PlanFileError("all pieces of a drone must have the same degree", source=source,
                                field=f"{w}pieces")
        b = np.asarray(breaks)
        if not np.all(np.diff(b) > 0):
            raise PlanFileError("piece times must increase", source=source, field=f"{w}pieces")
        drones.append(
            DronePlan(
                id=_need(dd, "id", str, source, w),
                goal=_need(dd, "goal", str, source, w),
                radius=float(_need(dd, "radius", (int, float), source, w)),
                arrival_point=_array([_need(dd, "arrival_point", list, source, w)], (2,), source,
                                     f"{w}arrival_point")[0],
                path=_array(dd.get("path", []) or np.zeros((0, 2)), (2,), source, f"{w}path"),
                trajectory=BezierTrajectory(breaks=b, control_points=np.stack(cps)),
            )
        )
    return Plan(scenario=scenario, arrival_time=arrival, drones=tuple(drones),
                stats=dict(doc.get("stats", {}) or {}))


def load_plan(path: str | Path) -> Plan:
    """Read a ``swarmsync.plan/1`` file. Raises :class:`PlanFileError` on any problem."""
    source = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PlanFileError("file not found; check the path", source=source) from None
    except (UnicodeDecodeError, json.JSONDecodeError, OSError) as e:
        raise PlanFileError(f"is not a readable JSON plan ({e})", source=source) from None
    return plan_from_dict(doc, source=source)
