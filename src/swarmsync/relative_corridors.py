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

We instead make the normal *turn around the collision disc in steps*, and choose where it
turns.  For every pair whose reference trajectories come too close somewhere, the normals of
the whole chain of consecutive pieces are chosen together, on an angular grid, by a least-cost
path (Viterbi): consecutive normals may differ by at most ``max_turn`` degrees, a direction is
allowed only where the two corridors leave room for the pair to be that far apart along it
(the support function of the relative corridor exceeds ``r_i + r_j``), and among those the
sequence keeps as close as it can to directions the reference already satisfies.  The turning
sense comes out of the costs: around the side where the reference passes, or where the
corridors have room (two drones in one narrow lane stay in file; side by side where the lane
is wide).  Consecutive normals then differ by small steps, so the junction control point shared
by two pieces always has a wide wedge of admissible relative positions, and corridor switches
falling on the same breakpoint as a normal step no longer make the program infeasible (the
paper's delay heuristic becomes unnecessary).  We measured the alternatives
(``benchmarks/rsfc_strategies.py``: 24 generated swap, ring and dense scenarios, first attempt
only, no recovery ladder): normals along the reference relative position (RBP's choice)
verified 21, per-piece max-margin normals 22, the stepped least-cost sequence 23, and it was
the fastest (failed attempts cost the most).  On a head-on swap along one line the relative-
position normals are infeasible outright and the stepped ones are not
(``tests/test_relative_corridors.py``).  The time grid matters as much as the normals: with
4 s pieces instead of 2 s the same three verified 14, 16 and 16 of 24.

Narrow lanes.  A lane narrower than ``r_i + r_j`` (a sliver corridor between two keep-out
zones) lets two drones fly it in file, never side by side, so never past each other.  The
room of each direction on its own does not show it: a kilometre-long lane has room for
normals a few degrees off its own normal (one drone far ahead), and the sequence could turn
from "behind" to "ahead" in such steps, while the control point two pieces share must meet
both half-planes, which in the lane means side by side.  Where a pair's relative corridor is
narrow, a step of the normal is therefore allowed only if the wedge of the two half-planes
meets it (:func:`_wedge_room`), and the cost of a direction is how far the reference must
move *inside* the corridor to meet it (:func:`_displacement`), not to the half-plane: a
normal nearly square to the lane costs the distance to one drone well ahead.  At 128 drones
(seed 0, repair rounds on) a pair whose reference overtook in a 4.3 m lane made the first
attempt infeasible; with both rules it plans on that attempt.  Which order, too, is not the
reference's to say: two drones in one such lane (the same corridor) leave it in the order
they came in, so the one whose first piece in it is earlier is ahead on every piece
(:func:`_in_file`; of two that enter on the same piece, the one the reference has ahead
there), wherever the two least-jerk references put them.  A third drone's normals, though,
follow the references: one crossing the lane between two references that overtake is
asked to be ahead of one and behind the other while those two keep their order, a cycle
(256 drones, seed 1: two such triples).  So the pipeline first re-plans the pairs whose
references overtake against the lane's order (:func:`lane_reversals`) together, and
chooses every normal from references that agree with it.  Last, in a piece the pair
cannot pass in (whether or not their corridors are the same rectangle), a normal keeps
within :data:`LANE_TILT` of the lane's axis (:func:`_across_lane`): a tilted one spends
the lane's width on one pair, and a third drone in file finds none left.

After a solve, the pipeline can re-linearise (``PlannerOptions.relinearise``): normals rebuilt
from the solution itself make every piece good, the previous solution stays feasible, and the
cost can only go down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmsync._checks import check, one_of, real, whole
from swarmsync.roadmap import MAX_MARGIN

__all__ = [
    "RelativeConstraints",
    "RsfcOptions",
    "build_relative_constraints",
    "candidate_pieces",
    "corridor_boxes",
    "lane_reversals",
    "normal_scores",
    "relative_support",
]


@dataclass(frozen=True)
class RsfcOptions:
    """Settings of the relative corridors.

    Attributes
    ----------
    margin:
        Separation margin [m] beyond ``r_i + r_j`` (reduced where the starts or arrival points
        are closer than that), from 0 to :data:`~swarmsync.roadmap.MAX_MARGIN`.
    directions:
        Size of the angular grid for the max-margin normal, from 4 to 720.
    max_turn:
        Largest turn [deg] of a pair's normal from one piece to the next, from one step of
        the grid (``360 / directions``) to 180.
    room:
        Least room [m] the two corridors must leave beyond the offset along a normal for
        that normal to be chosen; finite, >= 0.
    reach:
        Pieces where the reference keeps a pair at least this much [m] beyond the offset are
        left out of the program at first (lazily added back if the solution closes in);
        >= 0, ``math.inf`` imposes every piece from the start.
    strategy:
        How normals are chosen (see :func:`build_relative_constraints`).
    """

    margin: float = 0.1
    directions: int = 72
    max_turn: float = 45.0
    room: float = 0.5
    reach: float = 15.0
    strategy: str = "stepped"

    def __post_init__(self) -> None:
        check(self, margin=real(0.0, MAX_MARGIN), directions=whole(4, 720))
        check(self, max_turn=real(360.0 / self.directions, 180.0,
                                  why="one step of the directions' grid at least"),
              room=real(0.0), reach=real(0.0, infinite=True),
              strategy=one_of("stepped", "max-margin", "relative-position"))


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
    reference_margin:
        (M,) how far [m] the reference trajectories were from breaking the best half-plane of
        each piece (negative where they collide), or ``None``.
    """

    i: np.ndarray
    j: np.ndarray
    piece: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    reference_margin: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.i)

    def select(self, mask: np.ndarray) -> RelativeConstraints:
        """The constraints where ``mask`` is true."""
        rm = None if self.reference_margin is None else self.reference_margin[mask]
        return RelativeConstraints(self.i[mask], self.j[mask], self.piece[mask],
                                   self.normal[mask], self.offset[mask], rm)

    def margins(self, control_points: np.ndarray) -> np.ndarray:
        """(M,) least ``normal . (X_i - X_j) - offset`` [m] over each piece's control points."""
        rel = control_points[self.i, self.piece] - control_points[self.j, self.piece]
        return np.einsum("mcd,md->mc", rel, self.normal).min(axis=1) - self.offset

    def split_far(self, reach: float) -> tuple[RelativeConstraints, RelativeConstraints]:
        """(near, far): constraints whose reference margin is below / at least ``reach`` [m].

        Far ones hold at the reference with room to spare; the pipeline leaves them out of
        the program and adds back any that the solution comes close to breaking.
        """
        if self.reference_margin is None:
            return self, self.select(np.zeros(len(self), dtype=bool))
        far = self.reference_margin >= reach
        return self.select(~far), self.select(far)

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
    for piece in range(k_pc):
        b = boxes[:, piece]
        gx = np.maximum(b[jj, 0] - b[ii, 2], b[ii, 0] - b[jj, 2])
        gy = np.maximum(b[jj, 1] - b[ii, 3], b[ii, 1] - b[jj, 3])
        close = np.maximum(gx, gy) < need
        out_i.append(ii[close])
        out_j.append(jj[close])
        out_k.append(np.full(int(close.sum()), piece))
    i = np.concatenate(out_i)
    j = np.concatenate(out_j)
    k = np.concatenate(out_k)
    order = np.lexsort((k, j, i))
    return i[order], j[order], k[order]


_CHUNK = 20_000  # rows of the score table built at once


def _directions(count: int) -> tuple[np.ndarray, np.ndarray]:
    th = 2 * np.pi * np.arange(count) / count
    return th, np.column_stack([np.cos(th), np.sin(th)])


def normal_scores(rel: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(M, D) margin ``min_c n_d . rel_c`` [m] of every direction for every piece.

    ``rel`` is (M, m, 2): relative control points of M (pair, piece) cases.
    """
    out = np.empty((len(rel), len(dirs)))
    chunk = max(1, 2_000_000 // (len(dirs) + 1))
    for s in range(0, len(rel), chunk):
        # control point by control point: (M, D) products folded by a running minimum,
        # not an (M, m, D) table reduced along its middle axis (2.7 x faster, same values)
        block = out[s : s + chunk]
        np.matmul(rel[s : s + chunk, 0], dirs.T, out=block)
        for c in range(1, rel.shape[1]):
            np.minimum(block, rel[s : s + chunk, c] @ dirs.T, out=block)
    return out


def relative_support(corners_i: np.ndarray, corners_j: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(M, D) support ``max n . (p_i - p_j)`` over the two drones' corridors [m].

    ``corners_*`` are (M, 4, 2) corridor rectangles.  A half-plane ``n . d >= r`` can only be
    met inside the corridors when the support in direction ``n`` is at least ``r``.
    """
    hi = (corners_i @ dirs.T).max(axis=1)
    hj = (corners_j @ -dirs.T).max(axis=1)
    return hi + hj


def _pinned_breach(along: np.ndarray, pinned: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(L, D) whether direction d puts a pinned relative control point (``pinned``: (L, m))
    of each piece closer than its offset (pieces without pinned points: never); ``along``
    (L, m, D) is each relative control point's projection on each direction."""
    along = np.where(pinned[:, :, None], along, np.inf)
    return along.min(axis=1) < offset[:, None] - 1e-9


def _edges(corners_i: np.ndarray, corners_j: np.ndarray) -> np.ndarray:
    """(L, 4, 2) the two edge vectors of each of two (L, 4, 2) rectangles (along their
    segment, then across)."""
    return np.concatenate([np.diff(corners_i[:, :3], axis=1),
                           np.diff(corners_j[:, :3], axis=1)], axis=1)


def _wedge_room(corners_i: np.ndarray, corners_j: np.ndarray, dirs: np.ndarray,
                max_step: int) -> np.ndarray:
    """(J, S, D) room ``max min(n_a . p, n_b . p)`` [m] over the relative corridor of each
    junction, for every step of the normal from ``n_a = dirs[d - shift]`` to ``n_b = dirs[d]``
    (``shift`` from ``-max_step`` to ``max_step``, as in :func:`_viterbi`).

    The control point two pieces share must meet both pieces' half-planes: the step is
    possible only if the wedge ``n_a . p >= r, n_b . p >= r`` meets the relative corridor
    ``p_i - p_j``.  Each half-plane may have room on its own where the wedge has none: in a
    long lane narrower than ``r``, normals a little off the lane's axis have room (the lane
    is long), but a step from behind to ahead needs the two drones side by side at the
    junction.  By duality the room is ``min over lambda in [0, 1]`` of the support of the
    relative corridor in ``lambda n_a + (1 - lambda) n_b``: piecewise linear in lambda, with
    its corners where that direction is square to a rectangle's edge, so the minimum is
    among those lambdas and the two ends.  ``corners_*`` are (J, 4, 2) rectangles.

    A pair's rectangles change only where one of its drones changes segment: each distinct
    pair of rectangles is computed once (at 256 drones 416 of 1,876 junction pieces).
    """
    pairs = np.concatenate([corners_i.reshape(len(corners_i), -1),
                            corners_j.reshape(len(corners_j), -1)], axis=1)
    _, first, back = np.unique(pairs, axis=0, return_index=True, return_inverse=True)
    return _distinct_wedge_room(corners_i[first], corners_j[first], dirs,
                                max_step)[back.ravel()]


def _distinct_wedge_room(corners_i: np.ndarray, corners_j: np.ndarray, dirs: np.ndarray,
                         max_step: int) -> np.ndarray:
    """:func:`_wedge_room` of every junction piece given, one by one."""
    n_dir = len(dirs)
    shifts = np.arange(-max_step, max_step + 1)
    n_b = dirs  # (D, 2)
    diff = dirs[None, :, :] - dirs[(np.arange(n_dir)[None, :] - shifts[:, None]) % n_dir]
    # a rectangle's support is u . centre + |u . e1| / 2 + |u . e2| / 2 (e1, e2 its edges),
    # the relative corridor's the sum of one's and the other's mirror image's
    centre = corners_i.mean(axis=1) - corners_j.mean(axis=1)  # (J, 2)
    halves = 0.5 * _edges(corners_i, corners_j)  # (J, 4, 2)
    # u = n_b - lambda diff: every product is b - lambda a
    b_c, a_c = centre @ n_b.T, np.einsum("jk,sdk->jsd", centre, diff)  # (J, D), (J, S, D)
    b_e = np.einsum("jek,dk->jed", halves, n_b)[:, None]  # (J, 1, 4, D)
    a_e = np.einsum("jek,sdk->jsed", halves, diff)  # (J, S, 4, D)
    with np.errstate(divide="ignore", invalid="ignore"):
        corner = np.where(np.abs(a_e) > 1e-12, b_e / a_e, 0.0)  # u square to an edge
    best = np.full(a_c.shape, np.inf)
    ends = [np.zeros(a_c.shape), np.ones(a_c.shape)]
    for lam in ends + [np.clip(corner[:, :, e], 0.0, 1.0) for e in range(4)]:  # (J, S, D)
        h = b_c[:, None, :] - lam * a_c + np.abs(b_e - lam[:, :, None, :] * a_e).sum(axis=2)
        np.minimum(best, h, out=best)
    return best


def _viterbi(costs: list[np.ndarray], max_step: int,
             step_costs: list[np.ndarray | None] | None = None) -> list[np.ndarray]:
    """Least-cost cyclic direction sequences of many chains: (L_c, D) costs each, steps of
    at most ``max_step``.

    Returns each chain's (L_c,) direction indices minimising its summed cost subject to
    consecutive directions differing by at most ``max_step`` grid steps (cyclically).
    ``step_costs[c]`` (L_c - 1, S, D), optional, adds the cost of each step into direction
    ``d`` at piece ``k + 1`` from direction ``d - shift`` (``S`` shifts from ``-max_step``
    to ``max_step``).  The chains go through one dynamic program together, a piece at a
    time (a few hundred chains at 256 drones), with the arithmetic of one chain alone.
    """
    n_dir = costs[0].shape[1]
    lengths = np.array([len(c) for c in costs])
    longest = int(lengths.max())
    shifts = np.arange(-max_step, max_step + 1)
    came_from = (np.arange(n_dir)[None, :] - shifts[:, None]) % n_dir  # (S, D): d - shift_a
    cols = np.arange(n_dir)
    padded = np.zeros((len(costs), longest, n_dir))
    for c, cost in enumerate(costs):
        padded[c, : len(cost)] = cost
    # the steps that cost anything, by piece (a step that costs 0 adds nothing)
    extra: dict[int, tuple[list[int], list[np.ndarray]]] = {}
    for c, steps in enumerate(step_costs or []):
        if steps is None:
            continue
        for k in np.flatnonzero(steps.any(axis=(1, 2))).tolist():
            chains, rows = extra.setdefault(k + 1, ([], []))
            chains.append(c)
            rows.append(steps[k])
    value = padded[:, 0].copy()
    back = np.zeros((len(costs), longest, n_dir), dtype=np.int64)
    for k in range(1, longest):
        going = np.flatnonzero(lengths > k)
        cand = value[going][:, came_from]  # cand[c, a, d] = value[c, d - shift_a]
        if k in extra:
            chains, rows = extra[k]
            cand[np.searchsorted(going, chains)] += np.stack(rows)
        a = np.argmin(cand, axis=1)
        back[going, k] = came_from[a, cols]
        value[going] = np.take_along_axis(cand, a[:, None, :], axis=1)[:, 0] + padded[going, k]
    at = np.argmin(value, axis=1)
    out = np.zeros((len(costs), longest), dtype=np.int64)
    out[np.arange(len(costs)), lengths - 1] = at
    for k in range(longest - 1, 0, -1):
        going = np.flatnonzero(lengths > k)
        at[going] = back[going, k, at[going]]
        out[going, k - 1] = at[going]
    return [out[c, : lengths[c]] for c in range(len(costs))]


def _edge_form(corners_i: np.ndarray, corners_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The relative corridor ``{p_i - p_j}`` of (L, 4, 2) rectangles as ``normals . p <=
    heights``: (L, 8, 2) unit normals and (L, 8) heights.

    The set is the Minkowski sum of one rectangle and the other's mirror image, whose edges
    are theirs: its normals are the rectangles' edge normals, each at its support.  The
    least height is the least support of the set in any direction (the angular grid can miss
    it: along a lane a kilometre long and a few metres wide, a direction 2.5 degrees off its
    normal has a support of tens of metres).
    """
    edges = _edges(corners_i, corners_j)
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    normals = np.concatenate([normals, -normals], axis=1)
    heights = (np.einsum("lek,lck->lec", normals, corners_i).max(axis=2)
               + np.einsum("lek,lck->lec", normals, -corners_j).max(axis=2))
    return normals, heights


def _displacement(rel: np.ndarray, dirs: np.ndarray, offset: np.ndarray, normals: np.ndarray,
                  heights: np.ndarray) -> np.ndarray:
    """(L, D) how far [m] the relative control points ``rel`` (L, m, 2) must move, inside the
    relative corridor (``normals``, ``heights``: :func:`_edge_form`), to meet each
    direction's half-plane ``n . p >= offset`` (the farthest control point; ``inf`` where the
    half-plane misses the corridor).

    Each point is in the corridor (the reference flies its corridors), so its nearest point
    of the half-plane's part of the corridor lies on the line ``n . p = offset``, in the
    stretch of that line inside the corridor.  Across a wide corridor that is the distance
    to the line; along a narrow lane it is far more: a normal nearly square to the lane is
    met only where one drone is well ahead of the other.
    """
    tang = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)  # (D, 2)
    # the line p = offset n + t tang meets row e where t (e . tang) <= height - offset e . n
    en = normals @ dirs.T  # (L, 8, D)
    et = normals @ tang.T
    room = heights[:, :, None] - offset[:, None, None] * en
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = room / et
    lo = np.where(et < -1e-12, bound, -np.inf).max(axis=1)  # (L, D)
    hi = np.where(et > 1e-12, bound, np.inf).min(axis=1)
    empty = (lo > hi) | ((np.abs(et) <= 1e-12) & (room < 0)).any(axis=1)
    along = rel @ dirs.T  # (L, m, D)
    across = rel @ tang.T
    t = np.clip(across, lo[:, None, :], hi[:, None, :])
    gap = np.where(along < offset[:, None, None], np.hypot(offset[:, None, None] - along,
                                                         across - t), 0.0)
    return np.where(empty, np.inf, gap.max(axis=1))


def _step_cost(corners_i: np.ndarray, corners_j: np.ndarray, dirs: np.ndarray,
               max_step: int, need: np.ndarray, narrow: np.ndarray) -> np.ndarray | None:
    """(L - 1, S, D) cost of each step of a chain's normal (:func:`_viterbi`): 1e6 where
    the junction's wedge has less than ``need`` [m] of room in either piece's relative
    corridor (:func:`_wedge_room`; ``corners_*`` the chain's (L, 4, 2) rectangles), else 0;
    ``None`` when no step lacks room.

    Only junctions next to a ``narrow`` piece are checked: a piece whose relative corridor
    has a support of at least ``1.1 need`` all round holds the disc of that radius, and with
    it the corner of every wedge of a turn up to 45 degrees (at ``need / cos(22.5 deg)``
    from the origin).
    """
    tight = np.flatnonzero(narrow[:-1] | narrow[1:])
    if len(tight) == 0:
        return None
    # the junction lies in both pieces' corridors: each piece next to one, once
    pieces = np.union1d(tight, tight + 1)
    short = _wedge_room(corners_i[pieces], corners_j[pieces], dirs,
                        max_step) < need[pieces, None, None]
    steps = np.zeros((len(need) - 1, 2 * max_step + 1, len(dirs)))
    at = np.searchsorted(pieces, tight)
    steps[tight] = 1e6 * (short[at] | short[at + 1])
    return steps


#: Largest angle [deg] between a pair's normal and the axis of a lane too narrow for the
#: pair to pass in (:func:`_across_lane`).
LANE_TILT = 22.5


def _across_lane(normals: np.ndarray, heights: np.ndarray, offset: np.ndarray,
                 dirs: np.ndarray) -> np.ndarray:
    """(L, D) whether each direction is more than :data:`LANE_TILT` off the axis of a lane
    the pair cannot pass in: a piece whose relative corridor (:func:`_edge_form`) spans
    less than the ``offset`` either way across one of its edge directions (the lateral
    one), so that the two fly it in file.

    A tilted normal uses the lane's width: ``n . (p_i - p_j) >= offset`` with ``n`` at
    angle ``a`` to the axis lets the pair be closer along it by ``tan a`` times its
    lateral offset.  Two drones may, but a third in file with them cannot then keep its
    own pairs' half-planes as well: at 256 drones (seed 1) three drones in a 5.8 m lane,
    one of them in a collinear corridor of its own, were each asked to be to one side of
    the next at 70 degrees to the axis, which the lane's width cannot give to both pairs.
    """
    n_e = normals.shape[1] // 2  # normals[:, e + n_e] is -normals[:, e]
    blocked = (heights[:, :n_e] < offset[:, None]) & (heights[:, n_e:] < offset[:, None])
    out = np.zeros((len(offset), len(dirs)), dtype=bool)
    rows = np.flatnonzero(blocked.any(axis=1))
    if len(rows) == 0:
        return out
    lateral = normals[rows, np.argmax(blocked[rows], axis=1)]  # (R, 2)
    out[rows] = np.abs(lateral @ dirs.T) > np.sin(np.radians(LANE_TILT)) + 1e-9
    return out


def _run_starts(corners: np.ndarray) -> np.ndarray:
    """(N, K) the first piece of the run of pieces each drone spends in the rectangle of
    each of its pieces (``corners`` (N, K, 4, 2))."""
    n_dr, k_pc = corners.shape[:2]
    change = np.any(corners[:, 1:] != corners[:, :-1], axis=(2, 3))
    return np.maximum.accumulate(np.concatenate(
        [np.zeros((n_dr, 1), dtype=np.int64), np.where(change, np.arange(1, k_pc), 0)],
        axis=1), axis=1)


def _in_file(corners_i: np.ndarray, corners_j: np.ndarray, first_i: np.ndarray,
             first_j: np.ndarray, offset: np.ndarray, entry: np.ndarray) -> np.ndarray:
    """(L, 2) the direction, along their lane, in which drone ``i`` of each row is ahead of
    drone ``j``; zero where the order is free.  ``corners_*`` are the rows' (L, 4, 2)
    rectangles, ``first_*`` the first piece of each drone's run in them
    (:func:`_run_starts`), ``entry`` (L, 2) the reference's ``p_i - p_j`` on the later of
    the two (the mean of its control points).

    Two drones in one corridor (the same rectangle: the same path segment) narrower than
    their offset fly it in file, never side by side, so they leave it in the order they
    came in: the one that entered it on an earlier piece is ahead all through it, and of
    two that entered on the same piece the one the reference has ahead there.  The
    reference does not always say so later on (two least-jerk profiles through a long lane
    can overtake each other in it: at 256 drones, seed 1, a pair in a lane 4.8 m wide and
    1.7 km long did twice, and the normals that followed the reference's majority asked
    the later drone to lead from its first piece in the lane: infeasible).  The lane's
    direction is its rectangle's first edge, along the segment.
    """
    ci, cj = corners_i, corners_j
    edge, side = ci[:, 1] - ci[:, 0], ci[:, 3] - ci[:, 0]
    narrow = (np.linalg.norm(side, axis=1) < offset) & np.all(ci == cj, axis=(1, 2))
    unit = edge / np.maximum(np.linalg.norm(edge, axis=1, keepdims=True), 1e-12)
    lead = np.sign(first_j - first_i)  # +1: i came in first
    tied = lead == 0
    lead[tied] = np.sign(np.einsum("ld,ld->l", entry[tied], unit[tied]))
    return unit * (lead * narrow)[:, None]


def _entry_offsets(control_points: np.ndarray, i: np.ndarray, j: np.ndarray,
                   first_i: np.ndarray, first_j: np.ndarray) -> np.ndarray:
    """(L, 2) the reference's ``p_i - p_j`` (mean of the control points) on the later of
    each row's two run starts (the ``entry`` of :func:`_in_file`)."""
    at = np.maximum(first_i, first_j)
    return (control_points[i, at] - control_points[j, at]).mean(axis=1)


def _offsets(control_points: np.ndarray, radii: np.ndarray, i: np.ndarray, j: np.ndarray,
             margin: float) -> np.ndarray:
    """(M,) distance [m] pairs ``(i, j)`` keep along their normals: ``r_i + r_j`` plus
    ``margin``, less where their starts or arrival points are closer than that."""
    d0 = np.linalg.norm(control_points[i, 0, 0] - control_points[j, 0, 0], axis=1)
    d1 = np.linalg.norm(control_points[i, -1, -1] - control_points[j, -1, -1], axis=1)
    base = radii[i] + radii[j]
    return base + np.clip(np.minimum(np.minimum(d0, d1) - base, margin), 0.0, None)


def lane_reversals(control_points: np.ndarray, radii: np.ndarray, corners: np.ndarray,
                   bounds: tuple[float, float, float, float],
                   options: RsfcOptions | None = None,
                   candidates: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                   ) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` (i < j) whose references overtake in a lane too narrow to pass:
    on some piece both fly the same corridor narrower than their offset, and the reference
    has the one that came in later ahead (:func:`_in_file`).

    The stepped normals keep such a pair in the order it came in, whatever the reference
    says; the normals of any third drone crossing the lane between them follow the
    reference's order, and the three sets together ask for a cycle (ahead of one, behind
    the other, who is behind the first).  At 256 drones (seed 1) two such triples made a
    group of 29 drones inseparable.  The pipeline re-plans these pairs' references
    together so that they agree with the lane's order before any normal is chosen.
    Arguments as for :func:`build_relative_constraints`.
    """
    opt = options or RsfcOptions()
    if candidates is None:
        candidates = candidate_pieces(corridor_boxes(corners, bounds), radii)
    i, j, k = candidates
    same = np.all(corners[i, k] == corners[j, k], axis=(1, 2))
    i, j, k = i[same], j[same], k[same]
    if len(i) == 0:
        return []
    first = _run_starts(corners)
    fi, fj = first[i, k], first[j, k]
    ahead = _in_file(corners[i, k], corners[j, k], fi, fj,
                     _offsets(control_points, radii, i, j, opt.margin),
                     _entry_offsets(control_points, i, j, fi, fj))
    mid = (control_points[i, k] - control_points[j, k]).mean(axis=1)
    behind = np.einsum("md,md->m", mid, ahead) < 0.0
    return sorted({(int(a), int(b)) for a, b in zip(i[behind], j[behind], strict=True)})


def build_relative_constraints(
    control_points: np.ndarray,
    radii: np.ndarray,
    corners: np.ndarray,
    bounds: tuple[float, float, float, float],
    options: RsfcOptions | None = None,
    strategy: str | None = None,
    pinned: np.ndarray | None = None,
    candidates: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> RelativeConstraints:
    """RSFC half-planes from a reference solution (stage 7).

    Parameters
    ----------
    control_points:
        (N, K, m, 2) reference control points [m] (the initial trajectories, or the last
        solution when re-linearising).
    radii:
        (N,) drone safety radii [m].
    corners:
        (N, K, 4, 2) corridor rectangle of every drone's piece (for pruning and for room).
    bounds:
        World bounds [m].
    strategy:
        ``None`` takes ``options.strategy``.  ``"stepped"`` (the default): normals chosen per
        pair by a least-cost sequence over an angular grid that turns by at most ``max_turn``
        per piece, only through directions the two corridors leave room for, and as close as
        it can to directions the reference already meets.  ``"max-margin"``: every piece's
        own max-margin normal (used when re-linearising about a feasible solution, where
        every piece is already good).
        ``"relative-position"``: the direction of the reference relative position at the
        piece's middle (RBP's choice; the paper's is its nearest axis), for comparison.
    pinned:
        Optional (K, m) mask of the control points every program fixes (rest at the start,
        the arrival manoeuvre and the states it pins before it).  The reference has them
        where every solution has them, so a stepped normal they do not meet would make the
        program infeasible outright: such directions are ruled out like those without room.
    candidates:
        :func:`candidate_pieces` of these ``corners``, ``bounds`` and ``radii``, when the
        caller has them (they do not depend on the reference; at 256 drones 0.1 s a call).
    """
    opt = options or RsfcOptions()
    strategy = strategy or opt.strategy
    if strategy not in ("stepped", "max-margin", "relative-position"):
        raise ValueError(f"unknown RSFC strategy {strategy!r}")
    if candidates is None:
        candidates = candidate_pieces(corridor_boxes(corners, bounds), radii)
    i, j, k = candidates
    if len(i) == 0:
        z = np.zeros(0, dtype=np.int64)
        return RelativeConstraints(z, z, z, np.zeros((0, 2)), np.zeros(0))
    rel = control_points[i, k] - control_points[j, k]  # (M, m, 2)
    th, dirs = _directions(opt.directions)
    # the (M, D) score table is built in chunks: at hundreds of drones M is in the hundreds
    # of thousands, and only the pieces the reference does not separate need it whole
    best = np.empty(len(i), dtype=np.int64)
    score = np.empty(len(i))
    for c0 in range(0, len(i), _CHUNK):
        sc_ = normal_scores(rel[c0 : c0 + _CHUNK], dirs)
        best[c0 : c0 + _CHUNK] = np.argmax(sc_, axis=1)
        score[c0 : c0 + _CHUNK] = sc_[np.arange(len(sc_)), best[c0 : c0 + _CHUNK]]
    ang = th[best]
    offset = _offsets(control_points, radii, i, j, opt.margin)
    good = score >= offset
    if strategy == "relative-position":
        mid = rel.mean(axis=1)
        ang = np.arctan2(mid[:, 1], mid[:, 0])
    elif strategy == "stepped" and not good.all():
        step = max(1, int(np.floor(opt.max_turn / (360.0 / opt.directions) + 1e-9)))
        new_chain = np.ones(len(i), dtype=bool)
        new_chain[1:] = (i[1:] != i[:-1]) | (j[1:] != j[:-1]) | (k[1:] != k[:-1] + 1)
        starts = np.flatnonzero(new_chain)
        ends = np.append(starts[1:], len(i))
        first = _run_starts(corners)
        # every chain's costs, then one dynamic program for all of them
        chains: list[tuple[int, int]] = []
        costs: list[np.ndarray] = []
        step_costs: list[np.ndarray | None] = []
        for s, e in zip(starts, ends, strict=True):
            if good[s:e].all():
                continue
            ci, cj = corners[i[s:e], k[s:e]], corners[j[s:e], k[s:e]]
            need = offset[s:e] + opt.room
            along = rel[s:e] @ dirs.T  # (L, m, D): each control point along each direction
            scores = along.min(axis=1)  # normal_scores of the chain
            deficit = np.maximum(0.0, offset[s:e, None] - scores)
            no_room = relative_support(ci, cj, dirs) < need[:, None]
            if pinned is not None:
                no_room |= _pinned_breach(along, pinned[k[s:e]], offset[s:e])
            # in file: the first in stays ahead
            fi, fj = first[i[s:e], k[s:e]], first[j[s:e], k[s:e]]
            no_room |= _in_file(ci, cj, fi, fj, offset[s:e], _entry_offsets(
                control_points, i[s:e], j[s:e], fi, fj)) @ dirs.T < 0.0
            # where the relative corridor is narrow somewhere (a lane), the reference moves
            # inside it, not straight to the half-plane, and a step of the normal needs room
            # at the junction as well
            normals, heights = _edge_form(ci, cj)
            no_room |= _across_lane(normals, heights, offset[s:e], dirs)
            narrow = heights.min(axis=1) < 1.1 * need
            if narrow.any():
                deficit[narrow] = np.minimum(_displacement(
                    rel[s:e][narrow], dirs, offset[s:e][narrow], normals[narrow],
                    heights[narrow]), 1e5)
            # Lexicographic in practice: room first, then how far the reference must move,
            # then (tie-break) the largest margin at the reference.
            chains.append((int(s), int(e)))
            costs.append(1e6 * no_room + deficit - 1e-3 * scores)
            step_costs.append(_step_cost(ci, cj, dirs, step, need, narrow))
        if chains:
            for (lo, hi), best_dir in zip(chains, _viterbi(costs, step, step_costs),
                                          strict=True):
                ang[lo:hi] = th[best_dir]
    normal = np.column_stack([np.cos(ang), np.sin(ang)])
    if pinned is not None:
        normal, offset = _meet_pinned(rel, normal, offset, pinned[k], radii[i] + radii[j])
    return RelativeConstraints(i=i, j=j, piece=k, normal=normal, offset=offset,
                               reference_margin=score - offset)


def _meet_pinned(rel: np.ndarray, normal: np.ndarray, offset: np.ndarray, pinned: np.ndarray,
                 base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``normal`` and ``offset`` where the pinned relative control points meet them.

    Two drones may start (or arrive) closer than ``r_i + r_j + margin``: the offset is then
    their distance there, which only a normal along their difference meets, and the angular
    grid rarely holds that direction.  Every program pins those points, so such a row made
    the program infeasible at once (two drones 6.02 m apart with radii of 3 m, at 3.5
    degrees: "cannot be separated in piece 0").  Its offset is lowered to what the pinned
    points give along its normal, never below ``r_i + r_j``; where they give less than that,
    the normal is their mean difference's direction instead.  Rows that the pinned points
    meet are unchanged.  ``rel`` is (M, m, 2), ``pinned`` (M, m) and ``base`` (M,).
    """
    rows = np.flatnonzero(pinned.any(axis=1))
    least = np.where(pinned[rows], np.einsum("mcd,md->mc", rel[rows], normal[rows]),
                     np.inf).min(axis=1)
    breach = least < offset[rows] - _PINNED_SLACK
    rows, least = rows[breach], least[breach]
    if len(rows) == 0:
        return normal, offset
    normal, offset = normal.copy(), offset.copy()
    mean = np.where(pinned[rows][:, :, None], rel[rows], 0.0).sum(axis=1) / pinned[rows].sum(
        axis=1, keepdims=True)
    size = np.linalg.norm(mean, axis=1)
    turn = least < base[rows] + _PINNED_SLACK  # the normal's own direction cannot meet r_i + r_j
    along = mean / np.maximum(size, 1e-12)[:, None]
    least_along = np.where(pinned[rows], np.einsum("mcd,md->mc", rel[rows], along),
                           np.inf).min(axis=1)
    turn &= least_along >= base[rows] + _PINNED_SLACK
    normal[rows[turn]] = along[turn]
    least = np.where(turn, least_along, least)
    # (rows whose pinned points give less than r_i + r_j along any such normal are left:
    # they cannot be met safely, and the program says so)
    ok = least >= base[rows] + _PINNED_SLACK
    offset[rows[ok]] = np.minimum(offset[rows[ok]], least[ok] - _PINNED_SLACK)
    return normal, offset


#: How far [m] a lowered offset stays below what the pinned points give along its normal
#: (they are met to the solver's tolerances only).
_PINNED_SLACK = 1e-9
