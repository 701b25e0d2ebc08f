"""Piecewise Bezier curves in the Bernstein basis: evaluation, derivatives, exact Gram matrices.

A piece of degree ``n`` on ``[t0, t1]`` (duration ``h``) is ``p(t) = sum_i B_{i,n}(tau) c_i`` with
``tau = (t - t0) / h``.  Its derivative is a Bezier curve of degree ``n - 1`` with control points
``n / h * (c_{i+1} - c_i)``; by the convex-hull property, bounds on those control points bound the
derivative everywhere on the piece.  All matrices are cached per degree.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb

import numpy as np

__all__ = [
    "BezierTrajectory",
    "acceleration_cost_matrix",
    "bernstein",
    "bernstein_gram",
    "derivative_matrix",
    "elevation_matrix",
    "evaluate_many",
    "jerk_cost_matrix",
    "split_matrices",
]


def bernstein(n: int, tau: np.ndarray) -> np.ndarray:
    """Bernstein basis of degree ``n`` at ``tau`` in [0, 1]: (len(tau), n + 1) array."""
    tau = np.asarray(tau, dtype=float).ravel()
    rest = 1.0 - tau
    # column by column (n + 1 products of the whole vector), not ``tau ** i``: a power per
    # entry is ten times slower; the table is built transposed and returned as a view
    out = np.empty((n + 1, len(tau)))
    out[0] = 1.0
    for i in range(1, n + 1):
        np.multiply(out[i - 1], tau, out=out[i])
    falling = np.ones(len(tau))
    for i in range(n - 1, -1, -1):
        falling *= rest
        out[i] *= falling
    out *= _binomials(n)[:, None]
    return out.T


@lru_cache(maxsize=64)
def _binomials(n: int) -> np.ndarray:
    """(n + 1,) binomial coefficients ``C(n, i)`` (cached; do not modify)."""
    out = np.array([comb(n, k) for k in range(n + 1)], dtype=float)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=64)
def derivative_matrix(n: int, order: int = 1) -> np.ndarray:
    """Map control points of a degree-``n`` piece to those of its ``order``-th derivative.

    Returns an (n + 1 - order, n + 1) matrix ``D`` with ``d = D @ c / h**order`` for a piece of
    duration ``h``; it includes the factors ``n (n - 1) ...``.
    """
    mat = np.eye(n + 1)
    for k in range(order):
        m = n - k
        step = np.zeros((m, m + 1))
        step[np.arange(m), np.arange(m)] = -m
        step[np.arange(m), np.arange(1, m + 1)] = m
        mat = step @ mat
    mat.setflags(write=False)
    return mat


@lru_cache(maxsize=64)
def elevation_matrix(n: int, m: int) -> np.ndarray:
    """(m + 1, n + 1) matrix raising a degree-``n`` Bezier curve to degree ``m >= n`` exactly."""
    if m < n:
        raise ValueError("cannot elevate to a lower degree")
    mat = np.eye(n + 1)
    for k in range(n, m):
        step = np.zeros((k + 2, k + 1))
        for i in range(k + 2):
            if i <= k:
                step[i, i] += 1.0 - i / (k + 1)
            if i >= 1:
                step[i, i - 1] += i / (k + 1)
        mat = step @ mat
    mat.setflags(write=False)
    return mat


@lru_cache(maxsize=64)
def bernstein_gram(n: int) -> np.ndarray:
    """Exact Gram matrix ``G[i, j] = int_0^1 B_{i,n} B_{j,n} dtau`` of the degree-``n`` basis."""
    i = np.arange(n + 1)
    ci = np.array([comb(n, k) for k in i], dtype=float)
    c2 = np.array([[comb(2 * n, a + b) for b in i] for a in i], dtype=float)
    mat = np.outer(ci, ci) / ((2 * n + 1) * c2)
    mat.setflags(write=False)
    return mat


@lru_cache(maxsize=64)
def jerk_cost_matrix(n: int) -> np.ndarray:
    """(n + 1, n + 1) matrix ``H`` with ``int_0^h |p'''|^2 dt = c^T H c / h**5`` per axis."""
    return _squared_derivative_matrix(n, 3, "jerk")


@lru_cache(maxsize=64)
def acceleration_cost_matrix(n: int) -> np.ndarray:
    """(n + 1, n + 1) matrix ``A`` with ``int_0^h |p''|^2 dt = c^T A c / h**3`` per axis."""
    return _squared_derivative_matrix(n, 2, "acceleration")


def _squared_derivative_matrix(n: int, order: int, name: str) -> np.ndarray:
    """The Gram matrix of the ``order``-th derivative of degree-``n`` Bezier curves on
    ``[0, 1]`` (read-only)."""
    if n < order:
        raise ValueError(f"{name} needs degree >= {order}")
    d = derivative_matrix(n, order)
    mat = d.T @ bernstein_gram(n - order) @ d
    mat.setflags(write=False)
    return mat


@lru_cache(maxsize=64)
def split_matrices(n: int, parts: int) -> np.ndarray:
    """(parts, n + 1, n + 1) matrices ``S`` cutting a degree-``n`` piece into ``parts`` pieces
    of equal duration: ``S[j] @ c`` are the control points of part ``j`` (the same curve on
    ``[j / parts, (j + 1) / parts]``, exactly).

    Part ``j``'s control point ``i`` is the blossom of the curve at ``n - i`` copies of
    ``a = j / parts`` and ``i`` copies of ``b = (j + 1) / parts``; each is a convex
    combination of ``c``, so the parts stay inside any convex set that holds the piece's
    control points (cached; do not modify).
    """
    out = np.zeros((parts, n + 1, n + 1))
    for j in range(parts):
        a, b = j / parts, (j + 1) / parts
        for i in range(n + 1):
            # the blossom's weight on c_k: the coefficient of x^k in
            # (1 - a + a x)^(n - i) (1 - b + b x)^i, a product of Bernstein-like sums
            w = np.ones(1)
            for t, times in ((a, n - i), (b, i)):
                for _ in range(times):
                    w = np.convolve(w, [1.0 - t, t])
            out[j, i] = w
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class BezierTrajectory:
    """A piecewise Bezier curve in the plane.

    Attributes
    ----------
    breaks:
        (K + 1,) increasing piece boundaries [s], absolute time.
    control_points:
        (K, n + 1, 2) control points [m], world frame; degree ``n`` is the same for all pieces.
    """

    breaks: np.ndarray
    control_points: np.ndarray

    @property
    def degree(self) -> int:
        return int(self.control_points.shape[1] - 1)

    @property
    def n_pieces(self) -> int:
        return int(self.control_points.shape[0])

    @property
    def duration(self) -> float:
        return float(self.breaks[-1] - self.breaks[0])

    def derivative_control_points(self, order: int = 1) -> np.ndarray:
        """(K, n + 1 - order, 2) control points [m/s^order] of the ``order``-th derivative."""
        h = np.diff(self.breaks)[:, None, None]
        d = derivative_matrix(self.degree, order)
        return np.einsum("ij,kjd->kid", d, self.control_points) / h**order

    def piece_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the piece containing each time in ``t`` (clamped to the curve's span)."""
        k = np.searchsorted(self.breaks, np.asarray(t, dtype=float), side="right") - 1
        return np.clip(k, 0, self.n_pieces - 1)

    def evaluate(self, t: np.ndarray | float, order: int = 0) -> np.ndarray:
        """Position (``order=0``) or its ``order``-th derivative at times ``t``: (len(t), 2).

        Times outside the span are clamped: before the start the curve is at its start, after
        the end at its end (drones are at rest there).
        """
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.breaks[0], self.breaks[-1])
        k = self.piece_index(ts)
        h = np.diff(self.breaks)[k]
        tau = (ts - self.breaks[k]) / h
        cps = self.control_points if order == 0 else self.derivative_control_points(order)
        m = cps.shape[1] - 1
        basis = bernstein(m, tau)  # (T, m + 1)
        return np.einsum("tj,tjd->td", basis, cps[k])


def evaluate_many(curves: list[BezierTrajectory], t: np.ndarray,
                  order: int = 0) -> np.ndarray:
    """Every curve (or its ``order``-th derivative) at the same times ``t``: (N, len(t), 2).

    Curves with the same breaks and degree (a fleet on one time grid) share the basis
    evaluation: one Bernstein table and one small product per piece, instead of one full
    evaluation per curve.  Same values as :meth:`BezierTrajectory.evaluate`.
    """
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.empty((len(curves), len(ts), 2))
    groups: dict[tuple[int, bytes], list[int]] = {}
    for i, c in enumerate(curves):
        groups.setdefault((c.degree, np.asarray(c.breaks, dtype=float).tobytes()), []).append(i)
    for members in groups.values():
        first = curves[members[0]]
        tc = np.clip(ts, first.breaks[0], first.breaks[-1])
        k = first.piece_index(tc)
        h = np.diff(first.breaks)
        cps = np.stack([curves[i].control_points if order == 0
                        else curves[i].derivative_control_points(order) for i in members])
        basis = bernstein(cps.shape[2] - 1, (tc - first.breaks[k]) / h[k])  # (T, m + 1)
        # samples sorted by piece (times usually come sorted already): one (T_k, m + 1) x
        # (m + 1, 2 G) product per piece
        ordered = bool(np.all(k[1:] >= k[:-1]))
        order_t = None if ordered else np.argsort(k, kind="stable")
        k_sorted, b_sorted = (k, basis) if order_t is None else (k[order_t], basis[order_t])
        cut = np.searchsorted(k_sorted, np.arange(first.n_pieces + 1))
        flat = cps.transpose(1, 2, 0, 3).reshape(cps.shape[1], cps.shape[2], -1)  # (K, m+1, 2G)
        res = np.empty((len(ts), flat.shape[2]))
        for piece in np.flatnonzero(np.diff(cut)):
            a, b = cut[piece], cut[piece + 1]
            np.matmul(b_sorted[a:b], flat[piece], out=res[a:b])
        block = res.reshape(len(ts), len(members), 2)
        if order_t is not None:
            block = block[np.argsort(order_t)]  # back to the order of the times (whole rows)
        if len(members) == len(curves):
            out[:] = block.transpose(1, 0, 2)
        else:
            out[np.asarray(members)] = block.transpose(1, 0, 2)
    return out
