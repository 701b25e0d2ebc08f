"""The assignment MILP equals brute force on small cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarmsync.assignment import assign, assignment_objective, slot_conflicts
from swarmsync.errors import InfeasiblePlanError


def _brute_force(cost: list[np.ndarray], conflicts: list[list[tuple[int, int]]],
                 force: float) -> float:
    n = cost[0].shape[0]
    slots = [(g, a) for g, c in enumerate(cost) for a in range(c.shape[1])]
    best = np.inf
    for choice in itertools.product(range(len(slots)), repeat=n):
        if len(set(choice)) < n:
            continue  # a slot holds one drone
        goal = np.array([slots[c][0] for c in choice])
        slot = np.array([slots[c][1] for c in choice])
        if any(not np.isfinite(cost[g][d, a]) for d, (g, a) in enumerate(zip(goal, slot,
                                                                            strict=True))):
            continue
        if n >= len(cost) and len(set(goal.tolist())) < len(cost):
            continue  # spread: every goal gets a drone
        bad = False
        for g, pairs in enumerate(conflicts):
            used = set(slot[goal == g].tolist())
            if any(a in used and b in used for a, b in pairs):
                bad = True
        if not bad:
            best = min(best, assignment_objective(cost, goal, slot, force))
    return best


@pytest.mark.parametrize("seed", range(25))
def test_milp_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_drones = int(rng.integers(1, 5))
    n_goals = int(rng.integers(1, 3))
    cost = [rng.uniform(10, 100, (n_drones, int(rng.integers(1, 4)))) for _ in range(n_goals)]
    for c in cost:  # a few unreachable slots
        c[rng.uniform(size=c.shape) < 0.15] = np.inf
    conflicts = [[(0, 1)] if c.shape[1] > 1 and rng.uniform() < 0.5 else [] for c in cost]
    force = float(rng.uniform(0, 40))
    expected = _brute_force(cost, conflicts, force)
    if np.isinf(expected):
        with pytest.raises(InfeasiblePlanError):
            assign(cost, conflicts, force)
        return
    res = assign(cost, conflicts, force)
    assert res.objective == pytest.approx(expected, abs=1e-6)
    assert assignment_objective(cost, res.goal, res.slot, force) == pytest.approx(expected,
                                                                                 abs=1e-6)


def test_conflicting_bearings_are_those_too_close_for_separation() -> None:
    bearings = np.radians([0.0, 20.0, 70.0, 180.0])
    # ring of radius 10 m, separation 7 m: chord 2*10*sin(dth/2) >= 7 <=> dth >= 40.5 deg
    assert slot_conflicts(bearings, 10.0, 7.0, 15.0) == [(0, 1)]


def test_goal_capacity_is_the_largest_conflict_free_set_of_approaches() -> None:
    from swarmsync.assignment import _capacity

    bearings = np.radians(np.arange(0, 360, 30.0))
    # ring of 10 m, 7 m apart: neighbours 30 deg apart clash (chord 5.2 m), 60 deg do not
    conflicts = slot_conflicts(bearings, 10.0, 7.0, 15.0)
    assert _capacity(12, conflicts) == 6
    assert _capacity(12, slot_conflicts(bearings, 6.0, 7.0, 15.0)) == 4  # needs 90 deg steps
