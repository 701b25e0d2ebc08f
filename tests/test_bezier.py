"""Bezier identities: derivatives, degree elevation, exact jerk Gram matrix."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmsync.bezier import (
    BezierTrajectory,
    acceleration_cost_matrix,
    bernstein,
    bernstein_gram,
    derivative_matrix,
    elevation_matrix,
    evaluate_many,
    jerk_cost_matrix,
    split_matrices,
)

coords = st.floats(-100, 100, allow_nan=False)


def _curve(cps: np.ndarray, h: float = 2.0) -> BezierTrajectory:
    return BezierTrajectory(breaks=np.array([1.0, 1.0 + h]), control_points=cps[None])


@given(st.lists(st.tuples(coords, coords), min_size=4, max_size=9))
@settings(max_examples=50, deadline=None)
def test_derivative_control_points_match_finite_differences(pts: list[tuple[float, float]]) -> None:
    tr = _curve(np.array(pts, dtype=float), h=2.0)
    t = np.linspace(1.05, 2.95, 17)
    eps = 1e-5
    fd = (tr.evaluate(t + eps) - tr.evaluate(t - eps)) / (2 * eps)
    np.testing.assert_allclose(tr.evaluate(t, 1), fd, atol=1e-4 * (1 + np.abs(fd).max()))


@given(st.lists(st.tuples(coords, coords), min_size=2, max_size=8), st.integers(0, 4))
@settings(max_examples=50, deadline=None)
def test_degree_elevation_keeps_the_curve(pts: list[tuple[float, float]], extra: int) -> None:
    cps = np.array(pts, dtype=float)
    n = len(cps) - 1
    up = elevation_matrix(n, n + extra) @ cps
    tau = np.linspace(0, 1, 23)
    np.testing.assert_allclose(bernstein(n, tau) @ cps, bernstein(n + extra, tau) @ up,
                               atol=1e-9 * (1 + np.abs(cps).max()))


@given(st.lists(st.tuples(coords, coords), min_size=4, max_size=9), st.integers(1, 5))
@settings(max_examples=50, deadline=None)
def test_split_pieces_are_the_same_curve_and_stay_in_its_hull(
        pts: list[tuple[float, float]], parts: int) -> None:
    cps = np.array(pts, dtype=float)
    n = len(cps) - 1
    cut = split_matrices(n, parts)
    tau = np.linspace(0.0, 1.0, 11)
    for j in range(parts):
        whole = bernstein(n, (j + tau) / parts) @ cps
        assert np.allclose(bernstein(n, tau) @ (cut[j] @ cps), whole, atol=1e-9)
    # convex combinations of the piece's control points: the parts stay in any convex
    # corridor that holds it
    assert cut.min() >= 0.0
    assert np.allclose(cut.sum(axis=2), 1.0)


def test_bernstein_is_a_partition_of_unity() -> None:
    tau = np.linspace(0, 1, 11)
    for n in range(1, 10):
        np.testing.assert_allclose(bernstein(n, tau).sum(axis=1), 1.0)


def test_gram_matrix_integrates_products_exactly() -> None:
    n = 6
    x, w = np.polynomial.legendre.leggauss(20)
    tau, w = (x + 1) / 2, w / 2
    b = bernstein(n, tau)
    np.testing.assert_allclose(bernstein_gram(n), (b * w[:, None]).T @ b, atol=1e-14)


def test_third_derivative_matrix_includes_the_falling_factorial() -> None:
    # d^3/dtau^3 of tau^7 (Bezier cps 0,...,0,1) is 210 tau^4
    d3 = derivative_matrix(7, 3)
    cps = np.zeros(8)
    cps[-1] = 1.0
    tau = np.array([0.3])
    assert bernstein(4, tau) @ (d3 @ cps) == pytest.approx(210 * 0.3**4)


def test_jerk_cost_of_the_minimum_jerk_line_is_720_L2_over_T5() -> None:
    # rest-to-rest quintic from 0 to L in T: control points 0,0,0,L,L,L; cost = 720 L^2 / T^5
    length, duration = 7.0, 3.0
    cps = np.array([0, 0, 0, length, length, length], dtype=float)
    cost = cps @ jerk_cost_matrix(5) @ cps / duration**5
    assert cost == pytest.approx(720 * length**2 / duration**5, rel=1e-12)


def test_acceleration_cost_of_the_minimum_jerk_line_is_120_L2_over_7_T3() -> None:
    # the same quintic: a = L / T^2 (60 s - 180 s^2 + 120 s^3), whose square integrates to
    # 120 / 7 L^2 / T^3
    length, duration = 7.0, 3.0
    cps = np.array([0, 0, 0, length, length, length], dtype=float)
    cost = cps @ acceleration_cost_matrix(5) @ cps / duration**3
    assert cost == pytest.approx(120 / 7 * length**2 / duration**3, rel=1e-12)


def test_fleet_evaluation_matches_one_curve_at_a_time() -> None:
    """``evaluate_many`` on curves that share a grid and curves that do not (other breaks,
    other degree) gives each curve's own values and derivatives, outside the span too."""
    rng = np.random.default_rng(3)
    shared = np.array([0.0, 1.5, 4.0, 4.5, 7.0])
    curves = [BezierTrajectory(shared, rng.normal(size=(4, 6, 2))) for _ in range(5)]
    curves.append(BezierTrajectory(np.array([0.0, 3.0, 7.0]), rng.normal(size=(2, 6, 2))))
    curves.append(BezierTrajectory(shared, rng.normal(size=(4, 4, 2))))
    t = np.concatenate([np.linspace(-1.0, 8.0, 301), shared, [2.0, 0.3]])
    for order in range(3):
        fleet = evaluate_many(curves, t, order)
        for c, values in zip(curves, fleet, strict=True):
            assert values == pytest.approx(c.evaluate(t, order), abs=1e-12)
