"""Stage 5: the common arrival time and the shared time grid [paper: Eq. 13, Algorithm 2].

The common arrival time is ``T = longest path / cruise_speed`` unless the scenario forces one.
All drones share one uniform grid of ``K`` pieces on ``[0, T]``: any two drones' pieces then
cover the same intervals, so every pair's relative trajectory is itself a Bezier curve per
piece (the paper merges each interacting pair's breakpoints to the same end; a uniform grid
does it for the whole fleet at once and never multiplies breakpoints).  Each drone's pieces are
spread over its path segments in proportion to their lengths (largest-remainder rounding, at
least one piece per segment), so corridor switches fall on grid points.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from swarmsync.errors import InfeasiblePlanError

__all__ = [
    "TimeGrid",
    "TimingOptions",
    "allocate_pieces",
    "build_time_grid",
    "deconflict_waypoints",
    "min_duration",
    "peak_speed_needed",
]


@dataclass(frozen=True)
class TimingOptions:
    """Settings of the time grid.

    Attributes
    ----------
    piece_duration:
        Target duration [s] of a piece; the grid has ``ceil(T / piece_duration)`` pieces or
        more (never fewer than the longest path's segment count plus two).
    min_pieces:
        Least number of pieces.
    max_pieces:
        Long flights get longer pieces rather than more than this many (unless the longest
        path has more segments).
    ramp:
        How many times longer than a trapezoid's each speed-up and slow-down of a smooth flight
        is taken to be, when acceleration rather than cruise speed sets the arrival time.
    """

    piece_duration: float = 2.0
    min_pieces: int = 4
    max_pieces: int = 80
    ramp: float = 2.0


@dataclass(frozen=True)
class TimeGrid:
    """The shared time grid.

    Attributes
    ----------
    arrival_time:
        Common arrival time T [s].
    breaks:
        (K + 1,) piece boundaries [s], uniform on [0, T].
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
    total = lengths.sum()
    spare = n_pieces - int(floor.sum())
    share = lengths / total * spare if total > 0 else np.full(m, spare / m)
    count = floor + np.floor(share).astype(int)
    rest = n_pieces - count.sum()
    # Largest remainders first; ties broken by segment order for determinism.
    order = np.lexsort((np.arange(m), -(share - np.floor(share))))
    count[order[:rest]] += 1
    return np.repeat(np.arange(m), count)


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


def deconflict_waypoints(
    paths: list[np.ndarray],
    grid: TimeGrid,
    radii: np.ndarray,
    cruise_speed: float,
    max_speed: float,
    rounds: int = 3,
) -> tuple[TimeGrid, int]:
    """Stagger drones that would pass the same waypoint at the same time (a deconfliction
    step before the trajectory program).

    With the shared grid, a drone passes waypoint ``p`` of its path at the first breakpoint
    of segment ``p``, within the overlap of two corridors, so the optimiser cannot move that
    instant by more than a piece.  Two drones scheduled through the same roadmap node (a gap
    between zones, typically) less than ``(r_i + r_j) / cruise_speed`` plus one piece apart
    could only pass side by side; when the gap is narrow, no normal sequence separates them.
    This delays the later one (the one with more slack when tied) by moving pieces from its
    longest later segment to the segment that ends at the waypoint, as long as that later
    segment can still be flown at ``0.8 max_speed``.

    Returns the new grid and the number of waypoint passages delayed.
    """
    h = grid.piece_duration
    seg = grid.segment.copy()
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    # interior waypoints (not starts, not arrival points) keyed by exact coordinates: paths
    # through one roadmap node share the same floats
    keys: dict[tuple[float, float], list[tuple[int, int]]] = {}
    for i, p in enumerate(paths):
        for k in range(1, len(p) - 1):
            keys.setdefault((float(p[k, 0]), float(p[k, 1])), []).append((i, k))
    shared = {w: v for w, v in keys.items() if len({i for i, _ in v}) > 1}
    moved = 0
    for _ in range(rounds):
        changed = False
        for visits in shared.values():
            times = sorted((float(grid.breaks[int(np.searchsorted(seg[i], k))]), i, k)
                           for i, k in visits)
            for (ta, ia, _), (tb, ib, kb) in pairwise(times):
                need = (radii[ia] + radii[ib]) / cruise_speed + h
                if ia == ib or tb - ta >= need:
                    continue
                delay = int(np.ceil((need - (tb - ta)) / h - 1e-9))
                counts = np.bincount(seg[ib], minlength=len(lengths[ib]))
                later = np.arange(kb, len(counts))
                room = counts[later] - np.ceil(lengths[ib][later] / (0.8 * max_speed * h)) - 1
                room[-1] -= 1  # keep two pieces on the last leg (the arrival manoeuvre)
                if len(later) == 0 or room.max() < delay:
                    continue
                q = int(later[np.argmax(room)])
                counts[kb - 1] += delay
                counts[q] -= delay
                seg[ib] = np.repeat(np.arange(len(counts)), counts)
                moved += 1
                changed = True
        if not changed:
            break
    return TimeGrid(grid.arrival_time, grid.breaks, seg), moved
