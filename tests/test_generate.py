"""The seeded scenario generator: determinism, validity, and the clearances it promises."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from swarmsync.generate import (
    FAMILIES,
    generate_scenario,
    launch_grid,
    scenario_to_dict,
    world_side,
    write_scenario,
)
from swarmsync.scenario import Scenario, load_scenario, packaged_scenario, parse_scenario

# (drones, goals, zones): the paper's size, the corners of the supported range, and between
SIZES = [
    (5, 3, 15),
    (5, 3, 120),
    (16, 6, 30),
    (64, 12, 60),
    (5, 48, 120),
    (256, 3, 10),
    (256, 48, 120),
    (178, 14, 11),  # a column of starts that just fills the west side
]
R = 3.0  # drone radius [m]
ARRIVAL = 10.0  # arrival radius [m]


def _pairwise_min(p: np.ndarray) -> float:
    if len(p) < 2:
        return math.inf
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def _edge_clearance(p: np.ndarray, sc: Scenario) -> np.ndarray:
    """(P,) distance [m] from each point to the nearest zone edge (inf with no zones)."""
    if not sc.zones:
        return np.full(len(p), np.inf)
    d = np.hypot(*(p[:, None, :] - sc.zone_centers[None, :, :]).transpose(2, 0, 1))
    return np.min(d - sc.zone_radii[None, :], axis=1)


def _route_components(sc: Scenario, cell: float) -> tuple[set[int], int]:
    """Free-space components [labels] holding the starts and goals, on a ``cell`` [m] grid.

    A cell is free when its centre is at least ``zone.radius + r`` from every zone and inside
    the bounds.  Four-connected, so only passages at least a cell wide join components.
    Returns the labels found and how many starts and goals fall on a blocked cell.
    """
    xmin, ymin, xmax, ymax = sc.bounds
    nx, ny = int((xmax - xmin) / cell) + 1, int((ymax - ymin) / cell) + 1
    free = np.ones((nx, ny), dtype=bool)
    for (cx, cy), rz in zip(sc.zone_centers, sc.zone_radii, strict=True):
        reach = rz + R
        i0, i1 = (
            max(int((cx - reach - xmin) / cell), 0),
            min(int((cx + reach - xmin) / cell) + 2, nx),
        )
        j0, j1 = (
            max(int((cy - reach - ymin) / cell), 0),
            min(int((cy + reach - ymin) / cell) + 2, ny),
        )
        gx = xmin + cell * np.arange(i0, i1)[:, None]
        gy = ymin + cell * np.arange(j0, j1)[None, :]
        free[i0:i1, j0:j1] &= (gx - cx) ** 2 + (gy - cy) ** 2 >= reach**2
    labels, _ = ndimage.label(free)
    pts = np.vstack([sc.starts, sc.goal_positions])
    idx = np.rint((pts - (xmin, ymin)) / cell).astype(int)
    found = labels[idx[:, 0], idx[:, 1]]
    return set(found[found > 0].tolist()), int(np.sum(found == 0))


def _check_promises(sc: Scenario, family: str) -> None:
    """Every clearance the generator's docstring promises."""
    xmin, ymin, xmax, ymax = sc.bounds
    starts, goals = sc.starts, sc.goal_positions
    assert np.all(sc.drone_radii == R)
    assert all(g.arrival_radius == ARRIVAL for g in sc.goals)
    # spacing of starts and goals
    assert _pairwise_min(starts) >= 4 * R
    assert _pairwise_min(goals) >= 4 * ARRIVAL
    assert np.min(np.hypot(*(goals[:, None] - starts[None]).transpose(2, 0, 1))) >= 40.0
    # inside the bounds, with room for the arrival ring
    assert np.all((starts >= (xmin + 20, ymin + 20)) & (starts <= (xmax - 20, ymax - 20)))
    assert np.all((goals >= (xmin + 40, ymin + 40)) & (goals <= (xmax - 40, ymax - 40)))
    # clear of the zones: starts by more than r + 5 m, goals by 30 m of approach room (the
    # generator checks sums of its centimetre values, these differences of them, which float
    # arithmetic can put 1e-14 m on the other side: open, 92 zones, seed 92 has a zone at
    # y = 48.66 m of radius 28.66 m, and 48.66 - 28.66 < 20 in floats)
    assert np.all(_edge_clearance(starts, sc) >= R + 5.0 - _ROUNDING)
    assert np.all(_edge_clearance(goals, sc) >= 30.0 - _ROUNDING)
    if sc.zones:
        c, rz = sc.zone_centers, sc.zone_radii
        gap = 4 * R if family == "dense" else 20.0
        # zones inside the bounds and clear of them and of each other by at least two diameters
        assert np.all(c - rz[:, None] >= (xmin + gap - _ROUNDING, ymin + gap - _ROUNDING))
        assert np.all(c + rz[:, None] <= (xmax - gap + _ROUNDING, ymax - gap + _ROUNDING))
        d = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1)) - rz[:, None] - rz[None]
        np.fill_diagonal(d, np.inf)
        assert d.min() >= gap - _ROUNDING


#: Float error [m] allowed in the promises' differences of centimetre values (a millionth of
#: their resolution).
_ROUNDING = 1e-8


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize(("drones", "goals", "zones"), SIZES)
def test_every_family_and_size_validates_and_keeps_its_promises(
    family: str, drones: int, goals: int, zones: int
) -> None:
    sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=7)
    assert isinstance(sc, Scenario)
    assert (len(sc.drones), len(sc.goals), len(sc.zones)) == (drones, goals, zones)
    side = world_side(drones, goals, zones)
    assert sc.bounds == pytest.approx((0.0, 0.0, side, side), abs=0.01)
    _check_promises(sc, family)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize(("drones", "goals", "zones"), [(5, 3, 15), (64, 12, 120)])
def test_every_start_reaches_every_goal(family: str, drones: int, goals: int, zones: int) -> None:
    sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=11)
    labels, blocked = _route_components(sc, cell=1.0)
    assert blocked == 0
    assert len(labels) == 1, "the zones split the free space"


@pytest.mark.parametrize("family", FAMILIES)
def test_same_arguments_same_scenario(family: str) -> None:
    kw = {"drones": 20, "goals": 5, "zones": 40, "seed": 123}
    a, b = generate_scenario(family, **kw), generate_scenario(family, **kw)
    assert a == b
    assert scenario_to_dict(a) == scenario_to_dict(b)
    c = generate_scenario(family, **{**kw, "seed": 124})
    assert scenario_to_dict(c) != scenario_to_dict(a)


def test_a_launch_grid_spaces_rows_and_columns_and_turns_about_its_first_drone() -> None:
    starts = launch_grid(7, 3, 6.5, math.radians(30.0), (100.0, 50.0))
    assert starts.shape == (7, 2)
    np.testing.assert_allclose(starts[0], [100.0, 50.0])
    along, across = starts[1] - starts[0], starts[3] - starts[0]  # next column, next row
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    np.testing.assert_allclose(along, [6.5 * c, 6.5 * s])
    np.testing.assert_allclose(across, [-6.5 * s, 6.5 * c])
    gaps = np.linalg.norm(starts[:, None] - starts[None], axis=2)[np.triu_indices(7, 1)]
    assert gaps.min() == pytest.approx(6.5)
    assert launch_grid(0, 4, 2.0).shape == (0, 2)


def test_world_side_formula() -> None:
    assert world_side(5, 3, 15) == 800.0
    assert world_side(16, 12, 60) == 800.0
    assert world_side(64, 3, 10) == pytest.approx(1600.0)
    assert world_side(256, 3, 10) == pytest.approx(3200.0)
    assert world_side(5, 48, 10) == pytest.approx(1600.0)
    assert world_side(5, 3, 240) == pytest.approx(1600.0)


def test_size_overrides_the_world() -> None:
    sc = generate_scenario("open", drones=5, goals=3, zones=15, seed=0, size=1000.0)
    assert sc.bounds == (0.0, 0.0, 1000.0, 1000.0)
    _check_promises(sc, "open")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"family": "spiral"},
        {"drones": 0},
        {"goals": 0},
        {"zones": -1},
        {"drones": True},
        {"drones": 2.5},
        {"size": -5.0},
        {"size": math.nan},
        {"drones": 256, "size": 100.0},
        {"family": "ring", "goals": 48, "size": 500.0},
    ],
)
def test_bad_arguments_raise_value_error(kwargs: dict[str, object]) -> None:
    args: dict[str, object] = {"family": "open", "drones": 5, "goals": 3, "zones": 15, "seed": 0}
    args.update(kwargs)
    with pytest.raises(ValueError):
        generate_scenario(**args)  # type: ignore[arg-type]


def test_open_is_the_papers_layout() -> None:
    sc = generate_scenario("open", drones=5, goals=3, zones=15, seed=2)
    assert sc.bounds == (0.0, 0.0, 800.0, 800.0)
    assert np.all(sc.starts[:, 0] < 0.1 * 800)  # drones along the west side
    assert np.all(sc.goal_positions[:, 0] >= 0.6 * 800)  # goals in the east
    assert np.all((sc.zone_radii >= 25.0) & (sc.zone_radii <= 70.0))
    assert (sc.limits.cruise_speed, sc.limits.max_speed, sc.limits.max_acceleration) == (
        10.0,
        15.0,
        4.0,
    )


@pytest.mark.parametrize(("drones", "goals"), [(6, 4), (7, 5), (64, 12)])
def test_swap_groups_face_each_other(drones: int, goals: int) -> None:
    sc = generate_scenario("swap", drones=drones, goals=goals, zones=20, seed=3)
    half = sc.bounds[2] / 2
    west = sc.starts[:, 0] < half
    assert west.sum() == (drones + 1) // 2 and (~west).sum() == drones // 2
    east_goals = sc.goal_positions[:, 0] > half
    assert east_goals.sum() == (goals + 1) // 2 and (~east_goals).sum() == goals // 2
    # each group's goals are on the far side: beyond the middle, past the other group's goals
    assert sc.starts[west, 0].max() < sc.goal_positions[~east_goals, 0].min()
    assert sc.goal_positions[east_goals, 0].max() < sc.starts[~west, 0].min()


@pytest.mark.parametrize(("drones", "goals"), [(8, 4), (5, 3), (64, 12), (256, 48)])
def test_ring_starts_on_a_circle_goals_opposite(drones: int, goals: int) -> None:
    sc = generate_scenario("ring", drones=drones, goals=goals, zones=30, seed=4)
    c = np.array(sc.bounds[2:]) / 2
    rel = sc.starts - c
    rho = np.hypot(*rel.T)
    assert np.ptp(rho) < 0.05
    ang = np.sort(np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * np.pi))
    steps = np.diff(np.append(ang, ang[0] + 2 * np.pi))
    assert np.allclose(steps, 2 * np.pi / drones, atol=1e-3)  # evenly spaced
    g_rel = sc.goal_positions - c
    assert np.all(np.hypot(*g_rel.T) < rho.min())  # just inside the ring
    # goal k sits opposite start 0, turned by k / goals of a revolution (small jitter)
    theta0 = np.arctan2(rel[0, 1], rel[0, 0])
    expect = theta0 + np.pi + 2 * np.pi * np.arange(goals) / goals
    err = np.angle(np.exp(1j * (np.arctan2(g_rel[:, 1], g_rel[:, 0]) - expect)))
    assert np.all(np.abs(err) <= 0.16 * np.pi / goals)


@pytest.mark.parametrize("zones", [30, 120])
def test_dense_field_is_small_zones_with_narrow_gaps(zones: int) -> None:
    sc = generate_scenario("dense", drones=16, goals=6, zones=zones, seed=5)
    rz = sc.zone_radii
    assert np.all((rz >= 5.0) & (rz <= 15.0))
    c = sc.zone_centers
    d = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1)) - rz[:, None] - rz[None]
    np.fill_diagonal(d, np.inf)
    nearest = d.min(axis=1)
    assert nearest.min() >= 4 * R  # never narrower than two drone diameters
    assert np.median(nearest) < 8 * R  # but typically narrow: a dense field
    # the goals lie behind the field: the direct routes cross it
    assert c[:, 0].max() < sc.goal_positions[:, 0].min()
    assert c[:, 0].min() > sc.starts[:, 0].max()


# -- documents and files ---------------------------------------------------------------------


@pytest.mark.parametrize("family", FAMILIES)
def test_document_round_trips(family: str) -> None:
    sc = generate_scenario(family, drones=9, goals=4, zones=25, seed=8)
    doc = scenario_to_dict(sc)
    assert list(doc) == ["name", "bounds", "zones", "drones", "goals", "limits", "altitude"]
    assert parse_scenario(doc) == sc


def test_document_of_a_scenario_with_every_field() -> None:
    sc = load_scenario(Path(__file__).parent / "data" / "good" / "every_field.yaml")
    doc = scenario_to_dict(sc)
    assert doc["arrival_time"] == 95.0 and doc["origin"]["lat"] == 47.397
    assert parse_scenario(doc) == sc
    paper = packaged_scenario("paper")
    assert parse_scenario(scenario_to_dict(paper)) == paper


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
def test_written_files_load_back_equal(tmp_path: Path, suffix: str) -> None:
    sc = generate_scenario("swap", drones=12, goals=4, zones=30, seed=9)
    path = write_scenario(sc, tmp_path / "deep" / f"swap{suffix}")
    assert path.is_file()
    assert load_scenario(path) == sc
    # overwriting is atomic: no temporary file is left behind
    write_scenario(generate_scenario("ring", drones=3, goals=2, zones=5, seed=1), path)
    assert load_scenario(path).name.startswith("ring-")
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]


def test_yaml_and_json_files_parse_equal(tmp_path: Path) -> None:
    sc = packaged_scenario("paper")
    a = load_scenario(write_scenario(sc, tmp_path / "a.yaml"))
    b = load_scenario(write_scenario(sc, tmp_path / "a.json"))
    assert a == b == sc


def test_yaml_file_lists_one_item_per_line(tmp_path: Path) -> None:
    sc = generate_scenario("open", drones=5, goals=3, zones=15, seed=0)
    text = write_scenario(sc, tmp_path / "s.yaml").read_text(encoding="utf-8")
    assert "- {id: D1, start: [" in text
    assert text.count("\n") < 5 + 15 + 3 + 15


def test_unknown_suffix_is_refused(tmp_path: Path) -> None:
    sc = generate_scenario("open", drones=5, goals=3, zones=15, seed=0)
    with pytest.raises(ValueError, match="yaml"):
        write_scenario(sc, tmp_path / "s.toml")
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=60, deadline=None)
@given(
    family=st.sampled_from(FAMILIES),
    drones=st.integers(min_value=1, max_value=256),
    goals=st.integers(min_value=1, max_value=48),
    zones=st.integers(min_value=0, max_value=120),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
)
# a start jittered onto the east wall, which rounding to the centimetre put 0.5 cm past it
@example(family="swap", drones=105, goals=1, zones=0, seed=699173)
def test_random_requests_keep_the_promises(
    family: str, drones: int, goals: int, zones: int, seed: int
) -> None:
    sc = generate_scenario(family, drones=drones, goals=goals, zones=zones, seed=seed)
    assert (len(sc.drones), len(sc.goals), len(sc.zones)) == (drones, goals, zones)
    _check_promises(sc, family)
