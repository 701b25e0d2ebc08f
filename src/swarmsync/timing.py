"""Stage 5: the common arrival time and the shared time grid [paper: Eq. 13, Algorithm 2].

The common arrival time is ``T = longest path / cruise_speed`` unless the scenario forces one.
All drones share one uniform grid of ``K`` pieces on ``[0, T]``: any two drones' pieces then
cover the same intervals, so every pair's relative trajectory is itself a Bezier curve per
piece (the paper merges each interacting pair's breakpoints to the same end; a uniform grid
does it for the whole fleet at once and never multiplies breakpoints).  Each drone's pieces are
spread over its path segments in proportion to their lengths (largest-remainder rounding, at
least one piece per segment), so corridor switches fall on grid points.  Drones that would pass
the same place at the same time -- a shared node, or a crossing or merge of their paths inside
a narrow gap -- are then staggered by moving whole pieces between their segments
(:func:`deconflict_waypoints`).  Drones that share a lane too narrow to pass side by side
(a segment shared end to end, or on the planner's later attempts segments that start together
and part at their ends) fly it at one pace, and the lane's entry pieces are shared out for all
of them at once (:func:`_share_lanes`).
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbsv
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarmsync._checks import check, flag, positive, real, whole
from swarmsync.bezier import bernstein
from swarmsync.errors import InfeasiblePlanError
from swarmsync.solvers import worker_threads

__all__ = [
    "MAX_PIECES",
    "MAX_REPAIR_SWEEPS",
    "CloseRuns",
    "TimeGrid",
    "TimingOptions",
    "allocate_pieces",
    "build_time_grid",
    "crowded_lanes",
    "deconflict_waypoints",
    "min_duration",
    "parting_joins",
    "peak_speed_needed",
]


#: Most pieces a time grid may have (:attr:`TimingOptions.max_pieces`, and the recovery
#: ladder's finer grid).  The deconfliction's least-jerk model of a flight
#: (:func:`_smooth_passage_times`) is a banded system whose condition grows with the sixth
#: power of its samples (four a piece): on the paper's scenario its Cholesky factorisation
#: fails from about 850 pieces.  And the programs grow with the pieces, by ``2 (degree + 1)``
#: variables a drone and piece: at 256 drones one iteration of the joint program on the
#: default grid already takes about 14 s.
MAX_PIECES = 500

#: Most repair rounds of the deconfliction (:attr:`TimingOptions.repair_sweeps`).
MAX_REPAIR_SWEEPS = 50


@dataclass(frozen=True)
class TimingOptions:
    """Settings of the time grid.

    Attributes
    ----------
    piece_duration:
        Target duration [s] of a piece, > 0; the grid has ``ceil(T / piece_duration)`` pieces
        or more (never fewer than the longest path's segment count plus two).
    min_pieces:
        Least number of pieces, from 1 to ``max_pieces``.
    max_pieces:
        Long flights get longer pieces rather than more than this many (unless the longest
        path has more segments); at most :data:`MAX_PIECES`.
    ramp:
        How many times longer than a trapezoid's each speed-up and slow-down of a smooth flight
        is taken to be, when acceleration rather than cruise speed sets the arrival time: from
        1 (the trapezoid, which no smooth flight achieves) to 5.
    repair_sweeps:
        Rounds after the prioritised deconfliction in which every drone is rescheduled again
        against every drone it comes close to, earlier or later (see
        :func:`deconflict_waypoints`); the planner's recovery ladder turns them on.  At most
        :data:`MAX_REPAIR_SWEEPS` (the rounds stop once they move no drone).
    keep_lane_entries:
        Keep the entry pieces shared out to the drones of each narrow lane through the
        rest of the deconfliction, instead of taking them as its starting schedule only
        (see :func:`deconflict_waypoints`); the planner turns it on for every attempt after
        one on which a lane was crowded.
    parting_lanes:
        Also take narrow segments that start at one waypoint and part only at their ends as
        one lane (see :func:`deconflict_waypoints`); the planner turns it on for every
        attempt after the first, for the lanes of the drones the attempt before failed on.
    """

    piece_duration: float = 2.0
    min_pieces: int = 4
    max_pieces: int = 80
    ramp: float = 2.0
    repair_sweeps: int = 0
    keep_lane_entries: bool = False
    parting_lanes: bool = False

    def __post_init__(self) -> None:
        check(self, piece_duration=positive(), max_pieces=whole(1, MAX_PIECES),
              min_pieces=whole(1, self.max_pieces, why="at most max_pieces"),
              ramp=real(1.0, 5.0), repair_sweeps=whole(0, MAX_REPAIR_SWEEPS),
              keep_lane_entries=flag(), parting_lanes=flag())


@dataclass(frozen=True)
class TimeGrid:
    """The shared time grid.

    Attributes
    ----------
    arrival_time:
        Common arrival time T [s].
    breaks:
        (K + 1,) piece boundaries [s], uniform on [0, T] (a drone's program on merged pieces
        of its own, :func:`~swarmsync.trajopt.coarse_problem`, has a grid of unequal ones).
    segment:
        (N, K) index of the path segment (corridor) each drone's piece belongs to.
    """

    arrival_time: float
    breaks: np.ndarray
    segment: np.ndarray

    @property
    def n_pieces(self) -> int:
        return len(self.breaks) - 1

    @property
    def piece_duration(self) -> float:
        return float(self.breaks[1] - self.breaks[0])


@dataclass
class CloseRuns:
    """What :func:`deconflict_waypoints` finds of a fleet's paths that no grid changes: the
    samples of the paths and, for every sample, the other drones' samples close to it (as
    runs along their segments).  A caller that deconflicts the same paths and radii again
    (the planner's attempts) keeps one and passes it to every call: the first call that
    needs them fills it in.  At 256 drones the runs take 0.85 s to find.

    Attributes
    ----------
    samples:
        :func:`_path_samples` of the paths, or ``None`` until found.
    runs:
        :func:`_close_runs` of those samples, or ``None`` until found.
    earlier:
        The runs against earlier-ranked drones only (:func:`_close_runs` with ``pos``): all
        that a call without repair rounds reads, found when no call has needed ``runs``
        yet.  At 256 drones they are half the runs, in half the time.
    """

    samples: tuple[np.ndarray, ...] | None = None
    runs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    earlier: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None


def min_duration(
    length: float, max_speed: float, max_acceleration: float, ramp: float = 1.0
) -> float:
    """Least time [s] to fly ``length`` [m] rest to rest.

    With ``ramp = 1`` this is the trapezoidal profile (``L / v + v / a``, or ``2 sqrt(L / a)``
    when top speed is never reached); ``ramp > 1`` gives each speed-up and slow-down ``ramp``
    times longer, as a smooth (continuous-acceleration) flight needs.
    """
    v, a = max_speed, max_acceleration
    if length >= v * v / a:
        return length / v + ramp * v / a
    return (1.0 + ramp) * float(np.sqrt(length / a))


def peak_speed_needed(length: float, duration: float, max_acceleration: float) -> float:
    """Least peak speed [m/s] that covers ``length`` rest to rest in ``duration``.

    With a trapezoidal speed profile at acceleration ``a``: ``L = v (T - v / a)``, so
    ``v = (a T - sqrt(a^2 T^2 - 4 a L)) / 2``; ``inf`` when no speed suffices.
    """
    a, t = max_acceleration, duration
    disc = a * a * t * t - 4.0 * a * length
    if disc < 0:
        return float("inf")
    return 0.5 * (a * t - np.sqrt(disc))


def allocate_pieces(lengths: np.ndarray, n_pieces: int, last: int = 1) -> np.ndarray:
    """Spread ``n_pieces`` over segments in proportion to ``lengths``, at least one each.

    The last segment gets at least ``last`` pieces (two leave the piece before a fixed
    arrival manoeuvre in the same corridor as the manoeuvre).  Returns the (n_pieces,)
    segment index of every piece, non-decreasing.
    """
    lengths = np.asarray(lengths, dtype=float)
    m = len(lengths)
    floor = np.ones(m, dtype=int)
    floor[-1] = max(1, last)
    if floor.sum() > n_pieces:
        raise ValueError("more segments than pieces")
    return np.repeat(np.arange(m), _spread(lengths, floor, n_pieces))


def _spread(lengths: np.ndarray, floor: np.ndarray, n_pieces: int) -> np.ndarray:
    """Piece counts of segments: ``floor`` each, and the rest of ``n_pieces`` (at least
    ``floor.sum()``) in proportion to ``lengths``, by largest remainders (ties to the
    earlier segment, for determinism)."""
    m = len(lengths)
    total = float(lengths.sum())
    spare = n_pieces - int(floor.sum())
    share = lengths / total * spare if total > 0 else np.full(m, spare / m)
    count = floor + np.floor(share).astype(int)
    rest = n_pieces - count.sum()
    order = np.lexsort((np.arange(m), -(share - np.floor(share))))
    count[order[:rest]] += 1
    return count


def build_time_grid(
    path_lengths: list[np.ndarray],
    cruise_speed: float,
    max_speed: float,
    max_acceleration: float,
    arrival_time: float | None = None,
    options: TimingOptions | None = None,
    drone_ids: list[str] | None = None,
    goal_ids: list[str] | None = None,
) -> TimeGrid:
    """The common arrival time and the shared grid (stage 5).

    Parameters
    ----------
    path_lengths:
        Per drone, the (S_i,) lengths [m] of its path segments.
    cruise_speed, max_speed, max_acceleration:
        Fleet limits [m/s], [m/s], [m/s^2].
    arrival_time:
        Forced common arrival time [s], or ``None`` for longest path / cruise speed.

    Raises
    ------
    InfeasiblePlanError
        When a forced arrival time cannot be met within the limits; the message names the
        drone and the speed it would need.
    """
    opt = options or TimingOptions()
    totals = np.array([float(np.sum(s)) for s in path_lengths])
    if arrival_time is not None:
        t_arr = float(arrival_time)
    else:
        # Short flights are bound by acceleration, not cruise speed: never plan a common time
        # shorter than the limits allow the longest of them (the pipeline reports the change).
        quickest = max(min_duration(float(x), max_speed, max_acceleration, opt.ramp)
                       for x in totals)
        t_arr = max(float(totals.max() / cruise_speed), quickest, 1e-3)
    for i, length in enumerate(totals):
        need = peak_speed_needed(float(length), t_arr, max_acceleration)
        if need > max_speed:
            who = drone_ids[i] if drone_ids else f"drone {i}"
            goal = f" reach {goal_ids[i]}" if goal_ids else " arrive"
            shown = "no finite speed suffices" if not np.isfinite(need) else f"needs {need:.1f} m/s"
            raise InfeasiblePlanError(
                f"max_speed {max_speed:g} m/s cannot let {who}{goal} by arrival_time "
                f"{t_arr:g} s along its {length:.0f} m path ({shown} with max_acceleration "
                f"{max_acceleration:g} m/s^2); raise arrival_time or the limits",
                stage="timing",
                constraint="limits",
                drones=[who],
            )
    n_seg = max(len(s) for s in path_lengths)
    target = max(opt.piece_duration, t_arr / opt.max_pieces)
    k = max(opt.min_pieces, int(np.ceil(t_arr / target - 1e-9)), n_seg + 2)
    breaks = np.linspace(0.0, t_arr, k + 1)
    segment = np.stack([allocate_pieces(s, k, last=2) for s in path_lengths])
    return TimeGrid(arrival_time=t_arr, breaks=breaks, segment=segment)


def _path_samples(paths: list[np.ndarray], step: float) -> tuple[np.ndarray, ...]:
    """Points every ``step`` [m] (or closer) along every path, start and arrival excluded.

    Returns (P, 2) points, (P,) owner drone, (P,) segment index and (P,) fraction of the
    segment's length at which each point lies, and the number of parts each segment is cut
    into (drone by drone, segment by segment): the points of a segment of ``n`` parts lie at
    fractions ``q / n``, ``q = 1, ..., n`` (``n - 1`` on the last segment), in order.
    """
    pts, owner, segs, fracs, parts = [], [], [], [], []
    for i, p in enumerate(paths):
        for k in range(len(p) - 1):
            length = float(np.linalg.norm(p[k + 1] - p[k]))
            n = max(1, int(np.ceil(length / step)))
            parts.append(n)
            f = np.arange(n + 1) / n
            if k > 0:
                f = f[1:]  # the waypoint itself is the end of the segment before
            if k == len(p) - 2:
                f = f[:-1]  # arrival points are checked apart by the assignment
            if k == 0:
                f = f[1:]  # starts are apart by validation
            pts.append(p[k] + f[:, None] * (p[k + 1] - p[k]))
            owner.append(np.full(len(f), i))
            segs.append(np.full(len(f), k))
            fracs.append(f)
    return (np.vstack(pts) if pts else np.zeros((0, 2)), np.concatenate(owner).astype(int),
            np.concatenate(segs).astype(int), np.concatenate(fracs), np.array(parts, dtype=int))


def _interval(c0: np.ndarray, c1: np.ndarray, lo: np.ndarray | float,
              hi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """The interval of ``u`` where ``lo <= c0 + c1 u <= hi``, elementwise (empty: low > high)."""
    flat = np.abs(c1) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        u1, u2 = (lo - c0) / c1, (hi - c0) / c1
    inside = (c0 >= lo) & (c0 <= hi)
    low = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(u1, u2))
    high = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(u1, u2))
    return low, high


def _disk_interval(rel: np.ndarray, d: np.ndarray, r2: np.ndarray | float,
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The interval of ``u`` where ``|rel + u d|^2 < r2``, row by row (empty: low > high)."""
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", rel, d)
    c = np.einsum("ij,ij->i", rel, rel) - r2
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        low, high = (-b - root) / a, (-b + root) / a
    still = a <= 0.0  # no motion: everywhere or nowhere
    low = np.where(still, np.where(c < 0.0, -np.inf, np.inf), low)
    high = np.where(still, np.where(c < 0.0, np.inf, -np.inf), high)
    empty = (disc < 0.0) & ~still
    return np.where(empty, np.inf, low), np.where(empty, -np.inf, high)


#: Points tried at once by :func:`_close_runs`: its arrays then stay in the caches (the
#: 256-drone benchmark's runs in 0.41 s instead of 0.57-0.60 s with 2^19, 64 drones' in
#: 21 ms instead of 27-29 ms; the same runs).
_RUN_CHUNK = 1 << 16

#: How near [points] a root of :func:`_close_runs` must come to a whole point for the point
#: itself to be measured.  Rounding moves a root by about 1e-8 at worst (a tangent, where
#: the root's square root is small); a reach of 2.5 steps makes roots fall within a hundredth
#: of a point of whole ones at every shared roadmap edge (the points of one segment lie
#: almost exactly 5 points apart on the other's), so a wider doubt measures half the runs.
_ROOT_DOUBT = 1e-4


def _close_runs(paths: list[np.ndarray], pts: np.ndarray, owner: np.ndarray, segs: np.ndarray,
                parts: np.ndarray, radii: np.ndarray, step: float,
                pos: np.ndarray | None = None, poll: Callable[[], None] | None = None,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The close points of other drones of every path point, as runs along their segments.

    A point of drone ``i`` and one of drone ``j != i`` (of :func:`_path_samples`, with its
    ``parts``) are close when they are nearer than ``r_i + r_j + step``.  Along one segment
    of ``j`` the points close to a given point are consecutive (the distance to a point
    moving along a line is convex): each (point, segment of another drone) is one run, its
    first and last close point.  Segments that come within reach of each other are found by
    a coarse search, and on each such pair only the points of one segment near the other are
    tried (the line through it meets the other's reach in one interval), so the close pairs
    themselves are never listed: at 256 drones they are 26 million, their runs a tenth.

    Returns (R,) arrays: the point, the other drone's segment (numbered over every drone's
    segments in order), and the first and last point of the run (indices into ``pts``),
    in the order of the point's segment, the other segment, then the point (so drone by
    drone).  With ``pos`` (each drone's place in the order of priority), only the runs
    against drones placed before the point's: those of all the runs, in the same order.
    ``poll``, when given, is called after each chunk of points tried (what it raises ends
    the call: at 512 drones the runs take about 3 s).
    """
    none = np.zeros(0, dtype=np.int64)
    reach = 2.0 * float(np.max(radii)) + step
    uniform = bool(np.all(radii == radii[0]))
    # the segments, numbered over the drones in order; segment g holds the points
    # first[g] + q - 1 at fractions q / parts[g], q = 1 .. count[g]
    seg_owner = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(paths)])
    seg_start = np.concatenate([p[:-1] for p in paths])
    seg_along = np.concatenate([np.diff(p, axis=0) for p in paths])
    n_seg = len(seg_owner)
    base = np.concatenate([[0], np.cumsum([len(p) - 1 for p in paths])])
    seg_of = base[owner] + segs
    first = np.searchsorted(seg_of, np.arange(n_seg))
    count = np.bincount(seg_of, minlength=n_seg)
    # coarse points at most `coarse_step` apart along each segment with points: two points
    # nearer than the reach lie within half a coarse step of coarse ones nearer than the reach
    # plus a coarse step (four reaches: at 256 drones, 0.75 million coarse pairs instead of 3
    # million at one, for 9 % more segment pairs to try)
    coarse_step = 4.0 * reach
    used = np.flatnonzero(count > 0)
    length = np.linalg.norm(seg_along[used], axis=1)
    cuts = np.maximum(1, np.ceil(length / coarse_step).astype(int))
    label = np.repeat(used, cuts + 1)
    at = np.arange(len(label)) - np.repeat(np.cumsum(cuts + 1) - (cuts + 1), cuts + 1)
    frac = at / np.repeat(cuts, cuts + 1)
    coarse = seg_start[label] + frac[:, None] * seg_along[label]
    pairs = cKDTree(coarse).query_pairs(reach + coarse_step, output_type="ndarray")
    if len(pairs) == 0:
        return none, none, none, none
    g1, g2 = label[pairs[:, 0]], label[pairs[:, 1]]
    apart = seg_owner[g1] != seg_owner[g2]
    g1, g2 = np.minimum(g1[apart], g2[apart]), np.maximum(g1[apart], g2[apart])
    both = np.unique(g1 * n_seg + g2)
    g1, g2 = both // n_seg, both % n_seg
    # each pair both ways, by the first segment (so the runs come drone by drone)
    own, oth = np.concatenate([g1, g2]), np.concatenate([g2, g1])
    by_own = np.argsort(own * n_seg + oth)
    own, oth = own[by_own], oth[by_own]
    if pos is not None:
        before = pos[seg_owner[oth]] < pos[seg_owner[own]]
        own, oth = own[before], oth[before]
    # the part of `own` within the reach of segment `oth` (a capsule: a strip and two
    # disks), as an interval of its fraction; then its points, one more either side
    a0, d = seg_start[own], seg_along[own]
    b0, e = seg_start[oth], seg_along[oth]
    e_len = np.linalg.norm(e, axis=1)
    t = e / np.maximum(e_len, 1e-12)[:, None]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    rel = a0 - b0
    lo1, hi1 = _interval(np.einsum("ij,ij->i", rel, t), np.einsum("ij,ij->i", d, t), 0.0, e_len)
    lo2, hi2 = _interval(np.einsum("ij,ij->i", rel, nrm), np.einsum("ij,ij->i", d, nrm),
                         -reach, reach)
    strip_lo, strip_hi = np.maximum(lo1, lo2), np.minimum(hi1, hi2)
    lo3, hi3 = _disk_interval(rel, d, reach * reach)
    lo4, hi4 = _disk_interval(rel - e, d, reach * reach)
    lows = np.stack([strip_lo, lo3, lo4])
    highs = np.stack([strip_hi, hi3, hi4])
    hit = lows <= highs
    u_lo = np.where(hit, lows, np.inf).min(axis=0)
    u_hi = np.where(hit, highs, -np.inf).max(axis=0)
    keep = (u_lo <= 1.0) & (u_hi >= 0.0)  # (the whole line: a segment of no length)
    own, oth, u_lo, u_hi = own[keep], oth[keep], u_lo[keep], u_hi[keep]
    if len(own) == 0:
        return none, none, none, none
    q_lo = np.maximum(np.floor(np.maximum(u_lo, 0.0) * parts[own]).astype(np.int64), 1)
    q_hi = np.minimum(np.ceil(np.minimum(u_hi, 1.0) * parts[own]).astype(np.int64) + 1,
                      count[own])
    n_try = np.maximum(q_hi - q_lo + 1, 0)
    origin = first[own] + q_lo - 1  # the first point of own to try
    a_len = np.einsum("ij,ij->i", seg_along, seg_along)
    scale = np.divide(parts, a_len, out=np.zeros(len(a_len)), where=a_len > 0.0)
    index = np.int32 if len(pts) < 1 << 31 else np.int64

    def runs_of(pair: slice) -> tuple[np.ndarray, ...]:
        """The runs of the segment pairs ``pair`` (a slice of them, in order)."""
        tries = n_try[pair]
        point = (np.repeat(origin[pair], tries) + np.arange(int(tries.sum()))
                 - np.repeat(np.cumsum(tries) - tries, tries))
        other = np.repeat(oth[pair], tries)
        # the close points of other: q = parts v at the roots v of |rel - v e|^2 = bound; a
        # root within _ROOT_DOUBT of a whole q is settled on the points themselves
        bound = (np.full(len(point), np.nextafter(reach, 0.0) ** 2) if uniform
                 else (radii[owner[point]] + radii[seg_owner[other]] + step) ** 2)
        rx = pts[point, 0] - seg_start[other, 0]
        ry = pts[point, 1] - seg_start[other, 1]
        b = rx * seg_along[other, 0] + ry * seg_along[other, 1]
        c = rx * rx + ry * ry - bound
        disc = b * b - a_len[other] * c
        # (a segment of no length: its one point is close or not)
        ok = (disc >= 0.0) & ((a_len[other] > 0.0) | (c < 0.0))
        point, other, bound, b, disc = point[ok], other[ok], bound[ok], b[ok], disc[ok]
        root = np.sqrt(disc)
        lo_q = (b - root) * scale[other]
        hi_q = (b + root) * scale[other]
        still = a_len[other] <= 0.0
        lo_q[still], hi_q[still] = 1.0, np.inf
        top, start_i = count[other], first[other] - 1  # point q of segment g: first[g] + q - 1
        lo_i = np.maximum(np.ceil(lo_q - _ROOT_DOUBT), 1.0).astype(np.int64) + start_i
        hi_i = np.minimum(np.floor(hi_q + _ROOT_DOUBT), top).astype(np.int64) + start_i
        lo_sure = np.maximum(np.ceil(lo_q + _ROOT_DOUBT), 1.0).astype(np.int64) + start_i
        hi_sure = np.minimum(np.floor(hi_q - _ROOT_DOUBT), top).astype(np.int64) + start_i
        for loose, sure in ((lo_i, lo_sure), (hi_i, hi_sure)):
            doubt = np.flatnonzero((loose != sure) & (lo_i <= hi_i))
            gap = pts[point[doubt]] - pts[loose[doubt]]
            d2 = gap[:, 0] * gap[:, 0] + gap[:, 1] * gap[:, 1]
            far = ~(d2 <= bound[doubt] if uniform else d2 < bound[doubt])
            loose[doubt[far]] = sure[doubt[far]]
        ok = lo_i <= hi_i
        return (point[ok].astype(index), other[ok].astype(index), lo_i[ok].astype(index),
                hi_i[ok].astype(index))

    # in chunks of about _RUN_CHUNK points to try (at 256 drones, 5.7 million in all)
    ends = np.searchsorted(np.cumsum(n_try), np.arange(_RUN_CHUNK, int(n_try.sum()), _RUN_CHUNK))
    edges = np.unique([0, *(ends + 1).tolist(), len(own)])
    chunks = []
    for lo, hi in itertools.pairwise(edges.tolist()):
        chunks.append(runs_of(slice(lo, hi)))
        if poll is not None:
            poll()
    point, other, lo_i, hi_i = (np.concatenate(x) for x in zip(*chunks, strict=True))
    return point, other, lo_i, hi_i


def flown_passage_times(cps: np.ndarray, path: np.ndarray, piece_segment: np.ndarray,
                        seg: np.ndarray, frac: np.ndarray, h: float,
                        per_piece: int = 16) -> np.ndarray:
    """Times [s] at which a flight passes the points at fraction ``frac`` of segments ``seg``
    of its ``path``: the flight's (K, n + 1, 2) Bezier control points on pieces of ``h``
    [s], each piece flown in the corridor of its segment ``piece_segment``.

    Each sample of a piece is projected on the nearest of its segment and the two next to
    it (a piece may reach past its segment's ends: the corridors overlap there), and the
    progress along the path they give (made monotone) is inverted at the points.  A flight
    is free to pass a waypoint away from the breakpoint between its segments, and does: at
    64 drones the least-jerk model of :func:`_smooth_passage_times` puts passages seconds
    away from where the flights put them (median 1.7 s, and 4-10 s at the pairs that could
    not be separated).
    """
    n_k, n_c = cps.shape[0], cps.shape[1]
    tau = np.arange(per_piece) / per_piece
    pos = np.einsum("tj,kjd->ktd", bernstein(n_c - 1, tau), cps)  # (K, T, 2)
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    start = np.concatenate([[0.0], np.cumsum(lengths)])
    near = np.clip(np.asarray(piece_segment)[:, None] + np.arange(-1, 2), 0, len(lengths) - 1)
    a, ab = path[near], path[near + 1] - path[near]  # (K, 3, 2)
    ab2 = np.maximum(np.einsum("ksd,ksd->ks", ab, ab), 1e-12)
    rel = pos[:, :, None, :] - a[:, None, :, :]  # (K, T, 3, 2)
    u = np.clip(np.einsum("ktsd,ksd->kts", rel, ab) / ab2[:, None, :], 0.0, 1.0)
    off = rel - u[..., None] * ab[:, None, :, :]
    best = np.argmin(np.einsum("ktsd,ktsd->kts", off, off), axis=2)  # (K, T)
    seg_of = np.take_along_axis(np.broadcast_to(near[:, None, :], u.shape), best[..., None],
                                axis=2)[..., 0]
    u_of = np.take_along_axis(u, best[..., None], axis=2)[..., 0]
    progress = np.maximum.accumulate((start[seg_of] + u_of * lengths[seg_of]).ravel())
    times = (np.arange(n_k)[:, None] + tau[None, :]).ravel() * h
    arc = start[seg] + frac * lengths[seg]
    return np.interp(arc, progress + 1e-9 * np.arange(len(progress)), times)


def _passage_times(counts: np.ndarray, seg: np.ndarray, frac: np.ndarray, h: float) -> np.ndarray:
    """Times [s] at which a drone whose segments have ``counts`` pieces passes the points at
    fraction ``frac`` of segments ``seg``, at constant speed within each segment (linear in
    ``counts``)."""
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return h * (first[seg] + frac * counts[seg])


def _smooth_passage_times(counts: np.ndarray, lengths: np.ndarray, seg: np.ndarray,
                          frac: np.ndarray, h: float, sub: int = 4,
                          acceleration_weight: float = 0.0) -> np.ndarray:
    """Like :func:`_passage_times`, but for the motion the trajectory program will roughly
    produce: the least-jerk progress along the path, from rest to rest, through every
    waypoint at the first breakpoint of its segment.

    A drone does not fly its first and last segments at their mean speed (a long first leg
    is flown slowly at first, fast at its end), so constant-speed times can be off by many
    seconds there.  The progress ``s(t)`` is the least sum of squared third differences on
    ``sub`` samples per piece (a discrete quintic spline), solved as one small banded system.
    With ``acceleration_weight`` w [s^2] (the trajectory programs' cost ``int |j|^2 + w |a|^2
    dt``, :attr:`~swarmsync.pipeline.PlannerOptions.acceleration_weight`) the progress
    minimises the same sum, with ``w`` times the squared second differences (scaled by the
    samples' spacing squared, to the same units).
    """
    n = sub * int(counts.sum())
    if float(lengths.sum()) <= 1e-9 or n < 8:
        return _passage_times(counts, seg, frac, h)
    # (w int |a|^2 dt against int |j|^2 dt, in squared differences of samples dt apart)
    x = _least_jerk_progress(counts, lengths, sub, acceleration_weight * (h / sub) ** 2)
    prog = np.maximum.accumulate(x) + 1e-9 * np.arange(n + 1)  # monotone for the inverse
    arc = np.concatenate([[0.0], np.cumsum(lengths)])[seg] + frac * lengths[seg]
    return np.interp(arc, prog, (h / sub) * np.arange(n + 1))


def _least_jerk_progress(counts: np.ndarray, lengths: np.ndarray, sub: int,
                         second: float = 0.0) -> np.ndarray:
    """The progress [m] along a path of segments ``lengths`` flown in ``counts`` pieces, at
    ``sub`` samples per piece (``sub * sum(counts) + 1`` of them, the first at rest at 0 and
    the last at rest at the end): the least sum of squared third differences, plus
    ``second`` times that of the second differences, with waypoint ``p`` at sample
    ``sub * sum(counts[:p])`` (:func:`_smooth_passage_times`)."""
    total = float(lengths.sum())
    n = sub * int(counts.sum())
    fixed = np.zeros(n + 1, dtype=bool)
    value = np.zeros(n + 1)
    fixed[[0, 1, 2, n - 2, n - 1, n]] = True  # rest at both ends
    value[[n - 2, n - 1, n]] = total
    at = sub * np.cumsum(counts)[:-1]
    fixed[at] = True
    value[at] = np.cumsum(lengths)[:-1]
    # third differences d3 x (rows r: x[r + 3] - 3 x[r + 2] + 3 x[r + 1] - x[r]); least squares
    # in the free samples.  Their normal matrix is the free rows and columns of d3' d3, which
    # is banded (lags 0-3), and stays banded (lags 0-3) in the free samples' order
    # (and, with ``second``, its second differences d2 x: x[r + 2] - 2 x[r + 1] + x[r])
    bands = [(np.array([-1.0, 3.0, -3.0, 1.0]), 1.0)]
    if second:
        bands.append((np.array([1.0, -2.0, 1.0]), second))
    free = np.flatnonzero(~fixed)
    gram = np.zeros((4, n + 1))  # gram[l, i] = (d3' d3 + second d2' d2)[i, i + l]
    for taps, weight in bands:
        m = len(taps)
        for lag in range(m):
            for t in range(m - lag):  # row r = i - t meets sample i at tap t, i + lag at t + lag
                gram[lag, t : n + 2 - m + t] += weight * taps[t] * taps[t + lag]
    pos = np.full(n + 1, -1)
    pos[free] = np.arange(len(free))
    normal = np.zeros((4, len(free)))  # upper banded form (LAPACK pbsv)
    for lag in range(4):
        i = free[free + lag <= n]
        j = i + lag
        both = pos[j] >= 0
        i, j = i[both], j[both]
        normal[3 - (pos[j] - pos[i]), pos[j]] = gram[lag, i]
    fixed_part = np.where(fixed, value, 0.0)
    diffs = [fixed_part[3:] - 3.0 * fixed_part[2:-1] + 3.0 * fixed_part[1:-2] - fixed_part[:-3]]
    if second:
        diffs.append(fixed_part[2:] - 2.0 * fixed_part[1:-1] + fixed_part[:-2])
    back = np.zeros(n + 1)  # (d3' d3 + second d2' d2) (fixed part)
    for (taps, weight), diff in zip(bands, diffs, strict=True):
        for t, w in enumerate(taps):
            back[t : n + 2 - len(taps) + t] += weight * w * diff
    grad = -back[free]
    x = value.copy()
    if len(free):
        # LAPACK's banded Cholesky solve, as scipy's solveh_banded calls it, without that
        # wrapper's checks and copies (75 us of a call's 110; the same numbers)
        _, x_free, info = dpbsv(normal, grad, lower=0, overwrite_ab=1, overwrite_b=1)
        if info > 0:
            raise LinAlgError(f"{info}th leading minor not positive definite")
        x[free] = x_free
    return x


#: Fleets smaller than this are rescheduled on one thread: their programs are too small for
#: the thread pool's hand-offs to pay, and the GIL is held for most of each one.  Measured on
#: two cores, one thread against two, on the benchmark's recorded calls: 256 drones, the
#: prioritised pass 1.72-1.94 s against 2.23-2.38 s, with three repair rounds 6.6-6.7 s
#: against 7.2-7.5 s (256 drones seed 4's pass: 1.75-1.79 s against 2.15-2.19 s); 384
#: drones (160 zones, 64 goals), the pass 4.27-4.38 s against 4.20-4.55 s.  (When the
#: programs were slower, two threads gained at 128 drones and up.)
_THREADED_DRONES = 384

#: Whether a repair round skips the drones whose inputs did not move since their last task
#: found nothing to change (the same result; switched off by a test that checks so).
_SKIP_IDLE = True


def deconflict_waypoints(
    paths: list[np.ndarray],
    grid: TimeGrid,
    radii: np.ndarray,
    cruise_speed: float,
    max_speed: float,
    threads: int | None = None,
    sweeps: int = 0,
    widths: list[np.ndarray] | None = None,
    crowded: list[list[int]] | None = None,
    keep_entries: bool = False,
    stop_when_crowded: bool = False,
    prioritised: TimeGrid | None = None,
    prioritised_out: list[TimeGrid] | None = None,
    close: CloseRuns | None = None,
    parting: bool | AbstractSet[int] = False,
    flown: np.ndarray | None = None,
    poll: Callable[[], None] | None = None,
    acceleration_weight: float = 0.0,
) -> tuple[TimeGrid, int]:
    """Stagger drones whose paths would take them through the same place at the same time
    (a deconfliction step before the trajectory program).

    With the shared grid, a drone passes waypoint ``p`` of its path at the first breakpoint
    of segment ``p``; the optimiser cannot move a passage by much more than a piece.  Two
    drones whose paths come within ``r_i + r_j`` of each other -- through the same roadmap
    node, or where string-pulled paths cross or merge inside one gap between zones, often at
    shallow angles and in the middle of segments -- and that are scheduled there less than
    ``(r_i + r_j) / cruise_speed`` plus one piece apart could only pass side by side (or one
    overtakes the other).  In a narrow passage the corridors are slivers: no normal sequence
    separates the two and the joint program is infeasible.

    Passage times come from the least-jerk progress along each path
    (:func:`_smooth_passage_times`), not from constant speed: a long first leg is flown slowly
    at first, and constant-speed times are off by many seconds there.  Drones are taken
    longest path first (the least slack); each is rescheduled against the drones taken before
    it by a small program over integers (:func:`_reschedule`, solved exactly) that picks
    whether it passes before or after each of them and moves the fewest whole pieces between
    its segments.  A segment
    only gives pieces while it can still be flown at ``0.8 max_speed`` with a piece to spare
    (the last leg with two).  Conflicts left (no room) are left to the relative corridors.

    Drones that do not come close wait for each other's schedule only through the drones
    between them; independent ones are rescheduled on ``threads`` threads (default: one per
    CPU, at most 8; fleets of fewer than :data:`_THREADED_DRONES` on one) with the same
    result as one after the other.

    The prioritised pass can leave a drone no room: in a lane that a dozen drones from one
    start area share, the drones taken first spread over the time window and the last one
    finds every slot taken.  Each of ``sweeps`` repair rounds then reschedules every drone
    again, in the same order, against every drone it comes close to (earlier or later), each
    seeing the latest schedules (on threads too, with the result of one after the other);
    the rounds stop early when one changes nothing.

    ``widths`` (per drone, the (S_i,) width [m] of each segment's corridor across it) marks
    narrow lanes, segments several drones share end to end in corridors narrower than
    ``4 max(radii)``: their drones fly them in one count each, kept (:func:`_fix_lanes`), so
    that nobody overtakes where no relative corridor can pass two side by side.  The entries
    of each lane's drones are then shared out together (:func:`_schedule_lanes`: distinct
    entry pieces); a lane whose drones cannot all have one is *crowded*, and its drones are
    appended to ``crowded`` (a list, when given).  The entries are the reschedules' starting
    point; with ``keep_entries`` they are also kept (a drone's rows against the drones of
    its lane, inside the lane, are then dropped: their entries keep them apart).  As a
    starting point only, they plan more of the 64-drone sample (seeds 0-39: 40 / 40, kept
    37 / 40, neither 39 / 40): the reschedules trade a lane entry against the drones that
    join the lane mid-segment or cross it.  The planner keeps them on the attempts after one
    with a crowded lane, where one drone at a time would crowd it again (256 drones, second
    attempt: 10 drones of the three busiest lanes share an entry piece with free entries,
    none with kept ones).  With ``parting`` (``True``, or a set of drones: the lanes that
    have one of them), narrow segments that start at one waypoint and part only at their
    ends (two approach points of one goal, reached through one gap) are one lane too
    (:func:`_share_lanes`): without it, a drone whose segment ends a few metres beyond the
    others' enters their lane by its rows alone, and at 192 drones (seed 7) two such drones
    were left no room on every attempt; with it for the drones of each failed attempt, that
    fleet plans on its fourth.  With ``stop_when_crowded``, a crowded lane ends
    the call there,
    before the reschedules, with ``grid`` unchanged (for a caller that will not use a grid
    with a crowded lane: at 256 drones the reschedules take seconds).

    ``prioritised`` is the grid this function returned without repair rounds for the same
    paths, grid, radii, speeds, ``widths`` and ``keep_entries``: the prioritised pass is
    then taken from it instead of being run again, and only the repair rounds run (the
    planner's attempt at the same arrival time with them; the pass is half of the
    deconfliction's time, 3.7 of 7.5 s at 256 drones).  ``prioritised_out`` (a list, when
    given) receives the grid of the prioritised pass alone, before any repair round: what this
    function returns with ``sweeps=0`` (the planner's attempt at the same arrival time
    without the rounds, after one with them).

    ``close`` (:class:`CloseRuns`, kept by the caller) holds the samples of the paths and
    their close pairs, which do not depend on the grid: calls with the same paths and radii
    find them once (the planner's attempts: 0.85 s a call at 256 drones).  A call without
    repair rounds finds only the runs it reads, against earlier-ranked drones: half of them
    (at 256 drones the deconfliction without rounds takes 2.3 s instead of 3.2 s).

    ``flown`` ((N, K, n + 1, 2) control points) are flights on ``grid``, each piece in the
    corridor of its segment (the planner's per-drone programs of an attempt on it): the
    passage times are then those of the flights (:func:`flown_passage_times`), moved by
    as much as the least-jerk model's move when a schedule changes, and only the repair
    rounds run, from ``grid``.  The flights pass waypoints away from the breakpoints (the
    corridors overlap there), which the model cannot know: at 64 drones (seed 9) two drones
    it scheduled 4.5 s apart at a crossing flew through it 0.8 m apart at one instant.

    ``poll``, when given, is called while the close pairs are found (between chunks of
    them) and after, before each repair round and between the drones' reschedules; what it
    raises ends the call (the planner's time budget: at 512 drones the close pairs take
    about 3 s and the rounds half a minute, and at 1,024 drones the deconfliction 101 s).

    ``acceleration_weight`` [s^2] is the trajectory programs' weight on squared
    acceleration: the least-jerk model of the passages minimises the same cost.

    Returns the new grid and the number of drones whose schedule changed.
    """
    h = grid.piece_duration
    n_seg = [len(p) - 1 for p in paths]
    lengths, counts, least, fixed, entry = _schedules(paths, grid, max_speed)
    original = [c.copy() for c in counts]
    lane_of = [np.full(len(c), -1) for c in counts]
    if widths is not None and len(radii):
        lanes, full = _share_lanes(paths, lengths, widths, counts, least, fixed, entry,
                                   4.0 * float(np.max(radii)), parting)
        if crowded is not None:
            crowded.extend(full)
        if full and stop_when_crowded:
            return grid, 0
        if not keep_entries:  # a starting schedule only: the reschedules may move them
            entry = [np.full(len(c), -1) for c in counts]
        for n_lane, users in enumerate(lanes):
            for i, k in users:
                if entry[i][k] >= 0:
                    lane_of[i][k] = n_lane
    step = 0.5 * float(np.min(radii)) if len(radii) else 1.0
    step = max(step, 1e-3)
    close = close if close is not None else CloseRuns()
    if close.samples is None:
        close.samples = _path_samples(paths, step)
    pts, owner, segs, fracs, parts = close.samples
    if len(pts) == 0:
        return grid, 0
    uniform = bool(np.all(radii == radii[0]))
    # Prioritised: the drones with the longest paths (least slack) keep their schedule; each
    # later one is rescheduled only against those before it, so nothing oscillates.
    rank = np.argsort(-np.array([float(x.sum()) for x in lengths]), kind="stable")
    pos = np.empty(len(paths), dtype=int)
    pos[rank] = np.arange(len(paths))
    # every other drone's points close to each point, as runs along that drone's segments
    # (without repair rounds, only those against earlier-ranked drones are read)
    found = close.runs if close.runs is not None or sweeps > 0 else close.earlier
    if found is None:
        found = _close_runs(paths, pts, owner, segs, parts, radii, step,
                            None if sweeps > 0 else pos, poll)
        if sweeps > 0:
            close.runs = found
        else:
            close.earlier = found
    run_at, run_seg, run_lo, run_hi = found
    if len(run_at) == 0:
        return grid, 0
    if poll is not None:
        poll()
    seg_owner = np.concatenate([np.full(len(p) - 1, i) for i, p in enumerate(paths)])
    run_who = seg_owner[run_seg]

    # samples come drone by drone: drone i's are the slice span[i]; so do the runs
    first = np.searchsorted(owner, np.arange(len(paths) + 1))
    span = [slice(int(first[i]), int(first[i + 1])) for i in range(len(paths))]
    run_owner = owner[run_at]
    cut = np.searchsorted(run_owner, np.arange(len(paths) + 1))
    # a run against an earlier-ranked drone (None: all of them, when only those were found)
    earlier = pos[run_who] < pos[run_owner] if close.runs is not None else None
    del run_owner
    has_lanes = any((e >= 0).any() for e in entry)
    if has_lanes:  # the lane of every segment (-1: none)
        lane_seg = np.concatenate(lane_of)

    def model(i: int, c: np.ndarray) -> np.ndarray:
        return _smooth_passage_times(c, lengths[i], segs[span[i]], fracs[span[i]], h,
                                     acceleration_weight=acceleration_weight)

    # flown on ``grid``: the times of those flights, moved as the model's move with the counts
    shift = None if flown is None else np.concatenate([
        flown_passage_times(flown[i], paths[i], grid.segment[i], segs[span[i]], fracs[span[i]],
                            h) - model(i, original[i]) for i in range(len(paths))])

    def smooth(i: int, c: np.ndarray) -> np.ndarray:
        return model(i, c) if shift is None else model(i, c) + shift[span[i]]

    t_all = np.concatenate([smooth(i, counts[i]) for i in range(len(paths))])  # by owner
    # the earlier-ranked drones each drone comes close to, which it waits for in every pass
    # (see run below), and the reverse
    waits = [set(np.unique(run_who[cut[d] : cut[d + 1]] if earlier is None else
                           run_who[cut[d] : cut[d + 1]][earlier[cut[d] : cut[d + 1]]]).tolist())
             for d in range(len(paths))]
    unblocks: list[list[int]] = [[] for _ in paths]
    for d, w in enumerate(waits):
        for e in w:
            unblocks[e].append(d)

    def task(d: int, both: bool = False) -> np.ndarray | None:
        """Drone d rescheduled against the earlier-ranked drones it comes close to (with
        ``both``, against every one)."""
        runs = slice(cut[d], cut[d + 1])
        at, seg, lo, hi = run_at[runs], run_seg[runs], run_lo[runs], run_hi[runs]
        if not both and earlier is not None:
            pick = earlier[runs]
            at, seg, lo, hi = at[pick], seg[pick], lo[pick], hi[pick]
        mine = span[d]
        if has_lanes:
            # two drones inside one lane are apart by their distinct entries
            same = lane_of[d][segs[at]]
            pick = (same < 0) | (same != lane_seg[seg])
            at, seg, lo, hi = at[pick], seg[pick], lo[pick], hi[pick]
        if len(at) == 0:
            return None
        who = seg_owner[seg]
        need = (np.full(len(at), (radii[d] + radii[0]) / cruise_speed + h) if uniform
                else (radii[d] + radii[who]) / cruise_speed + h)
        # the program is linear in the counts: constant-speed times plus the smooth
        # model's correction at the current counts
        offset = t_all[mine] - _passage_times(counts[d], segs[mine], fracs[mine], h)
        return _reschedule_runs(counts[d], least[d], segs[mine], fracs[mine], offset,
                                at - mine.start, who, lo, hi, t_all, need, h,
                                fixed=fixed[d], entry=entry[d] if has_lanes else None)

    workers = worker_threads(threads)
    # a repair round's task reads the drone's own counts and its neighbours' times; when
    # none of them moved since its task of the round before found nothing to change, it
    # would find nothing again.  Logical time: a drone's task in round r is at
    # r * N + its rank, whichever thread runs it (the result is that of the serial order).
    neighbours = [np.unique(run_who[cut[d] : cut[d + 1]]) if sweeps > 0 else run_who[:0]
                  for d in range(len(paths))]
    moved_at = np.full(len(paths), -1, dtype=np.int64)  # logical time of the last change
    idle_in = np.full(len(paths), -2, dtype=np.int64)  # last repair round it changed nothing
    rounds = 0
    # drones with rows against earlier-ranked drones, and against any
    rows_of = np.bincount(owner[run_at if earlier is None else run_at[earlier]],
                          minlength=len(paths)) > 0
    rows_both = cut[1:] > cut[:-1]

    def run(both: bool) -> bool:
        """One pass over every drone in rank order (the prioritised pass, or with ``both``
        a repair round), on threads (numpy releases the GIL in the large table operations);
        whether any schedule changed.

        Drone d reads the schedules of the drones it comes close to: of the earlier-ranked
        ones as this pass leaves them, of the later-ranked ones as the pass before left
        them (in a repair round; the prioritised pass does not read them).  So d waits for
        its earlier-ranked neighbours and nothing else, and the later-ranked ones wait for
        it: the result is that of the serial order.
        """
        nonlocal rounds
        has_rows = rows_both if both else rows_of
        changed = False
        n = len(paths)
        now = rounds * n

        def settle(d: int, new: np.ndarray | None) -> None:
            nonlocal changed
            if new is not None:
                counts[d] = new
                t_all[span[d]] = smooth(d, new)
                moved_at[d] = now + pos[d]
                changed = True
            elif both:
                idle_in[d] = rounds

        def needed(d: int) -> bool:
            if not has_rows[d]:
                return False
            if not both or idle_in[d] != rounds - 1 or not _SKIP_IDLE:
                return True
            since = now - n + pos[d]  # its task of the round before
            return bool(moved_at[d] >= since or (moved_at[neighbours[d]] >= since).any())

        if workers <= 1 or n < _THREADED_DRONES:  # the serial order itself
            for d in rank.tolist():
                settle(d, task(d, both) if needed(d) else None)
                if poll is not None:
                    poll()
            rounds += 1
            return changed
        pending = [set(w) for w in waits]
        ready = [int(d) for d in rank if not pending[d]]
        running: dict[Future[np.ndarray | None], int] = {}
        with ThreadPoolExecutor(max_workers=workers) as pool:
            while ready or running:
                for d in ready:  # all inputs of d are final: read them now
                    running[pool.submit(task, d, both) if needed(d) else _done(None)] = d
                ready = []
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                if poll is not None:
                    poll()  # (the pool waits for the tasks running)
                for fut in sorted(finished, key=lambda f: pos[running[f]]):
                    d = running.pop(fut)
                    settle(d, fut.result())
                    for e in unblocks[d]:
                        pending[e].discard(d)
                        if not pending[e]:
                            ready.append(e)
        rounds += 1
        return changed

    # the prioritised pass; or its result, as given (the same counts, and the times they
    # give); or, from flights, none (the schedules flown are the start)
    if prioritised is not None and flown is None:
        for i in range(len(paths)):
            given = np.bincount(prioritised.segment[i], minlength=n_seg[i])
            if not np.array_equal(given, counts[i]):
                counts[i] = given
                t_all[span[i]] = smooth(i, given)
    elif flown is None:
        run(False)
    if prioritised_out is not None:
        prioritised_out.append(_grid_of(grid, counts))
    for _ in range(sweeps):
        if poll is not None:
            poll()  # (the planner's time budget: it raises when spent)
        if not run(True):
            break
    moved = sum(not np.array_equal(c, b) for c, b in zip(counts, original, strict=True))
    return _grid_of(grid, counts), moved


def _schedules(paths: list[np.ndarray], grid: TimeGrid, max_speed: float) -> tuple[
        list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Per drone: its segments' lengths, their counts on ``grid``, their least counts (flown
    at 0.8 ``max_speed`` with a piece to spare; two more on the last leg, the arrival
    manoeuvre), and no segment fixed and no entry kept yet (the deconfliction's start)."""
    h = grid.piece_duration
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    counts = [np.bincount(grid.segment[i], minlength=len(p) - 1) for i, p in enumerate(paths)]
    least = []
    for i in range(len(paths)):
        lo = np.ceil(lengths[i] / (0.8 * max_speed * h) - 1e-9).astype(int) + 1
        lo[-1] = max(lo[-1] + 1, 2)
        least.append(lo)
    fixed = [np.zeros(len(c), dtype=bool) for c in counts]
    entry = [np.full(len(c), -1) for c in counts]
    return lengths, counts, least, fixed, entry


def crowded_lanes(paths: list[np.ndarray], grid: TimeGrid, radii: np.ndarray,
                  max_speed: float, widths: list[np.ndarray],
                  parting: bool | AbstractSet[int] = False) -> list[list[int]]:
    """The drones of every narrow lane that has fewer entry pieces than drones on ``grid``,
    the most used first: the check :func:`deconflict_waypoints` makes first (with
    ``widths`` and ``parting``), alone (milliseconds at 256 drones)."""
    if not len(radii):
        return []
    lengths, counts, least, fixed, entry = _schedules(paths, grid, max_speed)
    return _share_lanes(paths, lengths, widths, counts, least, fixed, entry,
                        4.0 * float(np.max(radii)), parting)[1]


def parting_joins(paths: list[np.ndarray], radii: np.ndarray, widths: list[np.ndarray],
                  parting: bool | AbstractSet[int]) -> bool:
    """Whether ``parting`` joins any lane that segments shared end to end would not: when it
    does not, :func:`deconflict_waypoints` does the same with it as without it.  (Only a
    joined lane has segments with different end points: the others are split by them.)"""
    if not parting or not len(radii):
        return False
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    groups = _lane_groups(paths, lengths, widths, 4.0 * float(np.max(radii)), parting)
    return any(len({_waypoint(paths[i][k + 1]) for i, k in users}) > 1 for users in groups)


def _grid_of(grid: TimeGrid, counts: list[np.ndarray]) -> TimeGrid:
    """``grid``'s times with every drone's segments flown in ``counts[i]`` pieces each."""
    segment = np.stack([np.repeat(np.arange(len(c)), c) for c in counts])
    return TimeGrid(grid.arrival_time, grid.breaks, segment)


def _share_lanes(paths: list[np.ndarray], lengths: list[np.ndarray], widths: list[np.ndarray],
                 counts: list[np.ndarray], least: list[np.ndarray], fixed: list[np.ndarray],
                 entry: list[np.ndarray], narrow: float,
                 parting: bool | AbstractSet[int] = False,
                 ) -> tuple[list[list[tuple[int, int]]], list[list[int]]]:
    """The narrow lanes (:func:`_lane_groups`) at one pace each (:func:`_fix_lanes`) with
    their entries shared out (:func:`_schedule_lanes`), in place; the lanes, and the drones
    of the crowded ones.

    A lane whose segments end at different points takes in the drones that leave it before
    the others or after them.  Where that crowds it, it is split into the lanes of its
    segments' own end points, and the drones of different ones are kept apart by the
    reschedules' rows instead, as drones that merge into a lane or cross it are: at 128
    drones (seed 11) a lane of four drones took in three more that way and was crowded,
    where the four alone and the three by their rows planned on the first attempt.
    """
    split: set[tuple[int, int]] = set()
    while True:  # on copies: the inputs are written once the lanes are settled
        state = [[x.copy() for x in arrays] for arrays in (counts, least, fixed, entry)]
        groups = _lane_groups(paths, lengths, widths, narrow, parting, split)
        lanes = _fix_lanes(groups, lengths, *state[:3])
        crowded = _schedule_lanes(lanes, lengths, *state)
        mixed = [users for users in crowded
                 if len({_waypoint(paths[i][k + 1]) for i, k in users}) > 1
                 and not split.issuperset(users)]
        if not mixed:
            break
        split.update(u for users in mixed for u in users)
    for arrays, new in zip((counts, least, fixed, entry), state, strict=True):
        for x, y in zip(arrays, new, strict=True):
            x[:] = y
    return lanes, [[i for i, _ in users] for users in crowded]


def _waypoint(point: np.ndarray) -> tuple[float, ...]:
    """A waypoint to the millimetre: the key that paths sharing it have in common."""
    return tuple(np.round(point, 3).tolist())


def _lane_groups(paths: list[np.ndarray], lengths: list[np.ndarray], widths: list[np.ndarray],
                 narrow: float, parting: bool | AbstractSet[int] = False,
                 split: AbstractSet[tuple[int, int]] = frozenset(),
                 ) -> list[list[tuple[int, int]]]:
    """The narrow lanes: segments in corridors narrower than ``narrow`` [m] that start at
    the same waypoint and head the same way, each as its (drone, segment) pairs.

    Two such segments are one lane while they stay within ``narrow / 2`` (the largest
    separation of two drones) of each other all along the shorter one: the drones cannot
    pass there, even where their segments end at different points (two approach points of
    one goal, reached through one gap between zones).  Lanes are the connected sets of such
    pairs.  Without ``parting`` (or, when ``parting`` is a set of drones, for lanes that
    have none of them), and for lanes with a segment in ``split``, they are split by end
    point: the lanes of segments shared end to end.  The lanes come in the order of their
    first (drone, segment).
    """
    by_start: dict[tuple[float, ...], list[tuple[int, int]]] = {}
    for i, p in enumerate(paths):
        for k in range(len(p) - 1):
            if widths[i][k] < narrow and lengths[i][k] > 1e-9:
                by_start.setdefault(_waypoint(p[k]), []).append((i, k))
    groups: list[list[tuple[int, int]]] = []
    for users in by_start.values():
        if len(users) < 2:
            continue
        length = np.array([lengths[i][k] for i, k in users])
        u = np.array([paths[i][k + 1] - paths[i][k] for i, k in users]) / length[:, None]
        cross = np.abs(u[:, None, 0] * u[None, :, 1] - u[:, None, 1] * u[None, :, 0])
        along = u @ u.T > 0.0
        shorter = np.minimum(length[:, None], length[None, :])
        near = along & (cross * shorter < 0.5 * narrow)
        _, label = connected_components(sp.csr_matrix(near), directed=False)
        for c in np.unique(label):
            members = [users[m] for m in np.flatnonzero(label == c)]
            joined = parting if isinstance(parting, bool) else any(
                i in parting for i, _ in members)
            if joined and split.isdisjoint(members):
                parts = [members]
            else:
                by_end: dict[tuple[float, ...], list[tuple[int, int]]] = {}
                for i, k in members:
                    by_end.setdefault(_waypoint(paths[i][k + 1]), []).append((i, k))
                parts = list(by_end.values())
            groups.extend(m for m in parts if len(m) > 1)
    return sorted(groups, key=min)


def _fix_lanes(groups: list[list[tuple[int, int]]], lengths: list[np.ndarray],
               counts: list[np.ndarray], least: list[np.ndarray], fixed: list[np.ndarray],
               ) -> list[list[tuple[int, int]]]:
    """Give every drone of a narrow lane (``groups``, from :func:`_lane_groups`) the same
    pace on it, and keep its count there (in place).

    Drones that fly a lane at different speeds overtake inside it, which no relative corridor
    can separate; at one pace (pieces per metre) they cross it in the same time, so the
    order in which they enter is the order in which they leave, and the deconfliction only
    chooses when each enters.  On a lane whose segments are one (the same two waypoints,
    in the same order) that is one count: the largest of their least counts.  The lane is
    flown as fast as the slowest-allowed of them may (near 0.8 ``max_speed``), which
    leaves each drone the most pieces to choose its entry with (at cruise speed instead, the
    64-drone sample planned 18 / 20 instead of 19 / 20).  A segment of another length gets
    that pace rounded to whole pieces (never below its least count); two segments that the
    rounding would move half a piece or more apart over the shorter one cannot share the
    lane, and the one at odds with most others keeps its own count.  The other segments
    share the rest of a drone's pieces in proportion to their lengths, above their least
    counts; a drone whose other segments cannot take them keeps its own.  Returns the
    lanes, each as its drones' (drone, segment) pairs (only lanes that two drones or more
    fly at one pace).
    """
    kept: list[list[tuple[int, int]]] = []
    for users in groups:
        length = np.array([lengths[i][k] for i, k in users])
        pace = max(int(least[i][k]) / lengths[i][k] for i, k in users)
        count = np.maximum([int(least[i][k]) for i, k in users],
                           np.round(pace * length - 1e-9)).astype(int)
        # how far two of them drift apart over the shorter segment [pieces]: less than half
        # a piece, or the one that drifts from most others keeps its own count
        drift = (np.minimum(length[:, None], length[None, :])
                 * np.abs(count[:, None] / length[:, None] - count[None, :] / length[None, :]))
        keep = np.ones(len(users), dtype=bool)
        while True:
            bad = ((drift >= 0.5) & keep[:, None] & keep[None, :]).sum(axis=1)
            if not bad.any():
                break
            keep[int(np.argmax(bad))] = False
        want_k = {u: int(c) for u, c, k in zip(users, count, keep, strict=True) if k}
        users = [u for u in users if u in want_k]
        mine = []
        for i, k in users:
            want = counts[i].copy()
            want[k] = want_k[(i, k)]
            free = ~fixed[i]
            free[k] = False
            rest = int(counts[i].sum()) - int(want[~free].sum())
            if not free.any() or rest < int(least[i][free].sum()):
                continue
            want[free] = _spread(lengths[i][free], least[i][free], rest)
            counts[i][:] = want
            least[i][k] = want_k[(i, k)]
            fixed[i][k] = True
            mine.append((i, k))
        if len(mine) > 1:
            kept.append(mine)
    return kept


def _schedule_lanes(lanes: list[list[tuple[int, int]]], lengths: list[np.ndarray],
                    counts: list[np.ndarray], least: list[np.ndarray],
                    fixed: list[np.ndarray], entry: list[np.ndarray],
                    ) -> list[list[tuple[int, int]]]:
    """Give the drones of every narrow lane distinct entry pieces, all at once (in place).

    Drones of one lane fly it in one count (:func:`_fix_lanes`), so drones that enter it at
    different pieces stay at least a piece apart all through it: one piece (two seconds or
    more, tens of metres at lane speed) is far more than their separation.  What the
    one-drone-at-a-time deconfliction cannot do is share a lane's entries out: the drones
    taken first spread over the time window and later ones find no slot, or two are pushed
    to the fastest flight and enter together.  Here every lane, the most used first, gets
    distinct entry pieces for its drones (:func:`_lane_entries`), each within the pieces
    its other segments allow (their least counts, and the entries of lanes it was given
    before), nearest to where its proportional schedule puts it: ``entry[i][k]``, the
    pieces drone ``i`` flies before lane segment ``k``, which the deconfliction starts
    from (or keeps); its other segments share the rest of its pieces in proportion to their
    lengths.  A lane with more drones than entry pieces for them gets
    the schedule in which the fewest share a piece; such crowded lanes are returned (their
    (drone, segment) pairs), the most used first.
    """
    crowded = []
    for users in sorted(lanes, key=len, reverse=True):
        lo, hi, want = [], [], []
        for i, k in users:
            a, b = _entry_window(counts[i], least[i], entry[i], k)
            lo.append(a)
            hi.append(b)
            want.append(int(np.clip(counts[i][:k].sum(), a, max(a, b))))
        lo_a, hi_a, want_a = np.array(lo), np.array(hi), np.array(want)
        got = None
        for gap in (2, 1):  # two pieces apart where the lane has room, else one
            got = _lane_entries(lo_a, hi_a, want_a, gap)
            if got is not None:
                break
        if got is None:  # too few pieces: the fewest drones share one
            crowd = float(len(users) * (hi_a.max() - lo_a.min() + 1) + 1)
            got = _lane_entries(lo_a, hi_a, want_a, 1, crowd=crowd)
            crowded.append(users)
        if got is None:
            continue
        for (i, k), e in zip(users, got, strict=True):
            entry[i][k] = int(e)
            spread = _respread(counts[i], least[i], fixed[i], entry[i], lengths[i])
            if spread is None:  # cannot be met (not within its window): not kept
                entry[i][k] = -1
            else:
                counts[i][:] = spread
    return crowded


def _lane_entries(lo: np.ndarray, hi: np.ndarray, want: np.ndarray, gap: int,
                  crowd: float | None = None) -> np.ndarray | None:
    """Entry pieces of a lane's drones, each within ``[lo, hi]``, any two at least ``gap``
    apart, with the least total distance from ``want``; ``None`` when there are none.

    The drones enter in the order of ``want`` (ties: the earlier deadline ``hi``, then the
    index): with one order the program is a shortest path over (drone, entry piece).  With
    ``crowd``, a drone may also enter in the piece of the one before it, at that cost: the
    fewest drones share a piece when the lane has too few.
    """
    order = np.lexsort((np.arange(len(lo)), hi, want))
    first, last = int(lo.min()), int(hi.max())
    if last < first:
        return None
    slots = np.arange(first, last + 1)
    n_s = len(slots)
    value = np.full(n_s, np.inf)
    came = np.zeros((len(order), n_s), dtype=int)
    for r, d in enumerate(order):
        own = np.where((slots >= lo[d]) & (slots <= hi[d]), np.abs(slots - want[d]), np.inf)
        if r == 0:
            value = own.astype(float)
            continue
        # best previous slot at most slot - gap: a running minimum, shifted by gap
        best = np.minimum.accumulate(value)
        new_low = np.r_[True, value[1:] < best[:-1]]
        arg = np.maximum.accumulate(np.where(new_low, np.arange(n_s), 0))  # first argmin
        prev = np.full(n_s, np.inf)
        prev_at = np.zeros(n_s, dtype=int)
        prev[gap:] = best[: n_s - gap]
        prev_at[gap:] = arg[: n_s - gap]
        if crowd is not None:  # or the same piece as the drone before, at a cost
            same = value + crowd < prev
            prev = np.where(same, value + crowd, prev)
            prev_at = np.where(same, np.arange(n_s), prev_at)
        value = own + prev
        came[r] = prev_at
    if not np.isfinite(value).any():
        return None
    at = int(np.argmin(value))
    out = np.empty(len(order), dtype=int)
    for r in range(len(order) - 1, -1, -1):
        out[order[r]] = slots[at]
        at = int(came[r, at])
    return out


def _entry_window(counts: np.ndarray, least: np.ndarray, entry: np.ndarray,
                  k: int) -> tuple[int, int]:
    """Fewest and most pieces a drone can fly before segment ``k``: its least counts, its
    fixed counts (``least`` holds them) and the entries already fixed on other segments."""
    total = int(counts.sum())
    before = [j for j in range(k) if entry[j] >= 0]
    after = [j for j in range(k + 1, len(counts)) if entry[j] >= 0]
    if before:
        j = before[-1]
        lo = int(entry[j]) + int(counts[j]) + int(least[j + 1 : k].sum())
    else:
        lo = int(least[:k].sum())
    if after:
        j = after[0]
        hi = int(entry[j]) - int(least[k + 1 : j].sum()) - int(counts[k])
    else:
        hi = total - int(counts[k]) - int(least[k + 1 :].sum())
    return lo, hi


def _respread(counts: np.ndarray, least: np.ndarray, fixed: np.ndarray, entry: np.ndarray,
              lengths: np.ndarray) -> np.ndarray | None:
    """Counts with the fixed segments kept and every fixed entry met: between consecutive
    entries the free segments share the pieces left in proportion to their lengths, above
    their least counts; ``None`` where that is impossible."""
    out = counts.copy()
    marks = [j for j in range(len(counts)) if entry[j] >= 0]
    edges = [0, *marks, len(counts)]
    starts = [0, *(int(entry[j]) for j in marks)]
    for r in range(len(edges) - 1):
        a = edges[r] if r == 0 else edges[r] + 1  # a marked segment keeps its own count
        b = edges[r + 1]
        at = starts[r] if r == 0 else starts[r] + int(counts[edges[r]])
        end = int(entry[b]) if b < len(counts) else int(counts.sum())
        part = slice(a, b)
        free = ~fixed[part]
        rest = end - at - int(counts[part][~free].sum())
        if rest < int(least[part][free].sum()) or (not free.any() and rest != 0):
            return None
        if free.any():
            seg = out[part]
            seg[free] = _spread(lengths[part][free], least[part][free], rest)
            out[part] = seg
    return out


#: Parts of a segment in each of which only the tightest pair of points gets a row.  (Four
#: took a third less time with the same campaign results, but left the 64-drone benchmark
#: scenario infeasible on its first grid.)
_CELLS = 8


def _reschedule(counts: np.ndarray, least: np.ndarray, seg: np.ndarray, frac: np.ndarray,
                offset: np.ndarray, other: np.ndarray, t_other: np.ndarray,
                need: np.ndarray, h: float, weight: float = 50.0,
                fixed: np.ndarray | None = None,
                entry: np.ndarray | None = None) -> np.ndarray | None:
    """Piece counts of one drone that keep its passages ``need`` [s] from the others'.

    Each row is a close pair of points: this drone's at fraction ``frac`` of segment ``seg``
    (passed at the constant-speed time plus ``offset`` [s]), the other drone ``other``'s,
    passed at ``t_other`` [s].  The program chooses, for every other drone it comes close to,
    whether this one passes before or after it (one order for all their close points: nobody
    overtakes inside a passage), and moves the fewest pieces between segments, with at least
    ``least`` per segment and the total unchanged (:func:`_least_cost_counts` finds its
    optimum: a few segments, a few dozen spare pieces).  Pairs of points already far apart in
    time keep their order.  What cannot be met costs ``weight`` per second of shortfall.
    Returns ``None`` when nothing should change.
    """
    return _reschedule_samples(counts, least, seg, frac, offset, np.arange(len(seg)), other,
                               t_other, need, h, weight, fixed, entry)


def _reschedule_samples(counts: np.ndarray, least: np.ndarray, seg: np.ndarray,
                        frac: np.ndarray, offset: np.ndarray, local: np.ndarray,
                        other: np.ndarray, t_other: np.ndarray, need: np.ndarray, h: float,
                        weight: float = 50.0, fixed: np.ndarray | None = None,
                        entry: np.ndarray | None = None) -> np.ndarray | None:
    """:func:`_reschedule` with this drone's side of the rows given per sample: ``seg``,
    ``frac`` and ``offset`` are its samples', and row r is at sample ``local[r]``.
    """
    t_own = (_passage_times(counts, seg, frac, h) + offset)[local]
    gap = t_own - t_other
    if not (np.abs(gap) < need - 1e-9).any():
        return None
    floor = np.minimum(counts, least)
    keep, near = _row_masks(counts, floor, h, gap, need)
    return _settle(counts, floor, h, seg, frac, offset, local, other, t_other, need, t_own,
                   near, keep & (near | (gap >= 0)), keep & (near | (gap < 0)), weight,
                   fixed, entry)


def _row_masks(counts: np.ndarray, floor: np.ndarray, h: float, gap: np.ndarray,
               need: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which rows of time gaps ``gap`` [s] the program keeps (moves could bring them within
    ``need``), and which are near (moves could change their order)."""
    horizon = h * float(counts.sum())
    # No move shifts a passage by more than the pieces that can move: pairs further apart in
    # time than that keep their order and their distance, and need no row at all.
    shift = h * float(np.sum(counts - floor))
    # (a mask on the rows, not a copy of them: at 256 drones 95 % of the rows stay)
    keep = np.abs(gap) < need + shift
    near = np.abs(gap) < need + horizon / 4  # orders that moves could change
    return keep, near


def _reschedule_runs(counts: np.ndarray, least: np.ndarray, seg: np.ndarray, frac: np.ndarray,
                     offset: np.ndarray, local: np.ndarray, other: np.ndarray,
                     first: np.ndarray, last: np.ndarray, t_all: np.ndarray,
                     need: np.ndarray, h: float, weight: float = 50.0,
                     fixed: np.ndarray | None = None,
                     entry: np.ndarray | None = None) -> np.ndarray | None:
    """:func:`_reschedule_samples` with the rows given as runs: run r is this drone's sample
    ``local[r]`` against the other drone ``other[r]``'s samples ``first[r] .. last[r]``,
    passed at ``t_all[first[r] .. last[r]]`` (increasing), all with ``need[r]``.

    The same result as the rows one by one (ties between rows aside), without most of them:
    along a run the time gap falls, so when both its ends lie in one class of the program's
    rows (kept and near; kept, far and after; kept, far and before; not kept), every row
    between does too, and the tightest of them is an end (the last for "after", the first
    for "before").  Only runs whose ends differ are taken row by row.  At 256 drones a
    drone has about 100,000 rows in 10,000 runs, and the program 600.
    """
    t_s = _passage_times(counts, seg, frac, h) + offset
    t_own = t_s[local]
    gap_first, gap_last = t_own - t_all[first], t_own - t_all[last]
    band = need - 1e-9
    if not ((np.abs(gap_first) < band) | (np.abs(gap_last) < band)).any():
        # a run whose ends are on either side of the band may still have a row in it
        across = np.flatnonzero((gap_first >= band) & (gap_last <= -band))
        size = last[across] - first[across] + 1
        rows = _run_rows(first[across], size)
        if not (np.abs(np.repeat(t_own[across], size) - t_all[rows])
                < np.repeat(band[across], size)).any():
            return None
    floor = np.minimum(counts, least)
    keep_f, near_f = _row_masks(counts, floor, h, gap_first, need)
    keep_l, near_l = _row_masks(counts, floor, h, gap_last, need)
    # classes: 0 not kept (either side), 1 kept and far (after), 2 near, 3 kept and far (before)
    cls_f = np.where(~keep_f, 0, np.where(near_f, 2, np.where(gap_first >= 0, 1, 3)))
    cls_l = np.where(~keep_l, 0, np.where(near_l, 2, np.where(gap_last >= 0, 1, 3)))
    # (a run not kept at both ends is mixed when it spans the kept band, first end to last)
    spans = (cls_f == 0) & ((gap_first >= 0) != (gap_last >= 0))
    mixed = np.flatnonzero((cls_f != cls_l) | spans)
    even = np.ones(len(local), dtype=bool)
    even[mixed] = False
    # the rows of the mixed runs, one by one
    size = last[mixed] - first[mixed] + 1
    m_other = _run_rows(first[mixed], size)
    m_run = np.repeat(mixed, size)
    m_gap = t_own[m_run] - t_all[m_other]
    m_keep, m_near = _row_masks(counts, floor, h, m_gap, need[m_run])
    # the ends of the others: the last row of "after" classes, the first of "before" ones
    ends_after = np.flatnonzero(even & ((cls_f == 2) | (cls_f == 1)))
    ends_before = np.flatnonzero(even & ((cls_f == 2) | (cls_f == 3)))
    run = np.concatenate([m_run, ends_after, ends_before])
    o_sample = np.concatenate([m_other, last[ends_after], first[ends_before]])
    n_a, n_b = len(ends_after), len(ends_before)
    near = np.concatenate([m_near, cls_f[ends_after] == 2, cls_f[ends_before] == 2])
    in_after = np.concatenate([m_keep & (m_near | (m_gap >= 0)), np.ones(n_a, dtype=bool),
                               np.zeros(n_b, dtype=bool)])
    in_before = np.concatenate([m_keep & (m_near | (m_gap < 0)), np.zeros(n_a, dtype=bool),
                                np.ones(n_b, dtype=bool)])
    return _settle(counts, floor, h, seg, frac, offset, local[run], other[run],
                   t_all[o_sample], need[run], t_own[run], near, in_after, in_before, weight,
                   fixed, entry, present=other)


def _run_rows(first: np.ndarray, size: np.ndarray) -> np.ndarray:
    """The samples ``first[r] .. first[r] + size[r] - 1`` of every run, run after run."""
    return np.repeat(first - np.cumsum(size) + size, size) + np.arange(int(size.sum()))


def _settle(counts: np.ndarray, floor: np.ndarray, h: float, seg: np.ndarray,
            frac: np.ndarray, offset: np.ndarray, local: np.ndarray, other: np.ndarray,
            t_other: np.ndarray, need: np.ndarray, t_own: np.ndarray, near: np.ndarray,
            in_after: np.ndarray, in_before: np.ndarray, weight: float,
            fixed: np.ndarray | None, entry: np.ndarray | None,
            present: np.ndarray | None = None) -> np.ndarray | None:
    """The rescheduling program of the rows ``in_after`` and ``in_before`` (of every row
    given: its sample ``local``, the other drone and its passage time, ``need``, this
    drone's time ``t_own``, and whether the pair is near), solved; ``None`` when nothing
    should change.  ``present`` (default ``other``) holds every other drone with rows.
    """
    # Rows: for each other drone, segment and part of a segment, only the tightest pair of
    # points "after" (and "before"); near pairs get both, whose order z chooses.
    cell = np.minimum((frac * _CELLS).astype(int), _CELLS - 1)
    # one integer per (segment, cell, other drone, near), in the same lexicographic order;
    # the other drones numbered among those present, in order, so that the codes are few
    every = other if present is None else present
    seen = np.zeros(int(every.max()) + 1, dtype=np.int64)
    seen[every] = 1
    rank = np.cumsum(seen) - 1
    place = (seg.astype(np.int64) * _CELLS + cell)[local]
    code = (place * int(seen.sum()) + rank[other]) * 2 + near
    size = int(code.max()) + 1
    deficit = t_other + need - t_own  # how much later this drone would have to pass
    after = _tightest(code, deficit, in_after, size)
    before = _tightest(code, -deficit + 2 * need, in_before, size)
    rows = np.concatenate([after, before])
    sg = np.concatenate([np.ones(len(after)), -np.ones(len(before))])
    zn = near[rows]
    # sg * h * (sum_{s<k} c_s + f c_k) + shortfall >= sg * t_other + need, for "after" rows
    # (sg = 1) when this drone passes after the other (z = 1), "before" rows when before
    at = local[rows]
    active = sg * (t_other[rows] - offset[at]) + need[rows]
    # shortfall is averaged over each other drone's rows, so a long shared stretch weighs no
    # more than a single crossing
    # (the other drones numbered in order by counts over their indices, not np.unique's sort)
    them = other[rows]
    tally = np.bincount(them)
    who = (np.cumsum(tally > 0) - 1)[them]
    row_cost = weight / tally[them]
    slot = np.where(zn, (sg > 0).astype(int), -1)  # -1: the row binds in either order
    new = _least_cost_counts(counts, floor, h, seg[at], frac[at], sg, active, row_cost,
                             who, slot, fixed, entry)
    return None if np.array_equal(new, counts) else new


#: Most branch-and-bound nodes :func:`_least_cost_counts` opens before it settles for the
#: best schedule found (a count, not a time: the schedule must not depend on the machine).
_NODES = 400

#: Most table cells computed at once (rows x spare pieces before x spare pieces in).
_CHUNK = 1 << 21


def _order_tables(h: float, floor: np.ndarray, spare: int, seg: np.ndarray, frac: np.ndarray,
                  sg: np.ndarray, active: np.ndarray, row_cost: np.ndarray, who: np.ndarray,
                  slot: np.ndarray) -> np.ndarray:
    """Weighted shortfall of every other drone's rows in every segment, in either order, as
    a function of the pieces: (segments, drones, 2, spare + 1, spare + 1), indexed by
    (segment k, other drone, order, spare pieces before k, spare pieces in k).

    A row's passage time ``h (C_k + f c_k)`` depends only on its segment's count and the
    pieces before it, so the program's cost is a sum of these tables along the segments.
    Only the cells a schedule can reach are filled (the others hold 0 and are never read):
    at most ``spare`` pieces before and in a segment together, none before the first
    segment, and all that are left in the last (at 64 drones 40 % of the cells).
    """
    n_s, n_w = len(floor), int(who.max()) + 1
    width = spare + 1
    base = np.concatenate([[0], np.cumsum(floor)[:-1]])
    steps = np.arange(width, dtype=float)
    both = slot < 0  # such a row goes into both orders' tables
    rows = np.concatenate([np.flatnonzero(~both), np.flatnonzero(both), np.flatnonzero(both)])
    orders = np.concatenate([slot[~both], np.zeros(both.sum(), int), np.ones(both.sum(), int)])
    key = seg[rows] * (2 * n_w) + who[rows] * 2 + orders
    order = np.argsort(key, kind="stable")
    rows, key = rows[order], key[order]
    new_key = np.concatenate([[True], key[1:] != key[:-1]])
    tables = np.zeros((n_s * 2 * n_w, width * width))
    flat = tables.reshape(-1)
    # the rows by segment (sorted by key): the first, the middle ones, the last; and the
    # cells (before * width + in) each can reach
    s = np.arange(width)
    square = np.flatnonzero((s[:, None] + s[None, :] <= spare).ravel())
    cut = np.searchsorted(seg[rows], [1, n_s - 1]) if n_s > 1 else [len(rows), len(rows)]
    parts = [("first", 0, cut[0], s), ("middle", cut[0], cut[1], square),
             ("last", cut[1], len(rows), (spare - s) * width + s)]
    # chunks of rows cut where the whole square's would be (a key's rows are then summed in
    # the same parts, to the same bits)
    step = max(1, _CHUNK // (width * width))
    for part, first, stop, cells in parts:
        if stop <= first:
            continue
        for grid in range(first - first % step, stop, step):
            lo, hi = max(first, grid), min(stop, grid + step)
            mine, keys = rows[lo:hi], key[lo:hi]
            k = seg[mine]
            # cost * max(0, active - sg t), t = h (C_k + s_before + f (c_k + s_in)), in place
            # and in the same floating-point operations (sg = +-1: its products are exact),
            # as a (cell, row) table: the sums over each key's rows run along contiguous
            # memory (the same pairwise sums; 1.6 x faster than across rows)
            before = base[k][None, :] + steps[:, None]  # (spare before, row)
            inside = frac[mine][None, :] * (floor[k][None, :] + steps[:, None])  # (in, row)
            if part == "middle":  # row after row of the triangle, before + in <= spare
                short = np.empty((len(cells), len(mine)))
                at = 0
                for b in range(width):
                    np.add(before[b], inside[: width - b], out=short[at : at + width - b])
                    at += width - b
            elif part == "first":
                short = before[0][None, :] + inside  # none before it
            else:
                short = before[::-1] + inside  # the last: spare - s before, s in it
            short *= -h * sg[mine]
            short += active[mine]
            np.maximum(short, 0.0, out=short)
            short *= row_cost[mine]
            starts = np.flatnonzero(new_key[lo:hi])
            if not len(starts) or starts[0] != 0:  # a key's rows go on from the chunk before
                starts = np.concatenate([[0], starts])
            # (flat indices: 2.5 x faster than ``tables[np.ix_(...)] +=``, the same sums)
            at_cells = keys[starts][:, None] * (width * width) + cells[None, :]
            flat[at_cells] += np.add.reduceat(short, starts, axis=1).T
    return tables.reshape(n_s, n_w, 2, width, width)


@lru_cache(maxsize=128)
def _steps(spare: int) -> tuple[np.ndarray, np.ndarray]:
    """The steps of :func:`_least_cost_counts`'s shortest path, from ``before`` spare pieces
    to ``reach``, as (spare + 1, spare + 1) tables over (before, reach): the cell of a
    segment's table each takes (``before * (spare + 1) + reach - before``; the cell of no
    pieces where ``reach < before``), and where ``reach < before`` (cached; read-only)."""
    s = np.arange(spare + 1)
    before_of, reach_of = np.meshgrid(s, s, indexing="ij")
    back = reach_of < before_of
    cell = before_of * (spare + 1) + np.maximum(reach_of - before_of, 0)
    for table in (cell, back):
        table.setflags(write=False)
    return cell, back


def _least_cost_counts(counts: np.ndarray, floor: np.ndarray, h: float, seg: np.ndarray,
                       frac: np.ndarray, sg: np.ndarray, active: np.ndarray,
                       row_cost: np.ndarray, who: np.ndarray, slot: np.ndarray,
                       fixed: np.ndarray | None = None,
                       entry: np.ndarray | None = None) -> np.ndarray:
    """The optimum of :func:`_reschedule`'s program, by branch and bound over the orders.

    With every order fixed the cost is a sum along the segments, so the best counts are a
    shortest path over (segment, pieces so far): a dynamic program.  Letting each segment
    pick each other drone's order for itself gives a lower bound by the same program; where
    the path it finds uses one order for every drone, it is optimal.  Otherwise the drone
    whose mixed orders cost the most is branched on (before, after), best bound first; a
    node keeps its program's steps, and a child's are its parent's plus the cost of the
    order it fixes (one addition, not one per fixed drone: at 256 drones, with up to 20
    nodes a program, summing them from the root was 40 % of the branch and bound).
    ``who`` numbers the other drone of each row, ``slot`` is the order that makes the row
    bind (1 after, 0 before, -1 both).  After ``_NODES`` nodes the best schedule found is
    kept.  Ties go to the current counts.  ``entry`` (>= 0 where fixed) is the number of
    pieces before a segment that every schedule must keep (a lane's entry); the current
    counts must keep them.
    """
    n_s, spare = len(counts), int(counts.sum() - floor.sum())
    tables = _order_tables(h, floor, spare, seg, frac, sg, active, row_cost, who, slot)
    n_w = tables.shape[1]
    s = np.arange(spare + 1)
    cell, back = _steps(spare)
    moves = np.abs(floor[:, None] + s[None, :] - counts[:, None]).astype(float)
    if fixed is not None:
        moves[fixed, 1:] = np.inf  # a lane segment keeps its count (its floor)
    free = tables.min(axis=2)  # (n_s, n_w, S, S): each segment picks the order

    # a fixed entry leaves one state (spare pieces before the segment) open
    gate = None
    if entry is not None and (entry[1:] >= 0).any():
        gate = np.zeros((n_s, spare + 1))
        spare_before = entry - (np.cumsum(floor) - floor)
        for k in np.flatnonzero(entry >= 0):
            gate[k] = np.where(s == spare_before[k], 0.0, np.inf)

    def path(step_cost: np.ndarray) -> np.ndarray:
        """Spare pieces of each segment on the least-cost path; step_cost (n_s, S, S)."""
        value = np.full(spare + 1, np.inf)
        value[0] = 0.0
        came = np.zeros((n_s, spare + 1), dtype=int)
        # every segment's steps at once, from "before" to "reach" (inf where reach < before)
        steps = step_cost[:-1].reshape(n_s - 1, (spare + 1) ** 2)[:, cell]
        steps[:, back] = np.inf
        for k in range(n_s - 1):
            total = value[:, None] + steps[k]
            came[k + 1] = np.argmin(total, axis=0)
            value = total[came[k + 1], s]
            if gate is not None:
                value = value + gate[k + 1]
        d = np.zeros(n_s, dtype=int)
        at = int(np.argmin(value + step_cost[n_s - 1][s, spare - s]))  # the last takes the rest
        d[n_s - 1] = spare - at
        for k in range(n_s - 1, 0, -1):
            d[k - 1] = at - came[k, at]
            at = int(came[k, at])
        return d

    def costs(d: np.ndarray) -> tuple[float, np.ndarray]:
        """True cost of spare counts d, and each other drone's (mixed - consistent) gap."""
        before = np.cumsum(d) - d
        per = tables[np.arange(n_s), :, :, before, d]  # (n_s, n_w, 2)
        consistent = per.sum(axis=0).min(axis=1)
        mixed = per.min(axis=2).sum(axis=0)
        return float(consistent.sum() + moves[np.arange(n_s), d].sum()), consistent - mixed

    free_cost = free.sum(axis=1) + moves[:, None, :]

    fixing: dict[tuple[int, int], np.ndarray] = {}  # what fixing drone j's order z adds

    def bound(step_cost: np.ndarray) -> tuple[float, np.ndarray]:
        """The least-cost path's cost with these steps, and its spare counts."""
        d = path(step_cost)
        before = np.cumsum(d) - d
        return float(step_cost[np.arange(n_s), before, d].sum()), d

    best_cost, best = costs(counts - floor)[0], counts - floor
    root = np.full(n_w, -1)
    lb, d = bound(free_cost)
    heap = [(lb, 0, root, d, free_cost)]
    opened = 0
    while heap and opened < _NODES:
        lb, _, fixed, d, steps = heapq.heappop(heap)
        if lb >= best_cost - 1e-9:
            break
        opened += 1
        cost, gap = costs(d)
        if cost < best_cost - 1e-9:
            best_cost, best = cost, d
        gap[fixed >= 0] = 0.0  # a fixed order is paid in full by the bound already
        if gap.max() <= 1e-9:
            continue  # this node's bound is met: nothing better below it
        j = int(np.argmax(gap))
        for z in (0, 1):
            child = fixed.copy()
            child[j] = z
            add = fixing.get((j, z))
            if add is None:
                add = fixing[j, z] = tables[:, j, z] - free[:, j]
            child_steps = steps + add  # the parent's steps and this order's cost
            clb, cd = bound(child_steps)
            if clb < best_cost - 1e-9:
                heapq.heappush(heap, (clb, opened * 2 + z, child, cd, child_steps))
    return floor + best


def _done(value: np.ndarray | None) -> Future[np.ndarray | None]:
    """A future that already holds ``value``."""
    fut: Future[np.ndarray | None] = Future()
    fut.set_result(value)
    return fut


def _tightest(key: np.ndarray, score: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    """Indices of the rows of ``mask`` with the highest ``score`` in each ``key`` group (the
    last such row on ties), in ascending key order; keys are in ``[0, size)``.

    Tables over the keys, not a sort of the rows: in the repair rounds at 256 drones a drone
    has 160,000 rows on average and a few thousand keys, and the sort was a tenth of the
    deconfliction's time.
    """
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return idx
    k, sc = key[idx], score[idx]
    top = np.full(size, -np.inf)
    np.maximum.at(top, k, sc)
    tied = sc == top[k]
    last = np.full(size, -1)
    np.maximum.at(last, k[tied], idx[tied])
    return last[last >= 0]
