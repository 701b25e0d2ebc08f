"""Property: on any valid scenario, plan() returns a verified plan or raises a named error."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import swarmsync as ss
from swarmsync.errors import InfeasiblePlanError, NoPathError, ScenarioError
from swarmsync.generate import launch_grid


@st.composite
def small_scenarios(draw: st.DrawFn) -> dict:
    side = draw(st.floats(150.0, 600.0))
    n_drones = draw(st.integers(1, 5))
    n_goals = draw(st.integers(1, 3))
    n_zones = draw(st.integers(0, 8))
    coord = st.floats(0.0, side, allow_nan=False)
    return {
        "bounds": [0.0, 0.0, side, side],
        "zones": [{"center": [draw(coord), draw(coord)], "radius": draw(st.floats(3.0, side / 6))}
                  for _ in range(n_zones)],
        "drones": [{"id": f"D{i}", "start": [draw(coord), draw(coord)],
                    "radius": draw(st.floats(0.5, 4.0))} for i in range(n_drones)],
        "goals": [{"id": f"G{i}", "position": [draw(coord), draw(coord)]}
                  for i in range(n_goals)],
        "limits": {"cruise_speed": draw(st.floats(2.0, 9.0)), "max_speed": 12.0,
                   "max_acceleration": draw(st.floats(1.0, 6.0))},
    }


@st.composite
def launch_pads(draw: st.DrawFn) -> dict:
    """Drones on a launch grid packed to their radii (spacing ``2 r`` plus 1 mm to 1 m), at
    any bearing, flying to goals beyond a few zones."""
    radius = draw(st.sampled_from([0.5, 1.0, 3.0]))
    spacing = 2.0 * radius + draw(st.sampled_from([0.001, 0.01, 0.05, 0.2, 1.0]))
    n_drones, columns = draw(st.integers(2, 8)), draw(st.integers(1, 4))
    starts = launch_grid(n_drones, columns, spacing, draw(st.floats(0.0, np.pi)), (80.0, 80.0))
    spot = st.floats(200.0, 480.0)
    return {
        "bounds": [0.0, 0.0, 500.0, 500.0],
        "zones": [{"center": [draw(spot), draw(spot)], "radius": draw(st.floats(5.0, 30.0))}
                  for _ in range(draw(st.integers(0, 5)))],
        "drones": [{"id": f"D{k}", "start": p.tolist(), "radius": radius}
                   for k, p in enumerate(starts)],
        "goals": [{"id": f"G{k}", "position": [draw(spot), draw(spot)], "arrival_radius": 20.0}
                  for k in range(draw(st.integers(1, 4)))],
    }


def _check(doc: dict, allowed: tuple[str, ...] | None = None) -> None:
    """A verified plan, or a named error of one line (with ``allowed``, an
    :class:`InfeasiblePlanError` of one of those constraints only)."""
    try:
        sc = ss.parse_scenario(doc, source="<fuzz>")
    except ScenarioError:
        return  # invalid input is the loader's business (fuzzed in test_scenario.py)
    try:
        plan = ss.plan(sc)
    except (InfeasiblePlanError, NoPathError) as e:
        assert str(e) and "\n" not in str(e)
        if allowed is not None:
            assert isinstance(e, InfeasiblePlanError) and e.constraint in allowed, str(e)
        return
    report = ss.verify_plan(sc, plan)
    assert report.ok, [v.message for v in report.violations]
    assert np.isclose(plan.arrival_time, max(d.trajectory.breaks[-1] for d in plan.drones))


@given(small_scenarios())
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_plan_returns_a_verified_plan_or_a_named_error(doc: dict) -> None:
    _check(doc)


@pytest.mark.slow
@given(small_scenarios())
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_plan_fuzz_long(doc: dict) -> None:
    _check(doc)


@given(launch_pads())
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_drones_packed_on_a_launch_pad_plan(doc: dict) -> None:
    """Starts that meet the contract, however tightly packed, are never what stops a plan:
    a verified plan, or an assignment that has too few arrival slots for the drones."""
    _check(doc, allowed=("capacity",))


@pytest.mark.slow
@given(launch_pads())
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_launch_pad_fuzz_long(doc: dict) -> None:
    _check(doc, allowed=("capacity",))


@st.composite
def walls_with_a_gap(draw: st.DrawFn) -> dict:
    """A wall of overlapping zones (radius 10 m) across a 200 m world, with one gap of 2-8 m
    at a random height; a drone of 0.2-3.5 m behind it and a 4 m one in front, whose
    roadmap (inflated by 4 m plus the margin) shuts the gap."""
    width, middle = draw(st.floats(2.0, 8.0)), draw(st.floats(60.0, 140.0))
    return _wall(width, middle, draw(st.floats(30.0, 170.0)), draw(st.floats(0.2, 3.5)))


def _wall(width: float, middle: float, start: float, radius: float) -> dict:
    """The scenario of :func:`walls_with_a_gap`: a gap ``width`` wide centred at height
    ``middle``, the small drone of ``radius`` starting at height ``start``."""
    ys = [middle - width / 2 - 10.0, middle + width / 2 + 10.0]
    while ys[0] - 10.0 > 0.0:
        ys.insert(0, ys[0] - 18.0)
    while ys[-1] + 10.0 < 200.0:
        ys.append(ys[-1] + 18.0)
    return {
        "bounds": [0.0, 0.0, 200.0, 200.0],
        "zones": [{"center": [100.0, y], "radius": 10.0} for y in ys],
        "drones": [{"id": "small", "start": [50.0, start], "radius": radius},
                   {"id": "large", "start": [150.0, 30.0], "radius": 4.0}],
        "goals": [{"id": "G", "position": [160.0, 110.0]}, {"id": "H", "position": [160.0, 170.0]}],
        "name": f"gap {width:.3f} m at {middle:.1f}",
    }


def _check_gap(doc: dict) -> None:
    """A drone fits through a gap when twice its radius does, and no plan has it otherwise.

    Planned: a drone with room for the margin (0.25 m) and the passages' raster (about two
    cells of 0.2 m, and three quarters of a cell on either side) to spare.  Refused, by
    name: a drone wider than the gap.  Between the two, either (a plan is verified).
    """
    width = float(doc["name"].split()[1])
    radius = doc["drones"][0]["radius"]
    if 2.0 * (radius + 0.25 + 0.15) + 0.4 <= width:
        sc = ss.parse_scenario(doc, source="<wall>")
        plan = ss.plan(sc)
        assert ss.verify_plan(sc, plan).ok
    elif 2.0 * radius > width:
        with pytest.raises(NoPathError, match="drone small is walled in"):
            ss.plan(ss.parse_scenario(doc, source="<wall>"))
    else:
        _check(doc)


@given(walls_with_a_gap())
@example(_wall(3.75, 60.0, 30.0, 1.25))  # entered the gap at a slant: could not follow its
@example(_wall(4.099, 60.0, 30.0, 1.388))  # corridors with the narrow stretch at 8 times
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_a_drone_passes_a_gap_of_a_wall_when_it_fits(doc: dict) -> None:
    _check_gap(doc)


@pytest.mark.slow
@given(walls_with_a_gap())
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_gap_fuzz_long(doc: dict) -> None:
    _check_gap(doc)
