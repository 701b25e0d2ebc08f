"""Search: A* equals Dijkstra; path tables agree with the roadmap; string pulling stays clear."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarmsync.roadmap import build_roadmap
from swarmsync.search import astar, edge_costs, extract_path, search_paths, shorten_path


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
