"""Stage 4: segment-aligned Safe Flight Corridors [paper: SFC, Fig. 6].

For every segment of a drone's path, a rectangle aligned with the segment (not the map axes)
is grown outwards from the segment itself, all four sides in turn by ``step`` metres per round,
each side as far as the zones inflated by the drone's radius allow, up to ``max_half_width``
sideways and ``max_extension`` past each end.  The limit of one side is exact: for a circle
at local coordinates ``(s_c, w_c)`` and a rectangle spanning ``[s0, s1]`` along the segment,
the circle blocks the ``+w`` side at ``w_c - sqrt(R^2 - ds^2)`` where ``ds`` is the distance
from ``s_c`` to ``[s0, s1]``.  The rectangle is intersected with the world bounds.  Each
corridor is a set of half-planes ``A p <= b``; since a segment lies inside its own rectangle,
consecutive rectangles share at least the waypoint between them.  All rectangles of all drones
grow together, vectorised over (segments x zones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmsync._checks import check, positive, real
from swarmsync.scenario import MAX_EXTENT

__all__ = ["MAX_GROWTH_ROUNDS", "CorridorOptions", "Corridors", "build_corridors",
           "rectangle_clearance"]

#: Most growth rounds of the corridors (``max(max_half_width, max_extension) / step``): each
#: round tests every segment against its nearby zones.
MAX_GROWTH_ROUNDS = 1000


@dataclass(frozen=True)
class CorridorOptions:
    """Settings of the corridors.

    Attributes
    ----------
    max_half_width:
        Largest growth [m] of a rectangle to either side of its segment, > 0 (at most the
        largest world, :data:`~swarmsync.scenario.MAX_EXTENT`).
    max_extension:
        Largest growth [m] of a rectangle past either end of its segment, >= 0 (as well).
    step:
        Growth [m] of every side per round; small steps share free space evenly.  The
        rectangles grow in at most :data:`MAX_GROWTH_ROUNDS` rounds: ``step`` is at least
        the larger of the two growths over that.
    """

    max_half_width: float = 40.0
    max_extension: float = 20.0
    step: float = 5.0

    def __post_init__(self) -> None:
        check(self, max_half_width=positive(MAX_EXTENT), max_extension=real(0.0, MAX_EXTENT))
        least = max(self.max_half_width, self.max_extension) / MAX_GROWTH_ROUNDS
        check(self, step=real(least, why=f"the larger growth over {MAX_GROWTH_ROUNDS}, the "
                                         "most rounds the corridors grow in"))


@dataclass(frozen=True)
class Corridors:
    """The corridors of one drone, one per path segment.

    Attributes
    ----------
    A:
        (S, 8, 2) half-plane normals: 4 rectangle sides then 4 world bounds.
    b:
        (S, 8) offsets [m]: a point p is inside corridor k when ``A[k] @ p <= b[k]``.
    corners:
        (S, 4, 2) rectangle corners [m] (before intersecting with the bounds), for figures.
    """

    A: np.ndarray
    b: np.ndarray
    corners: np.ndarray

    def __len__(self) -> int:
        return len(self.b)

    def contains(self, k: int, p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether points ``p`` (P, 2) lie in corridor ``k``."""
        return np.all(np.asarray(p) @ self.A[k].T <= self.b[k] + tol, axis=-1)


def rectangle_clearance(
    corners: np.ndarray, centers: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """(S,) least (distance from rectangle to centre - radius) over circles [m].

    ``corners`` is (S, 4, 2) in order around the rectangle.  Negative means overlap.
    """
    c0, c1, c3 = corners[:, 0], corners[:, 1], corners[:, 3]
    u = c1 - c0
    v = c3 - c0
    lu = np.linalg.norm(u, axis=1)
    lv = np.linalg.norm(v, axis=1)
    uh = u / np.maximum(lu, 1e-12)[:, None]
    vh = v / np.maximum(lv, 1e-12)[:, None]
    rel = centers[None, :, :] - c0[:, None, :]
    su = np.einsum("szd,sd->sz", rel, uh)
    sv = np.einsum("szd,sd->sz", rel, vh)
    du = np.maximum(0, np.maximum(-su, su - lu[:, None]))
    dv = np.maximum(0, np.maximum(-sv, sv - lv[:, None]))
    return np.min(np.hypot(du, dv) - radii[None, :], axis=1)


def _grow(
    lo: np.ndarray, hi: np.ndarray, cs: np.ndarray, cw: np.ndarray, r: np.ndarray,
    w0: np.ndarray, w1: np.ndarray, cap: np.ndarray, upward: bool,
) -> np.ndarray:
    """New value of the moving side of the rectangles (vectorised over S segments).

    The rectangle spans ``[lo, hi]`` along the fixed axis and ``[w0, w1]`` along the moving
    axis; circles have coordinates ``cs`` (fixed axis), ``cw`` (moving axis), radius ``r``,
    all (S, Z).  Moves ``w1`` up (``upward``) or ``w0`` down, to at most ``cap``.
    """
    ds = np.maximum(0.0, np.maximum(lo[:, None] - cs, cs - hi[:, None]))
    reach = r**2 - ds**2
    h = np.sqrt(np.maximum(reach, 0.0))
    active = reach > 0
    eps = 1e-9
    if upward:
        edge = cw - h
        block = active & (edge >= w1[:, None] - eps)
        lim = np.min(np.where(block, edge, np.inf), axis=1)
        return np.maximum(w1, np.minimum(lim, cap))
    edge = cw + h
    block = active & (edge <= w0[:, None] + eps)
    lim = np.max(np.where(block, edge, -np.inf), axis=1)
    return np.minimum(w0, np.maximum(lim, cap))


#: How far [m] a segment's rectangle keeps inside the room it has from a zone it passes closer
#: than the margin (:func:`build_corridors`), so that the zone blocks its growth.
_TIGHT = 1e-6


def build_corridors(
    paths: list[np.ndarray],
    radii: np.ndarray,
    zone_centers: np.ndarray,
    zone_radii: np.ndarray,
    bounds: tuple[float, float, float, float],
    margin: float,
    options: CorridorOptions | None = None,
) -> list[Corridors]:
    """Corridors of every drone (stage 4).

    Parameters
    ----------
    paths:
        Per drone, a (P_i, 2) polyline [m] whose segments are clear of the zones inflated by
        ``radii[i] + margin``, or by ``radii[i]`` plus what room they have where that is
        less (a first leg from a start closer than the margin): a rectangle then keeps that
        room.
    radii:
        (N,) drone safety radii [m].
    zone_centers, zone_radii:
        (Z, 2), (Z,) the keep-out zones [m] (not inflated).
    bounds:
        World bounds ``(xmin, ymin, xmax, ymax)`` [m].
    margin:
        Planning margin [m] added to every inflation.
    """
    opt = options or CorridorOptions()
    seg_a = np.vstack([p[:-1] for p in paths])
    seg_b = np.vstack([p[1:] for p in paths])
    owner = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(paths)])
    n_seg = len(seg_a)
    d = seg_b - seg_a
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-12)[:, None]
    u[length < 1e-9] = (1.0, 0.0)  # a drone that stays put gets a square around its point
    nrm = np.column_stack([-u[:, 1], u[:, 0]])
    s0 = np.zeros(n_seg)
    s1 = length.copy()
    w0 = np.zeros(n_seg)
    w1 = np.zeros(n_seg)
    if len(zone_radii):
        rel = zone_centers[None, :, :] - seg_a[:, None, :]
        cs = np.einsum("szd,sd->sz", rel, u)
        cw = np.einsum("szd,sd->sz", rel, nrm)
        r = zone_radii[None, :] + radii[owner][:, None] + margin
        # A segment closer than the margin to a zone (the first leg of a drone that starts
        # that close: the roadmap lets it out) grows its rectangle with the room it has: a
        # circle that overlaps the segment itself would block no side.
        ds = np.maximum(0.0, np.maximum(-cs, cs - length[:, None]))
        room = np.hypot(ds, cw) - (zone_radii[None, :] + radii[owner][:, None])
        tight = room < margin - _TIGHT
        if tight.any():
            r = np.where(tight, zone_radii[None, :] + radii[owner][:, None]
                         + np.maximum(room - _TIGHT, 0.0), r)
        # Zones far from a segment can never block it within the caps: drop them per row.
        reach = max(opt.max_half_width, opt.max_extension) + r
        near = (cs > -reach) & (cs < length[:, None] + reach) & (np.abs(cw) < reach)
        r = np.where(near, r, 0.0)
    rounds = int(np.ceil(max(opt.max_half_width, opt.max_extension) / opt.step))
    for k in range(1, rounds + 1):
        side = min(k * opt.step, opt.max_half_width)
        ext = min(k * opt.step, opt.max_extension)
        if len(zone_radii):
            w1 = _grow(s0, s1, cs, cw, r, w0, w1, np.full(n_seg, side), upward=True)
            w0 = _grow(s0, s1, cs, cw, r, w0, w1, np.full(n_seg, -side), upward=False)
            s1 = _grow(w0, w1, cw, cs, r, s0, s1, length + ext, upward=True)
            s0 = _grow(w0, w1, cw, cs, r, s0, s1, np.full(n_seg, -ext), upward=False)
        else:
            w1, w0 = np.full(n_seg, side), np.full(n_seg, -side)
            s1, s0 = length + ext, np.full(n_seg, -ext)
    xmin, ymin, xmax, ymax = bounds
    A = np.zeros((n_seg, 8, 2))
    b = np.zeros((n_seg, 8))
    A[:, 0], b[:, 0] = u, np.einsum("sd,sd->s", u, seg_a) + s1
    A[:, 1], b[:, 1] = -u, -(np.einsum("sd,sd->s", u, seg_a) + s0)
    A[:, 2], b[:, 2] = nrm, np.einsum("sd,sd->s", nrm, seg_a) + w1
    A[:, 3], b[:, 3] = -nrm, -(np.einsum("sd,sd->s", nrm, seg_a) + w0)
    A[:, 4], b[:, 4] = (1.0, 0.0), xmax
    A[:, 5], b[:, 5] = (-1.0, 0.0), -xmin
    A[:, 6], b[:, 6] = (0.0, 1.0), ymax
    A[:, 7], b[:, 7] = (0.0, -1.0), -ymin
    corners = np.stack(
        [
            seg_a + s0[:, None] * u + w0[:, None] * nrm,
            seg_a + s1[:, None] * u + w0[:, None] * nrm,
            seg_a + s1[:, None] * u + w1[:, None] * nrm,
            seg_a + s0[:, None] * u + w1[:, None] * nrm,
        ],
        axis=1,
    )
    out = []
    for i in range(len(paths)):
        sel = owner == i
        out.append(Corridors(A=A[sel], b=b[sel], corners=corners[sel]))
    return out
