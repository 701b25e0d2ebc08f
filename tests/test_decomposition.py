"""The decomposed trajectory solve: exact splits, untouched lone drones, joint fallback."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import swarmsync as ss
from factories import open_field
from swarmsync.assignment import AssignmentOptions
from swarmsync.decomposition import (
    coupled_groups,
    coupled_windows,
    split_halfplanes,
    waves,
)
from swarmsync.pipeline import PlannerOptions
from swarmsync.relative_corridors import RelativeConstraints
from swarmsync.trajopt import jerk_cost


def _pair_and_bystander() -> ss.Scenario:
    # D1 and D2 fly side by side to one goal; D3 flies far away from both
    return open_field([(50, 190), (50, 210), (30, 30)], [(350, 190), (370, 30)])


#: The pair's two orders at the goal cost the same; left to the solver, the one taken makes
#: their reference trajectories cross on the way in (the planner's tie-break uncrosses them,
#: and no pair would need re-planning).  Every test using it asserts that the pair is coupled.
CROSSED = PlannerOptions(assignment=AssignmentOptions(tie_share=0.0))


def _converging() -> ss.Scenario:
    # two pairs converge on two goals: one coupled group, split half-planes against the rest
    return open_field([(50, 200), (50, 220), (50, 180), (30, 30)], [(350, 200), (370, 30)])


def _constraints(i, j, piece, normal, offset) -> RelativeConstraints:
    return RelativeConstraints(np.asarray(i), np.asarray(j), np.asarray(piece),
                               np.asarray(normal, dtype=float), np.asarray(offset, dtype=float))


def test_split_halfplanes_share_the_reference_margin_equally() -> None:
    rng = np.random.default_rng(3)
    cps = rng.normal(size=(2, 1, 6, 2))
    cps[0] += [5.0, 0.0]  # drone 0 to the right of drone 1
    n = np.array([[1.0, 0.0]])
    rel = _constraints([0], [1], [0], n, [2.0])
    margin = (cps[0, 0] - cps[1, 0]) @ n[0] - 2.0  # per control point
    for side, d in (("i", 0), ("j", 1)):
        hp = split_halfplanes(rel, cps, side)
        assert hp.drone.tolist() == [d]
        slack = cps[d, 0] @ hp.normal[0] - hp.bound[0]
        np.testing.assert_allclose(slack, margin / 2, atol=1e-12)


def test_two_split_halfplanes_imply_the_relative_constraint() -> None:
    rng = np.random.default_rng(4)
    ref = rng.normal(size=(2, 1, 6, 2)) + np.array([[[[6.0, 1.0]]], [[[0.0, 0.0]]]])
    n = np.array([[0.8, 0.6]])
    rel = _constraints([0], [1], [0], n, [1.5])
    hi, hj = split_halfplanes(rel, ref, "i"), split_halfplanes(rel, ref, "j")
    for _ in range(200):  # any pair of curves meeting both half-planes meets the pair's
        xi, xj = rng.normal(scale=5.0, size=(2, 6, 2))
        if np.all(xi @ hi.normal[0] >= hi.bound[0]) and np.all(xj @ hj.normal[0] >= hj.bound[0]):
            assert np.all((xi - xj) @ n[0] >= 1.5 - 1e-12)


def test_groups_are_the_components_of_violated_constraints() -> None:
    rel = _constraints([0, 1, 3, 0], [1, 2, 4, 5], [0, 0, 0, 1], np.ones((4, 2)), np.ones(4))
    groups = coupled_groups(6, rel, np.array([True, True, True, False]))
    assert groups == [[0, 1, 2], [3, 4]]
    assert coupled_groups(6, rel, np.zeros(4, dtype=bool)) == []


def test_a_drone_no_pair_constrains_keeps_its_own_optimum() -> None:
    res = ss.plan_detailed(_pair_and_bystander(), CROSSED)
    dec = res.decomposition
    assert dec is not None and dec.groups == [[0, 1]] and not dec.fallback
    assert res.plan.stats["solver"]["programs"] == 3 + 1  # one per drone, then the pair
    # the bystander was never re-planned: its trajectory is its corridor-only optimum
    np.testing.assert_allclose(res.plan.drones[2].trajectory.control_points, res.initial[2],
                               atol=1e-9)


@pytest.mark.parametrize("factory", [_pair_and_bystander, _converging])
def test_decomposed_plan_costs_at_least_the_joint_optimum_and_nearly_equals_it(factory) -> None:
    sc = factory()
    dec = ss.plan_detailed(sc)
    joint = ss.plan_detailed(sc, PlannerOptions(decompose=False))
    assert ss.verify_plan(sc, joint.plan).ok and ss.verify_plan(sc, dec.plan).ok
    cost_dec = jerk_cost(np.stack([d.trajectory.control_points for d in dec.plan.drones]),
                         dec.grid.piece_duration)
    cost_joint = jerk_cost(np.stack([d.trajectory.control_points for d in joint.plan.drones]),
                           joint.grid.piece_duration)
    # the split is a restriction of the joint program (up to solver tolerance) ...
    assert cost_dec >= cost_joint * (1 - 1e-6)
    # ... and it loses almost nothing here
    assert cost_dec == pytest.approx(cost_joint, rel=1e-2)


def test_an_infeasible_group_falls_back_to_the_joint_program(monkeypatch) -> None:
    import swarmsync.pipeline as pipeline

    real = pipeline.solve_decomposed

    def failing(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        cps, rel, report = real(prob, initial, near, far, lambda qps: [None] * len(qps), build,
                                margin, lazy_rounds, **kwargs)
        assert cps is None
        return cps, rel, report

    monkeypatch.setattr(pipeline, "solve_decomposed", failing)
    sc = _pair_and_bystander()
    res = ss.plan_detailed(sc, CROSSED)
    assert res.decomposition is not None and res.decomposition.fallback
    assert res.plan.stats["decomposition"]["fallback_to_joint"] is True
    assert ss.verify_plan(sc, res.plan).ok


def test_a_fleet_beyond_joint_drones_goes_to_its_next_attempt_instead(monkeypatch) -> None:
    """The same failing groups with ``joint_drones`` below the fleet: the joint program is
    never tried, and the planner goes on along its ladder (a later attempt, with more
    time, needs no group program), saying so in its recovery log."""
    import swarmsync.pipeline as pipeline

    real = pipeline.solve_decomposed

    def failing(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        return real(prob, initial, near, far, lambda qps: [None] * len(qps), build,
                    margin, lazy_rounds, **kwargs)

    def no_joint(*args, **kwargs):
        raise AssertionError("the joint program was tried")

    monkeypatch.setattr(pipeline, "solve_decomposed", failing)
    monkeypatch.setattr(pipeline, "_solve_lazily", no_joint)
    sc = _pair_and_bystander()
    res = ss.plan_detailed(sc, replace(CROSSED, joint_drones=2))
    assert "the joint program of 3 drones is not tried" in res.plan.stats["recovery"][0]
    assert ss.verify_plan(sc, res.plan).ok


def test_beyond_joint_drones_only_the_last_rung_proves_a_failed_group_with_its_cones(
        monkeypatch) -> None:
    """Every group program made to fail, ``joint_drones`` below the fleet: an attempt fails
    whatever the proof says, so the check of the failed group with its limit cones (seconds
    at 128 drones) is made on the ladder's last rung only, whose error it words; within
    ``joint_drones`` it decides whether the joint program is tried, on every rung.  The
    whole-flight groups after failed windows are asked for on the same attempts."""
    import swarmsync.decomposition as dc
    import swarmsync.pipeline as pipeline

    real, real_proof = pipeline.solve_decomposed, dc._proven_infeasible
    asked: list[bool] = []
    whole: list[bool] = []
    conic: list[int] = []

    def failing(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        asked.append(kwargs["conic_proof"])
        whole.append(kwargs["whole_flights"])
        return real(prob, initial, near, far, lambda qps: [None] * len(qps), build,
                    margin, lazy_rounds, **kwargs)

    def proof(*args, **kwargs):
        if kwargs.get("cones", False):
            conic.append(len(asked) - 1)  # the attempt that made it
        return real_proof(*args, **kwargs)

    monkeypatch.setattr(pipeline, "solve_decomposed", failing)
    monkeypatch.setattr(dc, "_proven_infeasible", proof)
    sc = _pair_and_bystander()
    runs = [(2, 3, False), (2, 1, True), (48, 3, True)]  # joint_drones, rungs, first proves
    for joint, rungs, proves in runs:
        asked.clear()
        whole.clear()
        conic.clear()
        try:
            ss.plan_detailed(sc, replace(CROSSED, joint_drones=joint, window_pad=None,
                                         recovery_rungs=rungs))
        except ss.InfeasiblePlanError:
            pass
        assert asked[0] is proves and whole == asked and asked[-1]
        assert all(asked[at] for at in conic)  # only attempts that ask make one
        assert (0 in conic) is proves  # the first attempt's failed group is checked


def test_each_attempt_and_why_it_did_not_plan_are_logged(monkeypatch, caplog) -> None:
    """The recovery ladder as it runs (``swarmsync.pipeline`` at level INFO): every attempt
    with its grid, and the reason each failed one gives in the recovery log."""
    import logging

    import swarmsync.pipeline as pipeline

    real = pipeline.solve_decomposed
    calls = []

    def failing_once(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        calls.append(1)
        given = (lambda qps: [None] * len(qps)) if len(calls) == 1 else solve
        return real(prob, initial, near, far, given, build, margin, lazy_rounds, **kwargs)

    monkeypatch.setattr(pipeline, "solve_decomposed", failing_once)
    sc = _pair_and_bystander()
    with caplog.at_level(logging.INFO, logger="swarmsync.pipeline"):
        res = ss.plan_detailed(sc, replace(CROSSED, joint_drones=2))
    (reason,) = res.plan.stats["recovery"]
    said = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert said[0].startswith("attempt 1: 3 drones, ")
    assert said[1] == f"attempt 1 did not plan: {reason}"
    assert said[2].startswith("attempt 2: 3 drones, ") and len(said) == 3
    assert f"T = {res.plan.arrival_time:.1f} s" in said[2]


def test_a_whole_flight_group_that_fails_takes_in_its_close_neighbours(monkeypatch) -> None:
    """D1 and D2 cross (one group); D3 flies within a separation of them without a breach.
    With programs of fewer than three drones made to fail, the pair's whole-flight program
    fails, the group grows to take in D3, and its program of three solves: no joint
    program, no later attempt."""
    import swarmsync.pipeline as pipeline

    real = pipeline.solve_decomposed
    solved: list[list[int]] = []

    def picky(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        def only_three(qps):
            solved.append([qp.shape[0] for qp in qps])
            return [None if qp.shape[0] < 3 else cps
                    for qp, cps in zip(qps, solve(qps), strict=True)]
        return real(prob, initial, near, far, only_three, build, margin, lazy_rounds,
                    **kwargs)

    monkeypatch.setattr(pipeline, "solve_decomposed", picky)
    sc = open_field([(50, 190), (50, 210), (60, 170)], [(350, 200), (350, 170)])
    res = ss.plan_detailed(sc, replace(CROSSED, window_pad=None))
    assert solved == [[2], [3]]
    assert res.decomposition is not None and not res.decomposition.fallback
    assert res.plan.stats["recovery"] == []
    assert ss.verify_plan(sc, res.plan).ok


def test_paper_plan_needs_no_joint_program(paper_result) -> None:
    # the paper's reference trajectories violate no relative constraint: one program per drone
    st = paper_result.plan.stats
    assert st["decomposition"]["groups"] == []
    assert st["solver"]["programs"] == len(paper_result.plan.drones)


def test_windows_split_groups_in_time_and_join_breaches_that_share_cells() -> None:
    # 0-1 break a constraint at piece 2 and 1-2 at piece 20: one group of three drones, but
    # two short programs in time; a third breach at piece 5 by 1-3 shares drone 1's padded
    # pieces with the first and joins its window
    rel = _constraints([0, 1, 1], [1, 2, 3], [2, 20, 5], np.ones((3, 2)), np.ones(3))
    both = np.array([True, True, False])
    windows = coupled_windows(4, 30, rel, both, pad=2)
    assert {(tuple(w.drones), w.first, w.stop) for w in windows} == {((0, 1), 0, 5),
                                                                     ((1, 2), 18, 23)}
    windows = coupled_windows(4, 30, rel, np.ones(3, dtype=bool), pad=2)
    assert {(tuple(w.drones), w.first, w.stop) for w in windows} == {((0, 1, 3), 0, 8),
                                                                     ((1, 2), 18, 23)}


def test_windows_that_replan_one_drone_on_one_piece_go_in_different_waves() -> None:
    # drone 1 breaches with 0 at piece 2 and with 2 at piece 9 (pad 2: its cells 0-4 and
    # 7-11 are two windows); drone 0's second breach, with 3 at piece 6, stretches the
    # first window to pieces 0-8, over drone 1's cells of the second: never solved at once
    rel = _constraints([0, 1, 0], [1, 2, 3], [2, 9, 6], np.ones((3, 2)), np.ones(3))
    windows = coupled_windows(4, 30, rel, np.ones(3, dtype=bool), pad=2)
    units = [(w.drones, (w.first, w.stop)) for w in windows]
    assert sorted(units) == [([0, 1, 3], (0, 9)), ([1, 2], (7, 12))]
    assert len(waves(units)) == 2
    # cells of different windows never overlap; disjoint drones share a wave
    cells = np.concatenate([w.cells for w in windows])
    assert len({tuple(c) for c in cells.tolist()}) == len(cells)
    assert waves([([0, 1], (0, 30)), ([2, 3], (0, 30)), ([4], (5, 9))]) == [[0, 1, 2]]


def test_window_plans_keep_the_reference_outside_their_windows() -> None:
    sc = _pair_and_bystander()
    res = ss.plan_detailed(sc, replace(CROSSED, window_pad=2))
    dec = res.decomposition
    assert dec is not None and dec.windows >= 1 and not dec.fallback
    assert ss.verify_plan(sc, res.plan).ok  # C2 where windows meet the untouched pieces
    rel = res.relative  # the near constraints (and any added back, which the reference met)
    windows = coupled_windows(len(sc.drones), res.grid.n_pieces, rel,
                              rel.margins(res.initial) < 0.0, pad=2)
    cps = np.stack([d.trajectory.control_points for d in res.plan.drones])
    inside = np.zeros(cps.shape[:2], dtype=bool)
    for w in windows:
        inside[np.ix_(w.drones, range(w.first, w.stop))] = True
    assert inside.any() and not inside.all()
    np.testing.assert_allclose(cps[~inside], res.initial[~inside], atol=1e-9)


def test_windows_in_waves_keep_constraints_left_at_zero_margin() -> None:
    """Dense, 24 drones: windows solved in waves.  A constraint that an earlier wave's exact
    half-plane left at zero margin reads as broken by round-off; it must still be imposed
    (only breaches owned by later windows may wait), or two drones end up 3 cm inside
    their separation and the verifier refuses the plan."""
    from swarmsync.generate import generate_scenario

    sc = generate_scenario("dense", drones=24, goals=6, zones=40, seed=0)
    res = ss.plan_detailed(sc)
    assert res.decomposition is not None and res.decomposition.windows > 0
    assert ss.verify_plan(sc, res.plan).ok


def test_the_tie_break_uncrosses_the_pair_so_nobody_is_replanned() -> None:
    # the same scenario with the planner's default tie-break: the pair takes the order in
    # which it does not cross, and every drone keeps its own optimum
    res = ss.plan_detailed(_pair_and_bystander())
    assert res.decomposition is not None and res.decomposition.groups == []
    assert res.plan.stats["solver"]["programs"] == 3
    crossed = ss.plan_detailed(_pair_and_bystander(), CROSSED)
    assert crossed.assignment.slot[:2].tolist() == res.assignment.slot[1::-1].tolist()


def _record_splits(monkeypatch) -> tuple[list[int], set[int]]:
    """Record how many half-planes of every group program are splits of its loose pairs,
    in order, and the ids of the programs built with such splits."""
    import swarmsync.decomposition as dec

    real_program = dec._group_program
    counts: list[int] = []
    split_programs: set[int] = set()

    def program(*args, **kwargs):
        qp, n_split, n_loose = real_program(*args, **kwargs)
        counts.append(n_loose)
        if n_loose:
            split_programs.add(id(qp))
        return qp, n_split, n_loose

    monkeypatch.setattr(dec, "_group_program", program)
    return counts, split_programs


def _spy_loose(monkeypatch, fail_split: bool) -> list[int]:
    """:func:`_record_splits`; with ``fail_split``, every program built with such splits is
    reported failed."""
    import swarmsync.pipeline as pipeline

    real_solve_all = pipeline._solve_all
    counts, split_programs = _record_splits(monkeypatch)

    def solve_all(qps, opt, log=None, deadline=float("inf")):
        out = real_solve_all(qps, opt, log, deadline)
        return [None if fail_split and id(q) in split_programs else x
                for q, x in zip(qps, out, strict=True)]

    monkeypatch.setattr(pipeline, "_solve_all", solve_all)
    return counts


def test_loose_pairs_of_large_programs_are_split_and_the_plan_stays_safe(monkeypatch) -> None:
    """With every program counted large, the pairs its reference meets with room to spare
    are split into a half-plane per drone: fewer joint rows, and the plan still verifies and
    costs at least as much as with every pair joint (a split is a restriction)."""
    sc = _pair_and_bystander()
    joint = ss.plan_detailed(sc, CROSSED)
    counts = _spy_loose(monkeypatch, fail_split=False)
    lax = replace(CROSSED, loose_split=0.0, loose_drones=2)
    split = ss.plan_detailed(sc, lax)
    assert any(counts), "no loose pair was split"
    assert ss.verify_plan(sc, split.plan).ok
    assert split.problem.grid.n_pieces == joint.problem.grid.n_pieces
    costs = [jerk_cost(np.stack([d.trajectory.control_points for d in r.plan.drones]),
                       r.grid.piece_duration) for r in (joint, split)]
    assert costs[1] >= costs[0] * (1 - 1e-6)
    counts.clear()
    ss.plan_detailed(sc, CROSSED)
    assert counts and not any(counts)  # small programs keep every pair joint


def test_a_program_that_fails_with_its_loose_pairs_split_is_solved_joint(monkeypatch) -> None:
    """When the program with the loose pairs split fails, the same program with all its
    pairs joint is solved instead: the plan is that of the joint programs."""
    sc = _pair_and_bystander()
    joint = ss.plan_detailed(sc, CROSSED)
    counts = _spy_loose(monkeypatch, fail_split=True)
    res = ss.plan_detailed(sc, replace(CROSSED, loose_split=0.0, loose_drones=2))
    assert any(counts) and 0 in counts  # split first, then rebuilt joint
    assert ss.verify_plan(sc, res.plan).ok
    assert res.decomposition is not None and not res.decomposition.fallback
    assert np.allclose(np.stack([d.trajectory.control_points for d in res.plan.drones]),
                       np.stack([d.trajectory.control_points for d in joint.plan.drones]),
                       atol=1e-9)


def test_a_group_whose_limits_alone_rule_it_out_is_proven_infeasible() -> None:
    """A drone must fly 300 m in 12 s (12 pieces of 1 s) with a speed limit of 15 m/s: its
    corridors and rest states alone are feasible (the linear rows), the speed cones are
    not (300 m needs more than 25 m/s on average).  The linear check cannot tell; with the
    cones the group's program has a certificate of infeasibility."""
    from swarmsync.decomposition import _proven_infeasible
    from swarmsync.safe_corridors import build_corridors
    from swarmsync.timing import TimeGrid, allocate_pieces
    from swarmsync.trajopt import TrajectoryProblem, build_trajectory_qp

    bounds = (-50.0, -100.0, 350.0, 100.0)
    starts, arrivals = np.array([[0.0, 0.0]]), np.array([[300.0, 0.0]])
    cor = build_corridors([np.vstack([starts[0], arrivals[0]])], np.array([3.0]),
                          np.zeros((0, 2)), np.zeros(0), bounds, 0.25)
    grid = TimeGrid(12.0, np.linspace(0.0, 12.0, 13), allocate_pieces(np.array([300.0]), 12)[None])
    none = _constraints(np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                        np.zeros((0, 2)), np.zeros(0))

    def problem(max_speed: float) -> TrajectoryProblem:
        return TrajectoryProblem(starts=starts, arrivals=arrivals, grid=grid, corridors=cor,
                                 degree=5, max_speed=max_speed, max_acceleration=20.0,
                                 bounds=bounds)

    slow = problem(15.0)
    assert not _proven_infeasible(slow, [0], none, build_trajectory_qp)
    assert _proven_infeasible(slow, [0], none, build_trajectory_qp, cones=True)
    assert not _proven_infeasible(problem(60.0), [0], none, build_trajectory_qp, cones=True)


def _breached_far(res) -> RelativeConstraints:
    """A far constraint between drone 0 (re-planned) and the bystander (drone 2) that the
    reference meets and the decomposed solution breaks: on the piece where drone 0 moves
    most, against the way it moves, halfway between the two."""
    cps = np.stack([d.trajectory.control_points for d in res.plan.drones])
    moved = (cps[0] - res.initial[0]).mean(axis=1)  # (K, 2)
    k = int(np.argmax(np.linalg.norm(moved, axis=1)))
    normal = -moved[k] / np.linalg.norm(moved[k])
    before = float(np.min((res.initial[0, k] - res.initial[2, k]) @ normal))
    after = float(np.min((cps[0, k] - cps[2, k]) @ normal))
    return _constraints([0], [2], [k], normal[None, :], [(before + after) / 2])


def _decompose(res, far, monkeypatch, fail_patches: bool = False):
    """``solve_decomposed`` on a plan's problem with ``far`` deferred; the units and patch
    windows it builds programs for (drones, window), in order."""
    import swarmsync.decomposition as dec
    from swarmsync.pipeline import _solve
    from swarmsync.trajopt import build_trajectory_qp

    built: list[tuple[tuple[int, ...], tuple[int, int], bool]] = []
    real_program, real_patch = dec._group_program, dec._patch
    patching = [False]

    def program(prob, members, *args, **kwargs):
        built.append((tuple(members), args[4], patching[0]))
        return real_program(prob, members, *args, **kwargs)

    def patch(*args, **kwargs):
        patching[0] = True
        try:
            out = real_patch(*args, **kwargs)
        finally:
            patching[0] = False
        return None if fail_patches else out

    monkeypatch.setattr(dec, "_group_program", program)
    monkeypatch.setattr(dec, "_patch", patch)
    near = res.relative
    solve = lambda qps: [_solve(qp, CROSSED) for qp in qps]  # noqa: E731
    cps, imposed, report = dec.solve_decomposed(
        res.problem, res.initial, near, far, solve, build_trajectory_qp, margin=0.1,
        lazy_rounds=3, pad=2)
    return cps, imposed, report, built


def test_a_far_constraint_broken_after_the_solve_is_mended_by_a_window_of_its_own(
        monkeypatch) -> None:
    """A lazy round's breach gets its own window on top of the solution: the units solved
    first are not solved again, and the result meets every constraint imposed."""
    res = ss.plan_detailed(_pair_and_bystander(), CROSSED)
    far = _breached_far(res)
    assert far.margins(res.initial)[0] > 0.0
    cps, imposed, report, built = _decompose(res, far, monkeypatch)
    assert cps is not None and report.lazy_added == 1
    first = [b for b in built if not b[2]]
    patches = [b for b in built if b[2]]
    assert patches and all({0, 2} <= set(d) for d, _, _ in patches)
    assert len(first) == len(built) - len(patches)  # the units once each, before the patch
    assert all(w[1] - w[0] < res.grid.n_pieces for _, w, _ in patches)
    assert imposed.margins(cps).min() >= -1e-6
    assert far.margins(cps)[0] >= -1e-6


def test_a_patch_that_fails_gives_way_to_solving_the_units_again(monkeypatch) -> None:
    """When a patch fails the round re-solves the units the breach touches, with it
    imposed: the result meets every constraint all the same."""
    res = ss.plan_detailed(_pair_and_bystander(), CROSSED)
    far = _breached_far(res)
    cps, imposed, report, built = _decompose(res, far, monkeypatch, fail_patches=True)
    assert cps is not None and report.lazy_added == 1
    units = [b[:2] for b in built if not b[2]]
    assert len(units) == 2 and units[0] == units[1]  # the pair's unit, solved again
    assert imposed.margins(cps).min() >= -1e-6
    assert far.margins(cps)[0] >= -1e-6


def _three_in_windows() -> tuple:
    """Three drones whose breaches make windows of two (planned without the decomposition,
    on minimum jerk, which this fleet was made for: the default weight on acceleration
    moves the flights, and its failed window then needs no growing): the plan, its relative
    constraints, and none deferred."""
    sc = open_field([(50, 190), (50, 210), (80, 200)], [(350, 200), (350, 185)])
    res = ss.plan_detailed(sc, replace(CROSSED, decompose=False, acceleration_weight=0.0))
    near = res.relative
    return res, near, near.select(np.zeros(len(near), dtype=bool))


def _record_spans(monkeypatch, dec) -> list[list[tuple[int, int]]]:
    """The spans of the units of every ``_attempt`` of ``dec`` (the decomposition module)
    from now on, attempt after attempt."""
    real_attempt = dec._attempt
    spans: list[list[tuple[int, int]]] = []

    def attempt(*args, **kwargs):
        spans.append([span for _, span in args[9]])
        return real_attempt(*args, **kwargs)

    monkeypatch.setattr(dec, "_attempt", attempt)
    return spans


def test_a_failed_window_whose_drones_are_proven_infeasible_is_not_grown(monkeypatch) -> None:
    """Three drones whose breaches make windows of two, with programs of fewer than three
    drones made to fail, and a failed window made to grow by the third drone (stubbed).
    When the failed window's own constraints are proven infeasible over whole flights
    (stubbed), nothing that contains them can be solved: the decomposition stops at the
    first failure and says so, without growing the window or trying whole flights; without
    the proof the window grows and solves."""
    import swarmsync.decomposition as dec
    from swarmsync.pipeline import _solve
    from swarmsync.trajopt import build_trajectory_qp

    res, near, none = _three_in_windows()
    real_attempt = dec._attempt

    def run(proof: bool) -> tuple:
        proofs: list[list[int]] = []
        solved: list[list[int]] = []
        attempts: list[int] = []

        def attempt(*args, **kwargs):
            attempts.append(len(args[9]))
            return real_attempt(*args, **kwargs)

        def grow(unit, near, margins):  # only a failed unit grows (after an attempt)
            return ([0, 1, 2], unit[1]) if attempts and len(unit[0]) < 3 else None

        def proven(prob, members, imposed, build, cones=False, iterations=60, **kwargs):
            proofs.append(list(members))
            return proof

        def only_three(qps):
            solved.append([qp.shape[0] for qp in qps])
            return [None if qp.shape[0] < 3 else _solve(qp, CROSSED) for qp in qps]

        monkeypatch.setattr(dec, "_attempt", attempt)
        monkeypatch.setattr(dec, "_grown", grow)
        monkeypatch.setattr(dec, "_proven_infeasible", proven)
        laps: list[int] = []  # the proofs made when the caller's clock was told
        cps, _, report = dec.solve_decomposed(res.problem, res.initial, near, none, only_three,
                                              build_trajectory_qp, margin=0.1, lazy_rounds=3,
                                              pad=2, proved=lambda: laps.append(len(proofs)))
        assert laps == list(range(1, len(proofs) + 1))  # after each proof, once
        return cps, report, attempts, proofs, solved

    cps, report, attempts, proofs, _ = run(False)  # the failed window of two grows and solves
    assert cps is not None and len(attempts) > 1 and proofs
    cps, report, attempts, proofs, solved = run(True)
    assert cps is None and report.proven_infeasible
    assert len(solved) == 1 and len(attempts) == 1
    assert len(proofs) == 1 and len(proofs[0]) == 2


def test_a_split_program_whose_drones_are_proven_infeasible_is_not_solved_joint(
        monkeypatch) -> None:
    """Every program counted large and its loose pairs split, and every split program made
    to fail: with its drones' own constraints proven infeasible over whole flights
    (stubbed), the joint retry is skipped (nothing containing them can be solved), and the
    proof, made once, ends the decomposition; without the proof the retry is solved."""
    import swarmsync.decomposition as dec
    from swarmsync.pipeline import _solve
    from swarmsync.trajopt import build_trajectory_qp

    res = ss.plan_detailed(_pair_and_bystander(), replace(CROSSED, decompose=False))
    near = res.relative
    none = near.select(np.zeros(len(near), dtype=bool))
    def run(proof: bool) -> tuple:
        monkeypatch.undo()
        built, split_ids = _record_splits(monkeypatch)
        proofs: list[list[int]] = []

        def proven(prob, members, imposed, build, cones=False, iterations=60, **kwargs):
            proofs.append(list(members))
            return proof

        def solve(qps):
            return [None if id(qp) in split_ids else _solve(qp, CROSSED) for qp in qps]

        monkeypatch.setattr(dec, "_proven_infeasible", proven)
        cps, _, report = dec.solve_decomposed(res.problem, res.initial, near, none, solve,
                                              build_trajectory_qp, margin=0.1, lazy_rounds=3,
                                              pad=2, loose=0.0, loose_drones=2)
        return cps, report, built, proofs

    cps, report, built, proofs = run(False)
    assert cps is not None and built[0] > 0 and 0 in built  # split, then rebuilt joint
    cps, report, built, proofs = run(True)
    assert cps is None and report.proven_infeasible
    assert built[0] > 0 and 0 not in built  # never rebuilt joint
    assert len(proofs) == 1


@pytest.mark.parametrize(("lead", "fail", "batches", "failed"), [
    (None, 3, [[3, 1, 1]], 0),   # one batch: the first failure in order is the answer
    (0, 3, [[3]], 0),            # the lead fails: nothing after it is solved
    (1, 3, [[3, 1]], 0),         # the units up to the lead first: the same answer
    (0, 1, [[3], [1, 1]], 1),    # the lead solves: the rest, and the same answer
    (None, 1, [[3, 1, 1]], 1),
])
def test_a_wave_solves_its_lead_first_and_fails_as_it_would_have(
        paper_result, lead: int | None, fail: int, batches: list[list[int]],
        failed: int) -> None:
    # Three whole-flight units of the paper's fleet in one wave, programs of ``fail`` drones
    # made to fail: the unit reported failed is the first failure in the wave's order with or
    # without a lead, and a failing lead spares the solves after it.
    from swarmsync.decomposition import _solve_waves
    from swarmsync.trajopt import build_trajectory_qp

    prob = paper_result.problem
    whole = (0, prob.grid.n_pieces)
    units = [([0, 1, 2], whole), ([3], whole), ([4], whole)]
    none = np.zeros(0, dtype=np.int64)
    imposed = _constraints(none, none, none, np.zeros((0, 2)), np.zeros(0))
    seen: list[list[int]] = []

    def solve(qps: list) -> list:
        seen.append([qp.shape[0] for qp in qps])
        return [None if qp.shape[0] == fail else np.zeros(qp.shape) for qp in qps]

    tally: list = [0, (0, 0)]
    got = _solve_waves(prob, units, [[0, 1, 2]], 0, np.zeros(3, dtype=int),
                       paper_result.initial.copy(), imposed, None, solve, build_trajectory_qp,
                       tally, [0], None, {}, None, lead)
    assert got == failed
    assert seen == batches
    assert tally[0] == sum(len(b) for b in batches)  # programs counted as solved


def _spy_holds(monkeypatch, fail_held: bool) -> list[tuple]:
    """Record every group program that holds pieces, with its drones' reference there;
    with ``fail_held``, every such program is reported failed."""
    import swarmsync.decomposition as dec
    import swarmsync.pipeline as pipeline

    real_program, real_solve_all = dec._group_program, pipeline._solve_all
    held: list[tuple] = []

    def program(prob, members, imposed, reference, busy, build, window, *args, **kwargs):
        out = real_program(prob, members, imposed, reference, busy, build, window, *args,
                           **kwargs)
        if out[0].free is not None:
            held.append((out[0], reference[members, window[0]:window[1]].copy()))
        return out

    def solve_all(qps, opt, log=None, deadline=float("inf")):
        out = real_solve_all(qps, opt, log, deadline)
        return [None if fail_held and q.free is not None else x
                for q, x in zip(qps, out, strict=True)]

    monkeypatch.setattr(dec, "_group_program", program)
    monkeypatch.setattr(pipeline, "_solve_all", solve_all)
    return held


def _sixteen() -> ss.Scenario:
    from swarmsync.generate import generate_scenario

    return generate_scenario("open", drones=16, goals=6, zones=30, seed=0)


def test_a_window_holds_its_drones_pieces_far_from_their_close_approaches(monkeypatch) -> None:
    """16 drones: a window's drones are re-planned near the pieces where they come close
    only: the program is smaller, its held pieces are the reference exactly, and the plan
    verifies."""
    sc = _sixteen()
    held = _spy_holds(monkeypatch, fail_held=False)
    res = ss.plan_detailed(sc)
    assert res.decomposition is not None and res.decomposition.windows >= 1
    assert held, "no window held a piece"
    for qp, reference in held:
        assert qp.problem.n_variables < int(np.prod(qp.shape))
        var_held = np.ones(int(np.prod(qp.shape)), dtype=bool)
        var_held[qp.free] = False
        kept = var_held.reshape(qp.shape).all(axis=(2, 3))  # the held pieces
        assert kept.any()
        cps = qp.control_points(np.zeros(qp.problem.n_variables))
        np.testing.assert_allclose(cps[kept], reference[kept], rtol=0, atol=1e-9)
    assert ss.verify_plan(sc, res.plan).ok


def test_a_window_that_fails_with_pieces_held_is_solved_with_every_piece_free(
        monkeypatch) -> None:
    """When the program holding pieces fails, the window is solved with every piece free
    instead: the plan is the one without holds."""
    sc = _sixteen()
    free = ss.plan_detailed(sc, PlannerOptions(window_holds=False))
    held = _spy_holds(monkeypatch, fail_held=True)
    res = ss.plan_detailed(sc)
    assert held
    assert res.decomposition is not None and not res.decomposition.fallback
    np.testing.assert_allclose(np.stack([d.trajectory.control_points for d in res.plan.drones]),
                               np.stack([d.trajectory.control_points for d in free.plan.drones]),
                               atol=1e-9)


def test_a_window_none_of_whose_pairs_come_close_holds_nothing() -> None:
    """A window whose constraints all keep their drones far apart (none here) is re-planned
    whole: holding every piece would leave a program without a variable."""
    from swarmsync.decomposition import _group_program
    from swarmsync.trajopt import build_trajectory_qp

    res = ss.plan_detailed(_sixteen())
    none = np.zeros(0, dtype=np.int64)
    imposed = _constraints(none, none, none, np.zeros((0, 2)), np.zeros(0))
    busy = np.zeros(res.initial.shape[:2], dtype=bool)
    owner = np.full(res.initial.shape[:2], -1)
    qp, _, _ = _group_program(res.problem, [0, 1], imposed, res.initial, busy,
                              build_trajectory_qp, (10, 20), owner, hold=4)
    assert qp.free is None and qp.problem.n_variables == int(np.prod(qp.shape))


def test_a_window_over_the_whole_flight_holds_pieces_and_a_whole_flight_group_none() -> None:
    """Held pieces are a window's (given the owners of its cells), whatever its span: a
    window whose breaches span the flight holds the pieces far from its close approaches;
    the same drones as a whole-flight group (after failed windows) hold none."""
    from swarmsync.decomposition import _group_program
    from swarmsync.trajopt import build_trajectory_qp

    res = ss.plan_detailed(_sixteen())
    assert res.decomposition is not None
    members = res.decomposition.groups[0]
    busy = np.zeros(res.initial.shape[:2], dtype=bool)
    whole = (0, res.problem.grid.n_pieces)
    owner = np.full(res.initial.shape[:2], -1)
    window, _, _ = _group_program(res.problem, members, res.relative, res.initial, busy,
                                  build_trajectory_qp, whole, owner, hold=4)
    group, _, _ = _group_program(res.problem, members, res.relative, res.initial, busy,
                                 build_trajectory_qp, whole, hold=4)
    assert window.free is not None and group.free is None
    assert window.problem.n_variables < group.problem.n_variables == int(np.prod(group.shape))
    assert group.likely_cones is not None and group.likely_cones.all()


def test_window_programs_impose_first_the_limits_their_reference_nearly_reaches(
        monkeypatch) -> None:
    """16 drones: each window program starts from the limit cones its reference comes
    within 30 % of (a strict subset), and solved so it reaches the optimum of the program
    with every cone, meeting every cone.  Programs over whole flights impose every cone."""
    import swarmsync.decomposition as dec
    from swarmsync.solvers import cone_room
    from swarmsync.trajopt import solve_trajectory_qp

    programs: list[tuple] = []
    real = dec._group_program

    def program(prob, members, imposed, reference, busy, build, window, *args, **kwargs):
        out = real(prob, members, imposed, reference, busy, build, window, *args, **kwargs)
        programs.append((out[0], reference[members, window[0]:window[1]].copy()))
        return out

    monkeypatch.setattr(dec, "_group_program", program)
    opt = PlannerOptions()
    res = ss.plan_detailed(_sixteen(), opt)
    assert programs and ss.verify_plan(_sixteen(), res.plan).ok
    capped = replace(opt.solver, max_iter=opt.group_iterations, cone_rounds=2)
    for qp, reference in programs[:4]:
        p = qp.problem
        likely = qp.likely_cones
        assert likely is not None and len(likely) == p.n_soc3 and 0 < likely.sum() < p.n_soc3
        n_lin = p.n_zero + p.n_nonneg
        at_ref = (p.b - p.A @ qp.to_x(reference))[n_lin:].reshape(-1, 3)
        np.testing.assert_array_equal(likely, cone_room(at_ref) < 0.3 * at_ref[:, 0])
        lazy = solve_trajectory_qp(qp, capped)
        every = solve_trajectory_qp(qp, replace(capped, cone_rounds=0))
        assert lazy.status == every.status == "solved"
        s = (p.b - p.A @ lazy.x)[n_lin:].reshape(-1, 3)
        assert cone_room(s).min() > -1e-7  # every cone, those left out too
        assert lazy.objective == pytest.approx(every.objective, rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(qp.control_points(lazy.x), qp.control_points(every.x),
                                   atol=1e-3)  # (a millimetre: the solver's tolerance)
    programs.clear()
    ss.plan_detailed(_sixteen(), replace(opt, window_pad=None))  # groups over whole flights
    assert programs and all(qp.likely_cones.all() for qp, _ in programs)


def test_a_flight_at_rest_comes_near_no_limit() -> None:
    """A program's cones near the limit at a flight that stays at its start: none (no
    speed, no acceleration); at the program's own optimum, some."""
    from swarmsync.generate import generate_scenario
    from swarmsync.trajopt import build_trajectory_qp, cones_near_limit, solve_trajectory_qp

    res = ss.plan_detailed(generate_scenario("open", drones=5, goals=3, zones=14, seed=0))
    from swarmsync.decomposition import subproblem

    prob = subproblem(res.problem, [0])
    qp = build_trajectory_qp(prob)
    rest = np.broadcast_to(prob.starts[0], qp.shape).copy()
    assert not cones_near_limit(qp, rest, 0.3).any()
    flight = qp.control_points(solve_trajectory_qp(qp).x)
    assert cones_near_limit(qp, flight, 0.3).any()


def test_the_proofs_get_what_is_left_of_the_time_budget(monkeypatch) -> None:
    """A proof of infeasibility may take what is left of the planner's time budget and no
    more (a proof cut short proves nothing, and the planner's next check ends the plan);
    without a budget, its own bounds only (30 s of the linear check, iterations of the
    conic one)."""
    import swarmsync.decomposition as dc
    import swarmsync.pipeline as pipeline

    real, real_proof = pipeline.solve_decomposed, dc._proven_infeasible
    limits: list[float] = []

    def failing(prob, initial, near, far, solve, build, margin, lazy_rounds, **kwargs):
        return real(prob, initial, near, far, lambda qps: [None] * len(qps), build,
                    margin, lazy_rounds, **kwargs)

    def proof(*args, **kwargs):
        limits.append(kwargs["time_limit"])
        return real_proof(*args, **kwargs)

    monkeypatch.setattr(pipeline, "solve_decomposed", failing)
    monkeypatch.setattr(dc, "_proven_infeasible", proof)
    sc = _pair_and_bystander()
    for budget in (600.0, math.inf):
        limits.clear()
        try:  # (every group program fails, and the joint one is not tried)
            ss.plan_detailed(sc, replace(CROSSED, joint_drones=2, window_pad=None,
                                         recovery_rungs=1, time_budget=budget))
        except ss.InfeasiblePlanError:
            pass
        assert limits, budget
        if budget == math.inf:
            assert all(t == math.inf for t in limits)
        else:
            assert all(590.0 < t < 600.0 for t in limits)


def test_a_failed_window_no_drone_would_help_is_made_longer_before_whole_flights(
        monkeypatch) -> None:
    """Windows that fail when they span too few pieces (stubbed), and no neighbour to take
    in (stubbed): the failed window is solved again over ``2 pad`` more pieces each side,
    within the flight, before any whole-flight group is tried; the result meets every
    constraint imposed."""
    import swarmsync.decomposition as dec
    from swarmsync.pipeline import _solve
    from swarmsync.trajopt import build_trajectory_qp

    res, near, none = _three_in_windows()
    n_pieces, pad = res.grid.n_pieces, 2
    spans = _record_spans(monkeypatch, dec)
    monkeypatch.setattr(dec, "_grown", lambda unit, near, margins: None)
    shortest = [math.inf]

    def long_enough(qps):  # the windows of the first attempt are too short
        if len(spans) == 1:
            shortest[0] = min([shortest[0], *(qp.shape[1] for qp in qps)])
        return [None if qp.shape[1] <= shortest[0] else _solve(qp, CROSSED) for qp in qps]

    cps, imposed, report = dec.solve_decomposed(res.problem, res.initial, near, none,
                                                long_enough, build_trajectory_qp, margin=0.1,
                                                lazy_rounds=3, pad=pad)
    assert cps is not None and report.failed is None and len(spans) >= 2
    whole = (0, n_pieces)
    assert all(whole not in attempt_spans for attempt_spans in spans)  # windows only
    grown = [(a, b) for a, b in zip(spans[0], spans[1], strict=True) if a != b]
    assert len(grown) == 1  # the failed window alone, longer by 2 pad each side
    (first, stop), wider = grown[0]
    assert wider == (max(0, first - 2 * pad), min(n_pieces, stop + 2 * pad))
    assert imposed.margins(cps).min() >= -1e-6


def test_widened_stops_at_the_whole_flight() -> None:
    """A window made longer stays within the flight; a whole flight is not made longer."""
    from swarmsync.decomposition import _widened

    assert _widened(([1, 2], (10, 14)), 4, 80) == ([1, 2], (2, 22))
    assert _widened(([1], (3, 78)), 4, 80) == ([1], (0, 80))
    assert _widened(([1], (0, 80)), 4, 80) is None


def test_without_whole_flights_a_failed_window_ends_the_solve(monkeypatch) -> None:
    """Every program made to fail, no neighbour to take in and no proof (stubbed): with
    ``whole_flights=False`` the decomposition returns the failed window's drones after the
    windows alone, not proven infeasible; by default whole-flight groups are tried next."""
    import swarmsync.decomposition as dec
    from swarmsync.trajopt import build_trajectory_qp

    res, near, none = _three_in_windows()
    whole = (0, res.grid.n_pieces)
    monkeypatch.setattr(dec, "_grown", lambda unit, near, margins: None)
    monkeypatch.setattr(dec, "_proven_infeasible", lambda *args, **kwargs: False)

    def run(**kwargs) -> tuple:
        spans = _record_spans(monkeypatch, dec)  # (this run's attempts from here)
        cps, _, report = dec.solve_decomposed(res.problem, res.initial, near, none,
                                              lambda qps: [None] * len(qps),
                                              build_trajectory_qp, margin=0.1, lazy_rounds=3,
                                              pad=2, **kwargs)
        return cps, report, spans

    cps, report, spans = run(whole_flights=False)
    assert cps is None and not report.proven_infeasible and report.failed
    assert spans and all(whole not in s for s in spans)
    cps, report, spans = run()
    assert cps is None and any(whole in s for s in spans)
