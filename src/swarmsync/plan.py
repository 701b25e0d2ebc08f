"""The planner's result and its file format ``swarmsync.plan/1``.

A :class:`Plan` holds, per drone, its goal, arrival point, roadmap path and piecewise Bezier
trajectory; plus the common arrival time and statistics.  ``save_plan`` writes it atomically
(a temporary file renamed into place, so a crash never leaves half a plan behind) and
``load_plan`` reads and checks it.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np

from swarmsync._checks import argument
from swarmsync._files import write_atomically
from swarmsync.bezier import BezierTrajectory
from swarmsync.errors import PlanFileError
from swarmsync.scenario import (
    MAX_ARRIVAL_TIME,
    MAX_COORDINATE,
    SCENARIO_FORMAT,
    _DuplicateKeyError,
    _load_json,
)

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


TIMING_KEYS = ("stage_seconds",)
"""Statistics that measure the machine rather than the plan (left out of reproducible files)."""


def finite_or_none(value: float | None) -> float | None:
    """``value``, or ``None`` where it is missing or infinite (a figure with no pair of drones
    or no zone behind it): JSON has no infinity."""
    return None if value is None or not math.isfinite(value) else float(value)


def save_plan(plan: Plan, path: str | Path, *, reproducible: bool = False) -> Path:
    """Write ``plan`` as ``swarmsync.plan/1`` JSON, atomically. Returns the path.

    With ``reproducible=True`` the wall-clock timings (``stats.stage_seconds``) are left
    out, so the same scenario gives a byte-identical file on every run and in every process.
    """
    doc = plan.to_dict()
    if reproducible:
        doc["stats"] = {k: v for k, v in doc["stats"].items() if k not in TIMING_KEYS}
    p = Path(path)
    write_atomically(p, json.dumps(doc, indent=1, sort_keys=False, allow_nan=False) + "\n")
    return p


_MIN_DEGREE = 3
"""Least Bezier degree a plan's pieces may have: the verifier bounds the jerk (the third
derivative) by its control points and the CSV export writes accelerations; below degree 3
those derivatives have no control points and both fail."""

_JSON_KINDS: dict[type, str] = {bool: "true/false", str: "a string", type(None): "null",
                                list: "a list", dict: "an object", int: "a number",
                                float: "a number"}


def _kind(val: Any) -> str:
    """What ``val`` is, in the words of JSON (for messages)."""
    return _JSON_KINDS.get(type(val), type(val).__name__)


def _kinds(types: set[type]) -> str:
    """What values of ``types`` are, in the words of JSON: ``"a list or a string"``."""
    return " or ".join(sorted({_JSON_KINDS.get(t, t.__name__) for t in types}))


def _need(obj: Any, key: str, kind: type | tuple[type, ...], source: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise PlanFileError("required field is missing", source=source, field=f"{where}{key}")
    val = obj[key]
    if not isinstance(val, kind) or isinstance(val, bool):
        raise PlanFileError(f"has the wrong type ({type(val).__name__})", source=source,
                            field=f"{where}{key}")
    return val


def _number(obj: Any, key: str, source: str, where: str, *, unit: str,
            positive: bool = False) -> float:
    """The finite number ``obj[key]`` (and > 0 if ``positive``) as a float."""
    val = _need(obj, key, (int, float), source, where)
    try:
        x = float(val)
        shown = f"{x:g}"
    except OverflowError:  # an integer beyond the float range
        x, shown = math.inf, "an integer too large for a float"
    if not (math.isfinite(x) and (x > 0 or not positive)):
        need = "a positive finite number" if positive else "a finite number"
        raise PlanFileError(f"must be {need} of {unit} (got {shown})", source=source,
                            field=f"{where}{key}")
    return x


def _points(val: list, source: str, fld: str, what: str = "a list of [x, y] points") -> np.ndarray:
    """``val``, a list of [x, y] number pairs, as an (n, 2) float array [m]."""
    if not val:
        return np.zeros((0, 2))
    if not set(map(type, val)) <= {list}:
        raise PlanFileError(f"must be {what}", source=source, field=fld)
    # numpy would quietly read true/false as 1/0 (even among floats: dtype float64) and a
    # string such as "1.5" as a number, so the element types are checked first: one pass in C
    bad = {t for t in set(map(type, chain.from_iterable(val)))
           if t is bool or not issubclass(t, (int, float))}
    if bad:
        raise PlanFileError(f"coordinates must be numbers, not {_kinds(bad)}", source=source,
                            field=fld)
    try:
        arr = np.asarray(val, dtype=float)
    except OverflowError:
        raise PlanFileError("holds an integer too large for a float", source=source,
                            field=fld) from None
    except ValueError:  # rows of different lengths
        raise PlanFileError(f"must be {what}", source=source, field=fld) from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise PlanFileError(f"must be {what}", source=source, field=fld)
    if not np.all(np.isfinite(arr)):
        raise PlanFileError("coordinates must be finite numbers (no NaN or Infinity)",
                            source=source, field=fld)
    if len(arr) and np.abs(arr).max() > MAX_COORDINATE:
        raise PlanFileError(f"coordinates must lie within {MAX_COORDINATE:g} m of the origin "
                            "(a local frame in metres)", source=source, field=fld)
    return arr


def _trajectory(dd: dict, arrival: float, source: str, w: str) -> BezierTrajectory:
    """The drone ``dd``'s pieces as a trajectory over [0, arrival] (``w``: its field prefix).

    The values are checked a whole drone at a time (a plan holds up to ~10^5 pieces); only
    when a check fails are the pieces walked one by one, to name the field.
    """
    pieces = _need(dd, "pieces", list, source, w)
    if not pieces:
        raise PlanFileError("needs at least one piece", source=source, field=f"{w}pieces")
    t0s: list[float] = []
    t1s: list[float] = []
    raws: list[list] = []
    for k, pc in enumerate(pieces):
        wk = f"{w}pieces[{k}]."
        if not isinstance(pc, dict):
            raise PlanFileError(f"must be an object, not {_kind(pc)}", source=source,
                                field=wk[:-1])
        t0s.append(_need(pc, "t0", (int, float), source, wk))
        t1s.append(_need(pc, "t1", (int, float), source, wk))
        raw = _need(pc, "control_points", list, source, wk)
        if len(raw) < _MIN_DEGREE + 1:
            raise PlanFileError(f"has {len(raw)} control point(s); a piece needs at least "
                                f"{_MIN_DEGREE + 1} (degree >= {_MIN_DEGREE}: the verifier "
                                "bounds the jerk, the third derivative)", source=source,
                                field=f"{wk}control_points")
        if raws and len(raw) != len(raws[0]):
            raise PlanFileError(f"has {len(raw)} control points, pieces[0] has {len(raws[0])}: "
                                "all pieces of a drone must have the same degree", source=source,
                                field=f"{wk}control_points")
        raws.append(raw)

    try:
        t0, t1 = np.array([t0s, t1s], dtype=float)
    except OverflowError:  # an integer beyond the float range: named below
        t0 = t1 = np.full(len(pieces), np.inf)
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        for k, pc in enumerate(pieces):
            for key in ("t0", "t1"):
                _number(pc, key, source, f"{w}pieces[{k}].", unit="seconds")
    tol = 1e-6 * arrival
    if abs(t0[0]) > tol:
        raise PlanFileError(f"the first piece must start at 0 s, not {t0[0]:.10g} s",
                            source=source, field=f"{w}pieces[0].t0")
    gaps = np.flatnonzero(np.abs(t0[1:] - t1[:-1]) > tol)
    if len(gaps):
        k = int(gaps[0]) + 1
        raise PlanFileError(f"must equal the previous piece's t1 ({t1[k - 1]:.10g} s), not "
                            f"{t0[k]:.10g} s: pieces must join", source=source,
                            field=f"{w}pieces[{k}].t0")
    starts = np.append(t0[0], t1[:-1])
    backwards = np.flatnonzero(~(t1 > starts))
    if len(backwards):
        k = int(backwards[0])
        raise PlanFileError(f"must be later than t0 ({starts[k]:.10g} s), not {t1[k]:.10g} s: "
                            "piece times must increase", source=source, field=f"{w}pieces[{k}].t1")
    if abs(t1[-1] - arrival) > tol:
        raise PlanFileError(f"the last piece must end at arrival_time ({arrival:.10g} s), not "
                            f"{t1[-1]:.10g} s", source=source,
                            field=f"{w}pieces[{len(pieces) - 1}].t1")

    try:
        cps = _points(list(chain.from_iterable(raws)), source, f"{w}pieces")
    except PlanFileError:
        for k, raw in enumerate(raws):  # name the piece
            _points(raw, source, f"{w}pieces[{k}].control_points")
        raise
    return BezierTrajectory(breaks=np.append(t0[0], t1),
                            control_points=cps.reshape(len(raws), len(raws[0]), 2))


def plan_from_dict(doc: Any, *, source: str = "<plan>") -> Plan:
    """Check a decoded ``swarmsync.plan/1`` document and build a :class:`Plan`.

    Every number must be finite (the arrival time and the radii also positive), coordinates
    numbers (not true/false), drone ids unique, pieces of degree >= 3 joined end to end from
    t = 0 to ``arrival_time``.  Raises
    :class:`PlanFileError` naming the first field that breaks the contract.
    """
    if isinstance(doc, dict) and doc.get("format") != PLAN_FORMAT and _scenario_like(doc):
        raise PlanFileError(f"is a scenario, not a plan; give the {PLAN_FORMAT} file that "
                            "swarmsync plan wrote for it (commands take the scenario first, "
                            "then the plan)", source=source)
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise PlanFileError(f"not a {PLAN_FORMAT} document (field 'format')", source=source,
                            field="format")
    scenario = _need(doc, "scenario", str, source, "")
    arrival = _number(doc, "arrival_time", source, "", unit="seconds", positive=True)
    if arrival > MAX_ARRIVAL_TIME:
        raise PlanFileError(f"must be at most {MAX_ARRIVAL_TIME:.0f} s (three hours), not "
                            f"{arrival:g} s", source=source, field="arrival_time")
    listed = _need(doc, "drones", list, source, "")
    if not listed:
        raise PlanFileError("needs at least one drone", source=source, field="drones")
    drones = []
    index_of: dict[str, int] = {}
    for i, dd in enumerate(listed):
        w = f"drones[{i}]."
        if not isinstance(dd, dict):
            raise PlanFileError(f"must be an object, not {_kind(dd)}", source=source,
                                field=f"drones[{i}]")
        drone_id = _need(dd, "id", str, source, w)
        if drone_id in index_of:
            raise PlanFileError(f"{drone_id!r} is already the id of drones[{index_of[drone_id]}]; "
                                "drone ids must be unique", source=source, field=f"{w}id")
        index_of[drone_id] = i
        path = dd.get("path")
        drones.append(
            DronePlan(
                id=drone_id,
                goal=_need(dd, "goal", str, source, w),
                radius=_number(dd, "radius", source, w, unit="metres", positive=True),
                arrival_point=_points([_need(dd, "arrival_point", list, source, w)], source,
                                      f"{w}arrival_point", what="an [x, y] point")[0],
                path=np.zeros((0, 2)) if path is None else _points(
                    _need(dd, "path", list, source, w), source, f"{w}path"),
                trajectory=_trajectory(dd, arrival, source, w),
            )
        )
    stats = doc.get("stats")
    if stats is not None and not isinstance(stats, dict):
        raise PlanFileError(f"must be an object (statistics by name), not {_kind(stats)}",
                            source=source, field="stats")
    return Plan(scenario=scenario, arrival_time=arrival, drones=tuple(drones),
                stats=dict(stats or {}))


class _HugeInteger(Exception):
    """An integer literal too long for Python to read (raised while decoding)."""


def _json_int(text: str) -> int:
    try:
        return int(text)
    except ValueError:  # more digits than ``sys.get_int_max_str_digits()``
        raise _HugeInteger(text) from None


def load_plan(path: str | Path) -> Plan:
    """Read a ``swarmsync.plan/1`` file. Raises :class:`PlanFileError` on any problem (and
    ``TypeError`` for a ``path`` that is no path)."""
    argument("load_plan", "path", path, str | os.PathLike, "a path (str or Path)")
    source = str(path)
    if Path(path).exists() and not Path(path).is_file():  # a folder, a pipe: would fail or block
        raise PlanFileError("is not a regular file; give a plan.json", source=source)
    try:
        # NaN and Infinity are read (and refused field by field, with the field's name)
        doc = _load_json(Path(path).read_text(encoding="utf-8"), parse_constant=float,
                         parse_int=_json_int)
    except FileNotFoundError:
        raise PlanFileError("file not found; check the path", source=source) from None
    except RecursionError:
        # the decoder recurses per nesting level; a hostile file must not escape as a crash
        raise PlanFileError("is nested too deeply to be a plan; flatten it", source=source
                            ) from None
    except _DuplicateKeyError as e:
        raise PlanFileError("is given twice in one object (a duplicate key); keep one",
                            source=source, field=e.field) from None
    except _HugeInteger as e:
        raise PlanFileError(f"holds an integer of {len(str(e).lstrip('-'))} digits, too large "
                            "for any field; write a number in the float range", source=source
                            ) from None
    except (ValueError, OSError) as e:  # ValueError covers JSON and UTF-8 decoding errors
        if Path(path).suffix.lower() in (".yaml", ".yml"):
            raise PlanFileError(f"is a YAML file, not a JSON plan (a scenario?); give the "
                                f"{PLAN_FORMAT} file that swarmsync plan wrote (commands take "
                                "the scenario first, then the plan)", source=source) from None
        raise PlanFileError(f"is not a readable JSON plan ({e})", source=source) from None
    return plan_from_dict(doc, source=source)


def _scenario_like(doc: dict[str, Any]) -> bool:
    """Whether ``doc`` reads as a scenario (its format, or its bounds, drones and goals)."""
    return (doc.get("format") == SCENARIO_FORMAT
            or {"bounds", "drones", "goals"} <= doc.keys())
