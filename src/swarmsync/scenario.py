"""Scenario files (``swarmsync.scenario/1``): parsing and validation at the edge.

A scenario is read once, validated once, and from then on every stage trusts it.  The pydantic
models below are the single source of truth for the format; ``swarmsync schema`` prints the
JSON Schema generated from them.  Every problem is reported as a :class:`ScenarioError` naming
the file, the field (``drones[2].start``) and what would fix it.

Units are metres and seconds, positions are in the local ENU world frame.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from swarmsync._checks import argument
from swarmsync.errors import ScenarioError

__all__ = [
    "Drone",
    "Goal",
    "Limits",
    "Origin",
    "Scenario",
    "Zone",
    "load_scenario",
    "packaged_scenario",
    "packaged_scenarios",
    "parse_scenario",
    "scenario_json_schema",
]

#: The format's name, a scenario's optional ``format`` key.
SCENARIO_FORMAT = "swarmsync.scenario/1"

MAX_DRONES = 2000
MAX_GOALS = 1000
MAX_ZONES = 5000
MAX_EXTENT = 1.0e6  # [m]; beyond this the local flat-earth frame stops making sense
#: Largest coordinate [m] of a local frame: a world further from its origin holds positions
#: to a micrometre at best, and squared distances of plan files beyond it overflow.
MAX_COORDINATE = 1.0e9
#: Longest common arrival time [s]: three hours, beyond any multirotor's battery.  The
#: verifier samples every drone each 0.05 s, so a flight of days (limits of 1e-9 m/s^2, say)
#: would take minutes and gigabytes to check.  The planner refuses limits that would need
#: more, and plan files may not hold more.
MAX_ARRIVAL_TIME = 10_800.0


def _not_bool(value: Any) -> Any:
    # pydantic's lax mode reads true as 1.0: a YAML ``radius: yes`` must not become 1 m, nor
    # ``radius: !!binary MS41`` (the bytes b"1.5") 1.5 m.
    # (Strings stay allowed: PyYAML reads ``1e3``, without a dot, as the string "1e3".)
    # a tuple, not bool | bytes | ...: isinstance is twice as fast so, and this runs per number
    if isinstance(value, (bool, bytes, bytearray)):
        if isinstance(value, bool):
            raise ValueError(f"{str(value).lower()} is not a number; use a number")
        raise ValueError("is binary data (a !!binary value), not a number; use a number")
    return value


Number = Annotated[float, BeforeValidator(_not_bool)]
# strict: pydantic's lax mode decodes bytes, and a YAML ``id: !!binary aGVsbG8=`` must not
# quietly become the id "hello" (for str, strict differs from lax only in refusing bytes)
def _one_line(value: str) -> str:
    # an id or name is printed in tables, logs and file names: a newline or tab breaks them
    if any(ord(c) < 32 or ord(c) == 127 for c in value):
        raise ValueError("holds a control character (a newline or a tab); write it on one line")
    return value


Text = Annotated[str, Field(strict=True), AfterValidator(_one_line)]
Finite = Annotated[Number, Field(allow_inf_nan=False)]
Positive = Annotated[Number, Field(gt=0.0, allow_inf_nan=False)]
Point = tuple[Finite, Finite]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class Zone(_Model):
    """A circular keep-out zone: no drone's centre may come within ``radius + r_i``."""

    center: Point = Field(description="Centre [x, y] of the zone [m], world frame.")
    radius: Positive = Field(description="Radius of the zone [m].")


class Drone(_Model):
    """A drone: its id, start position (at rest at t = 0) and safety radius r_i."""

    id: Annotated[Text, Field(min_length=1, max_length=64)]
    start: Point = Field(description="Start position [x, y] [m].")
    radius: Positive = Field(3.0, description="Safety radius r_i [m].")


class Goal(_Model):
    """A goal site; drones sharing it arrive within ``arrival_radius`` of it."""

    id: Annotated[Text, Field(min_length=1, max_length=64)]
    position: Point = Field(description="Goal position [x, y] [m].")
    arrival_radius: Positive = Field(
        10.0, description="Radius [m] of the ring on which drones sharing this goal arrive."
    )


class Limits(_Model):
    """Speed and acceleration limits shared by the fleet."""

    cruise_speed: Positive = Field(10.0, description="Mean speed [m/s] that sets arrival time.")
    max_speed: Positive = Field(15.0, description="Hard bound on |v| [m/s].")
    max_acceleration: Positive = Field(4.0, description="Hard bound on |a| [m/s^2].")

    @model_validator(mode="after")
    def _cruise_below_max(self) -> Limits:
        if self.cruise_speed >= self.max_speed:
            raise ValueError(
                f"cruise_speed ({self.cruise_speed}) must be below max_speed ({self.max_speed}): "
                "a drone that starts and stops at rest cannot average its top speed; "
                "lower cruise_speed or raise max_speed"
            )
        return self


class Origin(_Model):
    """Geodetic origin of the local ENU frame (for GeoJSON and QGroundControl exports)."""

    lat: Annotated[Number, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]
    lon: Annotated[Number, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
    # [m] above the WGS84 ellipsoid: from the Dead Sea shore to above the highest peaks
    alt: Annotated[Finite, Field(ge=-500.0, le=10_000.0)] = 0.0


class Scenario(_Model):
    """A planning problem: world bounds, keep-out zones, drones, goals and limits."""

    name: Annotated[Text, Field(min_length=1, max_length=128)] = "scenario"
    bounds: tuple[Finite, Finite, Finite, Finite] = Field(
        description="xmin, ymin, xmax, ymax of the flyable world [m]."
    )
    zones: tuple[Zone, ...] = ()
    drones: Annotated[tuple[Drone, ...], Field(min_length=1, max_length=MAX_DRONES)]
    goals: Annotated[tuple[Goal, ...], Field(min_length=1, max_length=MAX_GOALS)]
    limits: Limits = Field(default_factory=Limits)
    arrival_time: Positive | None = Field(
        None, le=MAX_ARRIVAL_TIME,
        description="Force the common arrival time [s] (at most three hours).")
    altitude: Annotated[Positive, Field(le=10_000.0)] = Field(
        30.0, description="Flight altitude for 3-D exports [m] (at most 10 km).")
    origin: Origin | None = None

    @field_validator("zones")
    @classmethod
    def _few_enough_zones(cls, zones: tuple[Zone, ...]) -> tuple[Zone, ...]:
        if len(zones) > MAX_ZONES:
            raise ValueError(
                f"{len(zones)} zones is more than the {MAX_ZONES} supported; merge or drop some"
            )
        return zones

    @field_validator("bounds")
    @classmethod
    def _bounds_ordered(cls, b: tuple[float, float, float, float]) -> tuple[float, ...]:
        if not (b[0] < b[2] and b[1] < b[3]):
            raise ValueError(
                "bounds must be [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax; "
                "swap the reversed pair"
            )
        if max(b[2] - b[0], b[3] - b[1]) > MAX_EXTENT:
            raise ValueError(f"the world may span at most {MAX_EXTENT:g} m; shrink the bounds")
        if max(abs(v) for v in b) > MAX_COORDINATE:
            raise ValueError(f"the world must lie within {MAX_COORDINATE:g} m of the origin of "
                             "its local frame; move the origin")
        return b

    def __eq__(self, other: object) -> bool:
        # pydantic compares __dict__ first, where the cached numpy views below make `==` raise
        # "truth value of an array is ambiguous"; compare the fields only
        if not isinstance(other, Scenario):
            return NotImplemented
        return all(getattr(self, k) == getattr(other, k) for k in type(self).model_fields)

    # -- numpy views (computed once; the model is frozen) -----------------------------------
    @cached_property
    def zone_centers(self) -> np.ndarray:
        """(Z, 2) array [m] of zone centres."""
        return np.array([z.center for z in self.zones], dtype=float).reshape(-1, 2)

    @cached_property
    def zone_radii(self) -> np.ndarray:
        """(Z,) array [m] of zone radii."""
        return np.array([z.radius for z in self.zones], dtype=float)

    @cached_property
    def starts(self) -> np.ndarray:
        """(N, 2) array [m] of drone start positions."""
        return np.array([d.start for d in self.drones], dtype=float)

    @cached_property
    def drone_radii(self) -> np.ndarray:
        """(N,) array [m] of drone safety radii."""
        return np.array([d.radius for d in self.drones], dtype=float)

    @cached_property
    def goal_positions(self) -> np.ndarray:
        """(G, 2) array [m] of goal positions."""
        return np.array([g.position for g in self.goals], dtype=float)

    @property
    def drone_ids(self) -> list[str]:
        return [d.id for d in self.drones]

    @property
    def goal_ids(self) -> list[str]:
        return [g.id for g in self.goals]

    def zone_id(self, index: int) -> str:
        """Human name of zone ``index`` in messages: ``Z1`` is the first zone of the file."""
        return f"Z{index + 1}"


# -- loading ---------------------------------------------------------------------------------

_FIX_HINTS = {
    "missing": "add it",
    "extra_forbidden": "remove it (or check its spelling)",
    "finite_number": "use a finite number",
    "greater_than": "use a positive number",
    "too_short": "give at least one",
    "float_parsing": "use a number",
    "float_type": "use a number",
    "string_type": "use a string",
    "tuple_type": "use a list",
    "too_long": "give fewer entries",
    "less_than_equal": "use a smaller number",
    "greater_than_equal": "use a larger number",
    "string_too_short": "give a non-empty string",
    "string_too_long": "use a shorter string",
    "model_type": "use a mapping of field: value",
    "dict_type": "use a mapping of field: value",
    "invalid_key": "use text keys",
}


#: pydantic's error types of a bound (``gt``, ``ge``, ``lt``, ``le``) that a number broke.
_BOUND_TYPES = frozenset({"greater_than", "greater_than_equal", "less_than", "less_than_equal"})


def _finite(value: Any) -> bool:
    """Whether ``value`` (a bound check's input: a number, or text read as one) is finite."""
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        return True  # not a number at all: the bound's own message stands


def _field_path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            # a key typed by the user may hold a newline: quote it to keep messages on one line
            text = str(part) if str(part).isprintable() and str(part) else repr(part)
            out += ("." if out else "") + text
    return out


def _from_validation_error(err: ValidationError, source: str) -> ScenarioError:
    first = err.errors(include_url=False)[0]
    path = _field_path(tuple(first["loc"]))
    msg = first["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    hint = _FIX_HINTS.get(first["type"])
    if first["type"] == "missing":
        msg = "required field is missing"
    elif first["type"] == "extra_forbidden":
        msg = "unknown field"
    elif first["type"] == "string_type" and isinstance(first.get("input"), bytes | bytearray):
        msg, hint = "is binary data (a !!binary value), not text", "write it as plain text"
    elif first["type"] in _BOUND_TYPES and not _finite(first.get("input")):
        # pydantic compares before it checks finiteness: NaN fails "greater than 0" first
        msg, hint = f"{first['input']} is not a finite number", _FIX_HINTS["finite_number"]
    more = len(err.errors()) - 1
    text = msg + (f"; {hint}" if hint else "") + (f" ({more} more problem(s))" if more else "")
    return ScenarioError(text, source=source, field=path)


def _check_geometry(sc: Scenario, source: str) -> None:
    """Semantic checks that need the whole scenario (ids, bounds, zones, overlaps)."""
    xmin, ymin, xmax, ymax = sc.bounds

    def inside(p: tuple[float, float]) -> bool:
        return xmin <= p[0] <= xmax and ymin <= p[1] <= ymax

    for kind, ids in (("drones", sc.drone_ids), ("goals", sc.goal_ids)):
        seen: dict[str, int] = {}
        for i, ident in enumerate(ids):
            if ident in seen:
                raise ScenarioError(
                    f"duplicate id {ident!r} (also {kind}[{seen[ident]}]); give each a unique id",
                    source=source,
                    field=f"{kind}[{i}].id",
                )
            seen[ident] = i
    centers, radii = sc.zone_centers, sc.zone_radii
    for i, d in enumerate(sc.drones):
        if not inside(d.start):
            raise ScenarioError(
                f"start {list(d.start)} is outside bounds {list(sc.bounds)}; move it inside",
                source=source,
                field=f"drones[{i}].start",
            )
        if len(centers):
            gap = np.hypot(*(np.asarray(d.start) - centers).T) - radii - d.radius
            k = int(np.argmin(gap))
            if gap[k] < 0:
                raise ScenarioError(
                    f"start is inside keep-out zone {sc.zone_id(k)} (zones[{k}]) inflated by "
                    f"the drone radius {d.radius} m; move it {-gap[k]:.2f} m further out",
                    source=source,
                    field=f"drones[{i}].start",
                )
    starts, rd = sc.starts, sc.drone_radii
    if len(starts) > 1:
        from scipy.spatial import cKDTree

        tree = cKDTree(starts)
        for i, j in sorted(tree.query_pairs(2.0 * float(rd.max()))):
            dist = float(np.hypot(*(starts[i] - starts[j])))
            if dist < rd[i] + rd[j]:
                raise ScenarioError(
                    f"drones {sc.drones[i].id!r} and {sc.drones[j].id!r} start {dist:.2f} m apart, "
                    f"closer than their radii allow ({rd[i] + rd[j]:.2f} m); move them apart",
                    source=source,
                    field=f"drones[{j}].start",
                )
    r_min = float(rd.min())
    for i, g in enumerate(sc.goals):
        if not inside(g.position):
            raise ScenarioError(
                f"position {list(g.position)} is outside bounds {list(sc.bounds)}; move it inside",
                source=source,
                field=f"goals[{i}].position",
            )
        if len(centers):
            gap = np.hypot(*(np.asarray(g.position) - centers).T) - radii - r_min
            k = int(np.argmin(gap))
            if gap[k] < 0:
                raise ScenarioError(
                    f"goal lies inside keep-out zone {sc.zone_id(k)} (zones[{k}]) inflated by "
                    f"the drone radius; move it {-gap[k]:.2f} m further out",
                    source=source,
                    field=f"goals[{i}].position",
                )


#: pydantic's names of bounds inside annotated types, and JSON Schema's
_SCHEMA_BOUNDS = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum",
                  "le": "maximum"}


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``swarmsync.scenario/1`` files (``swarmsync
    schema``): the models' own, with the optional ``format`` and ``$schema`` keys, and with
    bounds that pydantic leaves under its own names (``gt``, ``le``, ...) inside annotated
    number types written as JSON Schema's (``exclusiveMinimum``, ``maximum``, ...), which
    validators read.
    """
    def fix(node: Any) -> Any:
        if isinstance(node, dict):
            return {_SCHEMA_BOUNDS.get(k, k) if not isinstance(v, dict | list) else k: fix(v)
                    for k, v in node.items()}
        if isinstance(node, list):
            return [fix(v) for v in node]
        return node

    schema: dict[str, Any] = fix(Scenario.model_json_schema())
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["properties"] = {"$schema": {"type": "string", "description": (
                                "Optional: where an editor finds this schema (ignored by "
                                "swarmsync).")},
                            "format": {"const": SCENARIO_FORMAT,
                                       "description": "Optional: the format's name."},
                            **schema["properties"]}
    return schema


def parse_scenario(data: Any, *, source: str = "<scenario>", name: str | None = None) -> Scenario:
    """Validate already-decoded scenario data (a mapping) and return a :class:`Scenario`.

    Parameters
    ----------
    data:
        The decoded YAML/JSON document.
    source:
        Where it came from, used in error messages.
    name:
        Default scenario name when the document has none.
    """
    if not isinstance(data, dict):
        kind = type(data).__name__ if data is not None else "nothing"
        raise ScenarioError(
            f"expected a mapping with bounds, drones and goals at the top level, found {kind}; "
            "write the scenario as a mapping (see swarmsync.scenario/1)",
            source=source,
        )
    data = dict(data)
    # an editor's pointer to the schema (`swarmsync schema > scenario.schema.json`, then
    # "$schema": "scenario.schema.json" in the file): no meaning for the planner
    if "$schema" in data:
        if not isinstance(data["$schema"], str):
            raise ScenarioError("is not a string; give the path or URL of the JSON Schema "
                                "(swarmsync schema writes one), or remove it", source=source,
                                field="$schema")
        del data["$schema"]
    if data.get("format") == SCENARIO_FORMAT:
        del data["format"]
    if data.get("format") == "swarmsync.plan/1":
        raise ScenarioError(
            "is a plan (swarmsync.plan/1), not a scenario; give the scenario file it was "
            "planned from", source=source)
    if "format" in data:
        raise ScenarioError(
            f"unknown format {data['format']!r}; use {SCENARIO_FORMAT!r} or leave it out",
            source=source,
            field="format",
        )
    if name is not None and "name" not in data:
        data["name"] = name
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as e:
        raise _from_validation_error(e, source) from None
    _check_geometry(sc, source)
    return sc


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (``.yaml``, ``.yml`` or ``.json``).

    Raises
    ------
    ScenarioError
        On any problem, naming the file and the field.
    """
    argument("load_scenario", "path", path, str | os.PathLike, "a path (str or Path)")
    p = Path(path)
    source = str(path)
    if p.exists() and not p.is_file() and not p.is_dir():  # a pipe or a device: would block
        raise ScenarioError("is not a regular file (a pipe or a device); give a YAML or JSON "
                            "file", source=source)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ScenarioError("file not found; check the path", source=source) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", source=source) from None
    except OSError as e:
        raise ScenarioError(f"cannot read file ({e.strerror})", source=source) from None
    if not raw.strip():
        raise ScenarioError("file is empty; write bounds, drones and goals into it", source=source)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(
            "is not a text file (not UTF-8); give a YAML or JSON scenario", source=source
        ) from None
    if "\x00" in text:
        raise ScenarioError("is a binary file; give a YAML or JSON scenario", source=source)
    try:
        if p.suffix.lower() == ".json":
            data = _load_json(text)
        else:
            data = yaml.load(text, Loader=_YAML_LOADER)  # a safe loader
    except _DuplicateKeyError as e:
        raise ScenarioError(e.message, source=source, field=e.field) from None
    except json.JSONDecodeError as e:
        raise ScenarioError(
            f"malformed JSON at line {e.lineno}, column {e.colno}: {e.msg}; fix the syntax there",
            source=source,
        ) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or "syntax error"
        if "\\t" in problem or _char_at(text, mark) == "\t":
            fix = "indent with spaces, not tabs"
        elif "constructor for the tag" in problem:
            fix = "remove the tag (only plain YAML data is read)"
        else:
            fix = "fix the syntax there"
        raise ScenarioError(f"malformed YAML{at}: {problem}; {fix}", source=source) from None
    except RecursionError:
        # both decoders recurse per nesting level; a hostile file must not escape as a crash
        raise ScenarioError(
            "is nested too deeply to be a scenario; flatten it", source=source
        ) from None
    except ValueError as e:
        raise ScenarioError(str(e), source=source) from None
    return parse_scenario(data, source=source, name=p.stem)


# -- decoders that refuse duplicate keys ------------------------------------------------------
# PyYAML and json both keep the last of two equal keys without a word: a second ``bounds:``
# would silently replace the first.  These decoders stop at a repeated key instead.


class _DuplicateKeyError(Exception):
    """A mapping repeats a key; :func:`load_scenario` turns it into a :class:`ScenarioError`.

    Parameters
    ----------
    key:
        The key as written in the file.
    lines:
        1-based line of each occurrence (YAML), or ``None`` for each one (JSON: no positions).
    container:
        The mapping holding the key (a YAML node or a decoded dict), to locate it by identity.
    """

    def __init__(self, key: str, lines: list[int | None], container: object) -> None:
        self.key = key
        self.lines = lines
        self.container = container
        #: where the mapping holding the key is (``("drones", 1)``); ``()`` for the top level
        self.path: tuple[str | int, ...] = ()
        super().__init__(key)

    @property
    def field(self) -> str:
        return _field_path((*self.path, self.key))

    @property
    def message(self) -> str:
        times = "twice" if len(self.lines) == 2 else f"{len(self.lines)} times"
        known = [n for n in self.lines if n is not None]
        if not known:
            at = ""
        elif len(set(known)) == 1:
            at = f" ({'both' if len(known) == 2 else 'all'} on line {known[0]})"
        else:
            at = f" (lines {', '.join(map(str, known[:-1]))} and {known[-1]})"
        return f"key {self.key!r} appears {times}{at}; keep one"


def _path_to(root: Any, target: object, children: Any) -> tuple[str | int, ...]:
    """Keys and indices leading from ``root`` to ``target`` (found by identity, in file order).

    Iterative with a visited set: the document may nest deeply, and YAML aliases may loop.
    """
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(root, ())]
    seen: set[int] = set()
    while stack:
        node, path = stack.pop()
        if node is target:
            return path
        if id(node) in seen:
            continue
        seen.add(id(node))
        stack.extend((child, (*path, part)) for part, child in reversed(children(node)))
    return ()


def _json_children(value: Any) -> list[tuple[str | int, Any]]:
    if isinstance(value, dict):
        return list(value.items())
    if isinstance(value, list):
        return list(enumerate(value))
    return []


def _load_json(text: str, parse_constant: Any = None, **loads: Any) -> Any:
    """``json.loads`` refusing repeated keys (_DuplicateKeyError) and, unless another
    ``parse_constant`` is given, NaN/Infinity (ValueError); ``loads`` go to ``json.loads``
    (the plan loader's reading of integers).  Shared by the scenario and plan loaders."""
    repeated: list[_DuplicateKeyError] = []

    def unique_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        obj = dict(pairs)
        if len(obj) != len(pairs) and not repeated:
            counts = Counter(k for k, _ in pairs)
            key = next(k for k, _ in pairs if counts[k] > 1)
            repeated.append(_DuplicateKeyError(key, [None] * counts[key], obj))
        return obj

    data = json.loads(text, parse_constant=parse_constant or _reject_constant,
                      object_pairs_hook=unique_pairs, **loads)
    if repeated:
        # the hook sees each object before its parents exist: locate it in the whole document
        err = repeated[0]
        err.path = _path_to(data, err.container, _json_children)
        raise err
    return data


def _yaml_key_text(key_node: yaml.Node) -> str:
    # a list or mapping key is unhashable: SafeConstructor refuses it before any path is shown
    return str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else "?"


def _yaml_children(node: yaml.Node) -> list[tuple[str | int, Any]]:
    if isinstance(node, yaml.MappingNode):
        return [(_yaml_key_text(k), v) for k, v in node.value]
    if isinstance(node, yaml.SequenceNode):
        return list(enumerate(node.value))
    return []


_STR_TAG = "tag:yaml.org,2002:str"

# libyaml's safe loader when PyYAML was built with it (about 10 x faster), else PyYAML's own
_SafeLoader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SafeLoader):
    """The safe loader, refusing a key repeated in a mapping (raises _DuplicateKeyError).

    Only the mapping construction is changed; parsing (libyaml's, when available), tags and
    resolution are the safe loader's.
    """

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            # fast path, every mapping of a scenario: plain text keys, all written differently
            texts = {k.value for k, _ in node.value if k.tag == _STR_TAG and k.id == "scalar"}
            if len(texts) < len(node.value):
                self._refuse_repeated_keys(node)
        return super().construct_mapping(node, deep=deep)

    def _refuse_repeated_keys(self, node: yaml.MappingNode) -> None:
        # compares the keys as constructed: "a" and 'a', or 1 and 1.0, are one key in a dict.
        # Explicit keys only: overriding a key merged in by ``<<: *anchor`` is meant.
        lines: dict[Any, list[int | None]] = {}
        first: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue  # unhashable in a safe loader; SafeConstructor reports it
            if key_node.tag == "tag:yaml.org,2002:merge":
                key: Any = ("<<",)  # has no constructor of its own
            else:
                # the constructor memoises nodes: the key is not built twice
                key = self.construct_object(key_node)
                try:
                    hash(key)
                except TypeError:
                    continue  # a tagged scalar such as ``!!set``: SafeConstructor reports it
            lines.setdefault(key, []).append(key_node.start_mark.line + 1)
            first.setdefault(key, key_node)
        for key, at in lines.items():
            if len(at) > 1:
                raise _DuplicateKeyError(_yaml_key_text(first[key]), at, node)

    def construct_document(self, node: yaml.Node) -> Any:
        try:
            return super().construct_document(node)
        except _DuplicateKeyError as e:
            # construct_mapping knows the mapping, not where it sits: locate it from the root
            e.path = _path_to(node, e.container, _yaml_children)
            raise


#: the loader of :func:`load_scenario`: safe, libyaml's when available, no repeated keys
_YAML_LOADER = _UniqueKeyLoader


def _char_at(text: str, mark: Any) -> str:
    """The character at a YAML error mark ('' if none)."""
    lines = text.splitlines()
    if mark is None or mark.line >= len(lines) or mark.column >= len(lines[mark.line]):
        return ""
    return lines[mark.line][mark.column]


def _reject_constant(token: str) -> float:
    raise ValueError(f"{token} is not a valid number in a scenario; use a finite number")


def packaged_scenarios() -> list[str]:
    """Names of the scenarios shipped with swarmsync (``paper``, ...)."""
    root = resources.files("swarmsync") / "scenarios"
    return sorted(p.name.rsplit(".", 1)[0] for p in root.iterdir() if p.name.endswith(".yaml"))


def packaged_scenario(name: str) -> Scenario:
    """Load a packaged scenario by name (see :func:`packaged_scenarios`)."""
    root = resources.files("swarmsync") / "scenarios"
    res = root / f"{name}.yaml"
    if not res.is_file():
        raise ScenarioError(
            f"no packaged scenario {name!r}; choose one of {packaged_scenarios()}",
            source=f"<packaged:{name}>",
        )
    with resources.as_file(res) as path:
        return load_scenario(path)
