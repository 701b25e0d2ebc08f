"""The verifier accepts a planned scenario and catches planted violations of every kind."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import swarmsync as ss
from swarmsync.bezier import BezierTrajectory
from swarmsync.plan import DronePlan, Plan


def _with_drone(plan: Plan, k: int, **changes) -> Plan:
    drones = list(plan.drones)
    drones[k] = replace(drones[k], **changes)
    return replace(plan, drones=tuple(drones))


def _with_cps(plan: Plan, k: int, cps: np.ndarray, breaks: np.ndarray | None = None) -> Plan:
    tr = plan.drones[k].trajectory
    return _with_drone(plan, k, trajectory=BezierTrajectory(
        breaks=tr.breaks if breaks is None else breaks, control_points=cps))


def _kinds(sc: ss.Scenario, plan: Plan) -> set[str]:
    return {v.kind for v in ss.verify_plan(sc, plan).violations}


def test_planned_paper_scenario_passes(paper, paper_result) -> None:
    report = ss.verify_plan(paper, paper_result.plan)
    assert report.ok, report.violations
    assert report.min_separation_ratio >= 1.0
    assert np.all(report.min_clearance >= 0)
    assert np.all(report.peak_speed <= paper.limits.max_speed)
    assert np.all(report.peak_acceleration <= paper.limits.max_acceleration)


def test_catches_a_drone_inside_a_zone(paper, paper_result) -> None:
    plan = paper_result.plan
    cps = plan.drones[0].trajectory.control_points.copy()
    k = cps.shape[0] // 2
    cps[k, 1:7] = paper.zone_centers[0]  # pull the middle of one piece into zone Z1
    assert "clearance" in _kinds(paper, _with_cps(plan, 0, cps))


def test_catches_two_drones_too_close(paper, paper_result) -> None:
    plan = paper_result.plan
    other = plan.drones[1].trajectory.control_points.copy()
    cps = other + np.array([2.0, 0.0])  # fly 2 m beside drone 1, closer than r1 + r2 = 6 m
    kinds = _kinds(paper, _with_cps(plan, 0, cps))
    assert "separation" in kinds


def test_catches_speed_and_acceleration_beyond_limits(paper, paper_result) -> None:
    plan = paper_result.plan
    tr = plan.drones[0].trajectory
    fast = replace(plan, arrival_time=plan.arrival_time / 3)
    drones = [replace(d, trajectory=BezierTrajectory(d.trajectory.breaks / 3,
                                                     d.trajectory.control_points))
              for d in plan.drones]
    kinds = _kinds(paper, replace(fast, drones=tuple(drones)))
    assert {"speed", "acceleration"} <= kinds
    assert tr.breaks[-1] == plan.arrival_time  # the original is untouched


def test_catches_broken_continuity(paper, paper_result) -> None:
    plan = paper_result.plan
    cps = plan.drones[2].trajectory.control_points.copy()
    cps[4, 0] += 0.5  # piece 4 starts half a metre from where piece 3 ends
    assert "continuity" in _kinds(paper, _with_cps(plan, 2, cps))


def test_catches_a_late_arrival(paper, paper_result) -> None:
    plan = paper_result.plan
    tr = plan.drones[0].trajectory
    breaks = tr.breaks.copy()
    breaks[-1] += 1.0
    assert "timing" in _kinds(paper, _with_cps(plan, 0, tr.control_points, breaks))


def test_catches_a_start_not_at_rest(paper, paper_result) -> None:
    plan = paper_result.plan
    cps = plan.drones[0].trajectory.control_points.copy()
    cps[0, 1] += 1.0
    assert "start" in _kinds(paper, _with_cps(plan, 0, cps))


def test_catches_an_uncovered_goal(paper, paper_result) -> None:
    plan = paper_result.plan
    covered = {d.goal for d in plan.drones}
    assert covered == {g.id for g in paper.goals}
    lone = [d for d in plan.drones if sum(e.goal == d.goal for e in plan.drones) == 1]
    others = [g.id for g in paper.goals if g.id != (lone[0].goal if lone else "")]
    k = [d.id for d in plan.drones].index(lone[0].id) if lone else 0
    assert "coverage" in _kinds(paper, _with_drone(plan, k, goal=others[0]))


def test_catches_shared_goal_from_one_direction(paper, paper_result) -> None:
    plan = paper_result.plan
    by_goal: dict[str, list[int]] = {}
    for k, d in enumerate(plan.drones):
        by_goal.setdefault(d.goal, []).append(k)
    shared = next(v for v in by_goal.values() if len(v) > 1)
    a, b = shared[:2]
    gid = plan.drones[a].goal
    gp = np.asarray(next(g.position for g in paper.goals if g.id == gid))
    ap = plan.drones[a].arrival_point
    # move b's arrival point next to a's (same bearing), trajectory end included
    new_ap = gp + 0.6 * (ap - gp)
    cps = plan.drones[b].trajectory.control_points.copy()
    cps[-1, -3:] = new_ap
    bad = _with_drone(_with_cps(plan, b, cps), b, arrival_point=new_ap)
    assert "approach" in _kinds(paper, bad)


def test_catches_leaving_the_bounds(paper, paper_result) -> None:
    plan = paper_result.plan
    cps = plan.drones[0].trajectory.control_points.copy()
    cps[1, 3:5] = [-50.0, 10.0]
    assert "bounds" in _kinds(paper, _with_cps(plan, 0, cps))


def test_unknown_drone_is_reported(paper, paper_result) -> None:
    plan = paper_result.plan
    d0: DronePlan = plan.drones[0]
    assert "drones" in _kinds(paper, _with_drone(plan, 0, id=d0.id + "x"))


@pytest.mark.parametrize("kind", ["clearance", "separation"])
def test_violations_carry_time_and_amount(paper, paper_result, kind: str) -> None:
    plan = paper_result.plan
    cps = plan.drones[0].trajectory.control_points.copy()
    if kind == "clearance":
        cps[5, 1:7] = paper.zone_centers[3]
    else:
        cps = plan.drones[1].trajectory.control_points.copy()
    v = [v for v in ss.verify_plan(paper, _with_cps(plan, 0, cps)).violations if v.kind == kind]
    assert v and v[0].time is not None and v[0].amount > 0


def _plans_near_and_far(paper, paper_result) -> list[Plan]:
    """The paper plan; with drone 0 beside drone 1 and inside a zone (flagged samples); and
    with drone 0 moved far from every drone and zone (no block near anything)."""
    plan = paper_result.plan
    beside = plan.drones[1].trajectory.control_points + np.array([2.0, 0.0])
    beside[len(beside) // 2, 1:7] = paper.zone_centers[0]
    far = plan.drones[0].trajectory.control_points + np.array([0.0, 5000.0])
    return [plan, _with_cps(plan, 0, beside), _with_cps(plan, 0, far)]


def test_prefilter_reports_what_every_sample_reports(paper, paper_result, monkeypatch) -> None:
    """Pairs and zones proven apart block by block are skipped, yet every violation and every
    figure is the one sampling every pair and zone gives (no prefilter: infinite reach)."""
    from swarmsync import verify

    plans = _plans_near_and_far(paper, paper_result)
    fast = [ss.verify_plan(paper, p) for p in plans]
    monkeypatch.setattr(verify, "_REACH", np.inf)
    full = [ss.verify_plan(paper, p) for p in plans]
    for a, b in zip(fast, full, strict=True):
        assert a.violations == b.violations
        for name in ("min_separation", "min_clearance", "peak_speed", "path_length"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.min_separation_ratio == b.min_separation_ratio
    assert {v.kind for v in full[1].violations} >= {"separation", "clearance"}
    assert full[2].min_separation[0] > 4000  # the far drone's figures come from the fallback


@pytest.mark.parametrize("same_grid", [True, False])
def test_pair_gaps_are_the_distances_between_the_curves(same_grid: bool) -> None:
    # On one grid the gaps come from the curves' difference, a chunk of pairs at a time; on
    # different grids from each curve; both are the distances of the curves themselves.
    from swarmsync.verify import _pair_gaps

    rng = np.random.default_rng(5)
    breaks = np.array([0.0, 2.0, 2.5, 6.0])
    curves = [BezierTrajectory(breaks, rng.normal(size=(3, 6, 2)) * 10) for _ in range(4)]
    if not same_grid:
        curves.append(BezierTrajectory(np.array([0.0, 6.0]), rng.normal(size=(1, 4, 2))))
    ia, ib = np.array([0, 1, 3, 2, 0]), np.array([1, 2, 0, 3, len(curves) - 1])
    times = [np.sort(rng.uniform(-1.0, 7.0, size=n)) for n in (40, 1, 75, 30, 60)]
    gaps = _pair_gaps(curves, ia, ib, times, chunk=64)
    for a, b, ft, gap in zip(ia, ib, times, gaps, strict=True):
        direct = np.linalg.norm(curves[a].evaluate(ft) - curves[b].evaluate(ft), axis=1)
        assert gap == pytest.approx(direct, abs=1e-10)


def test_catches_two_drones_too_close_on_different_grids(paper, paper_result) -> None:
    # the same curve raised to degree 6: the drones no longer share one grid
    from swarmsync.bezier import elevation_matrix

    plan = paper_result.plan
    other = plan.drones[1].trajectory.control_points + np.array([2.0, 0.0])
    raised = np.einsum("ij,kjd->kid", elevation_matrix(5, 6), other)
    kinds = _kinds(paper, _with_cps(plan, 0, raised))
    assert "separation" in kinds


def test_peaks_are_those_of_every_sample(paper, paper_result) -> None:
    """The peak speed and acceleration of each drone and the first sample reaching it, from
    the few pieces whose control points could hold it: the same as evaluating every sample.
    On the paper plan, one three times faster (beyond both limits), and a fleet with a
    drone's pieces on a grid of its own and a drone at rest throughout (every sample ties).
    """
    from swarmsync.bezier import evaluate_many
    from swarmsync.verify import _peaks

    plan = paper_result.plan
    flights = [d.trajectory for d in plan.drones]
    fast = [BezierTrajectory(c.breaks / 3, c.control_points) for c in flights]
    tr = flights[2]
    uneven = np.sort(np.r_[tr.breaks, tr.breaks[:-1] + 0.3 * np.diff(tr.breaks)])
    pieces = tr.control_points[tr.piece_index(uneven[:-1])]
    regridded = BezierTrajectory(uneven, pieces)  # another grid (not the same curve)
    still = BezierTrajectory(tr.breaks, np.broadcast_to(tr.control_points[:1, :1],
                                                        tr.control_points.shape).copy())
    for curves in (flights, fast, [*flights[:2], regridded, still]):
        t = np.linspace(0.0, float(curves[0].breaks[-1]), 7919)
        for order in (1, 2):
            v = evaluate_many(curves, t, order)
            every = np.hypot(v[..., 0], v[..., 1])
            peak, first = _peaks(curves, [c.derivative_control_points(order) for c in curves], t)
            np.testing.assert_allclose(peak, every.max(axis=1), rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(first, every.argmax(axis=1))
    assert peak[-1] == 0 and first[-1] == 0  # at rest: the first sample


def test_thread_option_is_deprecated(paper, paper_result) -> None:
    from swarmsync.verify import VerifyOptions

    with pytest.warns(DeprecationWarning, match="threads"):
        report = ss.verify_plan(paper, paper_result.plan, VerifyOptions(threads=2))
    assert report.ok
