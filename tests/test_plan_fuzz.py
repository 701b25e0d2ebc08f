"""Property: on any valid scenario, plan() returns a verified plan or raises a named error."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmsync as ss
from swarmsync.errors import InfeasiblePlanError, NoPathError, ScenarioError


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


def _check(doc: dict) -> None:
    try:
        sc = ss.parse_scenario(doc, source="<fuzz>")
    except ScenarioError:
        return  # invalid input is the loader's business (fuzzed in test_scenario.py)
    try:
        plan = ss.plan(sc)
    except (InfeasiblePlanError, NoPathError) as e:
        assert str(e) and "\n" not in str(e)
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
