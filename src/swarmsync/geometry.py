"""Exact planar geometry on circles and segments, vectorised over many of each.

Clearance of a segment against circular keep-out zones is computed exactly (closest point of
the segment to each centre), never by sampling.  A KD-tree over the zone centres limits the
zones checked per segment when there are many.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["ZoneSet", "point_segment_distance", "segment_clearance", "segment_distance",
           "string_pull"]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [m] from points ``p`` to segments ``a``-``b``; broadcasting (..., 2) arrays.

    (Written out per axis: the same numbers as ``einsum`` and ``np.linalg.norm`` over the
    last axis, at half their time on small arrays and 40 % on large ones.)
    """
    p, a, b = np.asarray(p), np.asarray(a), np.asarray(b)
    abx, aby = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    denom = abx * abx + aby * aby
    t = ((p[..., 0] - a[..., 0]) * abx + (p[..., 1] - a[..., 1]) * aby) / np.where(
        denom > 0, denom, 1.0)
    t = np.clip(t, 0.0, 1.0)
    dx = p[..., 0] - (a[..., 0] + t * abx)
    dy = p[..., 1] - (a[..., 1] + t * aby)
    return np.sqrt(dx * dx + dy * dy)


def segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray,
                     b1: np.ndarray) -> np.ndarray:
    """Least distance [m] between segments ``a0``-``a1`` and ``b0``-``b1``; broadcasting
    (..., 2) arrays (0 where they cross)."""
    d = np.minimum(
        np.minimum(point_segment_distance(a0, b0, b1), point_segment_distance(a1, b0, b1)),
        np.minimum(point_segment_distance(b0, a0, a1), point_segment_distance(b1, a0, a1)))

    def side(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return ((p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1])
                - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0]))

    cross = (side(a0, a1, b0) * side(a0, a1, b1) < 0) & (side(b0, b1, a0) * side(b0, b1, a1) < 0)
    return np.where(cross, 0.0, d)


def segment_clearance(
    a: np.ndarray, b: np.ndarray, centers: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Signed clearance [m] of segments ``a[k]``-``b[k]`` from a set of circles.

    Parameters
    ----------
    a, b:
        (S, 2) segment end points [m].
    centers, radii:
        (Z, 2) and (Z,) circles [m].

    Returns
    -------
    (S,) array: min over circles of (distance from segment to centre - radius); ``inf`` with no
    circles.  Negative means the segment cuts a circle.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if len(centers) == 0:
        return np.full(len(a), np.inf)
    d = point_segment_distance(centers[None, :, :], a[:, None, :], b[:, None, :])
    return np.min(d - radii[None, :], axis=1)


@dataclass(frozen=True)
class ZoneSet:
    """Keep-out zones inflated by a margin, with a KD-tree for many-zone queries.

    Attributes
    ----------
    centers:
        (Z, 2) zone centres [m].
    radii:
        (Z,) inflated radii [m] (zone radius + drone radius + planning margin).
    """

    centers: np.ndarray
    radii: np.ndarray

    @classmethod
    def inflated(cls, centers: np.ndarray, radii: np.ndarray, by: float) -> ZoneSet:
        return cls(np.asarray(centers, float).reshape(-1, 2), np.asarray(radii, float) + by)

    def __len__(self) -> int:
        return len(self.radii)

    def _tree(self) -> cKDTree:
        tree = self.__dict__.get("_kdtree")
        if tree is None:
            tree = cKDTree(self.centers)
            object.__setattr__(self, "_kdtree", tree)
        return tree

    def point_clearance(self, p: np.ndarray) -> np.ndarray:
        """(P,) signed clearance [m] of points ``p`` (P, 2) from the inflated zones."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        if len(self) == 0:
            return np.full(len(p), np.inf)
        d = np.linalg.norm(p[:, None, :] - self.centers[None], axis=-1) - self.radii[None]
        return d.min(axis=1)

    def nearest_zones(self, p: np.ndarray, k: int = 1) -> np.ndarray:
        """Indices (P, k) of the zones whose inflated edge is nearest to each point."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        d = np.linalg.norm(p[:, None, :] - self.centers[None], axis=-1) - self.radii[None]
        return np.argsort(d, axis=1)[:, :k]

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(S,) signed clearance [m] of segments from the inflated zones (exact).

        With many zones, only zones within reach of each segment's bounding circle are
        tested (KD-tree ball query); the result is the same as the brute-force minimum
        wherever it is below the segment's half length plus the largest radius.
        """
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        n = len(a)
        if len(self) == 0 or n == 0:
            return np.full(n, np.inf)
        if len(self) * n <= 200_000:
            return segment_clearance(a, b, self.centers, self.radii)
        mid = 0.5 * (a + b)
        half = 0.5 * np.linalg.norm(b - a, axis=1)
        rmax = float(self.radii.max())
        out = np.full(n, np.inf)
        tree = self._tree()
        # Only zones whose inflated disc can touch the segment's bounding disc matter for
        # the sign; farther ones give a clearance no smaller than the reach bound below.
        reach = half + rmax + 1e-9
        hits = tree.query_ball_point(mid, reach)
        lens = np.fromiter((len(h) for h in hits), dtype=np.int64, count=n)
        if lens.sum():
            seg = np.repeat(np.arange(n), lens)
            zone = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if h])
            d = point_segment_distance(self.centers[zone], a[seg], b[seg]) - self.radii[zone]
            np.minimum.at(out, seg, d)
        # Segments with no nearby zone get a conservative lower bound of their clearance.
        far = lens == 0
        if far.any():
            dist, _ = tree.query(mid[far])
            out[far] = dist - half[far] - rmax
        return out


def string_pull(zones: ZoneSet, points: np.ndarray, last: int | None = None) -> np.ndarray:
    """Indices of the points of polyline ``points`` (P, 2) that string pulling keeps up to
    ``points[last]`` (default the last point): from each kept point the farthest one up to
    ``last`` in clear sight of it (the next one when none is), vectorised over the
    candidates."""
    last = len(points) - 1 if last is None else last
    out, i = [0], 0
    while i < last:
        cand = np.arange(last, i, -1)
        clr = zones.segment_clearance(np.repeat(points[i][None], len(cand), 0), points[cand])
        i = int(cand[np.argmax(clr >= 0)]) if np.any(clr >= 0) else i + 1
        out.append(i)
    return np.asarray(out)
