"""Stage 9: the independent verifier.

It reads only the scenario and the plan (never the optimiser's corridors or constraints) and
checks the contract of DESIGN.md at every instant:

* timing: every drone starts at t = 0 and its last piece ends at the common ``arrival_time``;
* boundary states: at rest at its start at t = 0 and at rest at its arrival point at T;
* C2 continuity: position, velocity and acceleration agree at every piece junction;
* clearance from every zone, separation of every pair, speed and acceleration limits, bounds;
* goals: every goal has a drone (when drones >= goals); arrival points within
  ``arrival_radius`` of the goal (a lone drone at the goal itself), drones sharing a goal from
  distinct directions (bearings at least ``min_approach_angle`` apart).

"Every instant" is made rigorous with Lipschitz bounds rather than hoped for by sampling: on a
grid of spacing ``dt`` a distance can move by at most ``speed bound x dt / 2`` between samples,
where the speed bound comes from the velocity control points (convex hull).  Samples whose
margin is below that slack are re-checked on a grid 64 times finer around them, which leaves an
unresolved slack of a few millimetres at most; that residual is what ``tolerance`` absorbs.
Pairs of drones, and drones and zones, that bounding circles of 32 samples at a time prove
apart by more than that slack plus 10 m are not sampled there: the violations and figures are
exactly those of sampling everything, for a fraction of the pairs at fleet scale.  Speeds
and accelerations are sampled four times finer, on the pieces whose control points could
hold a drone's peak only (the others' hulls prove them below it).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from swarmsync._checks import argument, check, real, whole
from swarmsync.bezier import BezierTrajectory, bernstein, evaluate_many
from swarmsync.errors import Violation
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario

__all__ = ["MAX_FINE_STEP", "MAX_TOLERANCE", "MIN_TOLERANCE", "VerifyOptions", "VerifyReport",
           "verify_plan"]


#: Least and largest :attr:`VerifyOptions.tolerance` [m, and relative on the limits].
MIN_TOLERANCE, MAX_TOLERANCE = 1e-6, 1e-2

#: Longest step [s] of the fine grid around near-contacts (``dt / refine``): at 15 m/s it
#: leaves up to 1.5 cm between fine samples unresolved (the default's 0.78 ms, 5.9 mm).
MAX_FINE_STEP = 2e-3


@dataclass(frozen=True)
class VerifyOptions:
    """Settings of the verifier.

    Attributes
    ----------
    dt:
        Coarse sampling step [s], from 0.01 (a three-hour flight is then a million samples a
        drone) to 0.25.
    refine:
        Refinement factor of the fine grid around near-contacts, from 1 to 1024, and at least
        ``dt /`` :data:`MAX_FINE_STEP`: what the fine grid leaves unresolved (speed times half
        its step) is what ``tolerance`` absorbs.
    tolerance:
        Absolute tolerance [m] on distances, and relative tolerance on limits, from
        :data:`MIN_TOLERANCE` (above round-off: with 0 the paper's plan fails on velocity
        jumps of 6e-14 m/s at its junctions) to
        :data:`MAX_TOLERANCE` (beyond it "verified" would pass a centimetre inside a zone or
        a limit broken by 1 %).
    min_approach_angle:
        Least angle [deg] between approach bearings of drones sharing a goal, from 0 to 180.
    threads:
        Deprecated and ignored (a value other than ``None`` warns).  It put the speed and
        acceleration samples on a second thread; they are now taken on the few pieces whose
        control points could hold a drone's peak (:func:`_peaks`), in a few milliseconds.
        ``None`` or a positive integer.
    """

    dt: float = 0.05
    refine: int = 64
    tolerance: float = 1e-3
    min_approach_angle: float = 15.0
    threads: int | None = None

    def __post_init__(self) -> None:
        check(self, dt=real(0.01, 0.25))
        check(self, refine=whole(max(1, math.ceil(self.dt / MAX_FINE_STEP - 1e-9)), 1024,
                                 why=f"the fine step dt / refine at most {MAX_FINE_STEP:g} s"),
              tolerance=real(MIN_TOLERANCE, MAX_TOLERANCE), min_approach_angle=real(0.0, 180.0),
              threads=whole(1, optional=True))


@dataclass(frozen=True)
class VerifyReport:
    """Result of :func:`verify_plan`: the violations and the measured figures.

    Attributes
    ----------
    violations:
        Every failed check (empty when the plan passes).
    min_separation:
        (N,) per drone, least distance [m] to any other drone minus ``r_i + r_j`` over the flight.
    min_clearance:
        (N,) per drone, least ``|p - c| - R - r_i`` [m] over zones and time.
    peak_speed, peak_acceleration:
        (N,) per drone [m/s], [m/s^2].
    path_length:
        (N,) flown length [m] of each trajectory.
    min_separation_ratio:
        Least ``|p_i - p_j| / (r_i + r_j)`` over pairs and time.
    """

    violations: list[Violation] = field(default_factory=list)
    min_separation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    peak_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    peak_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_separation_ratio: float = float("inf")

    @property
    def ok(self) -> bool:
        return not self.violations


def _fine_times(t: np.ndarray, bad: np.ndarray, dt: float, refine: int, t_end: float) -> np.ndarray:
    """Times on a grid ``refine`` times finer within ``dt`` of the flagged samples."""
    centres = t[bad]
    if len(centres) == 0:
        return np.zeros(0)
    offs = np.linspace(-dt, dt, 2 * refine + 1)
    ft = (centres[:, None] + offs[None, :]).ravel()
    return np.unique(np.clip(ft, 0.0, t_end))


def _lengths(v: np.ndarray) -> np.ndarray:
    """Norms of the planar vectors ``v`` (..., 2): the same values as
    ``np.linalg.norm(v, axis=-1)``, several times faster on large arrays."""
    x, y = v[..., 0], v[..., 1]
    return np.sqrt(x * x + y * y)


def _peaks(curves: list[BezierTrajectory], derived: list[np.ndarray],
           t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per curve, the largest norm of a derivative at the times ``t`` (sorted), and the index
    of the first time that reaches it: what evaluating every sample gives (to rounding in the
    last digit), from the samples of a few pieces only.

    ``derived[i]`` holds the (K, m + 1, 2) control points of curve ``i``'s derivative.  By the
    convex hull property no sample of a piece exceeds the largest norm of its control points,
    so once some samples reach ``m``, the pieces whose bound is below ``m`` cannot hold the
    peak (nor tie it).  Each curve's samples are taken first on its piece of the largest
    bound, then on every piece whose bound reaches what those gave: at 64 drones 2-3 % of
    the pieces.
    """
    n = len(curves)
    peak, first = np.zeros(n), np.zeros(n, dtype=np.int64)
    groups: dict[tuple[int, bytes], list[int]] = {}
    for i, c in enumerate(curves):
        groups.setdefault((derived[i].shape[1], np.asarray(c.breaks, dtype=float).tobytes()),
                          []).append(i)
    for members in groups.values():
        cps = np.stack([derived[i] for i in members])
        peak[members], first[members] = _group_peaks(curves[members[0]], cps, t)
    return peak, first


def _group_peaks(shape: BezierTrajectory, cps: np.ndarray,
                 t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_peaks` of curves on the breaks of ``shape``, with (G, K, m + 1, 2) control
    points ``cps``."""
    breaks = shape.breaks
    bound = _lengths(cps).max(axis=-1)  # (G, K)
    tc = np.clip(t, breaks[0], breaks[-1])
    k = shape.piece_index(tc)
    basis = bernstein(cps.shape[2] - 1, (tc - breaks[k]) / np.diff(breaks)[k])
    cut = np.searchsorted(k, np.arange(len(breaks)))  # piece p: samples cut[p]:cut[p+1]

    def values(g: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Norms at the samples of pieces ``p`` of curves ``g``: owner, sample, value."""
        size = cut[p + 1] - cut[p]
        owner = np.repeat(g, size)
        sample = np.repeat(cut[p] - np.cumsum(size) + size, size) + np.arange(size.sum())
        v = np.einsum("tj,tjd->td", basis[sample], cps[owner, k[sample]])
        return owner, sample, _lengths(v)

    everyone = np.arange(len(cps))
    owner, _, value = values(everyone, np.argmax(bound, axis=1))
    found = np.zeros(len(cps))
    np.maximum.at(found, owner, value)
    # every piece that could reach it (the first one again among them: the same values)
    owner, sample, value = values(*np.nonzero(bound >= found[:, None]))
    top = found.copy()
    np.maximum.at(top, owner, value)
    at = np.full(len(cps), len(t))
    hit = value == top[owner]
    np.minimum.at(at, owner[hit], sample[hit])
    return top, at


def _zone_margins(p: np.ndarray, centers: np.ndarray, radii: np.ndarray,
                  radius: float) -> np.ndarray:
    """(T, Z) margins ``|p - c| - R - r`` of points ``p`` (T, 2) from every zone."""
    d = np.square(p[:, :1] - centers[:, 0])
    d += np.square(p[:, 1:] - centers[:, 1])
    np.sqrt(d, out=d)
    d -= radii + radius
    return d


def _least_clearance(p: np.ndarray, blocks: np.ndarray, low: np.ndarray, high: np.ndarray,
                     centers: np.ndarray, radii: np.ndarray, radius: float) -> float:
    """The least margin of :func:`_zone_margins` over every point ``p`` and zone, from the
    samples of a few blocks only: ``low`` and ``high`` (B, Z) bound the margins of each
    block's samples (its circle's nearest and furthest reach), so only the blocks and zones
    whose lower bound is within the least upper bound can hold the least margin.  The value
    is the one every point gives (the same margin of the same point and zone)."""
    cand = low <= high.min() + 1e-6  # (a micrometre of rounding to spare)
    samples = np.unique(blocks[np.flatnonzero(cand.any(axis=1))])
    zones = cand.any(axis=0)
    return float(_zone_margins(p[samples], centers[zones], radii[zones], radius).min())


#: Samples per block of the verifier's prefilter.
_BLOCK = 32

#: Distance [m] beyond the sampling slack within which a pair of drones, or a drone and a
#: zone, are checked sample by sample; further ones are proven apart by bounding circles.
_REACH = 10.0


def _halving(a: np.ndarray, op: np.ufunc) -> np.ndarray:
    """``op`` (``np.minimum`` or ``np.maximum``) reduced over axis 2 of ``a`` by halving it:
    the same extremes as ``a.min(axis=2)``, 4 times faster on the (N, B, 32, 2) blocks
    (elementwise on contiguous halves instead of a strided reduction)."""
    while a.shape[2] > 1:
        half = a.shape[2] // 2
        head = op(a[:, :, :half], a[:, :, half : 2 * half])
        a = head if a.shape[2] % 2 == 0 else np.concatenate([head, a[:, :, 2 * half :]], axis=2)
    return a[:, :, 0]


def _block_circles(pos: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, B, 2) centres and (N, B) radii of circles that hold each drone's samples
    ``block`` at a time (the last block may be short)."""
    n, n_t, _ = pos.shape
    n_b = -(-n_t // block)
    padded = np.concatenate([pos, np.repeat(pos[:, -1:], n_b * block - n_t, axis=1)], axis=1)
    cells = padded.reshape(n, n_b, block, 2)
    lo, hi = _halving(cells, np.minimum), _halving(cells, np.maximum)
    return (lo + hi) / 2, _lengths(hi - lo) / 2


#: Blocks per group of the prefilter's first, coarser pass.
_GROUP = 8


def _circle_gaps(ca: np.ndarray, cb: np.ndarray, ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Distances between circles (centres ``ca``, ``cb`` (..., 2), radii ``ra``, ``rb``)."""
    return _lengths(ca - cb) - ra - rb


def _near_pairs(pos: np.ndarray, ii: np.ndarray, jj: np.ndarray, need: np.ndarray,
                slack: np.ndarray, centre: np.ndarray, spread: np.ndarray, blocks: np.ndarray,
                reach: float, chunk: int = 1 << 22,
                ) -> tuple[np.ndarray, np.ndarray, dict[int, np.ndarray]]:
    """Least margin and distance ratio of every pair over the blocks where it may come
    within ``reach`` of its separation (``inf`` where it never does), and the samples whose
    margin is below ``slack``, per pair (a mask over all samples).

    A pair's block is skipped when the distance between its circles, less both radii, is at
    least its separation plus ``reach``: every sample there is that far apart.
    """
    n_t = int(blocks.max()) + 1
    mins = np.full(len(ii), np.inf)
    ratio = np.full(len(ii), np.inf)
    flagged: dict[int, np.ndarray] = {}
    # circles holding _GROUP block circles each: a pair whose group circles are that far
    # apart is so in each of the group's blocks, which are then not tried one by one
    n_b = centre.shape[1]
    n_g = -(-n_b // _GROUP)
    fill = n_g * _GROUP - n_b
    c_pad = np.concatenate([centre, np.repeat(centre[:, -1:], fill, axis=1)], axis=1)
    r_pad = np.concatenate([spread, np.repeat(spread[:, -1:], fill, axis=1)], axis=1)
    c_pad = c_pad.reshape(len(centre), n_g, _GROUP, 2)
    r_pad = r_pad.reshape(len(centre), n_g, _GROUP)
    g_centre = (c_pad.min(axis=2) + c_pad.max(axis=2)) / 2
    g_spread = (_lengths(c_pad - g_centre[:, :, None, :]) + r_pad).max(axis=2)
    in_group = np.arange(_GROUP)
    per = max(1, chunk // max(n_g, 1))
    for first in range(0, len(ii), per):
        pa, pb = ii[first : first + per], jj[first : first + per]
        gap = _circle_gaps(g_centre[pa], g_centre[pb], g_spread[pa], g_spread[pb])
        p, g = np.nonzero(gap - need[first : first + per, None] < reach)
        p += first
        b = np.minimum(g[:, None] * _GROUP + in_group, n_b - 1)  # (M, _GROUP) blocks
        gap = _circle_gaps(centre[ii[p][:, None], b], centre[jj[p][:, None], b],
                           spread[ii[p][:, None], b], spread[jj[p][:, None], b])
        near = (gap - need[p, None] < reach) & (g[:, None] * _GROUP + in_group < n_b)
        rows, cols = np.nonzero(near)
        p, b = p[rows], b[rows, cols]
        if len(p) == 0:
            continue
        s = blocks[b]  # (M, _BLOCK)
        dist = _lengths(pos[ii[p][:, None], s] - pos[jj[p][:, None], s])
        marg = dist - need[p, None]
        np.minimum.at(mins, p, marg.min(axis=1))
        np.minimum.at(ratio, p, (dist / need[p, None]).min(axis=1))
        rows, cols = np.nonzero(marg < slack[p, None])
        if len(rows) == 0:
            continue
        owner, sample = p[rows], s[rows, cols]
        order = np.argsort(owner, kind="stable")
        owner, sample = owner[order], sample[order]
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        for q, mine in zip(owner[starts], np.split(sample, starts[1:]), strict=True):
            mask = np.zeros(n_t, dtype=bool)
            mask[mine] = True
            flagged[int(q)] = mask
    return mins, ratio, dict(sorted(flagged.items()))


def _least_ratio(pos: np.ndarray, ii: np.ndarray, jj: np.ndarray, need: np.ndarray,
                 chunk: int = 1 << 22) -> float:
    """Least ``distance / separation`` over every pair and sample."""
    least = float("inf")
    per = max(1, chunk // pos.shape[1])
    for first in range(0, len(ii), per):
        pa, pb = ii[first : first + per], jj[first : first + per]
        dist = _lengths(pos[pa] - pos[pb])
        least = min(least, float((dist / need[first : first + per, None]).min()))
    return least


def _pair_gaps(curves: list[BezierTrajectory], ia: np.ndarray, ib: np.ndarray,
               times: list[np.ndarray], chunk: int = 1 << 18) -> list[np.ndarray]:
    """Distances [m] between curves ``ia[p]`` and ``ib[p]`` at times ``times[p]``, per pair.

    On one grid (a plan's drones share their breaks and degree) the difference of two curves
    is itself a Bezier curve, of the differences of their control points: every pair's gaps
    then come from one basis table, a chunk of pairs at a time.  Otherwise each curve is
    evaluated on its own.
    """
    first = curves[0] if curves else None
    shared = first is not None and all(
        c.degree == first.degree and np.array_equal(c.breaks, first.breaks) for c in curves)
    if not shared:
        return [np.linalg.norm(curves[a].evaluate(ft) - curves[b].evaluate(ft), axis=1)
                for a, b, ft in zip(ia.tolist(), ib.tolist(), times, strict=True)]
    assert first is not None
    cps = np.stack([c.control_points for c in curves])  # (N, K, n + 1, 2)
    sizes = np.array([len(ft) for ft in times], dtype=np.int64)
    out: list[np.ndarray] = []
    lo = 0
    while lo < len(times):
        hi = lo + max(1, int(np.searchsorted(np.cumsum(sizes[lo:]), chunk, side="right")))
        tt = np.concatenate(times[lo:hi]) if hi > lo else np.zeros(0)
        owner = np.repeat(np.arange(hi - lo), sizes[lo:hi])
        tc = np.clip(tt, first.breaks[0], first.breaks[-1])
        k = first.piece_index(tc)
        tau = (tc - first.breaks[k]) / np.diff(first.breaks)[k]
        rel = cps[ia[lo:hi]] - cps[ib[lo:hi]]  # (P, K, n + 1, 2)
        gap = np.einsum("tj,tjd->td", bernstein(first.degree, tau), rel[owner, k])
        out.extend(np.split(np.hypot(gap[:, 0], gap[:, 1]), np.cumsum(sizes[lo:hi])[:-1]))
        lo = hi
    return out


def verify_plan(sc: Scenario, plan: Plan, options: VerifyOptions | None = None) -> VerifyReport:
    """Check ``plan`` against scenario ``sc``; returns a report (never raises on violations).

    Raises
    ------
    TypeError
        ``sc``, ``plan`` or ``options`` of another type (a path, a dict of settings).
    """
    argument("verify_plan", "sc", sc, Scenario, "a Scenario (from load_scenario or parse_scenario)")
    argument("verify_plan", "plan", plan, Plan, "a Plan (from plan or load_plan)")
    if options is not None:
        argument("verify_plan", "options", options, VerifyOptions, "a VerifyOptions or None")
    opt = options or VerifyOptions()
    if opt.threads is not None:
        warnings.warn("VerifyOptions.threads is ignored: the verifier runs on the caller's "
                      "thread", DeprecationWarning, stacklevel=2)
    tol = opt.tolerance
    out: list[Violation] = []
    drones = {d.id: d for d in sc.drones}
    goals = {g.id: g for g in sc.goals}
    T = float(plan.arrival_time)
    # -- structure --------------------------------------------------------------------------
    ids = [d.id for d in plan.drones]
    if sorted(ids) != sorted(drones):
        missing = sorted(set(drones) - set(ids))
        extra = sorted(set(ids) - set(drones))
        out.append(Violation("drones", f"plan drones differ from scenario (missing {missing}, "
                                       f"unknown {extra})"))
        return VerifyReport(violations=out)
    for d in plan.drones:
        tr = d.trajectory
        if d.goal not in goals:
            out.append(Violation("goal", f"{d.id} flies to unknown goal {d.goal!r}", (d.id,)))
        if abs(tr.breaks[0]) > 1e-9 or abs(tr.breaks[-1] - T) > 1e-6:
            out.append(Violation("timing", f"{d.id} flies [{tr.breaks[0]:g}, {tr.breaks[-1]:g}] s, "
                                           f"not [0, {T:g}] s", (d.id,)))
        if not abs(d.radius - drones[d.id].radius) <= 1e-12:  # (NaN too)
            out.append(Violation("radius", f"{d.id} has radius {d.radius}, scenario says "
                                           f"{drones[d.id].radius}", (d.id,)))
    if out:
        return VerifyReport(violations=out)

    lim = sc.limits
    n = len(plan.drones)
    radii = np.array([drones[d.id].radius for d in plan.drones])
    starts = np.array([drones[d.id].start for d in plan.drones])
    # -- boundary states and continuity --------------------------------------------------------
    hulls = []  # per drone: control points of position, velocity, acceleration (used below too)
    for idx, d in enumerate(plan.drones):
        tr = d.trajectory
        # a Bezier curve and its derivatives start at their first control points and end at
        # their last ones (the endpoint property: exact, no basis to evaluate)
        derived = [tr.control_points, *(tr.derivative_control_points(k) for k in (1, 2))]
        hulls.append(derived)
        p0, v0, a0 = (c[0, 0] for c in derived)
        p1, v1, a1 = (c[-1, -1] for c in derived)
        if np.linalg.norm(p0 - starts[idx]) > tol:
            out.append(Violation("start", f"{d.id} starts at {p0.round(3).tolist()}, not at its "
                                          f"start {starts[idx].tolist()}", (d.id,), 0.0))
        if np.linalg.norm(v0) > tol or np.linalg.norm(a0) > tol:
            out.append(Violation("start", f"{d.id} is not at rest at t = 0", (d.id,), 0.0))
        if np.linalg.norm(p1 - d.arrival_point) > tol:
            out.append(Violation("arrival", f"{d.id} ends at {p1.round(3).tolist()}, not at its "
                                            "arrival point", (d.id,), T))
        if np.linalg.norm(v1) > tol or np.linalg.norm(a1) > tol:
            out.append(Violation("arrival", f"{d.id} is not at rest at the arrival time", (d.id,),
                                 T))
        for order, name in ((0, "position"), (1, "velocity"), (2, "acceleration")):
            cps = derived[order]
            jump = np.linalg.norm(cps[:-1, -1] - cps[1:, 0], axis=1)
            scale = 1.0 if order == 0 else (lim.max_speed if order == 1 else lim.max_acceleration)
            for k in np.flatnonzero(jump > tol * max(scale, 1.0)):
                out.append(Violation("continuity", f"{d.id} {name} jumps by {jump[k]:.3g} at "
                                     f"t = {tr.breaks[k + 1]:.2f} s", (d.id,),
                                     float(tr.breaks[k + 1]), float(jump[k])))
    # -- goals --------------------------------------------------------------------------------
    by_goal: dict[str, list[int]] = {}
    for idx, d in enumerate(plan.drones):
        by_goal.setdefault(d.goal, []).append(idx)
    if n >= len(goals):
        for gid in goals:
            if gid not in by_goal:
                out.append(Violation("coverage", f"goal {gid} has no drone"))
    for gid, members in by_goal.items():
        g = goals[gid]
        gp = np.asarray(g.position)
        for idx in members:
            dist = float(np.linalg.norm(plan.drones[idx].arrival_point - gp))
            allowed = g.arrival_radius if len(members) > 1 else 0.0
            if dist > allowed + tol:
                out.append(Violation("arrival", f"{plan.drones[idx].id} arrives {dist:.2f} m from "
                                     f"goal {gid} (allowed {allowed:g} m)", (plan.drones[idx].id,),
                                     T, dist - allowed))
        if len(members) > 1:
            vec = np.array([plan.drones[i].arrival_point - gp for i in members])
            bear = np.arctan2(vec[:, 1], vec[:, 0])
            for a in range(len(members)):
                for b in range(a + 1, len(members)):
                    dth = np.degrees(abs((bear[a] - bear[b] + np.pi) % (2 * np.pi) - np.pi))
                    if dth < opt.min_approach_angle:
                        na, nb = plan.drones[members[a]].id, plan.drones[members[b]].id
                        out.append(Violation("approach", f"{na} and {nb} approach goal {gid} only "
                                             f"{dth:.1f} deg apart", (na, nb), T))

    # -- dense checks ---------------------------------------------------------------------------
    vbound = np.array([_lengths(h[1]).max() for h in hulls])
    t = np.arange(0.0, T + opt.dt, opt.dt)
    t[-1] = min(t[-1], T)
    t = np.unique(np.append(t, T))

    curves = [d.trajectory for d in plan.drones]
    # speeds and accelerations on a grid 4 times finer (for the limits, last)
    tf = np.linspace(0.0, T, max(len(t) * 4, 200))
    pos = evaluate_many(curves, t)  # (N, T, 2)
    flown = _lengths(np.diff(pos, axis=1)).sum(axis=1)

    # Near contacts are found block by block: a block's samples lie in a circle, and a pair
    # (or a drone and a zone) whose circles stay ``slack + _REACH`` apart is proven apart over
    # that block without a sample.  Only the rest is sampled; the flagged samples, the
    # violations and every reported figure are those of checking every sample.
    centre, spread = _block_circles(pos, _BLOCK)
    blocks = np.minimum(np.arange(centre.shape[1])[:, None] * _BLOCK + np.arange(_BLOCK),
                        len(t) - 1)  # (B, _BLOCK) sample indices, the last block padded

    # clearance (per drone, per zone)
    min_clear = np.full(n, np.inf)
    zc, zr = sc.zone_centers, sc.zone_radii
    if len(zr):
        for idx in range(n):
            slack = vbound[idx] * opt.dt / 2
            reach = slack + _REACH
            gap = _lengths(centre[idx][:, None, :] - zc[None]) - zr - radii[idx]
            low = gap - spread[idx][:, None]  # (B, Z): no sample of block b nearer zone z
            near = low < reach
            near_blocks = np.flatnonzero(near.any(axis=1))
            samples = np.unique(blocks[near_blocks])
            m_t = np.full(len(t), np.inf)
            if len(samples):
                zones = near.any(axis=0)
                m_t[samples] = _zone_margins(pos[idx, samples], zc[zones], zr[zones],
                                             radii[idx]).min(axis=1)
            if not m_t.min() <= reach:
                # never near a zone: its least clearance, from each zone's nearest sample
                # (every sample is more than the reach, hence the slack, from every zone)
                m_t = np.full(len(t), _least_clearance(pos[idx], blocks, low,
                                                       gap + spread[idx][:, None], zc, zr,
                                                       radii[idx]))
            flagged = m_t < slack
            if flagged.any():
                ft = _fine_times(t, flagged, opt.dt, opt.refine, T)
                fp = plan.drones[idx].trajectory.evaluate(ft)
                fm = _zone_margins(fp, zc, zr, radii[idx])
                fmin = fm.min(axis=1)
                worst = int(np.argmin(fmin))
                m_all = min(float(m_t.min()), float(fmin[worst]))
                if fmin[worst] < -tol:
                    z = int(np.argmin(fm[worst]))
                    out.append(Violation("clearance", f"{plan.drones[idx].id} enters zone "
                                         f"{sc.zone_id(z)} by {-fmin[worst]:.3f} m at "
                                         f"t = {ft[worst]:.2f} s", (plan.drones[idx].id,),
                                         float(ft[worst]), float(-fmin[worst])))
            else:
                m_all = float(m_t.min())
            min_clear[idx] = m_all

    # separation (pairs)
    min_sep = np.full(n, np.inf)
    min_ratio = float("inf")
    if n > 1:
        ii, jj = np.triu_indices(n, 1)
        need = radii[ii] + radii[jj]
        slack = (vbound[ii] + vbound[jj]) * opt.dt / 2
        reach = float(slack.max()) + _REACH
        mins, ratio, flagged = _near_pairs(pos, ii, jj, need, slack, centre, spread, blocks,
                                           reach)
        close = list(flagged)
        fine = [_fine_times(t, flagged[p], opt.dt, opt.refine, T) for p in close]
        gaps = _pair_gaps(curves, ii[close], jj[close], fine)
        for p, ft, fd in zip(close, fine, gaps, strict=True):
            ia, ib = int(ii[p]), int(jj[p])
            fm = fd - need[p]
            w = int(np.argmin(fm))
            mins[p] = min(mins[p], float(fm[w]))
            ratio[p] = min(ratio[p], float(fd[w] / need[p]))
            if fm[w] < -tol:
                out.append(Violation("separation", f"{plan.drones[ia].id} and "
                                     f"{plan.drones[ib].id} come {fd[w]:.3f} m apart (need "
                                     f"{need[p]:.2f} m) at t = {ft[w]:.2f} s",
                                     (plan.drones[ia].id, plan.drones[ib].id), float(ft[w]),
                                     float(-fm[w])))
        np.minimum.at(min_sep, ii, mins)
        np.minimum.at(min_sep, jj, mins)
        # a pair never sampled stays at least ``reach`` apart: a drone all of whose pairs do
        # gets its least separation in full
        for lone in np.flatnonzero(~(min_sep <= reach)):
            others = np.flatnonzero(np.arange(n) != lone)
            apart = _lengths(pos[others] - pos[lone])
            min_sep[lone] = float((apart - (radii[others] + radii[lone])[:, None]).min())
        min_ratio = float(ratio.min())
        if not min_ratio <= 1.0 + reach / float(need.max()):
            min_ratio = _least_ratio(pos, ii, jj, need)

    # limits and bounds
    xmin, ymin, xmax, ymax = sc.bounds
    peak_v, at_v = _peaks(curves, [h[1] for h in hulls], tf)
    peak_a, at_a = _peaks(curves, [h[2] for h in hulls], tf)
    for idx, d in enumerate(plan.drones):
        tr = d.trajectory
        # The control-point hulls bound |v| and |a| rigorously; where a hull exceeds a limit the
        # fine samples decide, widened by the derivative's own hull times half the step.
        half = (tf[1] - tf[0]) / 2 if len(tf) > 1 else 0.0
        v_hull = float(vbound[idx])
        a_hull = float(_lengths(hulls[idx][2]).max())
        j_hull = float(_lengths(tr.derivative_control_points(3)).max())
        v_lim, a_lim = lim.max_speed * (1 + tol), lim.max_acceleration * (1 + tol)
        if v_hull > v_lim and peak_v[idx] + a_hull * half > v_lim:
            at = int(at_v[idx])
            out.append(Violation("speed", f"{d.id} reaches {peak_v[idx]:.2f} m/s (max "
                                 f"{lim.max_speed:g}) at t = {tf[at]:.2f} s", (d.id,),
                                 float(tf[at]),
                                 peak_v[idx] - lim.max_speed))
        if a_hull > a_lim and peak_a[idx] + j_hull * half > a_lim:
            at = int(at_a[idx])
            out.append(Violation("acceleration", f"{d.id} reaches {peak_a[idx]:.2f} m/s^2 (max "
                                 f"{lim.max_acceleration:g}) at t = {tf[at]:.2f} s", (d.id,),
                                 float(tf[at]), peak_a[idx] - lim.max_acceleration))
        cps = tr.control_points.reshape(-1, 2)
        lo_ok = np.all(cps >= [xmin - tol, ymin - tol])
        hi_ok = np.all(cps <= [xmax + tol, ymax + tol])
        if not (lo_ok and hi_ok):
            pts = tr.evaluate(tf)
            outside = (pts[:, 0] < xmin - tol) | (pts[:, 0] > xmax + tol) | \
                      (pts[:, 1] < ymin - tol) | (pts[:, 1] > ymax + tol)
            if outside.any():
                at = int(np.argmax(outside))
                out.append(Violation("bounds", f"{d.id} leaves the bounds at t = {tf[at]:.2f} s",
                                     (d.id,), float(tf[at])))
    return VerifyReport(violations=out, min_separation=min_sep, min_clearance=min_clear,
                        peak_speed=peak_v, peak_acceleration=peak_a, path_length=flown,
                        min_separation_ratio=min_ratio)
