"""End to end: verified simultaneous-arrival plans, packaged scenarios, seeded families."""

from __future__ import annotations

import itertools
import json
import logging
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarmsync as ss
from factories import as_solves, lane_queue, open_field, slalom
from swarmsync.assignment import AssignmentOptions
from swarmsync.errors import InfeasiblePlanError, NoPathError
from swarmsync.generate import FAMILIES, generate_scenario
from swarmsync.geometry import ZoneSet
from swarmsync.roadmap import RoadmapOptions


def _check(sc: ss.Scenario, plan: ss.Plan) -> None:
    report = ss.verify_plan(sc, plan)
    assert report.ok, [v.message for v in report.violations]
    assert {d.trajectory.breaks[-1] for d in plan.drones} == {plan.arrival_time}
    assert report.min_separation_ratio >= 1.0


def test_paper_scenario_end_to_end(paper, paper_result) -> None:
    plan = paper_result.plan
    _check(paper, plan)
    assert {d.goal for d in plan.drones} == {"TA1", "TA2", "TA3"}
    longest = max(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in paper_result.paths)
    assert plan.arrival_time == pytest.approx(longest / paper.limits.cruise_speed)
    for name in ("roadmap", "search", "assignment", "corridors", "initial", "qp_solve", "verify"):
        assert name in plan.stats["stage_seconds"]


@pytest.mark.parametrize("name", ["crossing", "ring"])
def test_packaged_crossing_scenarios(name: str) -> None:
    sc = ss.packaged_scenario(name)
    _check(sc, ss.plan(sc))


def test_plan_file_round_trip(tmp_path, paper, paper_result) -> None:
    path = ss.save_plan(paper_result.plan, tmp_path / "plan.json")
    doc = json.loads(path.read_text())
    assert doc["format"] == "swarmsync.plan/1"
    back = ss.load_plan(path)
    _check(paper, back)
    for a, b in zip(back.drones, paper_result.plan.drones, strict=True):
        np.testing.assert_array_equal(a.trajectory.control_points, b.trajectory.control_points)


def test_head_on_swap_through_a_corridor_is_separated() -> None:
    # two drones trade places along the same line: their initial trajectories collide head on
    sc = open_field([(50, 200), (350, 200)], [(350, 210), (50, 190)])
    plan = ss.plan(sc)
    _check(sc, plan)


def test_forced_arrival_time_is_met_or_refused() -> None:
    sc = open_field([(50, 50)], [(350, 350)], arrival_time=60.0)
    plan = ss.plan(sc)
    assert plan.arrival_time == 60.0
    too_soon = open_field([(50, 50)], [(350, 350)], arrival_time=20.0)
    with pytest.raises(InfeasiblePlanError, match=r"needs .* m/s|no finite speed"):
        ss.plan(too_soon)


def test_enclosed_goal_names_the_zones() -> None:
    ring = [(200 + 40 * np.cos(a), 200 + 40 * np.sin(a), 20.0)
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    sc = open_field([(30, 30)], [(200, 200)], zones=ring)
    with pytest.raises(NoPathError, match="enclosed by zones Z"):
        ss.plan(sc)


@pytest.mark.parametrize(("bearing", "clearance"), [(3.5, 0.02), (17.0, 0.08), (44.0, 0.003)])
def test_drones_that_start_almost_touching_plan(bearing: float, clearance: float) -> None:
    """Two drones (radii 3 m) start ``6 m + clearance`` apart at a bearing off the normals'
    angular grid (steps of 5 degrees): a launch pad packed to the radii.  Their starts meet
    the contract, so the plan must too; its closest approach is at the start."""
    a = np.radians(bearing)
    second = (100.0 + (6.0 + clearance) * np.cos(a), 100.0 + (6.0 + clearance) * np.sin(a))
    sc = open_field([(100.0, 100.0), second], [(350, 120), (340, 330)],
                    zones=[(200, 300, 30)])
    plan = ss.plan(sc)
    _check(sc, plan)
    ratio = ss.verify_plan(sc, plan).min_separation_ratio
    assert 1.0 <= ratio <= (6.0 + clearance) / 6.0 + 1e-9


@pytest.mark.parametrize(("bearing", "room"), [(0.0, 0.001), (37.0, 0.05), (101.0, 0.2)])
def test_a_drone_that_starts_within_the_margin_of_a_zone_plans(bearing: float,
                                                               room: float) -> None:
    """A drone whose start is ``room`` from a zone inflated by its radius: less than the
    planning margin of 0.25 m, but the contract holds.  It is let out, and its plan keeps
    at least that room."""
    a = np.radians(bearing)
    start = np.array([200.0, 200.0]) + (40.0 + 3.0 + room) * np.array([np.cos(a), np.sin(a)])
    goal = np.array([200.0, 200.0]) - 100.0 * np.array([np.cos(a), np.sin(a)])
    sc = open_field([tuple(start)], [tuple(goal)], zones=[(200.0, 200.0, 40.0)],
                    bounds=(0, 0, 500, 500))
    plan = ss.plan(sc)
    _check(sc, plan)
    assert np.min(ss.verify_plan(sc, plan).min_clearance) >= room - 1e-6


@pytest.mark.parametrize(("drones", "room"), [(1, 0.001), (1, 0.2), (3, 0.05)])
def test_a_goal_within_the_margin_of_a_zone_is_reached(drones: int, room: float) -> None:
    """A goal ``room`` from a zone inflated by the drones' radius (3 m): its approach legs
    all started inside the roadmap's inflation (0.25 m more), and the goal was refused as
    enclosed.  A lone drone arrives at the goal itself, that close to the zone."""
    goal = np.array([200.0, 200.0]) + (40.0 + 3.0 + room) * np.array([np.cos(0.3), np.sin(0.3)])
    sc = open_field([(30.0 + 10 * k, 30.0) for k in range(drones)], [tuple(goal)],
                    zones=[(200.0, 200.0, 40.0)], bounds=(0, 0, 500, 500))
    plan = ss.plan(sc)
    _check(sc, plan)
    if drones == 1:
        assert np.min(ss.verify_plan(sc, plan).min_clearance) == pytest.approx(room, abs=1e-6)


def test_a_small_drone_beside_a_zone_in_a_fleet_of_large_ones_plans() -> None:
    """The roadmap inflates the zones by the largest radius (3 m) plus the margin; a drone
    of 0.5 m that starts 2 m from a zone's edge meets its own contract, and was refused as
    walled in."""
    doc = {"bounds": [0, 0, 500, 500], "zones": [{"center": [200, 200], "radius": 40}],
           "drones": [{"id": "small", "start": [242.5, 200.0], "radius": 0.5},
                      {"id": "large", "start": [30.0, 30.0], "radius": 3.0}],
           "goals": [{"id": "G", "position": [450, 450]}, {"id": "H", "position": [60, 450]}]}
    sc = ss.parse_scenario(doc)
    plan = ss.plan(sc)
    _check(sc, plan)


def test_a_roadmap_split_by_overlapping_zones_is_joined() -> None:
    """Overlapping zones split the roadmap's graph where free space is not split: a drone
    was refused as walled in.  The roadmap joins its part to the rest (nodes in sight of
    each other, or waypoints through a passage no node sees), through edges that clear the
    inflated zones like every other."""
    from swarmsync.roadmap import build_roadmap

    for name in ("split_roadmap.json", "narrow_passage.json"):
        sc = ss.load_scenario(Path(__file__).parent / "data" / "feasible" / name)
        rm = build_roadmap(sc)
        a, b = rm.nodes[rm.edges[:, 0]], rm.nodes[rm.edges[:, 1]]
        assert np.all(rm.zones.segment_clearance(a, b) >= -1e-9)
        plan = ss.plan(sc)
        _check(sc, plan)


def test_a_gap_only_the_small_drones_fit_carries_them_alone() -> None:
    """A wall of overlapping zones with one gap of 3 m: the roadmap, inflated by the largest
    radius (3 m) plus the margin, shut it, and the 0.5 m drone behind it was refused as
    walled in.  A narrow passage now carries the drones it fits, and no others."""
    from swarmsync.roadmap import build_roadmap
    from swarmsync.search import drone_classes

    path = Path(__file__).parent / "data" / "feasible" / "mixed_radii_gap.json"
    sc = ss.load_scenario(path)
    rm = build_roadmap(sc)
    assert rm.narrow and rm.fits is not None
    narrow = np.isfinite(rm.fits)
    # each narrow edge clears the zones by what it claims to carry plus the margin, exactly
    a, b = rm.nodes[rm.edges[narrow, 0]], rm.nodes[rm.edges[narrow, 1]]
    bare = ZoneSet.inflated(sc.zone_centers, sc.zone_radii, RoadmapOptions().margin)
    assert np.allclose(bare.segment_clearance(a, b), rm.fits[narrow])
    assert np.all((rm.fits[narrow] >= 0.5) & (rm.fits[narrow] < 3.0))
    # every other edge clears the zones inflated for the whole fleet
    a, b = rm.nodes[rm.edges[~narrow, 0]], rm.nodes[rm.edges[~narrow, 1]]
    assert np.all(rm.zones.segment_clearance(a, b) >= -1e-9)
    classes = drone_classes(rm)
    assert [list(members) for members, _ in classes] == [[1], [0]]  # large first
    plan = ss.plan(sc)
    _check(sc, plan)
    # the small drone crosses the wall (x = 100) in the gap, 95 + 10 < y < 118 - 10
    small = plan.drone("small").trajectory
    t = np.linspace(0.0, plan.arrival_time, 4001)
    p = small.evaluate(t)
    k = int(np.argmax(p[:, 0] >= 100.0))
    assert p[0, 0] < 100.0 <= p[-1, 0] and 105.5 < p[k, 1] < 107.5


def test_a_drone_larger_than_the_gap_is_still_walled_in() -> None:
    """The passage of the small drones carries no larger drone: one behind the wall that
    does not fit its 3 m gap with the margin (1.4 m: 2 x 1.65 > 3) is refused, named, and
    the message says the margin counts."""
    path = Path(__file__).parent / "data" / "feasible" / "mixed_radii_gap.json"
    doc = json.loads(path.read_text())
    doc["drones"].append({"id": "middle", "start": [50.0, 60.0], "radius": 1.4})
    doc["goals"].append({"id": "K", "position": [160, 60]})
    with pytest.raises(NoPathError, match="drone middle is walled in") as err:
        ss.plan(ss.parse_scenario(doc))
    assert err.value.drone == "middle"
    assert "with a 0.25 m margin on either side" in str(err.value)  # what shut the gap
    wider = ss.PlannerOptions(roadmap=RoadmapOptions(margin=0.5))
    with pytest.raises(NoPathError, match=r"with a 0\.5 m margin on either side"):
        ss.plan(ss.parse_scenario(doc), wider)


def test_a_goal_that_twelve_directions_cannot_hold_the_fleet_through_tries_finer_ones(
        caplog: pytest.LogCaptureFixture) -> None:
    """Eight 3 m drones at one goal of arrival radius 10 m: arrival points on its ring must
    be 7 m apart (2 r + the 1 m margin), 41 degrees, so the ring holds
    floor(360 / 41) = 8 of them, but twelve directions 30 degrees apart hold 6 (60 degrees).
    The planner tries again with 24 (45 degrees: 8 drones); nine drones are refused, after
    72 too, the goal holding 8."""
    def fleet(n: int) -> ss.Scenario:
        sc = open_field([(20 + 15 * k, 20) for k in range(n)], [(200, 250)], [(120, 140, 20)],
                        bounds=(0, 0, 400, 400))
        doc = sc.model_dump()
        for d in doc["drones"]:
            d["radius"] = 3.0
        return ss.parse_scenario(doc)

    sc = fleet(8)
    plan = ss.plan(sc)
    _check(sc, plan)
    assert plan.stats["approach_bearings"] == 24
    points = np.array([d.arrival_point for d in plan.drones])
    assert np.allclose(np.linalg.norm(points - [200, 250], axis=1), 10.0)
    gaps = np.linalg.norm(points[:, None] - points[None], axis=2) + 1e9 * np.eye(8)
    assert gaps.min() >= 7.0 - 1e-9
    with caplog.at_level(logging.INFO, logger="swarmsync.pipeline"):
        with pytest.raises(InfeasiblePlanError, match="G1 at most 8") as info:
            ss.plan(fleet(9))
    assert info.value.constraint == "capacity"
    tried = [r.getMessage() for r in caplog.records if "trying" in r.getMessage()]
    # every bearing has its node at full distance: no try with short approaches
    assert tried == ["the goals do not hold the fleet: trying 24 approach directions",
                     "the goals do not hold the fleet: trying 72 approach directions"]


def _edge_goal(n: int) -> ss.Scenario:
    """``n`` 1 m drones and one goal of arrival radius 5 m, 4 m from the world's edge: its
    approach nodes at 20 m lie outside the world on every bearing more than 11.5 degrees
    below the horizontal (sin > 0.2), and at 10 m on those more than 23.6 below (0.4)."""
    doc = open_field([(20 + 25 * (k % 6), 180 - 12 * (k // 6)) for k in range(n)], [(250, 4)],
                     [(150, 120, 10)], bounds=(0, 0, 300, 200)).model_dump()
    doc["goals"][0]["arrival_radius"] = 5.0
    for d in doc["drones"]:
        d["radius"] = 1.0
    return ss.parse_scenario(doc)


def test_short_approaches_keep_the_bearings_whose_full_distance_is_outside_the_world() -> None:
    """``short_approaches``: a bearing left out at ``approach_distance`` keeps a node closer
    in, at most that distance and at least 10 m (the arrival radius of 5 m and 5 m beyond
    it, more than a quarter of 20 m), inside the world and clear of the zones; the bearings
    that fit at full distance keep theirs."""
    from swarmsync.roadmap import NodeKind, build_roadmap

    sc = _edge_goal(1)
    goal = np.array([250.0, 4.0])
    rings = {}
    for short in (False, True):
        rm = build_roadmap(sc, RoadmapOptions(approach_bearings=72, short_approaches=short))
        ring = rm.nodes[rm.approach[0][rm.kind[rm.approach[0]] == NodeKind.APPROACH]]
        rings[short] = ring - goal
    full, short = rings[False], rings[True]
    assert np.allclose(np.linalg.norm(full, axis=1), 20.0)
    dist = np.linalg.norm(short, axis=1)
    assert np.all((dist >= 10.0 - 1e-9) & (dist <= 20.0 + 1e-9))
    assert np.all(short[:, 1] + 4.0 >= 0.0)  # inside the world
    kept = {round(float(np.degrees(np.arctan2(y, x)))) % 360 for x, y in full}
    both = {round(float(np.degrees(np.arctan2(y, x)))) % 360 for x, y in short}
    assert kept < both  # more bearings, and every full one
    # at full distance the bearings of sin >= -0.2, closer in those of sin >= -0.4, each at
    # the farthest of the eight distances from 20 m to 10 m whose node is inside the world
    assert kept == {b for b in range(0, 360, 5) if math.sin(math.radians(b)) >= -0.2}
    assert both == {b for b in range(0, 360, 5) if math.sin(math.radians(b)) >= -0.4}
    steps = np.linspace(20.0, 10.0, 8)
    for y, d in zip(short[:, 1], dist, strict=True):
        assert d == pytest.approx(steps[steps * y / d >= -4.0].max())


def test_short_approaches_within_twice_the_arrival_radius_still_give_a_direction() -> None:
    """A goal of arrival radius 10 m, 6 m from the world's edge: its short approach nodes
    reach down to 15 m (1.5 times the radius), closer than twice the radius, where a node
    of the roadmap gives no direction; a ring node there still does, so it is not a slot
    for a lone drone only."""
    from swarmsync.assignment import _lone_slots
    from swarmsync.roadmap import NodeKind, build_roadmap, shortest_approach

    doc = _edge_goal(1).model_dump()
    doc["goals"][0].update(position=[250.0, 6.0], arrival_radius=10.0)
    sc = ss.parse_scenario(doc)
    assert shortest_approach(10.0) == 15.0 and shortest_approach(2.0) == 7.0
    rm = build_roadmap(sc, RoadmapOptions(approach_bearings=72, short_approaches=True))
    app = rm.approach[0]
    ring = rm.kind[app] == NodeKind.APPROACH
    dist = np.linalg.norm(rm.nodes[app] - [250.0, 6.0], axis=1)
    assert np.any(ring & (dist < 20.0)) and np.all(dist[ring] >= 15.0 - 1e-9)
    assert not _lone_slots(sc, rm, 0)[ring].any()


def test_a_goal_at_the_world_edge_holds_more_drones_with_short_approaches(
        caplog: pytest.LogCaptureFixture) -> None:
    """Seven drones at the edge goal: 72 directions at full distance hold six of them, so
    the planner tries short approaches, and all seven arrive on its ring; eight are
    refused, the goal holding seven."""
    from swarmsync.assignment import fleet_capacity, slot_clashes
    from swarmsync.roadmap import build_roadmap

    sc = _edge_goal(7)
    for short, holds in ((False, 6), (True, 7)):
        rm = build_roadmap(sc, RoadmapOptions(approach_bearings=72, short_approaches=short))
        conflicts, cross = slot_clashes(sc, rm)
        assert fleet_capacity([len(rm.approach[0])], conflicts, cross) == holds
    plan = ss.plan(sc)
    _check(sc, plan)
    assert plan.stats["approach_bearings"] == 72 and plan.stats["short_approaches"]
    points = np.array([d.arrival_point for d in plan.drones])
    assert np.allclose(np.linalg.norm(points - [250, 4], axis=1), 5.0)
    with caplog.at_level(logging.INFO, logger="swarmsync.pipeline"):
        with pytest.raises(InfeasiblePlanError, match="G1 at most 7") as info:
            ss.plan(_edge_goal(8))
    assert "trying 72 approach directions with short approaches" in caplog.text
    assert info.value.constraint == "capacity"
    assert "move G1 (goals[0]) away from the world's edge and the zones near it" in str(info.value)


def test_drones_that_reach_only_a_goal_too_small_for_them_are_named() -> None:
    """A wall of zones splits the world: D1 and D2 (3 m) reach only G1, whose arrival
    radius of 2 m holds one of them (two need 7 m between arrival points); D3 and G2 are
    behind the wall.  The goals hold three drones, but not these: the message names the
    two drones and their goal instead of the goals' capacities alone."""
    wall = [(200, y, 25) for y in range(0, 401, 40)]
    doc = open_field([(50, 50), (100, 50), (300, 50)], [(100, 300), (300, 300)], wall).model_dump()
    doc["goals"][0]["arrival_radius"] = 2.0
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(ss.parse_scenario(doc))
    assert info.value.constraint == "capacity"
    assert "D1, D2 can reach only G1, which holds at most 1" in str(info.value)
    assert "enlarge the arrival_radius of that goal" in str(info.value)
    doc["goals"][0]["arrival_radius"] = 10.0  # a ring that holds both
    plan = ss.plan(ss.parse_scenario(doc))
    assert [d.goal for d in plan.drones] == ["G1", "G1", "G2"]


def test_a_mixed_fleet_too_large_for_its_goal_even_spaced_by_radii_is_told_so() -> None:
    """One goal of 5 m arrival radius, one 3 m drone and 0.5 m ones: eight of them fit, with
    the arrival points spaced by each pair's radii, but fifteen do not at any bearings (23
    degrees at least between two small ones, 53 between the large one and a small one),
    and the message says the count was spaced for the largest drones and that each
    pair's spacing did not fit either.  Above ``pairwise_drones`` it says only the first,
    and above ``pairwise_rows`` that the program was not solved."""
    def fleet(small: int) -> ss.Scenario:
        drones = [{"id": f"D{k}", "start": [20.0 + 12.0 * (k % 30), 20.0 + 12.0 * (k // 30)],
                   "radius": 3.0 if k == 0 else 0.5} for k in range(small + 1)]
        return ss.parse_scenario({"bounds": [0, 0, 400, 400], "zones": [], "drones": drones,
                                  "goals": [{"id": "G", "position": [200, 300],
                                             "arrival_radius": 5.0}]})

    ss.plan(fleet(8))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(fleet(15))
    assert info.value.constraint == "capacity"
    largest = ("each goal holds only as many drones as it has approach directions spaced for "
               "two of the fleet's largest drones (G at most")
    assert f"the 16 drones do not fit at the goals, even spaced by each pair's radii: {largest}" \
        in str(info.value)
    few = ss.PlannerOptions(assignment=AssignmentOptions(pairwise_drones=8))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(fleet(8), few)
    assert f"the 9 drones do not fit at the goals: {largest}" in str(info.value)
    # a program above pairwise_rows is not solved, and the message says so
    small = ss.PlannerOptions(assignment=AssignmentOptions(pairwise_rows=50))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(fleet(8), small)
    assert info.value.constraint == "capacity"
    assert f"the 9 drones do not fit at the goals: {largest}" in str(info.value)
    assert str(info.value).endswith("rows, more than 50 (AssignmentOptions.pairwise_rows), "
                                    "so it was not solved")


def test_an_assignment_program_beyond_program_entries_is_refused_naming_the_clashing_goals(
        ) -> None:
    """Six drones to two goals 25 m apart, whose approach legs clash: the fleet plans, and
    above ``program_entries`` non-zeros in its rows of clashing slots the program is not
    solved (HiGHS's presolve, which no time limit stops, ran for over 15 minutes on one
    with 2.8 million); the refusal says so and names the goals whose clashes make the
    program large."""
    drones = [{"id": f"D{k}", "start": [20.0 + 15.0 * k, 20.0], "radius": 1.0}
              for k in range(6)]
    sc = ss.parse_scenario({"bounds": [0, 0, 300, 300], "zones": [], "drones": drones,
                            "goals": [{"id": "G1", "position": [140, 200], "arrival_radius": 10.0},
                                      {"id": "G2", "position": [165, 200],
                                       "arrival_radius": 10.0}]})
    ss.plan(sc)
    small = ss.PlannerOptions(assignment=AssignmentOptions(program_entries=60))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(sc, small)
    assert info.value.constraint == "size"
    assert str(info.value) == (
        "the 6 drones were not assigned to the goals: the assignment's rows of clashing "
        "slots reached 62 non-zeros, more than 60 (AssignmentOptions.program_entries), so "
        "its program was not solved, from the clashes between approach legs of goals near "
        "each other (G1/G2); move those goals apart, add goals elsewhere or use fewer drones")


def test_two_goals_too_close_for_a_drone_each_are_named() -> None:
    """Two drones and two goals 8 m apart: each goal gets a drone, which arrives at the goal
    itself, so 5 m drones (10 m apart at least) cannot, while 3 m ones can.  The goals
    would hold both drones at one of them; the message says that their legs clash and
    names the pair.  It is said before the assignment's program, whose branch and bound
    took 3.5 s to fail with 72 approaches a goal (the whole refusal: 19 s, now 1 s)."""
    def fleet(radius: float) -> ss.Scenario:
        doc = open_field([(50, 50), (90, 50)], [(200, 300), (208, 300)], [(150, 150, 20)]
                         ).model_dump()
        for d in doc["drones"]:
            d["radius"] = radius
        return ss.parse_scenario(doc)

    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(fleet(5.0))
    assert info.value.constraint == "capacity"
    assert str(info.value).startswith("the 2 drones do not fit at the goals: not every goal "
                                      "can get a drone, because the approach legs of goals "
                                      "near each other clash (G1/G2)")
    assert "move those goals apart" in str(info.value)
    plan = ss.plan(fleet(3.0))
    assert sorted(d.goal for d in plan.drones) == ["G1", "G2"]


def test_several_drones_per_goal_arrive_apart_from_distinct_directions() -> None:
    sc = open_field([(30, 30), (30, 370), (370, 30), (370, 370)], [(200, 200)])
    plan = ss.plan(sc)
    _check(sc, plan)
    pts = np.array([d.arrival_point for d in plan.drones])
    assert np.all(np.linalg.norm(pts - [200, 200], axis=1) <= 10.0 + 1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_generated_families_plan_and_verify(seed: int) -> None:
    family = FAMILIES[seed % len(FAMILIES)]
    rng = np.random.default_rng(seed)
    sc = generate_scenario(family, drones=int(rng.integers(5, 12)), goals=int(rng.integers(3, 6)),
                           zones=int(rng.integers(10, 30)), seed=seed)
    _check(sc, ss.plan(sc))


def _campaign_scenario(seed: int) -> tuple[str, ss.Scenario]:
    """A campaign scenario: 5-16 drones, 3-6 goals, 10-40 zones, the families in turn."""
    rng = np.random.default_rng(seed)
    family = FAMILIES[seed % len(FAMILIES)]
    return family, generate_scenario(family, drones=int(rng.integers(5, 17)),
                                     goals=int(rng.integers(3, 7)),
                                     zones=int(rng.integers(10, 41)), seed=seed)


@pytest.mark.slow
def test_campaign_success_rate() -> None:
    """>= 95% of 120 random scenarios (5-16 drones, 3-6 goals, 10-40 zones) get a verified plan;
    every failure is a named InfeasiblePlanError/NoPathError, never a bad plan."""
    ok, failures = 0, []
    for seed in range(120):
        _, sc = _campaign_scenario(1000 + seed)
        try:
            plan = ss.plan(sc)
        except (InfeasiblePlanError, NoPathError) as e:
            failures.append(str(e))
            continue
        _check(sc, plan)
        ok += 1
    assert ok >= 0.95 * 120, failures


@pytest.mark.slow
def test_feasibility_campaign_of_500() -> None:
    """The reliability campaign: 500 seeded scenarios over the four families, 5-16 drones.

    Records the success rate, every failure's reason, and the worst verified separation and
    clearance; every returned plan passes the verifier (plan() itself refuses otherwise, and
    this checks again).  The bar asserted is the reliability issue's 99 %; measured 499 / 500
    (BENCHMARKS.md).
    """
    ok, failures, worst_ratio, worst_clear = 0, [], np.inf, np.inf
    for seed in range(500):
        family, sc = _campaign_scenario(5000 + seed)
        try:
            plan = ss.plan(sc)
        except (InfeasiblePlanError, NoPathError) as e:
            assert str(e)
            failures.append((family, seed, str(e)))
            continue
        report = ss.verify_plan(sc, plan)
        assert report.ok
        worst_ratio = min(worst_ratio, report.min_separation_ratio)
        worst_clear = min(worst_clear, float(report.min_clearance.min()))
        ok += 1
    print(f"\ncampaign: {ok}/500 verified, worst separation ratio {worst_ratio:.3f}, "
          f"worst clearance {worst_clear:.3f} m")
    for f in failures:
        print("  failed:", f)
    assert worst_ratio >= 1.0 and worst_clear >= 0.0
    assert ok >= 0.99 * 500


def test_long_lists_of_drones_are_shortened_in_messages() -> None:
    from swarmsync.errors import listed

    assert listed(["D1", "D2"]) == "D1, D2"
    assert listed([f"D{i}" for i in range(10)]) == "D0, D1, D2, D3, D4, D5 and 4 more"


def _paper_programs(result: ss.PlanResult) -> list[Any]:
    """Every paper drone's stage-6 program, alone on the grid, twice over (ten programs):
    the second time without the cones expected to bind, so that lazy cones add some in a
    second solve."""
    from swarmsync.decomposition import subproblem
    from swarmsync.trajopt import build_trajectory_qp

    alone = [build_trajectory_qp(subproblem(result.problem, [d]))
             for d in range(result.problem.n_drones)]
    return alone + [replace(qp, likely_cones=None) for qp in alone]


def test_solves_handed_to_a_worker_give_the_serial_results_in_order(monkeypatch,
                                                                    paper_result) -> None:
    """The per-drone programs' scheduler (programs built and set up here, only Clarabel's
    solves on workers) returns what solving them one after the other does, bit for bit and
    in order (lazy cones: some programs take two solves); the set-ups all run on the
    calling thread and the solves on a worker or, when the workers fall behind, on it."""
    import threading

    import swarmsync.pipeline as pipeline
    from swarmsync.solvers import ClarabelSolve

    opt = pipeline._lazy_limits(ss.PlannerOptions())
    qps = _paper_programs(paper_result)
    serial = [pipeline._solve_one(qp, opt) for qp in qps]
    set_up, solved = [], []
    real_init, real_solve = ClarabelSolve.__init__, ClarabelSolve.solve

    def init(self, *args):  # type: ignore[no-untyped-def]
        set_up.append(threading.get_ident())
        real_init(self, *args)

    def solve(self):  # type: ignore[no-untyped-def]
        solved.append(threading.get_ident())
        real_solve(self)

    monkeypatch.setattr(ClarabelSolve, "__init__", init)
    monkeypatch.setattr(ClarabelSolve, "solve", solve)
    ahead = pipeline._solve_ahead(qps, opt, workers=1)
    assert all(qp is given for (qp, _), given in zip(ahead, qps, strict=True))
    assert len(solved) == len(set_up) > len(qps)  # (some took a second, lazy round)
    assert set(set_up) == {threading.get_ident()}
    assert set(solved) - {threading.get_ident()}
    for (cps, iterations, stalled), (_, (cps2, iterations2, stalled2)) in zip(
            serial, ahead, strict=True):
        assert cps is not None and np.array_equal(cps, cps2)
        assert (iterations, stalled) == (iterations2, stalled2)


def test_a_solve_that_fails_on_a_worker_fails_the_call(monkeypatch, paper_result) -> None:
    """An error raised inside a handed-over solve reaches the caller (no lost error, no
    wait for a result that never comes)."""
    import swarmsync.pipeline as pipeline
    from swarmsync.solvers import ClarabelSolve

    opt = pipeline._lazy_limits(ss.PlannerOptions())
    real_solve = ClarabelSolve.solve
    calls = []

    def solve(self):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("the solver broke")
        real_solve(self)

    monkeypatch.setattr(ClarabelSolve, "solve", solve)
    with pytest.raises(RuntimeError, match="the solver broke"):
        pipeline._solve_ahead(_paper_programs(paper_result), opt, workers=1)


def test_a_cancelled_handover_is_not_solved() -> None:
    """A solve still waiting when its batch fails is not run by a worker afterwards, and
    nobody waits for it; one already claimed is not cancelled."""
    import swarmsync.pipeline as pipeline

    class Step:
        solved = 0

        def solve(self) -> None:
            Step.solved += 1

    waiting = pipeline._Handover(Step())  # type: ignore[arg-type]
    waiting.cancel()
    assert not waiting.run() and Step.solved == 0
    waiting.result()  # (returns at once)
    started = pipeline._Handover(Step())  # type: ignore[arg-type]
    assert started.run() and Step.solved == 1
    started.cancel()
    assert not started.run() and Step.solved == 1


def test_an_almost_solved_point_off_the_equalities_is_refused(monkeypatch, paper_result) -> None:
    """An "almost solved" point whose start or continuity rows are off by more than a few
    millimetres is no solution: projecting it onto the equalities would bend the curve
    (a jump of the pinned start control points shows up as a huge acceleration)."""
    import swarmsync.pipeline as pipeline
    from swarmsync.decomposition import subproblem
    from swarmsync.trajopt import build_trajectory_qp, solve_trajectory_qp

    opt = ss.PlannerOptions()
    qp = build_trajectory_qp(subproblem(paper_result.problem, [0]))
    good = solve_trajectory_qp(qp, opt.solver)
    cps, _, stalled = pipeline._solve_one(qp, opt)
    assert cps is not None and not stalled
    off = good.x.copy()
    off[qp.problem.n_variables // 2] += 1e-3  # about a metre in the scaled frame
    bad = replace(good, x=off, raw_status="AlmostSolved")
    monkeypatch.setattr(pipeline, "trajectory_qp_solves", as_solves(lambda *_: bad))
    cps, _, stalled = pipeline._solve_one(qp, opt)
    assert cps is None and stalled


def test_a_solver_stall_is_not_reported_as_infeasibility(monkeypatch, paper) -> None:
    """When the solver stalls on every rung, the error says so (and what may help), not that
    the corridors cannot be followed."""
    import swarmsync.pipeline as pipeline

    real = pipeline.solve_trajectory_qp

    def stalling(qp, options):
        sol = real(qp, options)
        if sol.x is None:
            return sol
        return replace(sol, x=sol.x + 1e-3, raw_status="AlmostSolved")

    monkeypatch.setattr(pipeline, "trajectory_qp_solves", as_solves(stalling))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(paper)
    err = info.value
    assert err.constraint == "solver" and "numerical trouble" in str(err)
    assert "stalled on the programs of" in str(err)


def test_the_64_drone_benchmark_scenario_plans_on_its_first_grid() -> None:
    """The scenario of `make bench` at 64 drones: verified without any recovery rung, every
    group re-planned in time windows (not over whole flights), nothing solved jointly."""
    sc = generate_scenario("open", drones=64, goals=16, zones=50, seed=0)
    res = ss.plan_detailed(sc)
    st = res.plan.stats
    assert st["recovery"] == []
    assert st["decomposition"]["windows"] > 0 and not st["decomposition"]["fallback_to_joint"]
    assert ss.verify_plan(sc, res.plan).ok


@pytest.mark.slow
def test_128_drones_plan_after_the_deconfliction_is_repaired() -> None:
    """128 drones, 28 goals, 77 zones (the benchmark's): drones from one start area share
    lanes, and the prioritised deconfliction leaves some no slot (a group of drones cannot
    be separated on the first grid).  A fleet this large has the repair rounds from the
    first attempt, which plans them all; without them the attempt rescheduled from the
    first one's flights does, at the same arrival time.  Without any rounds the ladder needs
    more time: the third attempt (a longer arrival time) or the fourth (a finer grid)
    plans."""
    from swarmsync.pipeline import PlannerOptions

    sc = generate_scenario("open", drones=128, goals=28, zones=77, seed=0)
    plan = ss.plan(sc)
    assert ss.verify_plan(sc, plan).ok
    assert plan.stats["recovery"] == []
    later = ss.plan(sc, PlannerOptions(repair_from_drones=129))
    assert ss.verify_plan(sc, later).ok
    (first,) = later.stats["recovery"]
    assert "cannot all be separated on 80 pieces" in first
    assert later.stats["repair_rounds"] > 0  # the rounds, from the flights
    assert f"T = {later.arrival_time:.1f} s" in first  # the time is kept
    assert later.arrival_time == pytest.approx(plan.arrival_time)
    unswept = ss.plan(sc, PlannerOptions(recovery_sweeps=0))
    assert ss.verify_plan(sc, unswept).ok
    assert unswept.arrival_time > 1.2 * plan.arrival_time


def test_the_ladder_repairs_the_schedule_at_the_same_time_then_with_more() -> None:
    """After drones that could not be separated, the second attempt keeps the arrival time
    and reschedules every drone against all the others (repair rounds); after a failure
    that needs more time it is skipped; the third has the longer arrival time with the
    rounds (after a crowded lane, first without them), and the finer grid goes back to what
    the caller asked for.  Every attempt after the first takes parting lanes as lanes."""
    from swarmsync.pipeline import PlannerOptions, _next_rung
    from swarmsync.timing import TimeGrid, TimingOptions

    grid = TimeGrid(100.0, np.linspace(0.0, 100.0, 51), np.zeros((1, 50), dtype=int))
    opt = PlannerOptions(recovery_sweeps=3)
    rung, same, t1 = _next_rung(0, opt.timing, grid, opt)
    assert (rung, same.repair_sweeps, t1) == (1, 3, pytest.approx(100.0))
    rung, longer, t2 = _next_rung(1, same, grid, opt)
    assert (rung, longer.repair_sweeps, t2) == (2, 3, pytest.approx(125.0))
    # lanes that part at their ends are one lane from the second attempt on
    assert not opt.timing.parting_lanes and same.parting_lanes and longer.parting_lanes
    assert _next_rung(0, opt.timing, grid, opt, retime=True)[::2] == (2, pytest.approx(125.0))
    # after a crowded lane the longer time comes without the rounds (the lane's entries are
    # kept instead), and drones that cannot be separated there get them at that time
    rung, lanes, t2 = _next_rung(0, opt.timing, grid, opt, retime=True, crowded=True)
    assert (rung, lanes.repair_sweeps, t2) == (2, 0, pytest.approx(125.0))
    rung, swept, t_same = _next_rung(2, lanes, grid, opt)
    assert (rung, swept.repair_sweeps, t_same) == (2, 3, pytest.approx(grid.arrival_time))
    assert _next_rung(2, swept, grid, opt)[:2] == (3, replace(swept, repair_sweeps=0,
                                                              piece_duration=1.0,
                                                              max_pieces=160))
    rung, finer, t3 = _next_rung(2, longer, grid, opt)
    assert (rung, finer.repair_sweeps, finer.max_pieces) == (3, 0, 2 * longer.max_pieces)
    assert t3 == pytest.approx(grid.arrival_time)  # the finer grid keeps the time
    # a caller's own rounds, as many: the same-time attempt would repeat the first
    asked = PlannerOptions(timing=TimingOptions(repair_sweeps=5), recovery_sweeps=3)
    rung, longer, t2 = _next_rung(0, asked.timing, grid, asked)
    assert (rung, longer.repair_sweeps, t2) == (2, 5, pytest.approx(125.0))
    assert _next_rung(2, longer, grid, asked)[1].repair_sweeps == 5


def test_after_a_first_attempt_with_repair_rounds_the_ladder_keeps_the_time_without() -> None:
    """A large fleet's first attempt has the repair rounds (``repair_from_drones``); after
    drones that could not be separated, the second keeps the arrival time without them,
    the third has the longer time with them; after a crowded lane the longer time comes
    without them, as for any fleet."""
    from swarmsync.pipeline import PlannerOptions, _next_rung
    from swarmsync.timing import TimeGrid

    grid = TimeGrid(100.0, np.linspace(0.0, 100.0, 51), np.zeros((1, 50), dtype=int))
    opt = PlannerOptions(recovery_sweeps=3)
    swept = replace(opt.timing, repair_sweeps=3)
    rung, bare, t1 = _next_rung(0, swept, grid, opt)
    assert (rung, bare.repair_sweeps, t1) == (1, 0, pytest.approx(100.0))
    rung, longer, t2 = _next_rung(1, bare, grid, opt)
    assert (rung, longer.repair_sweeps, t2) == (2, 3, pytest.approx(125.0))
    rung, lanes, t2 = _next_rung(0, swept, grid, opt, retime=True, crowded=True)
    assert (rung, lanes.repair_sweeps, t2) == (2, 0, pytest.approx(125.0))


def test_the_first_attempt_has_repair_rounds_from_repair_from_drones(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The first deconfliction of a fleet of ``repair_from_drones`` drones or more runs the
    repair rounds, of a smaller one not; a caller's own rounds are kept."""
    import swarmsync.pipeline as pl

    seen: list[int] = []
    real = pl.deconflict_waypoints

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(kwargs["sweeps"])
        return real(*args, **kwargs)

    monkeypatch.setattr(pl, "deconflict_waypoints", spy)
    sc = generate_scenario("open", drones=5, goals=3, zones=14, seed=0)
    for limit, asked, first in ((6, 0, 0), (5, 0, 3), (5, 4, 4)):
        seen.clear()
        opt = pl.PlannerOptions(repair_from_drones=limit, recovery_sweeps=3,
                                timing=replace(pl.PlannerOptions().timing, repair_sweeps=asked))
        plan = ss.plan(sc, opt)
        assert ss.verify_plan(sc, plan).ok
        assert seen[0] == first
        if not plan.stats["recovery"]:
            assert plan.stats["repair_rounds"] == first


@pytest.mark.parametrize("threads", [1, 2])
def test_a_poll_between_the_per_drone_programs_ends_the_stage(
        paper_result, threads, monkeypatch: pytest.MonkeyPatch) -> None:
    """The per-drone programs call ``poll`` before each is built (the planner's time
    budget): with nothing raised the flights are as without it, and what it raises ends
    the stage there, with no further program built."""
    import swarmsync.pipeline as pipeline
    from swarmsync.pipeline import PlannerOptions, _solve_each

    prob = paper_result.problem
    opt = PlannerOptions(threads=threads)
    calls: list[int] = []
    polled, _, _ = _solve_each(prob, opt, poll=lambda: calls.append(1))
    plain, _, _ = _solve_each(prob, opt)
    assert polled is not None and plain is not None
    np.testing.assert_array_equal(polled, plain)
    assert len(calls) == prob.n_drones

    built: list[int] = []
    real_build = pipeline.build_trajectory_qp

    def spent_at_third() -> None:
        if len(calls) == 2:
            raise RuntimeError("spent")
        calls.append(1)

    calls.clear()
    monkeypatch.setattr(pipeline, "build_trajectory_qp",
                        lambda p: built.append(1) or real_build(p))
    with pytest.raises(RuntimeError, match="spent"):
        _solve_each(prob, opt, poll=spent_at_third)
    assert len(built) == 2


def test_lazy_limits_leave_the_per_drone_optima_unchanged(paper_result) -> None:
    # Stage 6 generates the speed and acceleration cones lazily; each drone's optimum is the
    # one with every cone imposed (to the solver's tolerances), and it meets every limit.
    from swarmsync.pipeline import PlannerOptions, _solve_each
    from swarmsync.trajopt import jerk_cost

    prob = paper_result.problem
    lazy, _, _ = _solve_each(prob, PlannerOptions())
    every, _, _ = _solve_each(prob, PlannerOptions(initial_cone_rounds=0))
    assert lazy is not None and every is not None
    assert np.abs(lazy - every).max() < 0.01  # m, on an 800 m map
    h = prob.grid.piece_duration
    for d in range(prob.n_drones):
        assert jerk_cost(lazy[d], h) == pytest.approx(jerk_cost(every[d], h), rel=1e-5)
    speed = np.linalg.norm(prob.degree * np.diff(lazy, axis=2) / h, axis=-1)
    assert speed.max() <= prob.max_speed * (1 + 1e-6)
    assert speed.max() > 0.9 * prob.max_speed  # the limit binds somewhere: cones were added


def test_a_drone_whose_merged_program_fails_is_solved_on_the_grid(monkeypatch,
                                                                  paper_result) -> None:
    # Stage 6 solves each drone on merged pieces of its own; where that program fails (here:
    # made infeasible for drone 1), the drone's program on the shared grid is solved instead,
    # and the other drones keep their merged flights.
    from swarmsync import pipeline
    from swarmsync.pipeline import PlannerOptions, _solve_each

    prob = paper_result.problem
    merged, _, _ = _solve_each(prob, PlannerOptions())
    on_grid, _, _ = _solve_each(prob, PlannerOptions(initial_piece_time=0.0))
    # pieces shorter than one of the grid's are the grid's
    short, _, _ = _solve_each(prob, PlannerOptions(
        initial_piece_time=0.9 * prob.grid.piece_duration))
    assert short is not None and on_grid is not None and np.array_equal(short, on_grid)
    real = pipeline.coarse_problem

    def failing(sub: Any, span: int) -> Any:
        coarse, parts = real(sub, span)
        if np.array_equal(sub.starts[0], prob.starts[1]):
            coarse = replace(coarse, max_speed=1e-3)  # cannot reach the goal in time
        return coarse, parts

    monkeypatch.setattr(pipeline, "coarse_problem", failing)
    mixed, failed, _ = _solve_each(prob, PlannerOptions())
    assert merged is not None and on_grid is not None and mixed is not None and failed == []
    assert np.array_equal(mixed[1], on_grid[1])
    assert np.array_equal(np.delete(mixed, 1, axis=0), np.delete(merged, 1, axis=0))
    assert not np.array_equal(merged[1], on_grid[1])  # the two programs differ


def test_after_a_crowded_lane_the_arrival_time_is_the_least_the_lanes_need() -> None:
    """The time after a crowded lane is the least one (from a shortest) at which no lane is
    crowded, to the bisection's step: uncrowded there, crowded one step before; the
    stretched time itself when the lanes are crowded there too."""
    from types import SimpleNamespace

    from swarmsync.pipeline import _uncrowded_time
    from swarmsync.timing import TimingOptions, build_time_grid, crowded_lanes
    paths = lane_queue()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    radii = np.full(5, 3.0)
    narrow = [np.array([50.0, 4.0, 50.0]) for _ in paths]
    lim = SimpleNamespace(cruise_speed=10.0, max_speed=15.0, max_acceleration=4.0)
    timing = TimingOptions()

    def crowded(t: float) -> bool:
        grid = build_time_grid(lengths, 10.0, 15.0, 4.0, t, timing)
        return bool(crowded_lanes(paths, grid, radii, 15.0, narrow))

    assert crowded(90.0) and not crowded(180.0)
    t = _uncrowded_time(paths, lengths, narrow, radii, lim, timing, 90.0, 180.0, steps=6)
    assert 90.0 < t < 180.0
    assert not crowded(t) and crowded(t - 90.0 / 2**6)
    assert crowded(89.5)  # (45 pieces of 1.99 s)
    assert _uncrowded_time(paths, lengths, narrow, radii, lim, timing, 89.5, 90.0) == 90.0


def test_a_crowded_lane_moves_on_to_the_next_attempt_without_solving(monkeypatch,
                                                                       paper) -> None:
    """When the deconfliction reports a narrow lane with more drones than entry pieces, the
    attempt is given up before any trajectory program (the recovery names the lane's
    drones), and the next attempts keep the lanes' shared entries and take parting lanes
    for its drones; on the last attempt a crowded lane is solved anyway."""
    import swarmsync.pipeline as pipeline

    real_deconflict, real_solve = pipeline.deconflict_waypoints, pipeline._solve_each
    calls: list[str] = []

    kept: list[bool] = []
    stops: list[bool] = []
    parting: list[object] = []

    def crowding(*args, crowded=None, keep_entries=False, **kwargs):
        calls.append("deconflict")
        kept.append(keep_entries)
        parting.append(kwargs.get("parting"))
        stops.append(kwargs.get("stop_when_crowded", False))
        if crowded is not None:
            crowded.append([0, 1])
        return real_deconflict(*args, crowded=crowded, keep_entries=keep_entries, **kwargs)

    def solving(*args, **kwargs):
        calls.append("solve")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(pipeline, "deconflict_waypoints", crowding)
    monkeypatch.setattr(pipeline, "_solve_each", solving)
    # as if the paper had parting lanes (it has none): which drones they are asked for
    monkeypatch.setattr(pipeline, "parting_joins", lambda paths, radii, widths, p: bool(p))
    res = pipeline.plan_detailed(paper)
    assert calls[:3] == ["deconflict", "deconflict", "deconflict"]  # two attempts given up
    assert calls[3] == "solve"
    assert kept == [False, True, True]  # after a crowded lane, lane entries are kept
    assert stops == [True, True, False]  # the reschedules are skipped where unused
    # parting lanes from the second attempt on, for the drones of the crowded lane
    assert parting == [frozenset(), frozenset({0, 1}), frozenset({0, 1})]
    assert ss.verify_plan(paper, res.plan).ok
    (first, second) = res.plan.stats["recovery"]
    names = f"{paper.drones[0].id}, {paper.drones[1].id}"
    assert f"a narrow lane of 2 drones ({names}) has fewer entry pieces" in first
    assert "has fewer entry pieces" in second
    # the next time is half the stretch (the paper's lanes are not crowded in fact): 1.125 T
    # to the bisection's step (1/32 of the other half)
    t1, t2 = (float(m.split("T = ")[1].split(" s")[0]) for m in (first, second))
    assert 1.125 * t1 - 0.1 <= t2 <= (1.125 + 0.125 / 32) * t1 + 0.1
    calls.clear()
    unchecked = pipeline.plan_detailed(paper, pipeline.PlannerOptions(lane_capacity_check=False))
    assert calls[:2] == ["deconflict", "solve"] and unchecked.plan.stats["recovery"] == []
    assert stops[3] is False
    # with two attempts, the second is the last: the skipped step does not count
    calls.clear()
    del stops[:]
    two = pipeline.plan_detailed(paper, pipeline.PlannerOptions(recovery_rungs=2))
    assert calls[:3] == ["deconflict", "deconflict", "solve"] and stops == [True, False]
    assert ss.verify_plan(paper, two.plan).ok


def test_group_programs_are_bounded_by_iterations_not_time(monkeypatch) -> None:
    """The group and window programs run without a time limit (their iterations bound them),
    so a plan does not depend on the machine's load; the per-drone programs keep the
    solver's time limit."""
    import swarmsync.pipeline as pipeline

    real = pipeline._solve_one_steps
    seen: list[tuple[int, float]] = []

    def spy(qp, opt):
        seen.append((opt.solver.max_iter, opt.solver.time_limit))
        return real(qp, opt)

    monkeypatch.setattr(pipeline, "_solve_one_steps", spy)
    sc = generate_scenario("open", drones=16, goals=6, zones=30, seed=0)
    opt = pipeline.PlannerOptions()
    res = pipeline.plan_detailed(sc, opt)
    assert ss.verify_plan(sc, res.plan).ok
    groups = [limit for iters, limit in seen if iters == opt.group_iterations]
    alone = [limit for iters, limit in seen if iters == opt.solver.max_iter]
    assert groups and all(limit == float("inf") for limit in groups)
    assert len(alone) >= len(sc.drones) and all(limit == opt.solver.time_limit for limit in alone)


@pytest.mark.parametrize("cache", [True, False])
def test_the_projection_onto_the_equalities_is_the_least_norm_step(paper_result, monkeypatch,
                                                                   cache) -> None:
    """The continuity projection moves a point by the least-norm step onto the equality
    rows (checked against a dense least-squares solve), whether the factorisation is new or
    reused from another drone on the same grid; drones on one grid share one factorisation,
    and programs above the size limit are not kept."""
    import swarmsync.pipeline as pipeline
    from swarmsync.decomposition import subproblem
    from swarmsync.trajopt import build_trajectory_qp

    prob = paper_result.problem
    rng = np.random.default_rng(3)
    pipeline._GRAM_FACTORS.clear()
    if not cache:
        monkeypatch.setattr(pipeline, "_GRAM_MAX_VARIABLES", 0)
    for d in range(prob.n_drones):
        qp = build_trajectory_qp(subproblem(prob, [d]))
        a_eq, b_eq = qp.equalities
        x = rng.normal(size=qp.problem.n_variables)
        resid = qp.equality_residual(x)
        moved = pipeline._meet_equalities(qp, x, resid)
        dense = a_eq.toarray()
        step = np.linalg.lstsq(dense, resid, rcond=None)[0]  # least norm: a_eq' (a_eq a_eq')^-1
        assert np.allclose(moved, x + step, atol=1e-9)
        assert np.abs(dense @ moved - b_eq).max() < 1e-9
    if cache:
        assert 1 <= len(pipeline._GRAM_FACTORS) < prob.n_drones
    else:
        assert not pipeline._GRAM_FACTORS


def test_references_that_overtake_in_a_narrow_lane_are_replanned_in_its_order() -> None:
    """Drone 0 enters a 4 m lane (radii 3 m: no passing) three pieces before drone 1 and
    leaves it three before; drone 1 comes from far behind at speed, and the two least-jerk
    references overtake inside the lane.  The pair is re-planned with its own relative
    corridors: the new references keep drone 0 ahead all through the lane, by at least
    the pair's separation along it."""
    from swarmsync.pipeline import PlannerOptions, _lane_order, _solve_each
    from swarmsync.relative_corridors import lane_reversals
    from swarmsync.safe_corridors import Corridors
    from swarmsync.timing import TimeGrid
    from swarmsync.trajopt import TrajectoryProblem

    bounds = (-600.0, -100.0, 1000.0, 100.0)

    def rect(x0: float, x1: float, y0: float, y1: float) -> tuple[np.ndarray, ...]:
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
        a = np.array([[0, -1], [1, 0], [0, 1], [-1, 0], [-1, 0], [0, -1], [1, 0], [0, 1]],
                     dtype=float)
        b = np.array([-y0, x1, y1, -x0, -bounds[0], -bounds[1], bounds[2], bounds[3]])
        return corners, a, b

    rects = [rect(-600, 2, -40, 40), rect(0, 600, -2, 2), rect(598, 1000, -40, 40)]
    cor = Corridors(A=np.stack([r[1] for r in rects]), b=np.stack([r[2] for r in rects]),
                    corners=np.stack([r[0] for r in rects]))
    seg = np.array([[0] * 2 + [1] * 14 + [2] * 8, [0] * 5 + [1] * 13 + [2] * 6])
    grid = TimeGrid(96.0, np.linspace(0.0, 96.0, 25), seg)
    prob = TrajectoryProblem(
        starts=np.array([[-40.0, 0.0], [-500.0, 0.0]]),
        arrivals=np.array([[700.0, 20.0], [700.0, -20.0]]), grid=grid, corridors=[cor, cor],
        degree=5, max_speed=40.0, max_acceleration=5.0, bounds=bounds)
    opt = PlannerOptions(threads=1)
    initial, _, _ = _solve_each(prob, opt)
    corners = np.stack([cor.corners[seg[i]] for i in range(2)])
    radii = np.array([3.0, 3.0])
    assert lane_reversals(initial, radii, corners, bounds) == [(0, 1)]
    lead = initial[0, 2:16, :, 0] - initial[1, 2:16, :, 0]
    assert lead.min() < -50.0  # drone 1 passes drone 0 by tens of metres
    fixed, moved = _lane_order(prob, initial, radii, corners, bounds, opt)
    assert moved == [0, 1]
    assert lane_reversals(fixed, radii, corners, bounds) == []
    both = slice(5, 16)  # the pieces both fly the lane
    lead = fixed[0, both, :, 0] - fixed[1, both, :, 0]
    gap = fixed[0, both, :, :] - fixed[1, both, :, :]
    assert (lead > 0).all()
    assert np.hypot(gap[..., 0], gap[..., 1]).min() >= 6.0 - 1e-6


def test_plans_do_not_depend_on_the_thread_count(paper, paper_result) -> None:
    """The per-drone programs are built on the calling thread and solved on the workers, at
    most two per worker ahead: one, two and three threads give the same control points for
    the paper's five drones (more programs than the window, which exercises its hand-off)."""
    for threads in (1, 2, 3):
        plan = ss.plan(paper, ss.PlannerOptions(threads=threads))
        for mine, ref in zip(plan.drones, paper_result.plan.drones, strict=True):
            assert np.array_equal(mine.trajectory.control_points, ref.trajectory.control_points)


def test_after_a_crowded_lane_the_finer_grid_has_the_whole_stretch(monkeypatch,
                                                                    paper) -> None:
    """After a crowded lane the next attempt takes the least time the lanes need (at least
    half the stretch: 1.125 T on the paper, whose lanes are not crowded in fact); when it
    fails too, the last rung, the twice finer grid, takes the whole stretch (1.25 T)."""
    import swarmsync.pipeline as pipeline

    real_deconflict, real_each = pipeline.deconflict_waypoints, pipeline._solve_each
    deconflicted: list[int] = []
    solved: list[int] = []

    def crowding_once(*args, crowded=None, **kwargs):
        deconflicted.append(1)
        if crowded is not None and len(deconflicted) == 1:
            crowded.append([0, 1])
        return real_deconflict(*args, crowded=crowded, **kwargs)

    def failing_once(prob, opt, log=None, poll=None):
        solved.append(1)
        if len(solved) == 1:
            return None, [0], False  # drone 0 cannot follow its corridors
        return real_each(prob, opt, log, poll)

    monkeypatch.setattr(pipeline, "deconflict_waypoints", crowding_once)
    monkeypatch.setattr(pipeline, "_solve_each", failing_once)
    res = pipeline.plan_detailed(paper)
    assert ss.verify_plan(paper, res.plan).ok
    crowded, failed = res.plan.stats["recovery"]
    assert "cannot follow the corridors" in failed
    t0, t1 = (float(m.split("T = ")[1].split(" s")[0]) for m in (crowded, failed))
    assert 1.125 * t0 - 0.1 <= t1 < 1.13 * t0 + 0.1
    assert res.plan.arrival_time == pytest.approx(1.25 * t0, abs=0.06)
    before = int(failed.split(" pieces, T")[0].split()[-1])
    assert res.plan.stats["pieces"] >= 2 * before  # twice as fine, over a longer flight


def test_a_drone_that_cannot_follow_its_corridors_is_told_what_would_let_it(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario) -> None:
    """Every attempt's per-drone programs fail for one drone (as if its turns were too
    tight): the error names it and the limits, and says what to change: a later arrival
    (the arrival time, where the scenario forces one, else the cruise speed) or a higher
    acceleration."""
    from swarmsync import pipeline

    monkeypatch.setattr(pipeline, "_solve_each", lambda prob, opt, log=None, poll=None:
                        (None, [0], False))
    for doc in (paper.model_dump(), {**paper.model_dump(), "arrival_time": 120.0}):
        sc = ss.parse_scenario(doc)
        with pytest.raises(InfeasiblePlanError) as info:
            ss.plan(sc)
        assert info.value.constraint == "limits" and info.value.drones == ("UAV1",)
        later = ("set a later arrival_time" if sc.arrival_time is not None
                 else "lower limits.cruise_speed (a later arrival)")
        assert (f"UAV1 cannot follow its corridors within max_speed and max_acceleration by "
                f"the arrival time (tight turns between keep-out zones): {later}, raise "
                "limits.max_acceleration") in str(info.value)


def test_a_drone_too_fast_for_its_turns_plans_at_a_later_arrival() -> None:
    """Three hairpin turns at a cruise speed of 20 m/s and 3 m/s^2: every rung of the ladder
    (two arrival times, the finer grid) fails on the turns, and the rungs for the limits
    lengthen the arrival time until the drone can follow its corridors.  Without them the
    scenario is refused on the limits."""
    sc = slalom()
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(sc, ss.PlannerOptions(limit_rungs=0))
    assert info.value.constraint == "limits" and info.value.drones == ("D0",)
    assert len(info.value.attempts) == 3
    plan = ss.plan(sc)
    _check(sc, plan)
    tried = plan.stats["recovery"]
    assert len(tried) >= 3 and all("D0 cannot follow the corridors" in t for t in tried)
    last = float(tried[-1].rsplit("T = ", 1)[1].split(" s")[0])
    assert plan.arrival_time == pytest.approx(1.25 * last, rel=1e-3)
    assert plan.stats["arrival_time_extended"]["to"] == plan.arrival_time


def test_the_rungs_for_the_limits_lengthen_the_time_by_the_stretch_and_end(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario) -> None:
    """Where the per-drone programs always fail, the ladder's three rungs for the limits
    (the first time, a longer one, the finer grid) are followed by ``limit_rungs``
    attempts, each at ``time_stretch`` times the arrival time before, on the grid of the
    longer time before the finer one; then the error names the drone."""
    from swarmsync import pipeline

    monkeypatch.setattr(pipeline, "_solve_each", lambda prob, opt, log=None, poll=None:
                        (None, [0], False))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(paper, ss.PlannerOptions(limit_rungs=3, time_stretch=1.5))
    tried = info.value.attempts
    assert len(tried) == 3 + 3 and info.value.constraint == "limits"
    times = [float(t.rsplit("T = ", 1)[1].split(" s")[0]) for t in tried]
    pieces = [int(t.split(" on ")[1].split(" pieces")[0]) for t in tried]
    assert times[2] == times[1] == pytest.approx(1.5 * times[0], rel=1e-3)
    for before, after in itertools.pairwise(times[2:]):
        assert after == pytest.approx(1.5 * before, rel=1e-3)
    assert pieces[2] > pieces[1] and pieces[4] < pieces[2]  # the finer grid, then not


def _failing_decompositions(monkeypatch: pytest.MonkeyPatch,
                            groups: list[list[int]]) -> list[np.ndarray]:
    """Make the planner's first ``len(groups)`` decomposed solves report ``groups[n]`` as
    proven inseparable; the flights each solve was given, as they come."""
    import swarmsync.pipeline as pl

    real = pl.solve_decomposed
    flights: list[np.ndarray] = []

    def failing(prob: Any, initial: np.ndarray, *args: Any, **kwargs: Any) -> Any:
        cps, rel, dec = real(prob, initial, *args, **kwargs)
        flights.append(initial.copy())
        if len(flights) <= len(groups):
            return None, rel, replace(dec, failed=groups[len(flights) - 1],
                                      proven_infeasible=True)
        return cps, rel, dec

    monkeypatch.setattr(pl, "solve_decomposed", failing)
    return flights


def test_drones_taking_turns_through_gaps_plan_at_a_later_arrival() -> None:
    """Nine drones of 0.3-4.2 m between 15 zones of a world 33 m wide: every rung of the
    ladder fails on drones that cannot be separated, up to 1.25 times the first arrival
    time and on the finer grid.  The rungs for the separation lengthen the arrival time on
    the finer grid until they can; without them the scenario is refused."""
    sc = ss.load_scenario(Path(__file__).parent / "data" / "feasible" / "taking_turns.json")
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(sc, ss.PlannerOptions(separation_rungs=0))
    assert info.value.constraint == "separation" and len(info.value.attempts) == 5
    plan = ss.plan(sc)
    _check(sc, plan)
    tried = plan.stats["recovery"]
    assert tried[:5] == list(info.value.attempts)
    times = [float(t.rsplit("T = ", 1)[1].split(" s")[0]) for t in tried]
    pieces = [int(t.split(" on ")[1].split(" pieces")[0]) for t in tried]
    assert plan.arrival_time == pytest.approx(1.25 * times[-1], rel=1e-3)
    assert plan.arrival_time > 1.25 * times[0]
    # the finer grid's pieces (half the coarser one's)
    k = len(plan.drones[0].trajectory.breaks) - 1
    assert plan.arrival_time / k == pytest.approx(times[4] / pieces[4], rel=0.05)
    assert times[3] / pieces[3] == pytest.approx(2 * times[4] / pieces[4], rel=0.05)


def test_the_rungs_for_the_separation_lengthen_the_time_on_the_finer_grid(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario) -> None:
    """Where drones are proven inseparable on every rung of the ladder (the first time, the
    same from its flights, with repair rounds, a longer time, the finer grid), up to
    ``separation_rungs`` attempts follow, each at ``time_stretch`` times the arrival time
    before, on the finer grid; a fleet above ``joint_drones`` gets none."""
    failing = [[0, 1]] * 7
    _failing_decompositions(monkeypatch, failing)
    res = ss.plan_detailed(paper)
    tried = res.plan.stats["recovery"]
    assert len(tried) == 7 and all("cannot all be separated" in t for t in tried)
    times = [float(t.rsplit("T = ", 1)[1].split(" s")[0]) for t in tried]
    pieces = [int(t.split(" on ")[1].split(" pieces")[0]) for t in tried]
    assert times[4] == times[3] == pytest.approx(1.25 * times[0], rel=1e-3)
    assert pieces[4] > pieces[3]  # the finer grid
    for before, after in itertools.pairwise([*times[4:], res.plan.arrival_time]):
        assert after == pytest.approx(1.25 * before, rel=1e-3)
    for t, k in zip(times[5:], pieces[5:], strict=True):  # the finer grid's pieces (or its
        assert t / k < 0.6 * times[3] / pieces[3]  # most pieces), not the coarser one's
    for options, attempts in ((ss.PlannerOptions(separation_rungs=1), 6),
                              (ss.PlannerOptions(joint_drones=4), 5)):
        _failing_decompositions(monkeypatch, failing)
        with pytest.raises(InfeasiblePlanError) as info:
            ss.plan(paper, options)
        assert len(info.value.attempts) == attempts
        assert info.value.constraint == "separation"


@pytest.mark.parametrize("rungs", [1, 4])
def test_drones_that_cannot_be_separated_are_rescheduled_from_their_flights(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario, rungs: int) -> None:
    """After an attempt whose drones cannot all be separated, the next one keeps its grid
    and reschedules from the per-drone flights it flew (once a plan, not counted as a rung
    of ``recovery_rungs``); the recovery log says so."""
    import swarmsync.pipeline as pl

    real_deconflict = pl.deconflict_waypoints
    given: list[Any] = []
    flown: list[Any] = []
    grids: list[Any] = []

    def spy(paths: Any, grid: Any, *args: Any, **kwargs: Any) -> Any:
        given.append(grid)
        flown.append(kwargs.get("flown"))
        out = real_deconflict(paths, grid, *args, **kwargs)
        grids.append(out[0])
        return out

    # as if drones 0 and 1 had been proven inseparable on the first attempt
    flights = _failing_decompositions(monkeypatch, [[0, 1]])
    monkeypatch.setattr(pl, "deconflict_waypoints", spy)
    res = pl.plan_detailed(paper, pl.PlannerOptions(recovery_rungs=rungs))
    assert ss.verify_plan(paper, res.plan).ok
    assert flown[0] is None and len(flown) == 2
    assert np.array_equal(flown[1], flights[0])
    assert np.array_equal(given[1].segment, grids[0].segment)  # the grid that was flown
    assert res.plan.arrival_time == pytest.approx(grids[0].arrival_time)
    (first,) = res.plan.stats["recovery"]
    ids = f"{paper.drones[0].id}, {paper.drones[1].id}"
    assert f"drones {ids} cannot all be separated" in first
    # switched off, the next attempt is the ladder's next rung, from the model's times
    flights.clear(), given.clear(), flown.clear()
    res = pl.plan_detailed(paper, pl.PlannerOptions(recovery_rungs=max(rungs, 2),
                                                    retime_flights=False))
    assert flown == [None, None] and ss.verify_plan(paper, res.plan).ok
    # and so is it with no repair rounds to run (it would fly the same grid again)
    flights.clear(), given.clear(), flown.clear()
    res = pl.plan_detailed(paper, pl.PlannerOptions(recovery_rungs=max(rungs, 2),
                                                    recovery_sweeps=0))
    assert flown[:2] == [None, None] and ss.verify_plan(paper, res.plan).ok


def test_a_group_with_no_pair_to_blame_is_named_itself(monkeypatch: pytest.MonkeyPatch,
                                                        paper: ss.Scenario,
                                                        paper_result: Any) -> None:
    """When the ladder ends on a group whose diagnosis singles out no pair, the error names
    the group's drones (and the attempts), not just "no feasible trajectory"."""
    import swarmsync.pipeline as pl

    monkeypatch.setattr(pl, "_elastic_blame", lambda *args: [])
    failure = pl._Failure(paper_result.problem, paper_result.relative, paper_result.grid, [],
                          group=[0, 2, 3])
    err = pl._infeasible(paper, ["attempt one"], failure, pl.PlannerOptions())
    names = [paper.drones[d].id for d in (0, 2, 3)]
    assert f"drones {', '.join(names)} cannot all be separated" in str(err)
    assert "tried: attempt one" in str(err)
    assert err.stage == "joint_qp" and list(err.drones) == names
    assert "around" not in str(err)  # (these references break none of their constraints)


def test_a_group_without_constraints_of_its_own_is_named_itself(paper: ss.Scenario,
                                                              paper_result: Any) -> None:
    """A group that failed against the half-planes of the drones around it, with no
    relative constraint between its own drones, has no pair to blame: the error names the
    group (the elastic diagnosis once read its variables as constraints and named a pair
    out of range)."""
    import swarmsync.pipeline as pl

    rel = paper_result.relative
    pair = sorted((int(rel.i[0]), int(rel.j[0])))  # a pair with constraints of its own
    inside = np.isin(rel.i, pair) & np.isin(rel.j, pair)
    failure = pl._Failure(paper_result.problem, rel.select(~inside), paper_result.grid, [],
                          group=pair)
    err = pl._infeasible(paper, ["attempt one"], failure, pl.PlannerOptions())
    ids = f"{paper.drones[pair[0]].id}, {paper.drones[pair[1]].id}"
    assert str(err).startswith(f"drones {ids} cannot all be separated (no single pair")
    assert err.attempts == ("attempt one",) and err.reason + "; tried: attempt one" == str(err)


def test_a_group_with_no_pair_to_blame_is_told_where_and_when_its_drones_meet(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario, paper_result: Any) -> None:
    """The message of a group too large to blame a pair says where and when their
    references break their relative constraints: a point inside their corridors there, and
    times inside the pieces where they break."""
    import swarmsync.pipeline as pl

    monkeypatch.setattr(pl, "_elastic_blame", lambda *args: [])
    rel = paper_result.relative
    broken = rel.piece >= 41  # as if the references of those pieces collided
    rel = replace(rel, reference_margin=np.where(broken, -1.0, 5.0))
    grid, prob = paper_result.grid, paper_result.problem
    err = str(pl._infeasible(paper, ["attempt one"],
                             pl._Failure(prob, rel, grid, [], group=[0, 2, 3, 4]),
                             pl.PlannerOptions()))
    where = err.split("where their corridors meet at t = ")[1]
    t0, t1 = (float(v) for v in where.split(" s")[0].split("-"))
    x, y = (float(v) for v in where.split("around (")[1].split(")")[0].split(", "))
    boxes = [prob.corridors[d].corners[grid.segment[d][k]]
             for ends in (rel.i[broken], rel.j[broken])
             for d, k in zip(ends, rel.piece[broken], strict=True)]
    lo, hi = np.min([b.min(axis=0) for b in boxes], axis=0), np.max(
        [b.max(axis=0) for b in boxes], axis=0)
    assert lo[0] - 0.5 <= x <= hi[0] + 0.5 and lo[1] - 0.5 <= y <= hi[1] + 0.5
    pieces = rel.piece[broken]
    assert grid.breaks[pieces.min()] - 0.5 <= t0 < t1 <= grid.breaks[pieces.max() + 1] + 0.5
    # and the two keep-out zones whose edges are nearest that point
    edge = np.hypot(*(paper.zone_centers - [x, y]).T) - paper.zone_radii
    first, second = (paper.zone_id(int(k)) for k in np.argsort(edge)[:2])
    assert f"m, between keep-out zones {first} and {second};" in err


def test_a_pair_to_blame_is_told_where_it_cannot_pass(monkeypatch: pytest.MonkeyPatch,
                                                     paper: ss.Scenario,
                                                     paper_result: Any) -> None:
    """The message of the pair the diagnosis blames says when and where: the middle of their
    corridors in the pieces blamed, and the keep-out zones nearest it (the gap to widen)."""
    import swarmsync.pipeline as pl

    monkeypatch.setattr(pl, "_elastic_blame", lambda *args: [0])
    rel, grid, prob = paper_result.relative, paper_result.grid, paper_result.problem
    err = str(pl._infeasible(paper, ["attempt one"], pl._Failure(prob, rel, grid, []),
                             pl.PlannerOptions()))
    i, j, k = int(rel.i[0]), int(rel.j[0]), int(rel.piece[0])
    assert err.startswith(f"drones {paper.drones[i].id} and {paper.drones[j].id} cannot be "
                          f"separated in piece {k} (t = {grid.breaks[k]:.1f}-"
                          f"{grid.breaks[k + 1]:.1f} s) around (")
    x, y = (float(v) for v in err.split("around (")[1].split(")")[0].split(", "))
    boxes = [prob.corridors[d].corners[grid.segment[d][k]] for d in (i, j)]
    lo, hi = np.min([b.min(axis=0) for b in boxes], axis=0), np.max(
        [b.max(axis=0) for b in boxes], axis=0)
    assert lo[0] - 0.5 <= x <= hi[0] + 0.5 and lo[1] - 0.5 <= y <= hi[1] + 0.5
    edge = np.hypot(*(paper.zone_centers - [x, y]).T) - paper.zone_radii
    first, second = (paper.zone_id(int(k)) for k in np.argsort(edge)[:2])
    assert (f"m, between keep-out zones {first} and {second}: their corridors leave no room "
            "to pass; tried: attempt one") in err


def test_the_place_of_a_pair_that_cannot_pass_is_where_its_reference_flights_are(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario, paper_result: Any) -> None:
    """Given the attempt's reference flights, the place is where the pair flies in the
    pieces blamed (the median of its control points' means there), not the middle of
    its corridors: a first corridor can run hundreds of metres past the drones."""
    import swarmsync.pipeline as pl

    rel, grid, prob = paper_result.relative, paper_result.grid, paper_result.problem
    ref = paper_result.initial
    # the row whose pair's reference is furthest from its corridors' middle
    far = [np.linalg.norm(pl._middle(prob, grid, [int(a), int(b)], [int(k)] * 2)
                          - pl._middle(prob, grid, [int(a), int(b)], [int(k)] * 2, ref))
           for a, b, k in zip(rel.i, rel.j, rel.piece, strict=True)]
    m = int(np.argmax(far))
    assert far[m] > 5.0
    monkeypatch.setattr(pl, "_elastic_blame", lambda *args: [m])
    err = str(pl._infeasible(paper, ["attempt one"],
                             pl._Failure(prob, rel, grid, [], reference=ref),
                             pl.PlannerOptions()))
    x, y = (float(v) for v in err.split("around (")[1].split(")")[0].split(", "))
    i, j, k = int(rel.i[m]), int(rel.j[m]), int(rel.piece[m])
    at = np.median([ref[i, k].mean(axis=0), ref[j, k].mean(axis=0)], axis=0)
    assert (x, y) == (round(float(at[0])), round(float(at[1])))


def test_a_place_near_one_zone_or_none_is_worded_so() -> None:
    """With one keep-out zone the place is "next to" it; with none, the point alone."""
    import swarmsync.pipeline as pl

    base = dict(name="t", bounds=[-10, -100, 200, 100], drones=[{"id": "A", "start": [0, 0]}],
                goals=[{"id": "G", "position": [100, 0]}])
    one = ss.Scenario.model_validate({**base, "zones": [{"center": [50, 40], "radius": 5}]})
    assert pl._around(one, np.array([50.2, 0.0])) == " around (50, 0) m, next to keep-out zone Z1"
    none = ss.Scenario.model_validate(base)
    assert pl._around(none, np.array([49.6, -0.4])) == " around (50, 0) m"


def test_after_a_failed_attempt_from_flights_the_ladder_goes_on_as_without_it(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario) -> None:
    """When the attempt rescheduled from the flights fails too (on other drones), the next
    attempt is the one that would have followed the first failure: its rung, and parting
    lanes for the drones the first attempt failed on."""
    import swarmsync.pipeline as pl

    real_deconflict = pl.deconflict_waypoints
    parting: list[object] = []
    sweeps: list[int] = []

    def spy(*args: Any, **kwargs: Any) -> Any:
        parting.append(kwargs.get("parting"))
        sweeps.append(kwargs["sweeps"])
        return real_deconflict(*args, **kwargs)

    _failing_decompositions(monkeypatch, [[0, 1], [2]])
    monkeypatch.setattr(pl, "deconflict_waypoints", spy)
    monkeypatch.setattr(pl, "parting_joins", lambda paths, radii, widths, p: bool(p))
    opt = pl.PlannerOptions(recovery_sweeps=3)
    res = pl.plan_detailed(paper, opt)
    assert ss.verify_plan(paper, res.plan).ok
    first, retimed = res.plan.stats["recovery"]
    assert "rescheduled from the flights" in retimed and "rescheduled" not in first
    # the third attempt: the same time with the repair rounds (the paper's first has none),
    # parting lanes for drones 0 and 1, not for drone 2
    assert parting[2] == frozenset({0, 1}) and sweeps[2] == 3


@pytest.mark.slow
@pytest.mark.parametrize(("family", "seed", "first", "why"), [
    ("open", 20, 153.85, "could not be separated (the joint program of 64 drones is not tried)"),
    ("dense", 9, 276.49, "cannot all be separated")])
def test_fleets_the_model_mis_timed_plan_from_their_flights(family: str, seed: int,
                                                            first: float, why: str) -> None:
    """64-drone scenarios whose first attempt cannot separate drones that the least-jerk
    model had scheduled seconds apart plan on the next attempt, rescheduled from their
    flights, at the first attempt's arrival time (without it: a third attempt at a 25 %
    longer one).  On minimum jerk, which these fleets were found on: with the default
    weight on acceleration (and the model on the same cost) ``dense`` seed 9 plans on its
    first attempt."""
    sc = generate_scenario(family, drones=64, goals=16, zones=50, seed=seed)
    plan = ss.plan(sc, ss.PlannerOptions(acceleration_weight=0.0))
    _check(sc, plan)
    (failed,) = plan.stats["recovery"]
    assert why in failed  # proven only where its linear rows show it (before the last rung)
    assert plan.arrival_time == pytest.approx(first, abs=0.01)


def test_a_group_program_solved_before_in_the_plan_is_not_solved_again(monkeypatch, paper,
                                                                     paper_result) -> None:
    """The planner's group and window solves: a program it has solved (the same, built
    again) gets the same solution without a solve; one that differs in any bound is
    solved."""
    import swarmsync.pipeline as pipeline
    from swarmsync.decomposition import subproblem
    from swarmsync.trajopt import build_trajectory_qp

    solved: list[int] = []
    real = pipeline._solve_all

    def counting(qps, opt, log=None, deadline=float("inf")):
        solved.append(len(qps))
        return real(qps, opt, log, deadline)

    monkeypatch.setattr(pipeline, "_solve_all", counting)
    planner = pipeline._Planner(paper, ss.PlannerOptions())

    def program(d: int) -> Any:
        return build_trajectory_qp(subproblem(paper_result.problem, [d]))

    first = planner.solve([program(0), program(1)])
    again = planner.solve([program(1), program(0)])  # built anew, in another order
    assert solved == [2, 0] and planner.log.reused == 2
    np.testing.assert_array_equal(again[0], first[1])
    np.testing.assert_array_equal(again[1], first[0])
    assert not again[0].flags.writeable  # shared: nobody may change it
    moved = program(0)
    b = moved.problem.b.copy()
    b[moved.problem.n_zero] += 1e-9  # one corridor row, a nanometre looser
    planner.solve([replace(moved, problem=replace(moved.problem, b=b))])
    assert solved == [2, 0, 1]
    twice = planner.solve([program(2), program(3), program(2)])  # one twice in one call
    assert solved == [2, 0, 1, 2] and planner.log.reused == 3
    np.testing.assert_array_equal(twice[0], twice[2])


def test_a_plan_that_grows_its_windows_reuses_the_programs_it_builds_again() -> None:
    """Failed windows grow and their attempt is made again: the units unchanged are not
    solved again, and the plan is the one each solve would give (it verifies)."""
    sc = generate_scenario("open", drones=64, goals=16, zones=50, seed=20)
    # (on minimum jerk: with the default weight on acceleration no 64-drone fleet of seeds
    # 0-39 grows a window)
    res = ss.plan_detailed(sc, ss.PlannerOptions(threads=1, acceleration_weight=0.0))
    assert res.plan.stats["solver"]["reused"] > 0
    assert ss.verify_plan(sc, res.plan).ok


@pytest.mark.parametrize("arrival", [5000.0, 10_000.0])
def test_a_slow_forced_arrival_plans(arrival: float) -> None:
    # 130 m in 5,000-10,000 s: pieces of a minute or more.  The common braking piece once
    # took 0.9 of the shortest last leg; continuity then put the piece before it behind
    # the leg's first waypoint, outside its corridor, and every attempt was infeasible.
    sc = open_field([(10, 10), (10, 90)], [(90, 90), (90, 10)], [(50, 50, 10)],
                    bounds=(0, 0, 100, 100), arrival_time=arrival)
    result = ss.plan_detailed(sc)
    _check(sc, result.plan)
    assert result.plan.arrival_time == pytest.approx(arrival)
    manoeuvre = result.plan.stats["arrival_manoeuvre"]
    assert manoeuvre is not None
    _assert_braking_fits(result.paths, result.corridors, manoeuvre["distance"])


def _assert_braking_fits(paths: list, corridors: list, distance: float) -> None:
    """The points that C0-C2 continuity fixes behind the common braking piece (``distance``,
    1.6 and 2.5 times it behind the arrival, at degree 5) lie in every drone's last corridor,
    and the piece itself on 0.9 of its last leg."""
    for path, cor in zip(paths, corridors, strict=True):
        leg = path[-1] - path[-2]
        assert distance <= 0.9 * float(np.linalg.norm(leg)) + 1e-9
        u = leg / np.linalg.norm(leg)
        for s in (1.0, 1.6, 2.5):
            p = path[-1] - s * distance * u
            assert (cor.A[-1] @ p <= cor.b[-1] + 1e-9).all(), (s, p)


def test_the_braking_piece_uses_the_corridor_behind_a_short_last_leg() -> None:
    # a 4 m last leg in open space: the corridor reaches far behind it, so the common
    # braking piece takes 0.9 of the leg (3.6 m), not 0.9 / 2.5 of it (1.44 m); the points
    # continuity fixes behind it, up to 9 m back, are in the corridor
    from types import SimpleNamespace

    from swarmsync.pipeline import _arrival_manoeuvre
    from swarmsync.safe_corridors import build_corridors

    paths = [np.array([[100.0, 100.0], [496.0, 100.0], [500.0, 100.0]])]
    corridors = build_corridors(paths, np.array([3.0]), np.zeros((0, 2)), np.zeros(0),
                                (0.0, 0.0, 600.0, 200.0), 1.0)
    grid = SimpleNamespace(piece_duration=10.0)
    opt = ss.PlannerOptions()
    _, manoeuvre = _arrival_manoeuvre(paths, np.array([[500.0, 100.0]]), grid, opt, 2.0, 15.0,
                                      corridors)
    assert manoeuvre is not None
    assert manoeuvre["distance"] == pytest.approx(0.9 * 4.0)
    _assert_braking_fits(paths, corridors, manoeuvre["distance"])
    # without the corridors, only the leg: the continuity points must then be on it
    _, on_leg = _arrival_manoeuvre(paths, np.array([[500.0, 100.0]]), grid, opt, 2.0, 15.0)
    assert on_leg is not None and on_leg["distance"] == pytest.approx(0.9 * 4.0 / 2.5)


def test_a_goal_whose_approaches_leave_the_world_holds_one_drone() -> None:
    """Approach points 120 m and more from a goal 10 m from two edges of a 100 m world (320 m,
    or 1.5 times its arrival radius of 80 m with short approaches): none is in it, and
    every node in sight is within twice its arrival radius, so no direction to arrive from
    is spaced for two drones.  The goal was refused as having no approach direction (and
    once as "enclosed by zones Z1"), yet a lone drone arrives at the goal itself: it now
    plans, and more drones are refused, told to lower the radius.  (With a radius of 40 m,
    short approaches from 60 m fit, and three drones plan.)"""
    sc = open_field([(10, 10), (10, 90), (10, 50)], [(90, 90)], [(50, 50, 10)],
                    bounds=(0, 0, 100, 100))
    doc = sc.model_dump()
    doc["goals"][0]["arrival_radius"] = 40.0
    plan = ss.plan(ss.parse_scenario(doc))
    assert plan.stats["short_approaches"] and len({d.goal for d in plan.drones}) == 1
    doc["goals"][0]["arrival_radius"] = 80.0
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(ss.parse_scenario(doc))
    assert info.value.constraint == "capacity"
    text = str(info.value)
    assert "lower the arrival_radius of G1 (goals[0])" in text and "Z1" not in text
    doc["drones"] = doc["drones"][:1]
    lone = ss.parse_scenario(doc)
    plan = ss.plan(lone)
    _check(lone, plan)
    assert np.allclose(plan.drones[0].arrival_point, [90, 90])


# -- the time budget -----------------------------------------------------------------------------


def test_a_plan_found_within_its_time_budget_is_the_plan_found_without_one() -> None:
    sc = ss.packaged_scenario("paper")
    free = ss.plan(sc).to_dict()
    timed = ss.plan(sc, ss.PlannerOptions(time_budget=600.0)).to_dict()
    for d in (free, timed):
        d["stats"].pop("stage_seconds")
    assert timed == free


def test_a_spent_time_budget_ends_the_plan_with_a_message_naming_it() -> None:
    # the budget is checked before the assignment: the roadmap and search take longer than 1 µs
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan(ss.packaged_scenario("paper"), ss.PlannerOptions(time_budget=1e-6))
    assert info.value.constraint == "time_budget"
    assert "no plan within the time budget of 1e-06 s (PlannerOptions.time_budget)" in str(
        info.value)
    assert "before the first attempt (assignment)" in str(info.value)
    assert "raise time_budget" in str(info.value)
    # (the time spent to the millisecond below a second: never "stopped at 0.0 s")
    spent = float(str(info.value).split("stopped at ")[1].split(" s,")[0])
    assert 0.0 < spent < 1.0 and f"stopped at {spent:.3f} s," in str(info.value)


def test_the_assignment_gets_what_is_left_of_the_budget_and_its_stop_ends_the_plan(
        monkeypatch, paper) -> None:
    # HiGHS is given the budget left (at 1,024 drones its relaxation runs for minutes, past
    # any budget checked between stages); when it stops there, the plan ends with the
    # budget's message, before the first attempt
    import swarmsync.pipeline as pipeline

    limits: list[float] = []

    def stopped(sc, rm, table, options=None, time_limit=float("inf")):
        limits.append(time_limit)
        raise InfeasiblePlanError("no assignment within the time limit", stage="assignment",
                                  constraint="time_budget")

    monkeypatch.setattr(pipeline, "assign_goals", stopped)
    with pytest.raises(InfeasiblePlanError) as info:
        pipeline.plan_detailed(paper, pipeline.PlannerOptions(time_budget=600.0))
    assert info.value.constraint == "time_budget" and info.value.stage == "assignment"
    assert "no plan within the time budget of 600 s" in str(info.value)
    assert "before the first attempt (assignment)" in str(info.value)
    (left,) = limits
    assert 590.0 < left < 600.0
    # without a budget there is no limit
    limits.clear()
    with pytest.raises(InfeasiblePlanError):
        pipeline.plan_detailed(paper)
    assert limits == [float("inf")]


def test_a_budget_spent_by_the_chosen_paths_ends_the_plan_before_the_corridors(
        monkeypatch, paper) -> None:
    # the budget is checked once the assigned drones' paths are made, before their corridors
    import time

    import swarmsync.pipeline as pipeline

    real_paths, corridors = pipeline._paths, []

    def slow_paths(*args, **kwargs):
        out = real_paths(*args, **kwargs)
        time.sleep(0.4)
        return out

    monkeypatch.setattr(pipeline, "_paths", slow_paths)
    monkeypatch.setattr(pipeline, "build_corridors",
                        lambda *a, **k: corridors.append(1))
    with pytest.raises(InfeasiblePlanError) as info:
        pipeline.plan_detailed(paper, pipeline.PlannerOptions(time_budget=0.3))
    assert info.value.constraint == "time_budget" and info.value.stage == "search"
    assert "before the first attempt (search)" in str(info.value)
    assert corridors == []


def test_group_programs_stop_where_the_budget_ends(monkeypatch) -> None:
    # each group and window program's solver is given what is left of the budget as it
    # starts, when that is less than its own limit; without a budget, its own (none by
    # default)
    import swarmsync.pipeline as pipeline

    limits: list[float] = []
    real, real_until = pipeline._solve_all, pipeline._until

    def solve_all(qps, opt, log=None, deadline=float("inf")):
        limits.append(deadline - time.perf_counter())  # (what is left as the call starts)
        return real(qps, opt, log, deadline)

    def until(opt, deadline):  # each program's solver: at most what is left
        left = deadline - time.perf_counter()
        cut = real_until(opt, deadline)
        assert cut.solver.time_limit <= max(left, 1e-3)
        return cut

    monkeypatch.setattr(pipeline, "_solve_all", solve_all)
    monkeypatch.setattr(pipeline, "_until", until)
    sc = generate_scenario("open", drones=16, goals=6, zones=30, seed=0)
    free = ss.plan(sc).to_dict()
    assert limits and all(t == float("inf") for t in limits)
    limits.clear()
    timed = ss.plan(sc, ss.PlannerOptions(time_budget=600.0)).to_dict()
    assert limits and all(590.0 < t < 600.0 for t in limits)
    for doc in (free, timed):  # (what varies from run to run, as plan_hashes.py leaves out)
        doc["stats"].pop("stage_seconds")
        doc["stats"].pop("solver")
    assert json.dumps(free, sort_keys=True) == json.dumps(timed, sort_keys=True)


def test_a_budget_spent_in_an_attempt_names_the_attempts_that_failed(monkeypatch,
                                                                   paper) -> None:
    # the first attempt fails (drone 0 cannot follow its corridors, as if), then the clock
    # jumps past the budget: the error names that attempt's reason, and no second is made
    import swarmsync.pipeline as pipeline

    real_each = pipeline._solve_each
    solved: list[int] = []

    def failing_once(prob, opt, log=None, poll=None):
        solved.append(1)
        if len(solved) == 1:
            return None, [0], False
        return real_each(prob, opt, log, poll)

    real_check = pipeline._Planner._within_budget

    def late(self, stage, where=None):
        if self.ladder.attempts:
            self.clock.start -= 1e6
        real_check(self, stage, where)

    monkeypatch.setattr(pipeline, "_solve_each", failing_once)
    monkeypatch.setattr(pipeline._Planner, "_within_budget", late)
    with pytest.raises(InfeasiblePlanError) as info:
        pipeline.plan_detailed(paper, pipeline.PlannerOptions(time_budget=3600.0))
    assert info.value.constraint == "time_budget" and len(solved) == 1
    text = str(info.value)
    assert "before attempt 2" in text
    assert "attempts that did not plan: UAV1 cannot follow the corridors on" in text
    # the attempts also apart, and the message without them (what the command line prints
    # above them, one a line)
    (attempt,) = info.value.attempts
    assert attempt.startswith("UAV1 cannot follow the corridors on")
    assert attempt not in info.value.reason and "before attempt 2" in info.value.reason
    assert info.value.reason.endswith("to let the planner go on")


def test_a_ladder_that_ends_gives_its_attempts_apart_from_its_reason(
        monkeypatch: pytest.MonkeyPatch, paper: ss.Scenario) -> None:
    """When no attempt plans, the error's ``attempts`` are the ladder's, in order, and its
    message is its ``reason`` followed by them."""
    import swarmsync.pipeline as pl

    _failing_decompositions(monkeypatch, [[0, 1]] * 50)
    with pytest.raises(InfeasiblePlanError) as info:
        pl.plan_detailed(paper, pl.PlannerOptions(recovery_rungs=2))
    err = info.value
    assert len(err.attempts) >= 2
    ids = f"{paper.drones[0].id}, {paper.drones[1].id}"
    assert all(a.startswith(f"drones {ids} cannot all be separated") for a in err.attempts)
    assert str(err) == f"{err.reason}; tried: {'; '.join(err.attempts)}"
    assert err.stage == "joint_qp" and "tried" not in err.reason


# -- a second ladder on paths spread off crowded edges -------------------------------------------


def _first_ladder_fails(monkeypatch: pytest.MonkeyPatch, error: Exception | None = None) -> list:
    """Make the planner's first ladder end without a plan after an attempt (or raise
    ``error``); the routes each ladder flew."""
    import swarmsync.pipeline as pl

    real = pl._Planner.fly
    flown: list = []

    def fly(self, route, last=True):
        flown.append(route)
        if len(flown) == 1:
            self.ladder.attempts.append("attempt one")
            assert not last  # a second ladder may follow: no diagnosis yet
            raise error or pl._LadderEnded()
        return real(self, route, last)

    monkeypatch.setattr(pl._Planner, "fly", fly)
    return flown


def test_a_failed_ladder_is_run_again_on_paths_spread_off_crowded_edges(monkeypatch,
                                                                        paper) -> None:
    from swarmsync.search import SearchOptions

    flown = _first_ladder_fails(monkeypatch)
    opt = ss.PlannerOptions(search=SearchOptions(crowd_limit=1))  # 2 drones on an edge crowd
    res = ss.plan_detailed(paper, opt)
    assert ss.verify_plan(paper, res.plan).ok
    first, second = flown
    moved = res.plan.stats["paths_spread"]
    assert moved > 0
    pairs = zip(first.paths, second.paths, strict=True)
    assert sum(not np.array_equal(a, b) for a, b in pairs) >= 1
    assert [p.tolist() for p in res.paths] == [p.tolist() for p in second.paths]
    assert res.plan.stats["recovery"] == [
        "attempt one", f"the shortest paths did not plan: {moved} drones re-routed off roadmap "
        "edges that more than 1 drones shared, and the ladder again"]
    # the same goals and arrival points
    assert np.array_equal(second.assignment.goal, first.assignment.goal)
    np.testing.assert_array_equal(second.arrivals, first.arrivals)


@pytest.mark.parametrize("case", ["uncrowded", "budget"])
def test_no_second_ladder_without_crowded_edges_or_time(monkeypatch, paper, case) -> None:
    from swarmsync.search import SearchOptions

    error = (None if case == "uncrowded" else
             InfeasiblePlanError("spent", stage="qp_solve", constraint="time_budget"))
    flown = _first_ladder_fails(monkeypatch, error)
    opt = ss.PlannerOptions(search=SearchOptions(crowd_limit=1 if case == "budget" else 50))
    with pytest.raises(InfeasiblePlanError) as info:
        ss.plan_detailed(paper, opt)
    assert len(flown) == 1
    if error is not None:
        assert info.value is error
    else:  # the first ladder's own diagnosis, made once no second ladder follows
        assert "attempt one" in str(info.value)


@pytest.mark.slow
def test_a_fleet_crowded_through_one_gap_plans_on_spread_paths() -> None:
    """``dense`` 64 drones (seed 6): every attempt on the shortest paths fails on a group of
    15-29 drones; on paths spread off the crowded edges the second ladder plans, at the
    first attempt's arrival time.  On minimum jerk, which this fleet was found on.  Its
    assignment's relaxation leaves 48 drones fractional, so the branch and bound runs over
    the whole program, with HiGHS's own settings: an assignment of the same cost as the
    one before them, on whose spread paths the second attempt plans (the first before)."""
    sc = generate_scenario("dense", drones=64, goals=16, zones=40, seed=6)
    plan = ss.plan(sc, ss.PlannerOptions(acceleration_weight=0.0))
    _check(sc, plan)
    recovery = plan.stats["recovery"]
    ladder = [r.startswith("the shortest paths did not plan: ") for r in recovery].index(True)
    shortest = recovery[:ladder]
    assert len(shortest) >= 3
    assert all("cannot all be separated" in r or "narrow lane" in r for r in shortest)
    assert plan.stats["paths_spread"] > 0
    first = float(shortest[0].split("T = ")[1].split(" s")[0])  # (to 0.1 s)
    assert plan.arrival_time == pytest.approx(first, abs=0.06)


def test_an_acceleration_weight_keeps_waiting_drones_out_of_the_arrival_area() -> None:
    """On minimum jerk (``acceleration_weight=0``) a drone scheduled to wait on its approach
    leg brakes into the arrival area and backs off to where the common arrival manoeuvre
    starts (64 drones, seed 10: two drones reach their arrival point 28-40 s early); with
    the squared acceleration in the cost (the default weight) they wait out of it (another
    drone of this fleet still comes in early), and the plan is verified."""
    from swarmsync.generate import generate_scenario
    from swarmsync.tracking import early_arrivals as early

    sc = generate_scenario("open", drones=64, goals=16, zones=50, seed=10)

    jerk_only = early(ss.plan(sc, ss.PlannerOptions(acceleration_weight=0.0)))
    assert len(jerk_only) >= 2
    weighted = ss.plan(sc)
    assert ss.PlannerOptions().acceleration_weight > 0
    assert not set(early(weighted)) & set(jerk_only) and len(early(weighted)) < len(jerk_only)
    assert ss.verify_plan(sc, weighted).ok
