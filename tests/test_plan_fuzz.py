"""Property: on any valid scenario, plan() returns a verified plan or raises a named error."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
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
