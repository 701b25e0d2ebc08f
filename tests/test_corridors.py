"""Safe corridors are free, contain their segments, and consecutive ones overlap."""

from __future__ import annotations

import numpy as np
import pytest

from swarmsync.generate import generate_scenario
from swarmsync.safe_corridors import build_corridors, rectangle_clearance


@pytest.mark.parametrize("family,seed", [("open", 1), ("dense", 2), ("swap", 3), ("ring", 4)])
def test_every_corridor_rectangle_is_free(family: str, seed: int) -> None:
    import swarmsync as ss

    sc = generate_scenario(family, drones=8, goals=3, zones=30, seed=seed)
    res = ss.plan_detailed(sc)
    margin = 0.25
    for i, cor in enumerate(res.corridors):
        clr = rectangle_clearance(cor.corners, sc.zone_centers,
                                  sc.zone_radii + sc.drones[i].radius + margin)
        assert np.all(clr >= -1e-9)
        path = res.paths[i]
        for k in range(len(cor)):
            assert cor.contains(k, path[k : k + 2], tol=1e-6).all()  # its own segment
            if k + 1 < len(cor):
                assert cor.contains(k + 1, path[k + 1 : k + 2], tol=1e-6).all()  # shared waypoint


def test_a_corridor_stops_at_the_zone_beside_it() -> None:
    # a horizontal segment with a zone of radius 10 centred 30 m above its middle
    path = [np.array([[0.0, 0.0], [100.0, 0.0]])]
    cor = build_corridors(path, np.array([3.0]), np.array([[50.0, 30.0]]), np.array([10.0]),
                          (-500, -500, 500, 500), 0.0)[0]
    top = cor.corners[0, 2:, 1].max()
    assert top == pytest.approx(30.0 - 13.0)  # zone radius + drone radius
    bottom = cor.corners[0, :2, 1].min()
    assert bottom == pytest.approx(-40.0)  # nothing below: grows to max_half_width


def test_a_segment_closer_than_the_margin_to_a_zone_keeps_out_of_it() -> None:
    """A first leg that starts 0.05 m from a zone inflated by the drone's radius (the
    margin is 0.25 m) and runs past it.  Its rectangle grows only as far as that room
    allows: it holds its segment and stays out of the zone (before, a zone overlapping the
    segment's margin blocked no side, and the rectangle grew through it)."""
    center, radius, r = np.array([200.0, 200.0]), 40.0, 3.0
    start = center + (radius + r + 0.05) * np.array([np.cos(0.6), np.sin(0.6)])
    path = [np.array([start, start + np.array([60.0, -90.0])])]
    cor = build_corridors(path, np.array([r]), center[None], np.array([radius]),
                          (0, 0, 500, 500), 0.25)[0]
    assert rectangle_clearance(cor.corners, center[None], np.array([radius + r]))[0] >= 0.0
    assert cor.contains(0, path[0], tol=1e-6).all()
