"""Scenario loading: the bad-input corpus, the packaged scenarios, and fuzzing of the loader.

The corpus in ``tests/data/bad`` holds one broken file per failure mode; ``EXPECTED.yaml`` maps
each to the field its error must name.  The property tests feed the loader mutated scenarios
and random bytes: it must return a :class:`Scenario` or raise :class:`ScenarioError`, never
anything else.
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from swarmsync.errors import ScenarioError
from swarmsync.generate import scenario_to_dict
from swarmsync.scenario import (
    Scenario,
    load_scenario,
    packaged_scenario,
    packaged_scenarios,
    parse_scenario,
)

DATA = Path(__file__).parent / "data"
BAD = DATA / "bad"
GOOD = DATA / "good"
INFEASIBLE = DATA / "infeasible"
EXPECTED: dict[str, str] = yaml.safe_load((BAD / "EXPECTED.yaml").read_text(encoding="utf-8"))
BAD_FILES = sorted(p.name for p in BAD.iterdir() if p.name != "EXPECTED.yaml")

# every message ends its explanation with "; <what to do>"
FIX_HINT = re.compile(
    r";\s*(add|remove|use|give|move|write|fix|indent|lower|swap|shrink|flatten|check|choose"
    r"|merge|keep)\b"
)


def _minimal() -> dict[str, Any]:
    """The smallest valid scenario document: one drone, one goal, no zones."""
    return {
        "bounds": [0, 0, 100, 100],
        "drones": [{"id": "A", "start": [10, 10]}],
        "goals": [{"id": "G", "position": [90, 90]}],
    }


def _assert_well_formed(err: ScenarioError, source: str) -> None:
    """A ScenarioError names its source, is one non-empty line and is ``source: field: msg``."""
    assert err.source == source
    assert err.message.strip()
    assert "\n" not in str(err) and "\r" not in str(err)
    where = f"{source}: {err.field}: " if err.field else f"{source}: "
    assert str(err) == where + err.message


# -- the corpus ------------------------------------------------------------------------------


def test_corpus_is_large_and_fully_described() -> None:
    assert len(BAD_FILES) >= 45
    assert set(EXPECTED) == set(BAD_FILES)
    assert all(isinstance(v, str) for v in EXPECTED.values())


@pytest.mark.parametrize("name", BAD_FILES)
def test_bad_file_raises_scenario_error_naming_the_field(name: str) -> None:
    path = BAD / name
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert err.field == EXPECTED[name]
    _assert_well_formed(err, str(path))
    assert FIX_HINT.search(err.message), f"no fix hint in {err.message!r}"


def test_tab_indentation_is_named_as_the_fix() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(BAD / "yaml_tabs.yaml")
    assert "indent with spaces, not tabs" in info.value.message


def test_source_is_the_path_as_given(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "x.yaml"
    target.parent.mkdir()
    target.write_text("drones: []\n", encoding="utf-8")
    for given_path in (target, str(target)):
        with pytest.raises(ScenarioError) as info:
            load_scenario(given_path)
        assert info.value.source == str(target)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    for path in (tmp_path / "nope.yaml", tmp_path):
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
        assert info.value.field == ""
        _assert_well_formed(info.value, str(path))


def test_missing_drones_names_the_field() -> None:
    doc = _minimal()
    del doc["drones"]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, source="mem")
    assert info.value.field == "drones"
    assert "add it" in info.value.message
    _assert_well_formed(info.value, "mem")


def test_unknown_top_level_field_is_named() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**_minimal(), "max_speed": 12.0})
    assert info.value.field == "max_speed"
    assert "remove it" in info.value.message
    _assert_well_formed(info.value, "<scenario>")


@pytest.mark.parametrize(
    ("doc", "field", "hint"),
    [
        ({**_minimal(), "bounds": [100, 0, 0, 100]}, "bounds", "swap"),
        ({**_minimal(), "limits": {"cruise_speed": 15}}, "limits", "lower cruise_speed"),
        ({**_minimal(), "arrival_time": -1}, "arrival_time", "use a positive number"),
        (
            {**_minimal(), "drones": [{"id": "A", "start": [10, 10], "radius": True}]},
            "drones[0].radius",
            "use a number",
        ),
        (
            {**_minimal(), "goals": [{"id": "G", "position": [500, 90]}]},
            "goals[0].position",
            "move it inside",
        ),
    ],
)
def test_error_messages_carry_a_fix(doc: dict[str, Any], field: str, hint: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == field
    assert hint in info.value.message


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({**_minimal(), "origin": {"lat": math.nan, "lon": 3.0}}, "origin.lat"),
        ({**_minimal(), "origin": {"lat": 1.0, "lon": -math.inf}}, "origin.lon"),
        ({**_minimal(), "drones": [{"id": "A", "start": [10, 10], "radius": "nan"}]},
         "drones[0].radius"),
        ({**_minimal(), "limits": {"max_speed": math.inf}}, "limits.max_speed"),
    ],
)
def test_a_number_that_is_not_finite_is_named_so_not_out_of_range(doc: dict[str, Any],
                                                                  field: str) -> None:
    # pydantic checks the bound first, and NaN is neither above nor below it: the message
    # must not say "use a larger number" for a value no number fixes by being larger
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == field
    assert "finite number; use a finite number" in info.value.message
    assert "larger" not in info.value.message and "smaller" not in info.value.message


@pytest.mark.parametrize("data", [None, [], "bounds", 3, 2.5, True, b"x"])
def test_non_mapping_documents_are_rejected(data: Any) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert info.value.field == ""
    _assert_well_formed(info.value, "<scenario>")


def test_yaml_exponent_without_dot_is_a_number(tmp_path: Path) -> None:
    # PyYAML (YAML 1.1) reads 1e3 as the string "1e3"; the loader must still take it as 1000 m
    path = tmp_path / "exp.yaml"
    path.write_text(
        "bounds: [0, 0, 1e3, 1e3]\ndrones: [{id: A, start: [1e1, 1e1]}]\n"
        "goals: [{id: G, position: [9e2, 9e2]}]\n",
        encoding="utf-8",
    )
    sc = load_scenario(path)
    assert sc.bounds == (0.0, 0.0, 1000.0, 1000.0)
    assert sc.goals[0].position == (900.0, 900.0)


# -- valid scenarios ---------------------------------------------------------------------------


def test_packaged_scenarios_load() -> None:
    names = packaged_scenarios()
    assert "paper" in names
    for name in names:
        sc = packaged_scenario(name)
        assert isinstance(sc, Scenario)
        assert len(sc.drones) >= 1 and len(sc.goals) >= 1


def test_packaged_paper_is_the_papers_setup() -> None:
    sc = packaged_scenario("paper")
    assert sc.bounds == (0.0, 0.0, 800.0, 800.0)
    assert len(sc.drones) == 5 and len(sc.goals) == 3
    assert np.all(sc.drone_radii == 3.0)


def test_unknown_packaged_scenario() -> None:
    with pytest.raises(ScenarioError) as info:
        packaged_scenario("no-such-scenario")
    assert "paper" in info.value.message
    assert info.value.field == ""


@pytest.mark.parametrize("stem", ["minimal", "every_field"])
def test_yaml_and_json_forms_parse_equal(stem: str) -> None:
    from_yaml = load_scenario(GOOD / f"{stem}.yaml")
    from_json = load_scenario(GOOD / f"{stem}.json")
    assert from_yaml == from_json
    assert from_yaml.model_dump() == from_json.model_dump()


def test_defaults_of_the_contract() -> None:
    sc = load_scenario(GOOD / "minimal.yaml")
    assert sc.name == "minimal"  # the file stem
    assert sc.zones == ()
    assert sc.drones[0].radius == 3.0
    assert sc.goals[0].arrival_radius == 10.0
    assert (sc.limits.cruise_speed, sc.limits.max_speed, sc.limits.max_acceleration) == (
        10.0,
        15.0,
        4.0,
    )
    assert sc.arrival_time is None and sc.origin is None
    assert sc.altitude == 30.0


def test_every_field_is_read() -> None:
    sc = load_scenario(GOOD / "every_field.yaml")
    assert sc.arrival_time == 95.0 and sc.altitude == 45.0
    assert sc.origin is not None and sc.origin.lat == 47.397
    assert sc.limits.max_speed == 12.0
    assert len(sc.zones) == 2 and sc.drones[1].radius == 3.0


def test_equality_survives_numpy_views() -> None:
    a, b = packaged_scenario("paper"), packaged_scenario("paper")
    assert a.starts.shape == (5, 2) and b.zone_centers.shape == (15, 2)  # fill the caches
    assert a == b and hash(a) == hash(b)
    assert a != packaged_scenario("ring")


# -- valid but infeasible ----------------------------------------------------------------------


def _reachable_labels(sc: Scenario, cell: float) -> tuple[list[int], list[int]]:
    """Labels of the free-space components holding each start and each goal.

    Free space for drone centres: inside the bounds and at least ``zone.radius + max r_i`` from
    every zone centre, on a grid of ``cell`` [m].  Eight-connected, so a diagonal leak counts
    as a passage: components that stay apart are apart for certain at this resolution.
    """
    xmin, ymin, xmax, ymax = sc.bounds
    xs = np.arange(xmin, xmax + cell / 2, cell)
    ys = np.arange(ymin, ymax + cell / 2, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.ones(gx.shape, dtype=bool)
    r = float(sc.drone_radii.max())
    for (cx, cy), rz in zip(sc.zone_centers, sc.zone_radii, strict=True):
        free &= (gx - cx) ** 2 + (gy - cy) ** 2 >= (rz + r) ** 2
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))

    def label_at(p: np.ndarray) -> int:
        i, j = round((p[0] - xmin) / cell), round((p[1] - ymin) / cell)
        win = labels[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
        return int(win.max())

    return [label_at(p) for p in sc.starts], [label_at(p) for p in sc.goal_positions]


def test_infeasible_readme_states_the_exit_code() -> None:
    text = (INFEASIBLE / "README.md").read_text(encoding="utf-8")
    assert "exit" in text and "3" in text


@pytest.mark.parametrize("name", sorted(p.name for p in INFEASIBLE.glob("*.yaml")))
def test_infeasible_files_are_valid_but_cut_off(name: str) -> None:
    sc = load_scenario(INFEASIBLE / name)
    starts, goals = _reachable_labels(sc, cell=0.5)
    assert all(lab > 0 for lab in starts + goals)
    # some start reaches no goal, or some goal is reached by no start
    cut_off = any(s not in goals for s in starts) or any(g not in starts for g in goals)
    assert cut_off, f"{name}: every start reaches every goal"


def test_there_are_a_few_infeasible_files() -> None:
    assert 3 <= len(list(INFEASIBLE.glob("*.yaml"))) <= 6


# -- property tests: the loader never fails with anything but ScenarioError -------------------

_KEYS = [
    "name", "bounds", "zones", "drones", "goals", "limits", "arrival_time", "altitude",
    "origin", "format", "center", "radius", "id", "start", "position", "arrival_radius",
    "cruise_speed", "max_speed", "max_acceleration", "lat", "lon", "alt",
]  # fmt: skip

_leaves = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.sampled_from([10**400, -(10**400), 1e308, -1e308, 0, -1, 5e-324, 2**63]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["", "nan", "inf", "-1e999", "1e3", "swarmsync.scenario/1", "D1", "yes"]),
)
_json_values = st.recursive(
    _leaves,
    lambda kids: (
        st.lists(kids, max_size=4)
        | st.dictionaries(st.sampled_from(_KEYS) | st.text(max_size=6), kids, max_size=4)
    ),
    max_leaves=12,
)


def _base_documents() -> list[dict[str, Any]]:
    docs = [_minimal(), scenario_to_dict(packaged_scenario("paper"))]
    docs.append(yaml.safe_load((GOOD / "every_field.yaml").read_text(encoding="utf-8")))
    return docs


_BASES = _base_documents()


def _mutate(data: st.DataObject, doc: dict[str, Any]) -> dict[str, Any]:
    """Apply one random edit somewhere in ``doc`` (a deep copy): drop, replace, add, duplicate."""
    doc = copy.deepcopy(doc)
    node: Any = doc
    while True:
        keys = list(node.keys()) if isinstance(node, dict) else list(range(len(node)))
        if not keys:
            break
        key = data.draw(st.sampled_from(keys))
        child = node[key]
        if isinstance(child, dict | list) and data.draw(st.booleans()):
            node = child
            continue
        op = data.draw(st.sampled_from(["drop", "replace", "add", "duplicate", "wrap"]))
        if op == "drop":
            del node[key]
        elif op == "replace":
            node[key] = data.draw(_json_values)
        elif op == "wrap":
            node[key] = [child]
        elif op == "duplicate" and isinstance(node, list):
            node.insert(key, copy.deepcopy(child))
        elif isinstance(node, dict):
            node[data.draw(st.sampled_from(_KEYS) | st.text(max_size=6))] = data.draw(_json_values)
        else:
            node.append(data.draw(_json_values))
        return doc
    # an empty container: fill it
    if isinstance(node, dict):
        node[data.draw(st.sampled_from(_KEYS))] = data.draw(_json_values)
    else:
        node.append(data.draw(_json_values))
    return doc


def _check_mutated_parse(data: st.DataObject) -> None:
    doc = data.draw(st.sampled_from(_BASES))
    for _ in range(data.draw(st.integers(min_value=1, max_value=4))):
        doc = _mutate(data, doc)
    try:
        sc = parse_scenario(doc, source="<fuzz>")
    except ScenarioError as err:
        _assert_well_formed(err, "<fuzz>")
        return
    assert isinstance(sc, Scenario)
    # whatever was accepted is finite, positive where required, and inside the bounds
    assert all(math.isfinite(v) for v in sc.bounds)
    assert np.all(sc.drone_radii > 0) and np.all(np.isfinite(sc.starts))


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_documents_parse_or_raise_scenario_error(data: st.DataObject) -> None:
    _check_mutated_parse(data)


@pytest.mark.slow
@settings(max_examples=2000, deadline=None)
@given(st.data())
def test_mutated_documents_parse_or_raise_scenario_error_long(data: st.DataObject) -> None:
    _check_mutated_parse(data)


_TOKENS = [
    "bounds:", "drones:", "goals:", "zones:", "limits:", "origin:", "id:", "start:", "radius:",
    "position:", " ", "  ", "\n", "\t", "-", "- ", ":", ": ", ",", "[", "]", "{", "}", '"', "'",
    "0", "1", "-3", "800", "1.5", "1e999", ".nan", ".inf", "-.inf", "NaN", "Infinity", "null",
    "true", "yes", "&a ", "*a", "!!binary ", "!!python/object:os.system ", "!!set ", "? ",
    "---", "...", "%YAML 1.1\n", "|", ">", "#", "\x00", "\ufeff", "é", "\u2028",
]  # fmt: skip

_SUFFIXES = st.sampled_from([".yaml", ".yml", ".json"])


def _valid_texts() -> list[str]:
    paper = scenario_to_dict(packaged_scenario("paper"))
    return [
        yaml.safe_dump(paper, sort_keys=False),
        json.dumps(paper),
        (GOOD / "every_field.yaml").read_text(encoding="utf-8"),
    ]


_VALID_TEXTS = _valid_texts()


@st.composite
def _corrupted_text(draw: st.DrawFn) -> bytes:
    text = draw(st.sampled_from(_VALID_TEXTS))
    for _ in range(draw(st.integers(min_value=1, max_value=5))):
        i = draw(st.integers(min_value=0, max_value=len(text)))
        j = draw(st.integers(min_value=i, max_value=min(len(text), i + 40)))
        text = text[:i] + draw(st.sampled_from(["", *_TOKENS]) | st.text(max_size=5)) + text[j:]
    return text.encode("utf-8", errors="surrogatepass")


_file_contents = st.one_of(
    st.binary(max_size=400),
    st.text(max_size=300).map(lambda s: s.encode("utf-8", errors="surrogatepass")),
    st.lists(st.sampled_from(_TOKENS), max_size=80).map(lambda t: "".join(t).encode("utf-8")),
    _corrupted_text(),
)


def _check_random_file(folder: Path, content: bytes, suffix: str) -> None:
    path = folder / f"fuzz{suffix}"
    path.write_bytes(content)
    try:
        sc = load_scenario(path)
    except ScenarioError as err:
        _assert_well_formed(err, str(path))
        return
    assert isinstance(sc, Scenario)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(content=_file_contents, suffix=_SUFFIXES)
def test_random_files_load_or_raise_scenario_error(
    tmp_path_factory: pytest.TempPathFactory, content: bytes, suffix: str
) -> None:
    _check_random_file(tmp_path_factory.mktemp("fuzz", numbered=True), content, suffix)


@pytest.mark.slow
@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(content=_file_contents, suffix=_SUFFIXES)
def test_random_files_load_or_raise_scenario_error_long(
    tmp_path_factory: pytest.TempPathFactory, content: bytes, suffix: str
) -> None:
    _check_random_file(tmp_path_factory.mktemp("fuzz", numbered=True), content, suffix)


# -- repeated keys and binary values: refused, never resolved silently -------------------------

_ONE_DRONE_YAML = """\
bounds: [0, 0, 100, 100]
drones:
  - {id: A, start: [10, 10]}
goals:
  - {id: G, position: [90, 90]}
"""

_TWO_DRONES_REPEATED_START_YAML = """\
bounds: [0, 0, 100, 100]
drones:
  - {id: A, start: [10, 10]}
  - id: B
    start: [30, 30]
    start: [40, 40]
goals:
  - {id: G, position: [90, 90]}
"""


def _load_text(folder: Path, text: str, suffix: str) -> ScenarioError:
    """Write ``text`` to a scenario file, load it and return the ScenarioError it must raise."""
    path = folder / f"scenario{suffix}"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    _assert_well_formed(info.value, str(path))
    return info.value


def test_repeated_top_level_key_in_yaml_is_refused(tmp_path: Path) -> None:
    # without the check the second bounds silently wins and the file loads
    err = _load_text(tmp_path, _ONE_DRONE_YAML + "bounds: [0, 0, 200, 200]\n", ".yaml")
    assert err.field == "bounds"
    assert err.message == "key 'bounds' appears twice (lines 1 and 6); keep one"


def test_repeated_top_level_key_in_json_is_refused(tmp_path: Path) -> None:
    text = json.dumps(_minimal())[:-1] + ', "bounds": [0, 0, 200, 200]}'
    err = _load_text(tmp_path, text, ".json")
    assert err.field == "bounds"
    assert err.message == "key 'bounds' appears twice; keep one"


def test_repeated_key_inside_a_drone_is_refused_in_yaml(tmp_path: Path) -> None:
    err = _load_text(tmp_path, _TWO_DRONES_REPEATED_START_YAML, ".yaml")
    assert err.field == "drones[1].start"
    assert err.message == "key 'start' appears twice (lines 5 and 6); keep one"


def test_repeated_key_inside_a_drone_is_refused_in_json(tmp_path: Path) -> None:
    doc = _minimal()
    doc["drones"].append({"id": "B", "start": [30, 30]})
    text = json.dumps(doc).replace('"start": [30, 30]', '"start": [30, 30], "start": [40, 40]')
    err = _load_text(tmp_path, text, ".json")
    assert err.field == "drones[1].start"
    assert "'start' appears twice" in err.message


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ("limits: {max_speed: 20, cruise_speed: 5, max_speed: 30}\n", "limits.max_speed"),
        ("origin: {lat: 47.4, lon: 8.5, lat: 47.5}\n", "origin.lat"),
        ("zones: [{center: [50, 50], radius: 5, radius: 6}]\n", "zones[0].radius"),
    ],
)
def test_repeated_key_at_any_depth_is_refused(tmp_path: Path, extra: str, field: str) -> None:
    err = _load_text(tmp_path, _ONE_DRONE_YAML + extra, ".yaml")
    assert err.field == field
    assert f"{field.rsplit('.', 1)[-1]!r} appears twice (both on line 6); keep one" in err.message


def test_keys_written_differently_but_equal_are_one_key(tmp_path: Path) -> None:
    err = _load_text(tmp_path, _ONE_DRONE_YAML + "'bounds': [0, 0, 200, 200]\n", ".yaml")
    assert err.field == "bounds"


def test_overriding_a_merged_key_is_not_a_repeat(tmp_path: Path) -> None:
    text = _ONE_DRONE_YAML.replace(
        "  - {id: A, start: [10, 10]}\n",
        "  - &a {id: A, start: [10, 10], radius: 2}\n  - {<<: *a, id: B, start: [30, 30]}\n",
    )
    path = tmp_path / "merge.yaml"
    path.write_text(text, encoding="utf-8")
    sc = load_scenario(path)
    assert sc.drone_ids == ["A", "B"]
    assert sc.drones[1].start == (30.0, 30.0) and sc.drones[1].radius == 2.0


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("{id: A,", "{id: !!binary aGVsbG8=,", "drones[0].id"),  # b"hello"
        ("{id: G,", "{id: !!binary aGVsbG8=,", "goals[0].id"),
        ("bounds:", "name: !!binary aGVsbG8=\nbounds:", "name"),
    ],
)
def test_binary_text_is_refused(tmp_path: Path, old: str, new: str, field: str) -> None:
    # pydantic's lax str decodes bytes: without strict ids this loads with the id "hello"
    err = _load_text(tmp_path, _ONE_DRONE_YAML.replace(old, new), ".yaml")
    assert err.field == field
    assert err.message.startswith("is binary data (a !!binary value), not text")
    assert FIX_HINT.search(err.message)


def test_binary_number_is_refused(tmp_path: Path) -> None:
    # b"1.5": lax float parsing would read it as a 1.5 m radius
    text = _ONE_DRONE_YAML.replace("start: [10, 10]}", "start: [10, 10], radius: !!binary MS41}")
    err = _load_text(tmp_path, text, ".yaml")
    assert err.field == "drones[0].radius"
    assert "binary data" in err.message


def test_binary_id_in_memory_is_refused() -> None:
    doc = _minimal()
    doc["drones"][0]["id"] = b"A"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, source="mem")
    assert info.value.field == "drones[0].id"
    assert "binary" in info.value.message


def test_a_world_far_from_its_origin_is_refused() -> None:
    # at 1e15 m a double holds positions to an eighth of a metre: not a local frame
    doc = {"bounds": [1e15, 1e15, 1e15 + 800, 1e15 + 800], "zones": [],
           "drones": [{"id": "A", "start": [1e15 + 10, 1e15 + 10]}],
           "goals": [{"id": "G", "position": [1e15 + 700, 1e15 + 700]}]}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == "bounds" and "origin" in info.value.message


def test_a_forced_arrival_time_over_three_hours_is_refused() -> None:
    doc = {**scenario_to_dict(packaged_scenario("paper")), "arrival_time": 20_000.0}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == "arrival_time"


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="no named pipes")
def test_a_pipe_is_refused_without_blocking(tmp_path: Path) -> None:
    import os

    pipe = tmp_path / "scenario.yaml"
    os.mkfifo(pipe)  # reading it would wait for a writer forever
    with pytest.raises(ScenarioError) as info:
        load_scenario(pipe)
    assert "regular file" in info.value.message


@pytest.mark.parametrize(("where", "value"), [("drone", "A\nB"), ("goal", "G\t1"),
                                             ("name", "paper\r")])
def test_ids_and_names_hold_no_control_characters(where: str, value: str) -> None:
    doc = scenario_to_dict(packaged_scenario("paper"))
    if where == "name":
        doc["name"], field = value, "name"
    else:
        doc[f"{where}s"][1]["id"], field = value, f"{where}s[1].id"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == field and "control character" in info.value.message


@pytest.mark.parametrize(("field", "value"), [("altitude", 1e300), ("origin", 1e300),
                                              ("origin", -1e7)])
def test_altitudes_stay_in_the_atmosphere(field: str, value: float) -> None:
    doc = scenario_to_dict(packaged_scenario("paper"))
    if field == "origin":
        doc["origin"] = {**doc["origin"], "alt": value}
        field = "origin.alt"
    else:
        doc[field] = value
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.field == field


def test_the_json_schema_holds_the_bounds_the_loader_holds() -> None:
    # pydantic left bounds of annotated numbers as "gt"/"le", which validators ignore: a
    # radius of -5 passed the printed schema
    jsonschema = pytest.importorskip("jsonschema")
    from swarmsync.scenario import scenario_json_schema

    schema = scenario_json_schema()
    doc = scenario_to_dict(packaged_scenario("paper"))
    jsonschema.validate({**doc, "format": "swarmsync.scenario/1"}, schema)
    bad = copy.deepcopy(doc)
    bad["drones"][0]["radius"] = -5.0
    for wrong in (bad, {**doc, "arrival_time": 1e9}, {**doc, "altitude": -1.0}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(wrong, schema)
        with pytest.raises(ScenarioError):
            parse_scenario(wrong)


def test_a_schema_pointer_for_editors_is_allowed_and_ignored() -> None:
    """``"$schema": "scenario.schema.json"`` (what an editor reads to check the file against
    ``swarmsync schema``'s output) is valid for the schema and for the loader, which
    ignores it; once it was an unknown field."""
    jsonschema = pytest.importorskip("jsonschema")
    from swarmsync.scenario import scenario_json_schema

    doc = scenario_to_dict(packaged_scenario("paper"))
    pointed = {"$schema": "scenario.schema.json", **doc}
    jsonschema.validate(pointed, scenario_json_schema())
    assert parse_scenario(pointed) == parse_scenario(doc)


def test_loaders_refuse_what_is_no_path() -> None:
    """``load_scenario(123)`` and ``load_plan(None)`` name the function and what it takes
    (the TypeError came from inside ``pathlib``: "expected str, bytes or os.PathLike")."""
    from swarmsync.plan import load_plan

    with pytest.raises(TypeError, match=r"load_scenario\(\) takes a path \(str or Path\) as "
                                        r"path, got int"):
        load_scenario(123)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"load_plan\(\) takes a path \(str or Path\) as path, "
                                        r"got NoneType"):
        load_plan(None)  # type: ignore[arg-type]
