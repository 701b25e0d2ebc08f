"""Point-to-segment distances: the closed forms every clearance in the planner rests on."""

import numpy as np

from swarmsync.geometry import point_segment_distance, segment_clearance


def test_point_segment_distance_known_cases() -> None:
    a, b = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    points = np.array([[2.0, 3.0],    # above the middle: the perpendicular
                       [-3.0, 4.0],   # beyond a: the 3-4-5 triangle to a
                       [7.0, -4.0],   # beyond b: to b
                       [1.5, 0.0]])   # on the segment
    np.testing.assert_allclose(point_segment_distance(points, a, b), [3.0, 5.0, 5.0, 0.0],
                               atol=1e-15)


def test_point_segment_distance_of_a_point_segment_is_the_point_distance() -> None:
    a = np.array([1.0, 1.0])
    assert point_segment_distance(np.array([4.0, 5.0]), a, a) == 5.0


def test_point_segment_distance_broadcasts_and_takes_lists() -> None:
    rng = np.random.default_rng(3)
    p = rng.normal(size=(7, 1, 2))
    a, b = rng.normal(size=(1, 5, 2)), rng.normal(size=(1, 5, 2))
    d = point_segment_distance(p, a, b)
    assert d.shape == (7, 5)
    # each entry is the least distance to a dense sampling of its segment, from below
    s = np.linspace(0.0, 1.0, 20001)
    for i, j in [(0, 0), (3, 2), (6, 4)]:
        pts = a[0, j] + s[:, None] * (b[0, j] - a[0, j])
        sampled = np.hypot(*(pts - p[i, 0]).T).min()
        assert d[i, j] <= sampled + 1e-12
        assert sampled - d[i, j] < 1e-6 * max(1.0, float(np.hypot(*(b[0, j] - a[0, j]))))
    assert point_segment_distance([0.0, 2.0], [-1.0, 0.0], [1.0, 0.0]) == 2.0


def test_segment_clearance_is_distance_less_radius() -> None:
    centers, radii = np.array([[0.0, 5.0], [10.0, 0.0]]), np.array([2.0, 1.0])
    a, b = np.array([[-5.0, 0.0], [9.0, -3.0]]), np.array([[5.0, 0.0], [9.0, 3.0]])
    # segment 0: 5 m below the first circle's centre (clearance 3), 5 m from the second's
    # end; segment 1 passes 1 m from the second centre, on its rim
    np.testing.assert_allclose(segment_clearance(a, b, centers, radii), [3.0, 0.0], atol=1e-12)
