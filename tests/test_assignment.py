"""The assignment MILP equals brute force on small cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

import swarmsync as ss
from factories import open_field
from swarmsync.assignment import (
    RadiusClashes,
    assign,
    assign_goals,
    assignment_objective,
    leg_conflicts,
    radius_clashes,
    slot_clashes,
    slot_conflicts,
)
from swarmsync.errors import InfeasiblePlanError
from swarmsync.geometry import point_segment_distance, segment_distance
from swarmsync.roadmap import build_roadmap
from swarmsync.search import search_paths


def _brute_force(cost: list[np.ndarray], conflicts: list[list[tuple[int, int]]],
                 force: float, cross: list[tuple[int, int, int, int]] = ()) -> float:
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
        used_all = set(zip(goal.tolist(), slot.tolist(), strict=True))
        if any((g, a) in used_all and (h, b) in used_all for g, a, h, b in cross):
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


def _clash_by_radii(points: list[np.ndarray], radii: np.ndarray, margin: float
                    ) -> RadiusClashes:
    """The clashes of slots at ``points`` (per goal, (A_g, 2) [m]) for drones of ``radii``:
    two drones whose slots are closer than their radii plus ``margin``."""
    values, of = np.unique(radii, return_inverse=True)
    flat = [(g, a, p) for g, pts in enumerate(points) for a, p in enumerate(pts)]
    clashes = {}
    for c in range(len(values)):
        for e in range(c, len(values)):
            need = values[c] + values[e] + margin
            within: list[list[tuple[int, int]]] = [[] for _ in points]
            between = []
            for (g, a, p), (h, b, q) in itertools.combinations(flat, 2):
                if np.linalg.norm(p - q) < need:
                    if g == h:
                        within[g].append((a, b))
                    else:
                        between.append((g, a, h, b))
            clashes[c, e] = (within, between)
    return RadiusClashes(of=of, clashes=clashes)


@pytest.mark.parametrize("seed", range(30))
def test_clashes_by_each_pair_of_radii_equal_brute_force(seed: int) -> None:
    """Slots at random points, drones of two or three radii: the program with a clash per
    pair of radii (`radius_clashes`'s form) gives brute force's optimum, where two drones
    may not take slots closer than their radii plus the margin.  (Of these 30, 8 have
    another optimum spaced for the largest radius, and 12 without the clashes.)"""
    rng = np.random.default_rng(100 + seed)
    n_drones = int(rng.integers(2, 5))
    radii = rng.choice([0.3, 1.0, 3.0], n_drones)
    points = [rng.uniform(0, 10, (int(rng.integers(2, 5)), 2))
              for _ in range(int(rng.integers(1, 3)))]
    cost = [rng.uniform(10, 100, (n_drones, len(p))) for p in points]
    force = float(rng.uniform(0, 40))
    clashes = _clash_by_radii(points, radii, 1.0)

    best = np.inf
    slots = [(g, a) for g, p in enumerate(points) for a in range(len(p))]
    for choice in itertools.permutations(range(len(slots)), n_drones):
        goal = np.array([slots[c][0] for c in choice])
        if n_drones >= len(points) and len(set(goal.tolist())) < len(points):
            continue
        at = [(slots[c], d) for d, c in enumerate(choice)]
        if all(np.linalg.norm(points[g][a] - points[h][b]) >= radii[d] + radii[e] + 1.0
               for ((g, a), d), ((h, b), e) in itertools.combinations(at, 2)):
            slot = np.array([slots[c][1] for c in choice])
            best = min(best, assignment_objective(cost, goal, slot, force))
    empty: list[list[tuple[int, int]]] = [[] for _ in points]
    if np.isinf(best):
        with pytest.raises(InfeasiblePlanError):
            assign(cost, empty, force, radii=clashes)
        return
    res = assign(cost, empty, force, radii=clashes)
    assert res.objective == pytest.approx(best, abs=1e-6)


def test_small_drones_beside_a_large_one_fill_a_ring_spaced_for_their_own_radii() -> None:
    """One goal of arrival radius 10 m with 12 approaches (30 degrees, 5.18 m apart on the
    ring): spaced for two 3 m drones (7 m) it holds 6, for 0.5 m drones all 12, and a 3 m
    drone beside 0.5 m ones needs 4.5 m.  A fleet of one 3 m drone and nine 0.5 m ones
    plans, with every arrival point at least the two drones' radii plus the margin from
    every other."""
    from swarmsync.assignment import _capacity

    starts = [(60.0 + 12.0 * k, 40.0) for k in range(10)]
    doc_drones = [{"id": f"D{k}", "start": list(p), "radius": 3.0 if k == 0 else 0.5}
                  for k, p in enumerate(starts)]
    sc = ss.parse_scenario({"name": "ring", "bounds": [0, 0, 400, 400], "zones": [],
                            "drones": doc_drones,
                            "goals": [{"id": "G", "position": [200, 300],
                                       "arrival_radius": 10.0}]})
    rm = build_roadmap(sc)
    slots = len(rm.approach[0])  # the 12 ring nodes and 3 roadmap nodes in sight
    assert _capacity(slots, slot_clashes(sc, rm)[0][0]) < 10
    assert _capacity(slots, radius_clashes(sc, rm).clashes[0, 0][0][0]) >= 10
    plan = ss.plan(sc)
    ends = np.array([d.trajectory.evaluate(plan.arrival_time) for d in plan.drones])
    radii = sc.drone_radii
    for i, j in itertools.combinations(range(len(ends)), 2):
        assert np.linalg.norm(ends[i] - ends[j]) >= radii[i] + radii[j] + 1.0 - 1e-6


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


@pytest.mark.timeout(10)
@pytest.mark.parametrize("slots", [36, 48, 72])
def test_goal_capacity_of_a_large_ring_is_its_slots_over_each_clash_span(slots: int) -> None:
    """A ring of many approaches (``approach_bearings`` raised), each clashing with the next
    ``w``: it holds ``slots // (w + 1)`` (a branch and bound without memory took 15 s for
    36 slots with ``w = 1``)."""
    from swarmsync.assignment import _capacity

    for w in (1, 2, 3):
        ring = [(a, (a + k) % slots) for a in range(slots) for k in range(1, w + 1)]
        assert _capacity(slots, ring) == slots // (w + 1)


def test_fleet_capacity_counts_clashes_between_goals() -> None:
    """Known optima: two goals of four free slots whose legs clash slot by slot hold 4 (not
    8); five goals of one slot whose legs clash around a cycle hold 2 (the largest
    independent set of a 5-cycle), which a greedy set cannot claim to exceed."""
    from swarmsync.assignment import fleet_capacity

    matched = [(0, a, 1, a) for a in range(4)]
    assert fleet_capacity([4, 4], [[], []], []) == 8
    assert fleet_capacity([4, 4], [[], []], matched) == 4
    assert fleet_capacity([4, 4], [[], []], matched, enough=5) == 4
    assert fleet_capacity([4, 4], [[], []], matched, enough=3) >= 3
    cycle = [(g, 0, (g + 1) % 5, 0) for g in range(5)]
    assert fleet_capacity([1] * 5, [[]] * 5, cycle) == 2
    assert fleet_capacity([1] * 5, [[]] * 5, cycle, enough=3) == 2
    # with the clashes within a goal: a 12-slot ring of 10 m at 7 m holds 6, every other
    # slot; the six that leave out its slot 0 leave room for a goal whose leg clashes with it
    ring = slot_conflicts(np.radians(np.arange(0, 360, 30.0)), 10.0, 7.0, 15.0)
    assert fleet_capacity([12, 1], [ring, []], [(0, 0, 1, 0)]) == 7
    assert fleet_capacity([12, 1], [ring, []], [(0, 0, 1, 0), (0, 1, 1, 0)]) == 6


def test_fleet_capacity_with_a_drone_at_every_goal() -> None:
    """``cover``: the most slots with one at every goal.  Goal 1's only slot clashes with
    slots 0 and 1 of goal 0 (of 4, no clashes within): 3 with goal 1 covered, 4 without;
    when it clashes with all four, no set covers both goals (0), greedy or exact."""
    from swarmsync.assignment import fleet_capacity

    two = [(0, 0, 1, 0), (0, 1, 1, 0)]
    assert fleet_capacity([4, 1], [[], []], two) == 4
    assert fleet_capacity([4, 1], [[], []], two, cover=True) == 3
    assert fleet_capacity([4, 1], [[], []], two, enough=3, cover=True) == 3
    assert fleet_capacity([4, 1], [[], []], two, enough=4, cover=True) == 3
    every = [(0, a, 1, 0) for a in range(4)]
    assert fleet_capacity([4, 1], [[], []], every) == 4
    assert fleet_capacity([4, 1], [[], []], every, cover=True) == 0
    assert fleet_capacity([4, 1], [[], []], every, enough=2, cover=True) == 0
    assert fleet_capacity([4, 1, 0], [[], [], []], two, cover=True) == 3  # (no slots: none asked)


def test_a_fleet_the_clashing_goals_cannot_hold_is_refused_naming_the_clashes() -> None:
    """Two goals 40 m apart in an open field: one by one they would hold 12 drones, but
    their rings face each other, the approach legs between them clash, and together they
    hold 9.  Ten drones are refused with that, not with each goal's own capacity."""
    from swarmsync.pipeline import PlannerOptions

    sc = open_field([(20.0, 40.0 + 25.0 * i) for i in range(10)], [(300.0, 180.0), (300.0, 220.0)])
    opt = PlannerOptions()
    rm = build_roadmap(sc, opt.roadmap)
    with pytest.raises(InfeasiblePlanError, match="together they hold at most 9") as err:
        assign_goals(sc, rm, search_paths(rm, opt.search), opt.assignment)
    assert "(G1/G2)" in str(err.value) and "one by one they would hold 12" in str(err.value)
    assert err.value.constraint == "capacity"


def test_dense_goals_are_spread_when_their_legs_would_not_hold_the_fleet() -> None:
    """`dense` packs goals 40 m apart; at 24 drones and 4 goals (seed 0) their legs clash
    and the goals would hold 23 together, so the generator draws them again far enough apart
    that no legs clash.  A fleet that fits is drawn as before: the 16 drones at 6 goals of
    seed 5 keep goals closer than that."""
    from swarmsync.assignment import fleet_capacity, slot_clashes
    from swarmsync.generate import _clear_goal_spacing, _pair_min, generate_scenario

    sc = generate_scenario("dense", drones=24, goals=4, zones=10, seed=0)
    rm = build_roadmap(sc)
    conflicts, cross = slot_clashes(sc, rm)
    assert cross == []
    assert fleet_capacity([len(a) for a in rm.approach], conflicts, cross) >= 24
    goals = np.array([g.position for g in sc.goals])
    assert _pair_min(goals) >= _clear_goal_spacing()
    packed = np.array([g.position for g in generate_scenario(
        "dense", drones=16, goals=6, zones=20, seed=5).goals])
    assert _pair_min(packed) < _clear_goal_spacing()


def _odd_cycle_instances() -> list[tuple[list[np.ndarray], list[list[tuple[int, int]]], float]]:
    """Forty small programs whose first goal's five approaches clash around a cycle (the
    relaxation can put half a drone on every slot)."""
    cycle = [(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)]
    out = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        n_drones = int(rng.integers(2, 4))
        cost = [rng.uniform(10, 100, (n_drones, 5)), rng.uniform(10, 100, (n_drones, 2))]
        out.append((cost, [cycle, []], float(rng.uniform(0, 60))))
    return out


def test_odd_cycles_of_clashes_are_solved_exactly(monkeypatch) -> None:
    # Five approaches clashing around a cycle: the relaxation can put half a drone on every
    # slot, so some instances need branch and bound; every answer equals brute force.
    import swarmsync.assignment as asg

    calls = {"relaxed": 0, "integer": 0}
    real, relax = asg._branch_and_bound, asg.LinearRelaxation

    def counted(program, lb, ub, **kwargs):
        calls["integer"] += 1
        return real(program, lb, ub, **kwargs)

    def relaxation(*args, **kwargs):
        calls["relaxed"] += 1
        return relax(*args, **kwargs)

    monkeypatch.setattr(asg, "_branch_and_bound", counted)
    monkeypatch.setattr(asg, "LinearRelaxation", relaxation)
    for cost, conflicts, force in _odd_cycle_instances():
        res = assign(cost, conflicts, force)
        assert res.objective == pytest.approx(_brute_force(cost, conflicts, force), abs=1e-6)
    assert calls["relaxed"] == 40
    assert calls["integer"] > 0  # some relaxations were fractional


def _record_relaxations(monkeypatch) -> list[str]:
    """Patch the assignment to log its relaxations' solves (``integral`` or ``fractional``),
    the capacity rows added (``rows``) and its branch and bound (``branch``)."""
    import swarmsync.assignment as asg

    log: list[str] = []
    relax, real = asg.LinearRelaxation, asg._branch_and_bound

    class Logged(relax):
        def solve(self, deadline=float("inf")):
            res = super().solve(deadline)
            log.append("fractional" if np.abs(res.x - np.round(res.x)).max() > 1e-6
                       else "integral")
            return res

        def add_rows(self, rows, lower, upper):
            log.append("rows")
            super().add_rows(rows, lower, upper)

    def branch(program, lb, ub, **kwargs):
        log.append("branch")
        return real(program, lb, ub, **kwargs)

    monkeypatch.setattr(asg, "LinearRelaxation", Logged)
    monkeypatch.setattr(asg, "_branch_and_bound", branch)
    return log


def test_a_goal_holding_fewer_drones_than_its_relaxation_gets_a_capacity_row(
        monkeypatch) -> None:
    """A cheap goal whose five approaches clash around a cycle holds two drones; the
    relaxation puts half a drone on each (2.5).  The row ``sum u <= 2`` makes it integral,
    with no branch and bound, at brute force's optimum."""
    log = _record_relaxations(monkeypatch)
    cycle = [(a, (a + 1) % 5) for a in range(5)]
    for seed in range(10):
        rng = np.random.default_rng(seed)
        cost = [rng.uniform(10, 20, (4, 5)), rng.uniform(80, 100, (4, 3))]
        force = float(rng.uniform(0, 5))
        log.clear()
        res = assign(cost, [cycle, []], force)
        assert log == ["fractional", "rows", "integral"]
        assert res.objective == pytest.approx(_brute_force(cost, [cycle, []], force), abs=1e-6)
        assert np.sum(res.goal == 0) == 2


def test_goals_joined_by_clashes_get_a_capacity_row_of_their_own(monkeypatch) -> None:
    """Two goals whose slots clash around a cycle through both (three slots of the first, two
    of the second) hold two drones together, though one by one they would hold three; the
    relaxation puts 2.5 there.  The row over both goals' slots settles it."""
    log = _record_relaxations(monkeypatch)
    inside = [[(0, 1), (0, 2)], [(0, 1)], []]
    cross = [(0, 1, 1, 0), (0, 2, 1, 1)]
    for seed in range(10):
        rng = np.random.default_rng(seed)
        cost = [rng.uniform(10, 20, (4, 3)), rng.uniform(10, 20, (4, 2)),
                rng.uniform(80, 100, (4, 3))]
        force = float(rng.uniform(0, 5))
        log.clear()
        res = assign(cost, inside, force, cross=cross)
        assert log == ["fractional", "rows", "integral"]
        assert res.objective == pytest.approx(_brute_force(cost, inside, force, cross),
                                              abs=1e-6)
        assert np.sum(res.goal < 2) == 2


@pytest.mark.parametrize("seed", range(12))
def test_capacity_rows_keep_the_optimum_of_random_cycles(seed: int) -> None:
    """A cycle of five clashing slots at a goal (it holds two drones), its neighbour's
    slots clashing with some of them, four drones and random costs: whether or not the
    capacity rows come in (on half of these), the assignment equals brute force."""
    rng = np.random.default_rng(900 + seed)
    ring = 5
    cycle = [(a, (a + 1) % ring) for a in range(ring)]
    cost = [rng.uniform(10, 30, (4, ring)), rng.uniform(20, 80, (4, 3))]
    cross = [(0, a, 1, b) for a in range(ring) for b in range(3) if rng.uniform() < 0.15]
    force = float(rng.uniform(0, 20))
    expected = _brute_force(cost, [cycle, []], force, cross)
    res = assign(cost, [cycle, []], force, cross=cross)
    assert res.objective == pytest.approx(expected, abs=1e-6)
    assert assignment_objective(cost, res.goal, res.slot, force) == pytest.approx(expected,
                                                                                 abs=1e-6)


def test_cliques_of_clashes_are_maximal_and_cover_every_clash() -> None:
    from swarmsync.assignment import _cliques

    rng = np.random.default_rng(11)
    for _ in range(30):
        n = int(rng.integers(1, 9))
        pairs = [(a, b) for a in range(n) for b in range(a + 1, n) if rng.uniform() < 0.4]
        edges = set(pairs)

        def adjacent(a: int, b: int, edges: set = edges) -> bool:
            return (min(a, b), max(a, b)) in edges

        found = _cliques(list(range(n)), pairs)
        # brute force: every subset that is complete and that no other slot extends
        expected = []
        for size in range(1, n + 1):
            for sub in itertools.combinations(range(n), size):
                complete = all(adjacent(a, b) for a, b in itertools.combinations(sub, 2))
                extendable = any(all(adjacent(v, a) for a in sub) for v in range(n)
                                 if v not in sub)
                if complete and not extendable:
                    expected.append(sub)
        assert found == sorted(expected)


def test_ties_go_to_the_least_squared_distances_and_leave_the_objective() -> None:
    # two drones 10 m apart, two approaches 10 m apart 100 m ahead, every path the same cost:
    # the uncrossed order wins, and the objective is the path costs alone
    starts = np.array([[0.0, 0.0], [0.0, 10.0]])
    approaches = np.array([[100.0, 10.0], [100.0, 0.0]])
    cost = [np.full((2, 2), 50.0)]
    ties = [np.sum((starts[:, None] - approaches[None]) ** 2, axis=2)]
    res = assign(cost, [[]], 0.0, ties)
    assert res.slot.tolist() == [1, 0]
    assert res.objective == pytest.approx(assign(cost, [[]], 0.0).objective, abs=1e-9)
    # where costs differ, the ties never overrule them
    cost = [np.array([[50.0, 50.001], [50.0, 50.0]])]
    assert assign(cost, [[]], 0.0, ties).slot.tolist() == [0, 1]


@pytest.mark.parametrize("seed", range(15))
def test_milp_with_clashing_legs_of_two_goals_equals_brute_force(seed: int) -> None:
    """Pairs of slots of two goals that may not both be used (approach legs side by side)
    are met exactly."""
    rng = np.random.default_rng(500 + seed)
    n_drones = int(rng.integers(2, 5))
    cost = [rng.uniform(10, 100, (n_drones, int(rng.integers(1, 4)))) for _ in range(2)]
    cross = [(0, a, 1, b) for a in range(cost[0].shape[1]) for b in range(cost[1].shape[1])
             if rng.uniform() < 0.5]
    force = float(rng.uniform(0, 40))
    expected = _brute_force(cost, [[], []], force, cross)
    if np.isinf(expected):
        with pytest.raises(InfeasiblePlanError):
            assign(cost, [[], []], force, cross=cross)
        return
    res = assign(cost, [[], []], force, cross=cross)
    assert res.objective == pytest.approx(expected, abs=1e-6)
    used = set(zip(res.goal.tolist(), res.slot.tolist(), strict=True))
    assert not any((g, a) in used and (h, b) in used for g, a, h, b in cross)


def test_segment_distance_matches_dense_sampling() -> None:
    """The exact distance between segments equals the least distance between densely
    sampled points of one and the other segment (within the sampling step), and is zero
    where they cross."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    for _ in range(40):
        a0, a1, b0, b1 = rng.uniform(-10, 10, size=(4, 2))
        exact = float(segment_distance(a0, a1, b0, b1))
        pts = a0 + t * (a1 - a0)
        sampled = float(point_segment_distance(pts, b0, b1).min())
        assert exact <= sampled + 1e-9
        assert sampled - exact < 0.02
    assert segment_distance(np.array([0.0, -1.0]), np.array([0.0, 1.0]),
                            np.array([-1.0, 0.0]), np.array([1.0, 0.0])) == 0.0


def test_approach_legs_of_goals_facing_each_other_clash() -> None:
    """Two goals 40 m apart: approach legs that run toward the other goal come within a
    drone separation of that goal's legs and clash; two legs on the far sides never do, and
    the assignment never uses two clashing legs at once."""
    sc = open_field([(20, 150), (20, 250), (20, 200), (20, 100)], [(200, 200), (240, 200)],
                    bounds=(0, 0, 400, 400))
    rm = build_roadmap(sc)
    sep = 2.0 * float(sc.drone_radii.max()) + 1.0
    cross = leg_conflicts(sc, rm, sep, 30.0)
    assert cross
    gp = sc.goal_positions
    for g, a, h, b in cross:
        assert g != h
        u = rm.nodes[rm.approach[g][a]] - gp[g]
        v = rm.nodes[rm.approach[h][b]] - gp[h]
        toward = (gp[h] - gp[g]) @ u > 0 or (gp[g] - gp[h]) @ v > 0
        assert toward  # one of them faces the other goal
    west = {a for a, node in enumerate(rm.approach[0]) if (rm.nodes[node] - gp[0])[0] < -20}
    east = {b for b, node in enumerate(rm.approach[1]) if (rm.nodes[node] - gp[1])[0] > 20}
    assert west and east
    assert not any(a in west and b in east for g, a, h, b in cross if (g, h) == (0, 1))
    table = search_paths(rm)
    asg = assign_goals(sc, rm, table)
    used = set(zip(asg.goal.tolist(), asg.slot.tolist(), strict=True))
    assert not any((g, a) in used and (h, b) in used for g, a, h, b in cross)


def _with_settled_drones(cost: list[np.ndarray], conflicts: list[list[tuple[int, int]]],
                         extra: np.ndarray) -> tuple[list[np.ndarray], list[list[tuple[int, int]]]]:
    """The instance with the drones of ``extra`` (their costs to the three approaches of a
    goal of their own, which only they reach) added: a part whose relaxation is integral."""
    n, more = cost[0].shape[0], extra.shape[0]
    grown = [np.vstack([c, np.full((more, c.shape[1]), np.inf)]) for c in cost]
    grown.append(np.vstack([np.full((n, extra.shape[1]), np.inf), extra]))
    return grown, [*conflicts, []]


def test_a_fractional_relaxation_is_settled_by_the_small_program(monkeypatch) -> None:
    """Where the relaxation is fractional, branch and bound over the drones with fractional
    choices (the others keep theirs) is accepted only when its objective is within the
    optimality gap of the relaxation's bound; every answer stays within that gap (a share
    of the least path cost) of brute force, and some instances need no branch and bound
    over the whole program.  The odd cycles' instances get three drones more, which settle
    at a goal of their own: the small program frees at most half the fleet, or it would
    be hardly smaller than the whole one, and does not run.  Where its optimum is not
    within the gap, the branch and bound over everything starts from it.  The parts do not
    interact, so the optimum is the sum of theirs."""
    import swarmsync.assignment as asg

    settled = {"small": 0, "whole": 0, "started": 0}
    real = asg._branch_and_bound

    def counted(program, lb, ub, **kwargs):
        whole = np.all(lb == 0) and np.all(ub == 1)
        settled["whole" if whole else "small"] += 1
        if whole:
            settled["started"] += kwargs.get("start") is not None
        return real(program, lb, ub, **kwargs)

    monkeypatch.setattr(asg, "_branch_and_bound", counted)
    rng = np.random.default_rng(11)
    for cost, conflicts, force in _odd_cycle_instances():
        extra = rng.uniform(10, 100, (3, 3))
        best = _brute_force(cost, conflicts, force) + _brute_force([extra], [[]], force)
        cost, conflicts = _with_settled_drones(cost, conflicts, extra)
        res = assign(cost, conflicts, force)
        least = sum(min(c[d].min() for c in cost) for d in range(cost[0].shape[0]))
        assert res.objective <= best + asg._MIP_GAP * least + 1e-9
        assert assignment_objective(cost, res.goal, res.slot, force) == pytest.approx(
            res.objective, abs=1e-6)
    assert settled["small"] > 0
    assert settled["started"] > 0  # from the small program's optimum, where it was no proof


def test_a_relaxation_fractional_for_most_drones_goes_to_the_whole_program(
        monkeypatch) -> None:
    """The odd cycles' instances alone leave most of their two or three drones fractional:
    no small program runs on more than half the fleet, and the branch and bound over
    everything runs with HiGHS's own settings (probing, the feasibility jump); the answers
    equal brute force."""
    import swarmsync.assignment as asg

    calls: list[tuple[str, bool]] = []
    real = asg._branch_and_bound

    def counted(program, lb, ub, **kwargs):
        whole = bool(np.all(lb == 0) and np.all(ub == 1))
        calls.append(("whole" if whole else "small", kwargs.get("thorough", False)))
        return real(program, lb, ub, **kwargs)

    monkeypatch.setattr(asg, "_branch_and_bound", counted)
    for cost, conflicts, force in _odd_cycle_instances():
        res = assign(cost, conflicts, force)
        assert res.objective == pytest.approx(_brute_force(cost, conflicts, force), abs=1e-6)
    assert calls and all(kind == "whole" and thorough for kind, thorough in calls)


def test_with_fewer_drones_than_goals_the_path_cost_is_exactly_the_least() -> None:
    """Two or three drones, four goals: covering a goal is worth 1000 force N, so the
    objective is large and negative, and a gap relative to it would let longer paths pass
    (10.8 m on one of these instances).  The gap is relative to the fleet's least path cost:
    every answer equals brute force."""
    rng = np.random.default_rng(700)
    solved = 0
    for _ in range(30):
        n_drones = int(rng.integers(2, 4))
        cost = [rng.uniform(10, 100, (n_drones, int(rng.integers(1, 4)))) for _ in range(4)]
        conflicts = [[(0, 1)] if c.shape[1] > 1 and rng.uniform() < 0.5 else [] for c in cost]
        cross = [(g, a, h, b) for g in range(4) for h in range(g + 1, 4)
                 for a in range(cost[g].shape[1]) for b in range(cost[h].shape[1])
                 if rng.uniform() < 0.2]
        force = float(rng.uniform(0, 40))
        expected = _brute_force(cost, conflicts, force, cross)
        if np.isinf(expected):
            continue
        assert assign(cost, conflicts, force, cross=cross).objective == pytest.approx(
            expected, abs=1e-6)
        solved += 1
    assert solved >= 20


def test_the_assignment_stops_at_its_time_limit_and_is_the_same_within_it() -> None:
    """HiGHS stops at ``time_limit`` (an error naming it, ``constraint="time_budget"``), and a
    limit it does not reach leaves the assignment as it is without one."""
    rng = np.random.default_rng(0)
    cost = [rng.uniform(100.0, 1000.0, (200, 8)) for _ in range(40)]  # 0.2 s of dual simplex
    conflicts: list[list[tuple[int, int]]] = [[] for _ in range(40)]
    free = assign(cost, conflicts, 30.0)
    with pytest.raises(InfeasiblePlanError, match=r"within the time limit of 0\.001 s") as info:
        assign(cost, conflicts, 30.0, time_limit=1e-3)
    assert info.value.constraint == "time_budget" and info.value.stage == "assignment"
    timed = assign(cost, conflicts, 30.0, time_limit=600.0)
    np.testing.assert_array_equal(timed.goal, free.goal)
    np.testing.assert_array_equal(timed.slot, free.slot)
    assert timed.objective == free.objective


def test_large_relaxations_are_priced_by_devex_weights(monkeypatch) -> None:
    """The assignment's relaxation has HiGHS's default pricing below
    ``_DEVEX_COLUMNS`` columns (the vertex small plans were measured on) and Devex from
    there (fewer simplex iterations on large ones)."""
    import swarmsync.assignment as asg

    weights = "simplex_dual_edge_weight_strategy"
    rows = sp.csc_matrix(np.ones((1, 10)))
    program = asg._Program(np.arange(10.0), rows, np.ones(1), np.ones(1), 1e-4)
    assert asg._relaxation(program)._h.getOptionValue(weights)[1] != 1
    monkeypatch.setattr(asg, "_DEVEX_COLUMNS", 10)
    relaxation = asg._relaxation(program)
    assert relaxation._h.getOptionValue(weights)[1] == 1
    solved = relaxation.solve()
    assert solved.status == "optimal" and solved.objective == pytest.approx(0.0)
