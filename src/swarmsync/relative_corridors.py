"""Stage 7: Relative Safe Flight Corridors between pairs of drones [paper: RSFC, Eq. 12, Fig. 7-8].

On the shared time grid, drone ``i`` minus drone ``j`` is a Bezier curve per piece whose control
points are the differences of theirs.  A half-plane ``n . (p_i - p_j) >= r_i + r_j + margin`` on
all of them keeps the pair apart on the whole piece (convex hull).

Which pairs.  A pair needs constraints in piece ``k`` only if their corridors for that piece
can come within ``r_i + r_j`` of each other: corridors whose bounding boxes are farther apart
than that are a proof of separation on their own, whatever the optimiser does.  This is the
exact pruning; it keeps the program linear in the number of interacting pairs.

Which normal, and why crossings are the crux.  For a piece where the initial (SFC-only)
trajectories already keep the pair apart, the normal is the max-margin direction of the
initial relative control points (the direction ``n`` maximising ``min_c n . d_c``, found on an
angular grid), so the initial solution is feasible for that piece.  Where the initial
trajectories cross, the relative position passes through the collision disc and its direction
flips by up to 180 degrees within a few pieces; taking each piece's own best normal (the
paper's axis choice or RBP's segment normal) then asks the junction control point, which
belongs to two pieces, to lie on the safe side of two nearly opposite half-planes: infeasible.

We instead make the normal *turn around the collision disc in steps*: over every run of pieces
where the initial trajectories are too close, the normal is interpolated in angle from the
last good piece before the run to the first good piece after it, turning in the sense in which
the initial relative position actually swept around the origin (its winding angle; head-on
encounters, which have none, turn counter-clockwise).  When that needs more than
``max_turn`` degrees per piece, the run is widened into the good pieces around it, so the
turn is spread over enough pieces for the optimiser to realise it.  Consecutive normals then
differ by at most ``max_turn``, and the junction between two pieces always has a wide wedge of
admissible relative positions.  Because corridor switches and normal steps are both on the
grid but normal steps are small, the paper's collisions of SFC and RSFC switches do not
make the program infeasible.  We measured the alternatives on the generated crossing
families (see BENCHMARKS.md): per-piece best normals fail on most swaps, this scheme solves
them; if the joint program is still infeasible the pipeline reverses the turning sense of the
pairs its elastic diagnosis blames, then refines the grid.

After a solve, :func:`relinearise` rebuilds the normals from the solution itself: every piece is
then good, the previous solution stays feasible, and the cost can only go down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "RelativeConstraints",
    "RsfcOptions",
    "best_normals",
    "build_relative_constraints",
    "candidate_pieces",
    "corridor_boxes",
]


@dataclass(frozen=True)
class RsfcOptions:
    """Settings of the relative corridors.

    Attributes
    ----------
    margin:
        Separation margin [m] beyond ``r_i + r_j`` (reduced where the starts or arrival points
        are closer than that).
    directions:
        Size of the angular grid for the max-margin normal.
    max_turn:
        Largest turn [deg] of a pair's normal from one piece to the next.
    """

    margin: float = 0.1
    directions: int = 72
    max_turn: float = 45.0


@dataclass(frozen=True)
class RelativeConstraints:
    """Half-planes ``normal . (X_i - X_j) >= offset`` on all control points of a piece.

    Attributes
    ----------
    i, j, piece:
        (M,) drone indices (i < j) and piece index of each constraint.
    normal:
        (M, 2) unit normals.
    offset:
        (M,) required distance [m] along the normal.
    """

    i: np.ndarray
    j: np.ndarray
    piece: np.ndarray
    normal: np.ndarray
    offset: np.ndarray

    def __len__(self) -> int:
        return len(self.i)

    @property
    def n_pairs(self) -> int:
        return len({(int(a), int(b)) for a, b in zip(self.i, self.j, strict=True)})


def corridor_boxes(
    corners: np.ndarray, bounds: tuple[float, float, float, float]
) -> np.ndarray:
    """(N, K, 4) axis-aligned boxes [xmin, ymin, xmax, ymax] of each drone's piece corridor.

    ``corners`` is (N, K, 4, 2): the rectangle of the corridor of each drone's piece.  The box
    contains the corridor (rectangle intersected with the world bounds).
    """
    lo = corners.min(axis=2)
    hi = corners.max(axis=2)
    lo = np.maximum(lo, [bounds[0], bounds[1]])
    hi = np.minimum(hi, [bounds[2], bounds[3]])
    return np.concatenate([lo, hi], axis=-1)


def candidate_pieces(
    boxes: np.ndarray, radii: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i, j, k) of every pair and piece whose corridors may bring them within r_i + r_j.

    Pairs whose boxes are farther apart than ``r_i + r_j`` along x or y are provably separated
    in that piece and are left out.
    """
    n, k_pc, _ = boxes.shape
    ii, jj = np.triu_indices(n, 1)
    out_i, out_j, out_k = [], [], []
    need = radii[ii] + radii[jj]
    for k in range(k_pc):
        b = boxes[:, k]
        gx = np.maximum(b[jj, 0] - b[ii, 2], b[ii, 0] - b[jj, 2])
        gy = np.maximum(b[jj, 1] - b[ii, 3], b[ii, 1] - b[jj, 3])
        close = np.maximum(gx, gy) < need
        out_i.append(ii[close])
        out_j.append(jj[close])
        out_k.append(np.full(int(close.sum()), k))
    i = np.concatenate(out_i)
    j = np.concatenate(out_j)
    k = np.concatenate(out_k)
    order = np.lexsort((k, j, i))
    return i[order], j[order], k[order]


def best_normals(rel: np.ndarray, directions: int) -> tuple[np.ndarray, np.ndarray]:
    """Max-margin directions of relative control points.

    Parameters
    ----------
    rel:
        (M, m, 2) relative control points [m].

    Returns
    -------
    angle (M,) [rad] of the direction ``n`` maximising ``min_c n . rel_c`` on the grid, and
    that margin (M,) [m].
    """
    th = 2 * np.pi * np.arange(directions) / directions
    dirs = np.column_stack([np.cos(th), np.sin(th)])
    ang = np.empty(len(rel))
    score = np.empty(len(rel))
    chunk = max(1, 2_000_000 // (rel.shape[1] * directions + 1))
    for s in range(0, len(rel), chunk):
        sc = np.einsum("mcd,kd->mck", rel[s : s + chunk], dirs).min(axis=1)
        best = np.argmax(sc, axis=1)
        ang[s : s + chunk] = th[best]
        score[s : s + chunk] = sc[np.arange(len(best)), best]
    return ang, score


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _winding(points: np.ndarray) -> float:
    """Signed angle [rad] swept around the origin along a polyline (P, 2)."""
    ang = np.arctan2(points[:, 1], points[:, 0])
    return float(np.sum((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi))


def _turn(theta_a: float, theta_b: float, winding: float, flip: bool) -> float:
    """The turn from ``theta_a`` to ``theta_b`` [rad] in the sense of ``winding``."""
    d1 = _wrap(theta_b - theta_a)
    d2 = d1 - 2 * np.pi if d1 > 0 else d1 + 2 * np.pi
    if abs(abs(d1) - np.pi) < 1e-6 and abs(abs(winding) - np.pi) < 0.2:
        pick = abs(d1)  # head-on: turn counter-clockwise
    else:
        pick = d1 if abs(d1 - winding) <= abs(d2 - winding) else d2
    if flip:
        pick = d2 if pick == d1 else d1
    return pick


def _smooth_pair(
    rel: np.ndarray, ang: np.ndarray, good: np.ndarray, max_turn: float, flip: bool
) -> np.ndarray:
    """Normals (angles) of one contiguous chain of pieces of one pair.

    ``rel`` (L, m, 2) relative control points, ``ang`` (L,) best angles, ``good`` (L,) whether
    the best normal already holds the pair apart.
    """
    n = len(ang)
    out = ang.copy()
    k = 0
    while k < n:
        if good[k]:
            k += 1
            continue
        a = k
        while k < n and not good[k]:
            k += 1
        b = k - 1  # bad run [a, b]
        prev, nxt = a - 1, b + 1
        while True:
            th_a = out[prev] if prev >= 0 else float(np.arctan2(*rel[0, 0][::-1]))
            th_b = ang[nxt] if nxt < n else float(np.arctan2(*rel[-1, -1][::-1]))
            lo, hi = max(prev, 0), min(nxt, n - 1)
            wind = _winding(rel[lo : hi + 1].reshape(-1, 2))
            turn = _turn(th_a, th_b, wind, flip)
            steps = nxt - prev
            if abs(turn) / steps <= np.radians(max_turn) or (prev < 0 and nxt >= n):
                break
            # Spread the turn over more pieces: widen into the good pieces around the run.
            if prev >= 0 and (nxt >= n or (a - prev) <= (nxt - b)):
                prev -= 1
            else:
                nxt += 1
        for t in range(max(prev + 1, 0), min(nxt, n)):
            frac = (t - prev) / steps
            out[t] = th_a + turn * frac
        k = max(k, min(nxt, n))
    return out


def build_relative_constraints(
    control_points: np.ndarray,
    radii: np.ndarray,
    boxes: np.ndarray,
    options: RsfcOptions | None = None,
    flip: frozenset[tuple[int, int]] = frozenset(),
    smooth: bool = True,
) -> RelativeConstraints:
    """RSFC half-planes from a reference solution (stage 7).

    Parameters
    ----------
    control_points:
        (N, K, m, 2) reference control points [m] (the initial trajectories, or the last
        solution when re-linearising).
    radii:
        (N,) drone safety radii [m].
    boxes:
        (N, K, 4) corridor boxes (:func:`corridor_boxes`) for pruning.
    flip:
        Pairs ``(i, j)`` whose crossing turns are to be taken in the other sense.
    smooth:
        Turn normals in steps through crossings (the default); ``False`` takes every piece's
        own best normal (the naive choice, kept for comparison).
    """
    opt = options or RsfcOptions()
    i, j, k = candidate_pieces(boxes, radii)
    if len(i) == 0:
        z = np.zeros(0, dtype=np.int64)
        return RelativeConstraints(z, z, z, np.zeros((0, 2)), np.zeros(0))
    rel = control_points[i, k] - control_points[j, k]  # (M, m, 2)
    ang, score = best_normals(rel, opt.directions)
    d0 = np.linalg.norm(control_points[:, 0, 0][i] - control_points[:, 0, 0][j], axis=1)
    d1 = np.linalg.norm(control_points[:, -1, -1][i] - control_points[:, -1, -1][j], axis=1)
    base = radii[i] + radii[j]
    offset = base + np.clip(np.minimum(np.minimum(d0, d1) - base, opt.margin), 0.0, None)
    good = score >= offset
    if smooth and not good.all():
        # Chains: maximal runs of consecutive pieces of one pair.
        new_chain = np.ones(len(i), dtype=bool)
        new_chain[1:] = (i[1:] != i[:-1]) | (j[1:] != j[:-1]) | (k[1:] != k[:-1] + 1)
        starts = np.flatnonzero(new_chain)
        ends = np.append(starts[1:], len(i))
        for s, e in zip(starts, ends, strict=True):
            if good[s:e].all():
                continue
            pair = (int(i[s]), int(j[s]))
            ang[s:e] = _smooth_pair(rel[s:e], ang[s:e], good[s:e], opt.max_turn, pair in flip)
    normal = np.column_stack([np.cos(ang), np.sin(ang)])
    return RelativeConstraints(i=i, j=j, piece=k, normal=normal, offset=offset)
