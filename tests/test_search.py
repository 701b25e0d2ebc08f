"""Search: A* equals Dijkstra; path tables agree with the roadmap; string pulling stays clear."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarmsync.roadmap import build_roadmap
from swarmsync.search import (
    SearchOptions,
    astar,
    edge_costs,
    extract_path,
    search_paths,
    shorten_path,
    spread_paths,
)


def _random_graph(seed: int, n: int = 60) -> tuple[np.ndarray, csr_matrix]:
    rng = np.random.default_rng(seed)
    nodes = rng.uniform(0, 100, (n, 2))
    rows, cols, vals = [], [], []
    for i in range(n):
        for j in rng.choice(n, size=4, replace=False):
            if i != j:
                length = float(np.linalg.norm(nodes[i] - nodes[j]))
                cost = length * rng.uniform(1.0, 2.0)  # never below length: h admissible
                rows += [i, j]
                cols += [j, i]
                vals += [cost, cost]
    adj = csr_matrix((vals, (rows, cols)), shape=(n, n))
    adj.sum_duplicates()
    # keep one cost per undirected edge (duplicates were summed: still symmetric and >= length)
    return nodes, adj


@pytest.mark.parametrize("seed", range(20))
def test_astar_cost_equals_dijkstra(seed: int) -> None:
    nodes, adj = _random_graph(seed)
    dist = dijkstra(adj, directed=False, indices=0)
    for target in (5, 17, 33, 59):
        path, cost = astar(nodes, adj, 0, target)
        if np.isinf(dist[target]):
            assert path == [] and np.isinf(cost)
            continue
        assert cost == pytest.approx(dist[target], rel=1e-12)
        assert path[0] == 0 and path[-1] == target
        walked = sum(adj[a, b] for a, b in itertools.pairwise(path))
        assert walked == pytest.approx(cost, rel=1e-12)


def test_path_table_costs_match_the_extracted_paths(paper) -> None:
    rm = build_roadmap(paper)
    table = search_paths(rm)
    cost = edge_costs(rm)
    lookup = {(int(a), int(b)): c for (a, b), c in zip(rm.edges, cost, strict=True)}
    for g in range(len(paper.goals)):
        for d in range(len(paper.drones)):
            a = int(np.argmin(table.cost[g][d]))
            nodes = extract_path(rm, table, d, g, a)
            walked = sum(lookup[(min(u, v), max(u, v))] for u, v in
                         itertools.pairwise(nodes))
            assert walked == pytest.approx(table.cost[g][d, a], rel=1e-9)


def test_every_roadmap_edge_clears_the_inflated_zones(paper) -> None:
    rm = build_roadmap(paper)
    clr = rm.zones.segment_clearance(rm.nodes[rm.edges[:, 0]], rm.nodes[rm.edges[:, 1]])
    assert np.all(clr >= 0)
    np.testing.assert_allclose(clr, rm.clearance, atol=1e-9)


def test_shortened_paths_are_clear_and_no_longer(paper) -> None:
    rm = build_roadmap(paper)
    table = search_paths(rm)
    for d in range(len(paper.drones)):
        nodes = extract_path(rm, table, d, 0, int(np.argmin(table.cost[0][d])))
        pts = rm.nodes[nodes]
        short = shorten_path(rm, pts, keep_last=1)
        assert np.all(rm.zones.segment_clearance(short[:-1], short[1:]) >= 0)
        assert np.linalg.norm(np.diff(short, axis=0), axis=1).sum() <= \
            np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() + 1e-9
        np.testing.assert_array_equal(short[-2:], pts[-2:])


# -- spreading crowded paths ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def crowded() -> tuple:
    """64 drones from one edge of the field to 16 goals: 16 of them share the busiest
    roadmap edges of their shortest paths."""
    import swarmsync as ss
    from swarmsync.assignment import assign_goals
    from swarmsync.generate import generate_scenario

    sc = generate_scenario("open", drones=64, goals=16, zones=50, seed=0)
    opt = ss.PlannerOptions()
    rm = build_roadmap(sc, opt.roadmap)
    table = search_paths(rm, opt.search)
    asg = assign_goals(sc, rm, table, opt.assignment)
    return rm, table, asg


def _busiest(rm, paths) -> int:
    use: dict[frozenset, int] = {}
    for p in paths:
        for u, v in zip(p[1:-2].tolist(), p[2:-1].tolist(), strict=True):
            use[frozenset((u, v))] = use.get(frozenset((u, v)), 0) + 1
    return max(use.values())


def _length(rm, p) -> float:
    return float(np.linalg.norm(np.diff(rm.nodes[p], axis=0), axis=1).sum())


def test_spread_paths_take_drones_off_crowded_edges_within_the_longest_path(crowded) -> None:
    from swarmsync.search import SearchOptions, spread_paths

    rm, table, asg = crowded
    shortest = [extract_path(rm, table, d, int(asg.goal[d]), int(asg.slot[d]))
                for d in range(len(asg.goal))]
    paths, moved = spread_paths(rm, table, asg.goal, asg.slot, SearchOptions(crowd_limit=8))
    assert moved > 0
    assert _busiest(rm, paths) < _busiest(rm, shortest)
    edges = {frozenset(e) for e in rm.edges.tolist()}
    longest = max(_length(rm, p) for p in shortest)
    for d, (p, q) in enumerate(zip(paths, shortest, strict=True)):
        # the same start, approach node and goal: the assignment stands
        assert p[0] == q[0] and p[-2:].tolist() == q[-2:].tolist()
        assert p[-2] == rm.approach[int(asg.goal[d])][int(asg.slot[d])]
        assert all(frozenset(h) in edges for h in zip(p[:-1].tolist(), p[1:].tolist(), strict=True))
        if not np.array_equal(p, q):  # re-routed: the common arrival time does not grow
            assert _length(rm, p) <= 0.99 * longest + 1e-9
    again, moved_again = spread_paths(rm, table, asg.goal, asg.slot, SearchOptions(crowd_limit=8))
    assert moved_again == moved
    assert all(np.array_equal(a, b) for a, b in zip(again, paths, strict=True))


def test_paths_under_the_crowd_limit_or_with_no_rounds_stay_the_shortest(crowded) -> None:
    from swarmsync.search import SearchOptions, spread_paths

    rm, table, asg = crowded
    shortest = [extract_path(rm, table, d, int(asg.goal[d]), int(asg.slot[d]))
                for d in range(len(asg.goal))]
    for opt in (SearchOptions(crowd_limit=_busiest(rm, shortest)),
                SearchOptions(crowd_limit=1, spread_rounds=0)):
        paths, moved = spread_paths(rm, table, asg.goal, asg.slot, opt)
        assert moved == 0
        assert all(np.array_equal(a, b) for a, b in zip(paths, shortest, strict=True))


def test_paths_of_a_mixed_fleet_take_only_the_edges_that_carry_each_drone() -> None:
    """A narrow passage (``Roadmap.fits``) carries the small drone behind a wall; every path,
    shortest or spread, of every drone uses only edges that carry it, and the path table's
    costs are those of the paths it gives (edge costs, then the approach leg's length)."""
    from pathlib import Path

    import swarmsync as ss

    sc = ss.load_scenario(Path(__file__).parent / "data" / "feasible" / "mixed_radii_gap.json")
    rm = build_roadmap(sc)
    table = search_paths(rm)
    assert rm.fits is not None
    fits = {(int(u), int(v)): float(f) for (u, v), f in zip(rm.edges, rm.fits, strict=True)}
    cost = dict(zip(map(tuple, rm.edges.tolist()), edge_costs(rm).tolist(), strict=True))
    goal = np.zeros(len(sc.drones), np.int64)
    for d, drone in enumerate(sc.drones):
        for g in range(len(sc.goals)):
            for a in range(len(rm.approach[g])):
                path = extract_path(rm, table, d, g, a)
                hops = [(min(h), max(h)) for h in itertools.pairwise(path.tolist())]
                assert all(fits[h] >= drone.radius for h in hops)
                leg = float(np.linalg.norm(rm.nodes[path[-1]] - rm.nodes[path[-2]]))
                assert table.cost[g][d, a] == pytest.approx(sum(cost[h] for h in hops[:-1])
                                                            + leg)  # the goal leg: its length
        goal[d] = int(np.argmin([table.cost[g][d].min() for g in range(len(sc.goals))]))
    assert np.all(np.isfinite([table.cost[g][d].min() for g in range(2) for d in range(2)]))
    slot = np.array([int(np.argmin(table.cost[goal[d]][d])) for d in range(len(sc.drones))])
    spread, _ = spread_paths(rm, table, goal, slot, SearchOptions(crowd_limit=1))
    for d, path in enumerate(spread):
        hops = [(min(h), max(h)) for h in itertools.pairwise(path.tolist())]
        assert all(fits[h] >= sc.drones[d].radius for h in hops)
