"""The plan loader turns every broken ``swarmsync.plan/1`` file into one PlanFileError that
names the field (found by fuzzing ``swarmsync verify``: none of these may crash or pass)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarmsync as ss
from factories import open_field
from swarmsync.errors import PlanFileError

RAW = "__raw__"
"""A string value that :func:`_write` replaces by raw JSON text (for what json.dumps cannot
write: ``1e400``, a 401-digit integer, a repeated key)."""


@pytest.fixture(scope="module")
def planned() -> tuple[ss.Scenario, ss.Plan]:
    sc = open_field([(50, 50), (300, 60)], [(350, 350), (60, 300)])
    return sc, ss.plan(sc)


@pytest.fixture
def doc(planned: tuple[ss.Scenario, ss.Plan]) -> dict[str, Any]:
    """A valid plan document of two drones (a fresh copy per test, to mutate)."""
    return copy.deepcopy(planned[1].to_dict())


def _write(tmp_path: Path, doc: dict[str, Any], raw: str = "") -> Path:
    text = json.dumps(doc)  # NaN and inf are written as the JSON extensions NaN, Infinity
    if raw:
        assert text.count(f'"{RAW}"') == 1
        text = text.replace(f'"{RAW}"', raw)
    path = tmp_path / "plan.json"
    path.write_text(text, encoding="utf-8")
    return path


def _error(tmp_path: Path, doc: dict[str, Any], raw: str = "") -> PlanFileError:
    path = _write(tmp_path, doc, raw)
    with pytest.raises(PlanFileError) as info:
        ss.load_plan(path)
    err = info.value
    assert str(err).startswith(f"{path}: ") and "\n" not in str(err)
    return err


NOT_FINITE = ["NaN", "Infinity", "-Infinity", "1e400",
              pytest.param("1" + "0" * 400, id="401-digit-integer")]


def test_the_valid_document_loads(tmp_path: Path, doc: dict[str, Any]) -> None:
    # the baseline of every test below: only the mutation makes the file invalid
    assert len(ss.load_plan(_write(tmp_path, doc)).drones) == 2


@pytest.mark.parametrize("raw", [*NOT_FINITE, "0", "-0.0", "-95"])
def test_arrival_time_must_be_a_positive_finite_number(tmp_path: Path, doc: dict[str, Any],
                                                       raw: str) -> None:
    doc["arrival_time"] = RAW
    err = _error(tmp_path, doc, raw)
    assert err.field == "arrival_time"
    assert "a positive finite number" in err.message


@pytest.mark.parametrize("raw", NOT_FINITE)
@pytest.mark.parametrize(("piece", "key"), [(0, "t0"), (0, "t1"), (3, "t0"), (-1, "t1")])
def test_piece_times_must_be_finite(tmp_path: Path, doc: dict[str, Any], piece: int, key: str,
                                    raw: str) -> None:
    pieces = doc["drones"][1]["pieces"]
    pieces[piece][key] = RAW
    err = _error(tmp_path, doc, raw)
    assert err.field == f"drones[1].pieces[{piece % len(pieces)}].{key}"
    assert "finite" in err.message and "increase" not in err.message


def test_the_first_piece_starts_at_zero(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["drones"][0]["pieces"][0]["t0"] = 0.5
    err = _error(tmp_path, doc)
    assert err.field == "drones[0].pieces[0].t0"
    assert "start at 0" in err.message


def test_the_last_piece_ends_at_the_arrival_time(tmp_path: Path, doc: dict[str, Any]) -> None:
    pieces = doc["drones"][1]["pieces"]
    pieces[-1]["t1"] = doc["arrival_time"] + 1.0
    err = _error(tmp_path, doc)
    assert err.field == f"drones[1].pieces[{len(pieces) - 1}].t1"
    assert "arrival_time" in err.message


def test_times_within_the_tolerance_load_unchanged(tmp_path: Path, doc: dict[str, Any]) -> None:
    # 1e-6 relative to the arrival time: rounding by another writer is not an error
    eps = 1e-8 * doc["arrival_time"]
    doc["drones"][0]["pieces"][0]["t0"] = eps
    doc["drones"][0]["pieces"][-1]["t1"] = doc["arrival_time"] - eps
    breaks = ss.load_plan(_write(tmp_path, doc)).drones[0].trajectory.breaks
    assert breaks[0] == eps and breaks[-1] == doc["arrival_time"] - eps


def test_pieces_must_join(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["drones"][0]["pieces"][3]["t0"] += 0.5
    err = _error(tmp_path, doc)
    assert err.field == "drones[0].pieces[3].t0"
    assert "join" in err.message


def test_piece_times_must_increase(tmp_path: Path, doc: dict[str, Any]) -> None:
    pieces = doc["drones"][0]["pieces"]
    pieces[2]["t1"] = pieces[3]["t0"] = pieces[2]["t0"]
    err = _error(tmp_path, doc)
    assert err.field == "drones[0].pieces[2].t1"
    assert "piece times must increase" in err.message


@pytest.mark.parametrize("stats", [[1, 2], "fast", 3, True])
def test_stats_must_be_an_object(tmp_path: Path, doc: dict[str, Any], stats: Any) -> None:
    doc["stats"] = stats
    err = _error(tmp_path, doc)
    assert err.field == "stats"
    assert "must be an object" in err.message


@pytest.mark.parametrize("drop", [False, True])
def test_null_or_missing_stats_mean_none(tmp_path: Path, doc: dict[str, Any],
                                         drop: bool) -> None:
    if drop:
        del doc["stats"]
    else:
        doc["stats"] = None
    assert ss.load_plan(_write(tmp_path, doc)).stats == {}


def test_deeply_nested_json_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    path.write_text('{"format": "swarmsync.plan/1", "x": ' + "[" * 100_000, encoding="utf-8")
    with pytest.raises(PlanFileError, match="nested too deeply"):
        ss.load_plan(path)


def test_an_integer_too_long_to_read_is_refused(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["arrival_time"] = RAW
    err = _error(tmp_path, doc, "9" * 5000)  # beyond Python's int-from-text limit
    assert "5000 digits" in err.message and "set_int_max_str_digits" not in err.message


def test_a_plan_needs_a_drone(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["drones"] = []
    err = _error(tmp_path, doc)
    assert err.field == "drones"
    assert "at least one drone" in err.message


@pytest.mark.parametrize("n_points", [0, 1, 2, 3])
def test_pieces_below_degree_three_are_refused(tmp_path: Path, doc: dict[str, Any],
                                               n_points: int) -> None:
    for pc in doc["drones"][1]["pieces"]:
        pc["control_points"] = pc["control_points"][:n_points]
    err = _error(tmp_path, doc)
    assert err.field == "drones[1].pieces[0].control_points"
    assert "at least 4" in err.message


def test_the_least_degree_accepted_can_be_verified(tmp_path: Path, doc: dict[str, Any],
                                                   planned: tuple[ss.Scenario, ss.Plan]) -> None:
    # degree 3 (cubic pieces along each piece's chord) loads and the verifier judges it
    # instead of crashing on a derivative without control points
    for d in doc["drones"]:
        for pc in d["pieces"]:
            ends = np.array(pc["control_points"])[[0, -1]]
            pc["control_points"] = np.linspace(ends[0], ends[1], 4).tolist()
    plan = ss.load_plan(_write(tmp_path, doc))
    assert {d.trajectory.degree for d in plan.drones} == {3}
    report = ss.verify_plan(planned[0], plan)
    assert not report.ok  # the chords have corners: the velocity jumps between pieces
    assert "continuity" in {v.kind for v in report.violations}


def test_pieces_of_one_drone_share_a_degree(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["drones"][0]["pieces"][4]["control_points"].pop()
    err = _error(tmp_path, doc)
    assert err.field == "drones[0].pieces[4].control_points"
    assert "same degree" in err.message


@pytest.mark.parametrize("raw", [*NOT_FINITE, "0", "-3"])
def test_radius_must_be_a_positive_finite_number(tmp_path: Path, doc: dict[str, Any],
                                                 raw: str) -> None:
    doc["drones"][1]["radius"] = RAW
    err = _error(tmp_path, doc, raw)
    assert err.field == "drones[1].radius"
    assert "a positive finite number" in err.message


@pytest.mark.parametrize(("where", "value", "kind"), [
    ("control_points", [[True, False]] * 6, "true/false"),
    ("control_points", [[1.0, 2.0]] * 5 + [[1.0, True]], "true/false"),  # numpy: float64
    ("control_points", [[1.0, 2.0]] * 5 + [[1.0, "2.5"]], "a string"),  # numpy: 2.5
    ("arrival_point", [True, 300.0], "true/false"),
    ("path", [[50.0, 50.0], [0, False]], "true/false"),
    ("path", [[50.0, 50.0], [None, 1.0]], "null"),
])
def test_coordinates_must_be_numbers(tmp_path: Path, doc: dict[str, Any], where: str,
                                     value: list, kind: str) -> None:
    d = doc["drones"][0]
    if where == "control_points":
        d["pieces"][2]["control_points"] = value
        field = "drones[0].pieces[2].control_points"
    else:
        d[where] = value
        field = f"drones[0].{where}"
    err = _error(tmp_path, doc)
    assert err.field == field
    assert err.message == f"coordinates must be numbers, not {kind}"


@pytest.mark.parametrize("raw", ["NaN", "Infinity", "1e400"])
def test_coordinates_must_be_finite(tmp_path: Path, doc: dict[str, Any], raw: str) -> None:
    doc["drones"][1]["pieces"][5]["control_points"][2][1] = RAW
    err = _error(tmp_path, doc, raw)
    assert err.field == "drones[1].pieces[5].control_points"
    assert "finite" in err.message


@pytest.mark.parametrize(("old", "new", "field"), [
    pytest.param('"arrival_time": ', '"arrival_time": 1.0, "arrival_time": ', "arrival_time",
                 id="top-level"),
    pytest.param('"t0": ', '"t0": 0.0, "t0": ', "drones[0].pieces[0].t0", id="in-a-piece"),
])
def test_duplicate_keys_are_refused(tmp_path: Path, doc: dict[str, Any], old: str, new: str,
                                    field: str) -> None:
    path = _write(tmp_path, doc)
    path.write_text(path.read_text(encoding="utf-8").replace(old, new, 1), encoding="utf-8")
    with pytest.raises(PlanFileError) as info:
        ss.load_plan(path)
    assert info.value.field == field
    assert "duplicate key" in info.value.message


def test_drone_ids_must_be_unique(tmp_path: Path, doc: dict[str, Any]) -> None:
    doc["drones"][1]["id"] = doc["drones"][0]["id"]
    err = _error(tmp_path, doc)
    assert err.field == "drones[1].id"
    assert "unique" in err.message and repr(doc["drones"][0]["id"]) in err.message


def test_a_planned_plan_round_trips(tmp_path: Path, planned: tuple[ss.Scenario, ss.Plan]) -> None:
    sc, plan = planned
    back = ss.load_plan(ss.save_plan(plan, tmp_path / "plan.json"))
    assert (back.scenario, back.arrival_time, back.stats) == (plan.scenario, plan.arrival_time,
                                                              plan.stats)
    assert len(back.drones) == len(plan.drones)
    for a, b in zip(back.drones, plan.drones, strict=True):
        assert (a.id, a.goal, a.radius) == (b.id, b.goal, b.radius)
        for name in ("arrival_point", "path"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(a.trajectory.breaks, b.trajectory.breaks)
        np.testing.assert_array_equal(a.trajectory.control_points, b.trajectory.control_points)
    assert ss.verify_plan(sc, back).ok


def test_coordinates_must_lie_in_a_local_frame(tmp_path: Path, doc: dict[str, Any]) -> None:
    # 1e300 is finite, but its squared distances overflow in the verifier and the MPC
    doc["drones"][1]["pieces"][2]["control_points"][1] = [1e300, 0.0]
    err = _error(tmp_path, doc)
    assert err.field == "drones[1].pieces[2].control_points"
    assert "origin" in err.message


def test_an_arrival_time_over_three_hours_is_refused(tmp_path: Path,
                                                     doc: dict[str, Any]) -> None:
    scale = 20_000.0 / doc["arrival_time"]  # the same flights, slowed down to 20,000 s
    doc["arrival_time"] = 20_000.0
    for drone in doc["drones"]:
        for piece in drone["pieces"]:
            piece["t0"] *= scale
            piece["t1"] *= scale
    err = _error(tmp_path, doc)
    assert err.field == "arrival_time" and "three hours" in err.message


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="no named pipes")
def test_a_pipe_is_refused_without_blocking(tmp_path: Path) -> None:
    import os

    pipe = tmp_path / "plan.json"
    os.mkfifo(pipe)  # reading it would wait for a writer forever
    with pytest.raises(PlanFileError) as info:
        ss.load_plan(pipe)
    assert "regular file" in str(info.value)
