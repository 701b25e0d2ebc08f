"""Exports: Crazyswarm polynomials are exact, QGC missions and GeoJSON follow their formats."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarmsync.pipeline
import swarmsync.scenario
from swarmsync.bezier import BezierTrajectory, elevation_matrix
from swarmsync.errors import ScenarioError, SwarmsyncError
from swarmsync.export import (
    ExportError,
    export,
    geojson_document,
    write_crazyswarm,
    write_csv,
    write_geojson,
    write_qgc,
)
from swarmsync.export.crazyswarm import CRAZYSWARM_HEADER, bezier_to_monomial
from swarmsync.plan import DronePlan, Plan
from swarmsync.scenario import Scenario


@pytest.fixture(scope="module")
def plan(paper_result: swarmsync.pipeline.PlanResult) -> Plan:
    """The paper plan, planned once per session (``paper`` and ``paper_result`` are in
    conftest.py)."""
    return paper_result.plan


def _line_plan(ids: list[str], degree: int = 5, duration: float = 8.0) -> Plan:
    """Drones flying straight lines at constant speed (equally spaced control points)."""
    drones = []
    for k, ident in enumerate(ids):
        a, b = np.array([10.0 * k, 0.0]), np.array([10.0 * k + 40.0, 30.0])
        cps = a + np.linspace(0.0, 1.0, degree + 1)[:, None] * (b - a)
        traj = BezierTrajectory(breaks=np.array([0.0, duration]), control_points=cps[None])
        drones.append(DronePlan(id=ident, goal="G1", radius=1.0, arrival_point=b,
                                path=np.array([a, b]), trajectory=traj))
    return Plan(scenario="lines", arrival_time=duration, drones=tuple(drones))


def _no_temporaries(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]


# -- Crazyswarm ------------------------------------------------------------------------------


def _read_polynomials(path: Path) -> np.ndarray:
    assert path.read_text().splitlines()[0] == CRAZYSWARM_HEADER
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    assert rows.shape[1] == 33
    return rows


def _eval_polynomials(rows: np.ndarray, t: np.ndarray, order: int = 0) -> np.ndarray:
    """Evaluate a Crazyswarm table at absolute times ``t``: (T, 4) for x, y, z, yaw."""
    starts = np.concatenate([[0.0], np.cumsum(rows[:, 0])[:-1]])
    k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(rows) - 1)
    s = t - starts[k]
    out = np.empty((len(t), 4))
    for axis in range(4):
        coeffs = rows[:, 1 + 8 * axis : 9 + 8 * axis]
        for _ in range(order):
            coeffs = coeffs[:, 1:] * np.arange(1, coeffs.shape[1])
        powers = s[:, None] ** np.arange(coeffs.shape[1])
        out[:, axis] = np.einsum("tk,tk->t", coeffs[k], powers)
    return out


def test_crazyswarm_polynomials_reproduce_the_plan_to_a_micrometre(
    plan: Plan, paper: Scenario, tmp_path: Path
) -> None:
    files = write_crazyswarm(plan, tmp_path, paper)
    assert [p.name for p in files] == [f"{d.id}.csv" for d in plan.drones]
    t = np.linspace(0.0, plan.arrival_time, 1000)
    for d, path in zip(plan.drones, files, strict=True):
        rows = _read_polynomials(path)
        assert len(rows) == d.trajectory.n_pieces
        np.testing.assert_allclose(rows[:, 0], np.diff(d.trajectory.breaks), rtol=0, atol=1e-12)
        assert math.isclose(rows[:, 0].sum(), plan.arrival_time, abs_tol=1e-9)
        got = _eval_polynomials(rows, t)
        assert np.max(np.abs(got[:, :2] - d.trajectory.evaluate(t))) < 1e-6
        assert np.all(got[:, 2] == paper.altitude) and np.all(got[:, 3] == 0.0)
        vel = _eval_polynomials(rows, t, order=1)[:, :2]
        assert np.max(np.abs(vel - d.trajectory.evaluate(t, 1))) < 1e-6
    _no_temporaries(tmp_path)


def test_a_straight_bezier_line_is_a_first_order_polynomial() -> None:
    pl = _line_plan(["D1"], degree=7, duration=8.0)
    coeffs = bezier_to_monomial(pl.drones[0].trajectory)[0]  # (8, 2)
    np.testing.assert_allclose(coeffs[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(coeffs[1], [40.0 / 8.0, 30.0 / 8.0], atol=1e-12)  # m/s
    np.testing.assert_allclose(coeffs[2:], 0.0, atol=1e-10)


def test_elevated_pieces_convert_to_the_same_polynomial() -> None:
    rng = np.random.default_rng(3)
    cps = rng.uniform(-50, 50, size=(2, 4, 2))
    low = BezierTrajectory(breaks=np.array([0.0, 1.5, 4.0]), control_points=cps)
    high = BezierTrajectory(breaks=low.breaks,
                            control_points=np.einsum("ij,kjd->kid", elevation_matrix(3, 7), cps))
    a, b = bezier_to_monomial(low), bezier_to_monomial(high)
    np.testing.assert_allclose(b[:, :4], a, atol=1e-9)
    np.testing.assert_allclose(b[:, 4:], 0.0, atol=1e-9)


def test_crazyswarm_defaults_to_30_m_and_pads_low_degrees(tmp_path: Path) -> None:
    (path,) = write_crazyswarm(_line_plan(["D1"], degree=3), tmp_path)
    rows = _read_polynomials(path)
    assert rows[0, 17] == 30.0 and np.all(rows[0, 18:] == 0.0)
    assert np.all(rows[0, 5:9] == 0.0) and np.all(rows[0, 13:17] == 0.0)  # x^4.., y^4.. padded


def test_crazyswarm_refuses_degrees_above_seven(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="degree <= 7"):
        write_crazyswarm(_line_plan(["D1"], degree=8), tmp_path)
    assert not list(tmp_path.iterdir())


def test_drone_ids_become_safe_distinct_file_names(tmp_path: Path) -> None:
    files = write_crazyswarm(_line_plan(["a/b", "../x", "A", "a", ".hidden"]), tmp_path / "o")
    names = [p.name for p in files]
    assert names == ["a_b.csv", "x.csv", "A.csv", "a-2.csv", "hidden.csv"]
    assert all(p.parent == tmp_path / "o" for p in files)


def test_an_existing_file_is_not_a_valid_output_folder(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("x")
    with pytest.raises(ExportError, match="is a file"):
        write_csv(_line_plan(["D1"]), target)


# -- CSV samples -----------------------------------------------------------------------------


def test_samples_csv_holds_exact_states_at_the_rate(plan: Plan, tmp_path: Path) -> None:
    (path,) = write_csv(plan, tmp_path)
    assert path.name == "samples.csv"
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["drone", "t", "x", "y", "vx", "vy", "ax", "ay"]
    body = rows[1:]
    for d in plan.drones:
        mine = np.array([[float(v) for v in r[1:]] for r in body if r[0] == d.id])
        t = mine[:, 0]
        assert t[0] == 0.0 and math.isclose(t[-1], plan.arrival_time, abs_tol=1e-6)
        np.testing.assert_allclose(np.diff(t[:-1]), 0.1, atol=2e-6)
        for k in range(3):
            ref = d.trajectory.evaluate(t, k)
            assert np.max(np.abs(mine[:, 1 + 2 * k : 3 + 2 * k] - ref)) < 1e-5
        np.testing.assert_allclose(mine[-1, 3:], 0.0, atol=1e-6)  # at rest on arrival
    assert len(body) == sum(len({r[1] for r in body if r[0] == d.id}) for d in plan.drones)


def test_samples_csv_quotes_awkward_ids_and_follows_the_rate(tmp_path: Path) -> None:
    (path,) = export(_line_plan(['a,"b"']), tmp_path, "csv", rate=4.0)
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    assert {r[0] for r in rows} == {'a,"b"'}
    assert [float(r[1]) for r in rows] == pytest.approx(np.arange(0.0, 8.01, 0.25).tolist())


# -- QGroundControl --------------------------------------------------------------------------


def _expected_waypoint_times(t_end: float, interval: float) -> np.ndarray:
    regular = [k * interval for k in range(1, int(t_end / interval) + 2)
               if k * interval <= t_end - interval / 2]
    return np.array([*regular, t_end])


def test_qgc_missions_follow_the_plan_file_format(
    plan: Plan, paper: Scenario, tmp_path: Path
) -> None:
    pymap3d = pytest.importorskip("pymap3d")
    files = write_qgc(plan, tmp_path, paper)
    assert [p.name for p in files] == [f"{d.id}.plan" for d in plan.drones]
    o = paper.origin
    assert o is not None
    for d, path in zip(plan.drones, files, strict=True):
        doc = json.loads(path.read_text())
        assert doc["fileType"] == "Plan" and doc["version"] == 1
        assert doc["groundStation"] == "QGroundControl"
        mission = doc["mission"]
        assert mission["version"] == 2 and mission["firmwareType"] == 12
        assert mission["vehicleType"] == 2
        assert mission["cruiseSpeed"] > 0 and mission["hoverSpeed"] > 0
        assert len(mission["plannedHomePosition"]) == 3
        items = mission["items"]
        assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
        for it in items:
            assert it["type"] == "SimpleItem" and it["autoContinue"] is True
            assert len(it["params"]) == 7
            if it["command"] == 178:
                assert it["frame"] == 2 and it["params"][0] == 1 and it["params"][1] > 0
            else:
                assert it["frame"] == 3 and it["AltitudeMode"] == 1
                assert {"AMSLAltAboveTerrain", "Altitude"} <= set(it)
        assert items[0]["command"] == 22 and items[-1]["command"] == 21

        # waypoints: the trajectory at the documented times, converted with pymap3d
        t = _expected_waypoint_times(plan.arrival_time, 2.0)
        wps = [it for it in items if it["command"] == 16]
        assert len(wps) == len(t)
        p = d.trajectory.evaluate(t)
        lat, lon, _ = pymap3d.enu2geodetic(p[:, 0], p[:, 1], paper.altitude, o.lat, o.lon, o.alt)
        got = np.array([it["params"][4:6] for it in wps])
        assert np.max(np.abs(got[:, 0] - lat)) < 1e-6 and np.max(np.abs(got[:, 1] - lon)) < 1e-6
        assert all(it["params"][6] == paper.altitude == it["Altitude"] for it in wps)
        land = items[-1]["params"]
        assert land[4:6] == wps[-1]["params"][4:6]  # lands at the arrival point

        # the speed in force on every leg keeps the schedule within the threshold
        legs = np.hypot(*np.diff(np.vstack([d.trajectory.evaluate(0.0), p]), axis=0).T)
        needed = np.maximum(legs / np.diff(np.concatenate([[0.0], t])), 0.5)
        speed, leg = None, 0
        for it in items[1:]:
            if it["command"] == 178:
                speed = it["params"][1]
            elif it["command"] == 16:
                assert speed is not None and abs(speed - needed[leg]) <= 0.5 + 1e-9
                leg += 1

        fence = doc["geoFence"]
        assert fence["version"] == 2 and len(fence["circles"]) == len(paper.zones)
        assert all(c["inclusion"] is False for c in fence["circles"])
        assert [c["circle"]["radius"] for c in fence["circles"]] == list(paper.zone_radii)
        assert fence["polygons"][0]["inclusion"] is True
        assert len(fence["polygons"][0]["polygon"]) == 4
        assert doc["rallyPoints"] == {"points": [], "version": 2}
    _no_temporaries(tmp_path)


def test_qgc_can_loiter_at_the_arrival_point(plan: Plan, paper: Scenario, tmp_path: Path) -> None:
    pytest.importorskip("pymap3d")
    (path, *_) = write_qgc(plan, tmp_path, paper, arrival="loiter", interval=5.0)
    items = json.loads(path.read_text())["mission"]["items"]
    assert items[-1]["command"] == 17 and items[-1]["Altitude"] == paper.altitude


@pytest.mark.parametrize("writer", [write_qgc, write_geojson])
def test_geodetic_exports_need_an_origin(writer: Any, plan: Plan, paper: Scenario,
                                         tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as info:
        writer(plan, tmp_path, None)
    assert info.value.field == "origin"
    with pytest.raises(ScenarioError, match="origin") as info:
        writer(plan, tmp_path, paper.model_copy(update={"origin": None}))
    assert info.value.field == "origin"
    assert not list(tmp_path.iterdir())


def test_missing_pymap3d_is_a_clear_error(plan: Plan, paper: Scenario, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pymap3d", None)  # makes `import pymap3d` fail
    with pytest.raises(SwarmsyncError, match=r"pymap3d.*pip install swarmsync\[geo\]"):
        write_qgc(plan, tmp_path, paper)
    with pytest.raises(ImportError):
        write_geojson(plan, tmp_path, paper)


# -- GeoJSON ---------------------------------------------------------------------------------


def _check_position(pos: Any) -> None:
    assert isinstance(pos, list) and len(pos) in (2, 3), pos
    assert all(isinstance(v, int | float) and math.isfinite(v) for v in pos)
    assert -180.0 <= pos[0] <= 180.0 and -90.0 <= pos[1] <= 90.0


def _signed_area(ring: list[list[float]]) -> float:
    x, y = np.array(ring)[:, 0], np.array(ring)[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _check_geometry(geom: dict[str, Any]) -> None:
    kind, coords = geom["type"], geom["coordinates"]
    if kind == "Point":
        _check_position(coords)
    elif kind in ("LineString", "MultiPoint"):
        assert len(coords) >= (2 if kind == "LineString" else 1)
        for p in coords:
            _check_position(p)
    elif kind == "Polygon":
        assert len(coords) >= 1
        for r, ring in enumerate(coords):
            assert len(ring) >= 4 and ring[0] == ring[-1]  # closed linear ring
            for p in ring:
                _check_position(p)
            area = _signed_area(ring)
            assert area > 0 if r == 0 else area < 0  # exterior CCW, holes CW
    else:
        raise AssertionError(f"unexpected geometry type {kind}")


def _check_rfc7946(doc: Any) -> None:
    """Structural checks of RFC 7946 (sections 3 and 4) for a FeatureCollection."""

    def no_crs(node: Any) -> None:
        if isinstance(node, dict):
            assert "crs" not in node
            for v in node.values():
                no_crs(v)
        elif isinstance(node, list):
            for v in node:
                no_crs(v)

    no_crs(doc)
    assert doc["type"] == "FeatureCollection" and isinstance(doc["features"], list)
    for feat in doc["features"]:
        assert feat["type"] == "Feature"
        assert "geometry" in feat and "properties" in feat
        assert feat["properties"] is None or isinstance(feat["properties"], dict)
        if "id" in feat:
            assert isinstance(feat["id"], str | int | float)
        _check_geometry(feat["geometry"])


def test_geojson_is_rfc7946_with_trajectories_zones_and_goals(
    plan: Plan, paper: Scenario, tmp_path: Path
) -> None:
    pymap3d = pytest.importorskip("pymap3d")
    (path,) = write_geojson(plan, tmp_path, paper)
    assert path.name == "plan.geojson"
    doc = json.loads(path.read_text())
    _check_rfc7946(doc)
    assert doc == geojson_document(plan, paper)
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for f in doc["features"]:
        by_kind.setdefault(f["properties"]["kind"], []).append(f)
    o = paper.origin
    assert o is not None

    lines = by_kind["trajectory"]
    assert [f["properties"]["id"] for f in lines] == [d.id for d in plan.drones]
    for f, d in zip(lines, plan.drones, strict=True):
        assert f["geometry"]["type"] == "LineString"
        assert f["properties"]["goal"] == d.goal
        assert f["properties"]["arrival_time"] == pytest.approx(plan.arrival_time)
        coords = np.array(f["geometry"]["coordinates"])
        assert coords.shape[1] == 3
        e, n, u = pymap3d.geodetic2enu(coords[:, 1], coords[:, 0], coords[:, 2],
                                       o.lat, o.lon, o.alt)
        assert np.hypot(e[-1] - d.arrival_point[0], n[-1] - d.arrival_point[1]) < 1e-3
        assert np.allclose(u, paper.altitude, atol=1e-3)

    zones = by_kind["keep-out zone"]
    assert len(zones) == len(paper.zones)
    for f, c, r in zip(zones, paper.zone_centers, paper.zone_radii, strict=True):
        ring = np.array(f["geometry"]["coordinates"][0])
        assert len(ring) == 65
        e, n, _ = pymap3d.geodetic2enu(ring[:, 1], ring[:, 0], o.alt, o.lat, o.lon, o.alt)
        mid_e, mid_n = 0.5 * (e[1:] + e[:-1]), 0.5 * (n[1:] + n[:-1])
        # the polygon circumscribes the zone: edges touch the circle, vertices lie outside
        assert np.allclose(np.hypot(mid_e - c[0], mid_n - c[1]), r, atol=1e-3)
        assert np.all(np.hypot(e - c[0], n - c[1]) > r)

    goals = by_kind["goal"]
    assert [f["properties"]["id"] for f in goals] == paper.goal_ids
    assert all(f["geometry"]["type"] == "Point" for f in goals)


def test_the_rfc7946_checker_rejects_clockwise_and_open_rings() -> None:
    good = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]]
    _check_geometry({"type": "Polygon", "coordinates": [good]})
    with pytest.raises(AssertionError):
        _check_geometry({"type": "Polygon", "coordinates": [good[::-1]]})
    with pytest.raises(AssertionError):
        _check_geometry({"type": "Polygon", "coordinates": [[*good[:-1], [0.0, 1.0]]]})
    with pytest.raises(AssertionError):
        _check_geometry({"type": "Point", "coordinates": [200.0, 0.0]})


# -- dispatch --------------------------------------------------------------------------------


def test_export_dispatches_by_format_name(plan: Plan, paper: Scenario, tmp_path: Path) -> None:
    files = export(plan, tmp_path, "crazyswarm", scenario=paper)
    assert [p.name for p in files] == [f"{d.id}.csv" for d in plan.drones]
    with pytest.raises(ValueError, match="unknown export format"):
        export(plan, tmp_path, "kml")
    with pytest.raises(ValueError, match="rate"):
        export(plan, tmp_path, "csv", rate=0.0)


# -- command line ----------------------------------------------------------------------------

PAPER = Path(swarmsync.scenario.__file__).parent / "scenarios" / "paper.yaml"


@pytest.fixture(scope="module")
def plan_file(plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from swarmsync.plan import save_plan

    return save_plan(plan, tmp_path_factory.mktemp("cli") / "plan.json")


@pytest.mark.parametrize(("fmt", "first"), [("crazyswarm", "UAV1.csv"), ("csv", "samples.csv"),
                                            ("geojson", "plan.geojson"), ("qgc", "UAV1.plan")])
def test_cli_export_writes_each_format(fmt: str, first: str, plan_file: Path,
                                       tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from swarmsync.cli import app

    if fmt in ("geojson", "qgc"):
        pytest.importorskip("pymap3d")
    res = CliRunner().invoke(app, ["export", str(plan_file), "--format", fmt, "--scenario",
                                   str(PAPER), "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / first).is_file()


def test_cli_export_input_errors_exit_2(plan_file: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from swarmsync.cli import app
    from swarmsync.plan import save_plan

    runner = CliRunner()
    res = runner.invoke(app, ["export", str(plan_file), "--format", "qgc", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "--scenario" in res.output
    no_origin = tmp_path / "no_origin.yaml"
    no_origin.write_text("\n".join(line for line in PAPER.read_text().splitlines()
                                   if not line.startswith("origin:")))
    res = runner.invoke(app, ["export", str(plan_file), "--format", "geojson", "--scenario",
                              str(no_origin), "-o", str(tmp_path)])
    assert res.exit_code == 2 and "no_origin.yaml" in res.output and "origin" in res.output
    res = runner.invoke(app, ["export", str(plan_file), "--format", "kml", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "crazyswarm" in res.output
    high = save_plan(_line_plan(["D1"], degree=9), tmp_path / "high.json")
    res = runner.invoke(app, ["export", str(high), "--format", "crazyswarm", "-o",
                              str(tmp_path / "o")])
    assert res.exit_code == 2 and "degree" in res.output
    assert "Traceback" not in res.output


@pytest.mark.parametrize("t_end", [0.5, 1.2, 2.9, 3.0, 8.0, 97.68])
def test_qgc_waypoint_times_follow_the_documented_rule(t_end: float) -> None:
    from swarmsync.export.qgc import qgc_waypoint_times

    np.testing.assert_allclose(qgc_waypoint_times(t_end, 2.0),
                               _expected_waypoint_times(t_end, 2.0))


def test_geojson_at_a_rate_below_once_a_flight_keeps_its_ends(plan: Plan, paper: Scenario,
                                                              tmp_path: Path) -> None:
    pytest.importorskip("pymap3d")
    (path,) = write_geojson(plan, tmp_path, paper, interval=1e9)  # one vertex per 31 years
    lines = [f for f in json.loads(path.read_text())["features"]
             if f["properties"]["kind"] == "trajectory"]
    assert {len(f["geometry"]["coordinates"]) for f in lines} == {2}  # take-off and arrival


def test_file_stems_keep_the_letters_of_any_script_and_stay_in_their_folder() -> None:
    """A stem keeps letters and digits of any script (an id "无人机 2" once became "2"),
    replaces separators, spaces and markup, never starts with a dot, and two ids that
    clean to one stem, or differ in case only, get distinct ones."""
    from swarmsync.export._common import file_stems

    ids = ["UAV 1/a", "无人机 2", "Drohne Ä/1", "../etc", ".hidden", "a", "A", "", "x\ty"]
    assert file_stems(ids) == ["UAV_1_a", "无人机_2", "Drohne_Ä_1", "etc", "hidden", "a",
                               "A-2", "drone", "x_y"]


def test_a_streamed_write_is_whole_or_not_at_all(tmp_path: Path) -> None:
    """The CSV table is written drone by drone as it is formatted (never whole in memory),
    and still atomically: a failure midway leaves the old file and no temporary one."""
    from swarmsync._files import write_atomically

    target = tmp_path / "samples.csv"
    target.write_text("old\n")

    def failing() -> Any:
        yield "drone,t\n"
        raise RuntimeError("the disk is full")

    with pytest.raises(RuntimeError):
        write_atomically(target, failing())
    assert target.read_text() == "old\n" and list(tmp_path.iterdir()) == [target]
    write_atomically(target, (f"{k}\n" for k in range(3)))
    assert target.read_text() == "0\n1\n2\n"
    # a folder for a file: said so, naming the folder (the rename's error named the
    # temporary file), and nothing written
    with pytest.raises(IsADirectoryError, match="is a folder, not a file to write") as info:
        write_atomically(tmp_path, "x")
    assert info.value.filename == str(tmp_path) and list(tmp_path.iterdir()) == [target]
