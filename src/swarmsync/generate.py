"""Seeded scenario generators: reproducible ``swarmsync.scenario/1`` problems of any size.

Four families, each a different kind of difficulty:

``open``
    The paper's set-up (Section 6): drones along the west side of a square field, goals in the
    east part, keep-out zones of radius about 25-70 m (scaled with the world) scattered over
    the field.
``swap``
    Two groups of drones on the west and east sides; half the goals near each side, so each
    group's goals lie on the far side and the groups' paths cross in the middle.
``ring``
    Drones evenly spaced on a ring, goals just inside the ring near antipodal points, so paths
    converge on the centre, where the zones are.
``dense``
    A square field of many small zones (radius 5-15 m) in the middle, between west starts and
    the goals straight behind it in the east, packed with gaps as narrow as two drone
    diameters.

The world is the square ``[0, L] x [0, L]`` with side [m]
``L = 800 * sqrt(max(1, drones / 16, goals / 12, zones / 60))`` unless ``size`` is given: 800 m
(the paper's map) up to 16 drones, 1600 m for 64 drones, 3200 m for 256.  Drones have the
safety radius r = 3 m, goals the arrival radius 10 m.

Guarantees (checked by the tests):

- starts are pairwise >= 4 r apart and >= r + 10 m from every zone edge;
- goals are pairwise >= 4 arrival radii apart, >= 40 m from starts and the bounds, and >= 30 m
  from every zone edge, so drones sharing a goal can reach its arrival ring from distinct
  directions;
- zones lie inside the bounds and are pairwise, and from the bounds, at least 20 m apart (12 m,
  two drone diameters, in ``dense``).  Inflated by r they are therefore disjoint and clear of
  the bounds, so the free space is connected: every goal is reachable from every start.

The generator draws from ``numpy.random.default_rng(seed)`` only and rounds coordinates to
1 cm, so the same arguments always give the same :class:`~swarmsync.scenario.Scenario`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from swarmsync._files import write_atomically
from swarmsync.scenario import MAX_DRONES, MAX_GOALS, MAX_ZONES, Scenario, parse_scenario

__all__ = ["FAMILIES", "generate_scenario", "launch_grid", "scenario_to_dict", "world_side",
           "write_scenario"]

FAMILIES = ("open", "swap", "ring", "dense")

Array = NDArray[np.float64]
Sampler = Callable[[np.random.Generator, int], Array]

DRONE_RADIUS = 3.0  # [m], r_i of every generated drone
ARRIVAL_RADIUS = 10.0  # [m]
_BASE_SIDE = 800.0  # [m], the paper's map
_START_WALL = 20.0  # [m], least distance of a start from the bounds
_GOAL_WALL = 40.0  # [m], room for the arrival ring and an approach from outside it
_START_CLEAR = DRONE_RADIUS + 10.0  # [m], least distance of a start from a zone edge
_GOAL_CLEAR = 30.0  # [m], least distance of a goal from a zone edge
_START_SPACING = 4.0 * DRONE_RADIUS  # [m]
_GOAL_SPACING = 4.0 * ARRIVAL_RADIUS  # [m]
_GOAL_START_SPACING = 40.0  # [m]
_BATCH = 64  # candidates drawn per rejection-sampling round
_ROUNDS = 40  # rounds before a zone is shrunk
_CM = 2  # decimals kept: coordinates and radii are rounded to 1 cm


@dataclass(frozen=True)
class _Family:
    """How one family sizes its zones and limits."""

    radius_range: tuple[float, float]  # [m] before scaling
    scale_with_world: bool  # multiply radii by L / 800
    coverage: float  # share of the zone region the zones may cover (dense: with half gaps)
    gap: float  # [m] least gap between zones and from zones to the bounds
    limits: tuple[float, float, float]  # cruise [m/s], max speed [m/s], max acceleration [m/s^2]


_FAMILIES: dict[str, _Family] = {
    "open": _Family((25.0, 70.0), True, 0.20, 20.0, (10.0, 15.0, 4.0)),
    "swap": _Family((25.0, 70.0), True, 0.20, 20.0, (10.0, 15.0, 4.0)),
    "ring": _Family((25.0, 70.0), True, 0.20, 20.0, (8.0, 12.0, 4.0)),
    "dense": _Family((5.0, 15.0), False, 0.40, 4.0 * DRONE_RADIUS, (6.0, 10.0, 3.0)),
}


@dataclass(frozen=True)
class _Layout:
    """Starts, goals and where zones may go, before the zones are drawn."""

    starts: Array  # (N, 2) [m]
    goals: Array  # (G, 2) [m]
    sample_zone: Sampler  # draws (k, 2) candidate zone centres [m]
    zone_area: float  # [m^2] of the region sample_zone covers


def world_side(drones: int, goals: int, zones: int) -> float:
    """Side [m] of the square world the generator uses for these counts.

    ``800 * sqrt(max(1, drones / 16, goals / 12, zones / 60))``: the paper's 800 m map up to
    16 drones, growing so the area per drone (and per goal and zone) stays constant.
    """
    return _BASE_SIDE * math.sqrt(max(1.0, drones / 16.0, goals / 12.0, zones / 60.0))


def launch_grid(drones: int, columns: int, spacing: float, bearing: float = 0.0,
                origin: tuple[float, float] = (0.0, 0.0)) -> Array:
    """(drones, 2) starts [m] on a launch grid: rows of ``columns`` drones ``spacing`` apart
    (the first at ``origin``), turned by ``bearing`` [rad] counter-clockwise about it.

    Drones of radius ``r`` may stand as close as ``spacing = 2 r`` (the scenario's contract),
    and the planner flies them from there at any bearing.
    """
    turn = np.array([[math.cos(bearing), -math.sin(bearing)],
                     [math.sin(bearing), math.cos(bearing)]])
    cells = np.array([(k % columns, k // columns) for k in range(drones)], dtype=float)
    return cells.reshape(-1, 2) * spacing @ turn.T + np.asarray(origin, dtype=float)


def generate_scenario(
    family: str,
    *,
    drones: int,
    goals: int,
    zones: int,
    seed: int,
    size: float | None = None,
) -> Scenario:
    """Generate a valid scenario of the given family, deterministically from ``seed``.

    Parameters
    ----------
    family:
        One of :data:`FAMILIES`: ``"open"``, ``"swap"``, ``"ring"`` or ``"dense"``.
    drones:
        Number of drones (>= 1), each of safety radius 3 m.
    goals:
        Number of goals (>= 1), each of arrival radius 10 m.
    zones:
        Number of keep-out zones (>= 0); the result has exactly this many.
    seed:
        Seed of ``numpy.random.default_rng``; equal arguments give equal scenarios.
    size:
        Side [m] of the square world ``[0, size]^2``; default :func:`world_side`.

    Returns
    -------
    Scenario
        Validated by :func:`~swarmsync.scenario.parse_scenario`, with source
        ``<generated:{family}:{seed}>``.  Limits [m/s, m/s, m/s^2] (cruise, max speed, max
        acceleration): ``open`` and ``swap`` 10, 15, 4 (the defaults); ``ring`` 8, 12, 4;
        ``dense`` 6, 10, 3.

        ``dense`` packs its goals 40 m apart behind the field.  With several drones a goal,
        the approach legs of such goals can clash, and then the goals may hold fewer drones
        than the fleet (:func:`~swarmsync.assignment.fleet_capacity`; 256 drones at 48
        goals, seeds 0 and 1: 253 and 252).  The goals are then drawn again from the same
        seed, far enough apart that no legs clash (88 m), when the goal box has room.  Every
        dense scenario the fleet fits is drawn as before.

    Raises
    ------
    ValueError
        For an unknown family, counts out of range, or a ``size`` too small for the counts.
    """
    if family not in _FAMILIES:
        raise ValueError(f"unknown family {family!r}; choose one of {FAMILIES}")
    for what, n, lo, hi in (
        ("drones", drones, 1, MAX_DRONES),
        ("goals", goals, 1, MAX_GOALS),
        ("zones", zones, 0, MAX_ZONES),
    ):
        if not isinstance(n, int) or isinstance(n, bool) or not lo <= n <= hi:
            raise ValueError(f"{what} must be an integer in [{lo}, {hi}], got {n!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    side = world_side(drones, goals, zones) if size is None else float(size)
    if not (math.isfinite(side) and side > 0.0):
        raise ValueError(f"size must be a positive number of metres, got {size!r}")
    side = round(side, _CM)
    fam = _FAMILIES[family]
    rng = np.random.default_rng(seed)
    layout = _LAYOUTS[family](rng, drones, goals, zones, side, fam)
    _check_layout(layout, side, family)
    centers, radii = _place_zones(rng, zones, side, fam, layout)
    doc = _document(family, seed, side, fam, layout, centers, radii)
    sc = parse_scenario(doc, source=f"<generated:{family}:{seed}>")
    if family == "dense" and not _goals_hold_fleet(sc):
        # the approach legs of goals packed 40 m apart clash: drawn again (from the same
        # seed: the same starts) with goals far enough apart that none can
        rng = np.random.default_rng(seed)
        try:
            layout = _layout_dense(rng, drones, goals, zones, side, fam, _clear_goal_spacing())
            _check_layout(layout, side, family)
        except ValueError:  # no room for them: the scenario as drawn (the planner says why)
            return sc
        centers, radii = _place_zones(rng, zones, side, fam, layout)
        doc = _document(family, seed, side, fam, layout, centers, radii)
        sc = parse_scenario(doc, source=f"<generated:{family}:{seed}>")
    return sc


def _clear_goal_spacing() -> float:
    """[m] Goals this far apart have approach legs that never clash: each leg reaches the
    arrival radius and the assignment's leg tail out from its goal, and two such legs stay
    1 m farther apart than the separation the assignment keeps between legs."""
    from swarmsync.assignment import AssignmentOptions

    opt = AssignmentOptions()
    return 2.0 * (ARRIVAL_RADIUS + opt.leg_tail) + 2.0 * DRONE_RADIUS + opt.separation_margin + 1.0


def _goals_hold_fleet(sc: Scenario) -> bool:
    """Whether the goals of ``sc`` can hold its drones together, with the default roadmap
    and assignment options (:func:`~swarmsync.assignment.fleet_capacity`)."""
    from swarmsync.assignment import fleet_capacity, slot_clashes
    from swarmsync.roadmap import build_roadmap

    rm = build_roadmap(sc)
    conflicts, cross = slot_clashes(sc, rm)
    slots = [len(a) for a in rm.approach]
    return fleet_capacity(slots, conflicts, cross, enough=len(sc.drones)) >= len(sc.drones)


# -- layouts of starts and goals ----------------------------------------------------------------


def _round(p: Array) -> Array:
    return np.round(np.asarray(p, dtype=float), _CM)


def _round_inside(p: Array, lo: Array | tuple[float, float],
                  hi: Array | tuple[float, float]) -> Array:
    """``p`` rounded to the centimetre and kept within [lo, hi]: a point drawn at a bound
    can round past it (by under half a centimetre), and the bound is then the nearest
    centimetre inside."""
    unit = 10.0**_CM
    lo_c = np.ceil(np.asarray(lo, dtype=float) * unit - 1e-9) / unit
    hi_c = np.floor(np.asarray(hi, dtype=float) * unit + 1e-9) / unit
    lo_c = np.where(lo_c < lo, lo_c + 1.0 / unit, lo_c)  # float rounding of the bounds
    hi_c = np.where(hi_c > hi, hi_c - 1.0 / unit, hi_c)
    return np.clip(_round(p), lo_c, hi_c)


def _side_block(rng: np.random.Generator, n: int, side: float, east: bool) -> Array:
    """``n`` starts [m] in columns along the west (or east) side, jittered, >= 4 r apart.

    The pitch spreads a few drones over the side (at most 80 m apart) and packs many into
    more columns; jitter is bounded so neighbours keep at least the start spacing.
    """
    if n == 0:
        return np.empty((0, 2))
    height = side - 2.0 * _START_WALL
    pitch = max(1.5 * _START_SPACING, min(height / max(n, 1), 80.0))
    jitter = min(0.25 * pitch, 0.45 * (pitch - _START_SPACING))
    per_col = min(n, int((height - 2.0 * jitter) // pitch) + 1)  # jitter stays inside too
    pts = []
    for i in range(n):
        col, row = divmod(i, per_col)
        in_col = min(per_col, n - col * per_col)
        x = _START_WALL + jitter + col * pitch
        y = side / 2.0 + (row - (in_col - 1) / 2.0) * pitch
        pts.append((side - x if east else x, y))
    p = np.asarray(pts, dtype=float) + rng.uniform(-jitter, jitter, size=(n, 2))
    wall = (_START_WALL, _START_WALL)
    return _round_inside(p, wall, (side - _START_WALL, side - _START_WALL))


def _scatter(
    rng: np.random.Generator,
    n: int,
    box: tuple[float, float, float, float],
    avoid: Array,
    side: float,
    spacing: float = _GOAL_SPACING,
) -> Array:
    """``n`` goals [m] uniform in ``box`` (xmin, ymin, xmax, ymax), by rejection.

    Goals keep ``spacing`` [m] from each other and the goal-start spacing from ``avoid``,
    and the goal wall from the bounds of a world of ``side`` [m].
    """
    xmin, ymin, xmax, ymax = box
    if not (xmin < xmax and ymin < ymax):
        raise ValueError("the world is too small for the goals; give a larger size")
    out: list[Array] = []
    for _ in range(n):
        for _round_no in range(_ROUNDS):
            cand = _round_inside(rng.uniform((xmin, ymin), (xmax, ymax), size=(_BATCH, 2)),
                                 (_GOAL_WALL, _GOAL_WALL), (side - _GOAL_WALL,) * 2)
            ok = np.ones(_BATCH, dtype=bool)
            if len(avoid):
                ok &= _min_dist(cand, avoid) >= _GOAL_START_SPACING
            if out:
                ok &= _min_dist(cand, np.asarray(out)) >= spacing
            if ok.any():
                out.append(cand[int(np.argmax(ok))])
                break
        else:
            raise ValueError(f"cannot fit {n} goals in the world; give a larger size")
    return np.asarray(out, dtype=float).reshape(-1, 2)


def _box_sampler(box: tuple[float, float, float, float]) -> Sampler:
    lo, hi = (box[0], box[1]), (box[2], box[3])

    def sample(rng: np.random.Generator, k: int) -> Array:
        return rng.uniform(lo, hi, size=(k, 2))

    return sample


def _disk_sampler(center: tuple[float, float], radius: float) -> Sampler:
    def sample(rng: np.random.Generator, k: int) -> Array:
        u = rng.uniform(0.0, 1.0, size=(k, 2))
        rho, phi = radius * np.sqrt(u[:, 0]), 2.0 * np.pi * u[:, 1]
        return np.column_stack([center[0] + rho * np.cos(phi), center[1] + rho * np.sin(phi)])

    return sample


def _layout_open(
    rng: np.random.Generator, n: int, g: int, z: int, side: float, fam: _Family
) -> _Layout:
    starts = _side_block(rng, n, side, east=False)
    box = (0.6 * side, _GOAL_WALL, side - _GOAL_WALL, side - _GOAL_WALL)
    goals = _scatter(rng, g, box, starts, side)
    return _Layout(starts, goals, _box_sampler((0.0, 0.0, side, side)), side * side)


def _layout_swap(
    rng: np.random.Generator, n: int, g: int, z: int, side: float, fam: _Family
) -> _Layout:
    west = _side_block(rng, (n + 1) // 2, side, east=False)
    east = _side_block(rng, n // 2, side, east=True)
    starts = np.vstack([west, east])
    # the west group's goals lie near the east side and the east group's near the west side
    east_goals = _scatter(
        rng, (g + 1) // 2, (0.72 * side, _GOAL_WALL, 0.9 * side, side - _GOAL_WALL), starts,
        side,
    )
    west_goals = _scatter(
        rng, g // 2, (0.1 * side, _GOAL_WALL, 0.28 * side, side - _GOAL_WALL), starts,
        side,
    )
    goals = np.vstack([east_goals, west_goals])
    return _Layout(starts, goals, _box_sampler((0.0, 0.0, side, side)), side * side)


def _layout_ring(
    rng: np.random.Generator, n: int, g: int, z: int, side: float, fam: _Family
) -> _Layout:
    c = side / 2.0
    r_start = 0.42 * side
    r_goal = r_start - max(_GOAL_START_SPACING + 10.0, 0.08 * r_start)
    theta0 = rng.uniform(0.0, 2.0 * np.pi)
    theta = theta0 + 2.0 * np.pi * np.arange(n) / n
    starts = _round(np.column_stack([c + r_start * np.cos(theta), c + r_start * np.sin(theta)]))
    # goals opposite the ring's start, with small jitter in angle and radius
    phi = theta0 + np.pi + 2.0 * np.pi * np.arange(g) / g
    phi += rng.uniform(-0.15, 0.15, size=g) * (np.pi / g)
    rho = r_goal + rng.uniform(-5.0, 5.0, size=g)
    goals = _round(np.column_stack([c + rho * np.cos(phi), c + rho * np.sin(phi)]))
    return _Layout(starts, goals, _disk_sampler((c, c), r_start), np.pi * r_start**2)


def _layout_dense(
    rng: np.random.Generator, n: int, g: int, z: int, side: float, fam: _Family,
    spacing: float = _GOAL_SPACING,
) -> _Layout:
    # a square field in the middle, sized so its zones with half their gaps around them cover
    # ``coverage`` of it (E[(r + gap/2)^2] for r uniform in radius_range)
    lo, hi = fam.radius_range
    mean_eff = (lo**2 + lo * hi + hi**2) / 3.0 + fam.gap * (lo + hi) / 2.0 + fam.gap**2 / 4.0
    field = math.sqrt(z * np.pi * mean_eff / fam.coverage)
    field = float(np.clip(field, 2.0 * hi + 2.0 * fam.gap, 0.6 * side))
    c = side / 2.0
    starts = _side_block(rng, n, side, east=False)
    # goals straight behind the field, so the direct routes cross it; the goal box is taller
    # than the field only when that many goals need the room
    width = 0.18 * side - _GOAL_WALL
    height = max(field, 3.0 * g * spacing**2 / max(width, 1.0))
    y0, y1 = max(_GOAL_WALL, c - height / 2.0), min(side - _GOAL_WALL, c + height / 2.0)
    goals = _scatter(rng, g, (0.82 * side, y0, side - _GOAL_WALL, y1), starts, side, spacing)
    box = (c - field / 2.0, c - field / 2.0, c + field / 2.0, c + field / 2.0)
    return _Layout(starts, goals, _box_sampler(box), field * field)


_LAYOUTS: dict[str, Callable[[np.random.Generator, int, int, int, float, _Family], _Layout]] = {
    "open": _layout_open,
    "swap": _layout_swap,
    "ring": _layout_ring,
    "dense": _layout_dense,
}


def _min_dist(p: Array, q: Array) -> Array:
    """(P,) distance [m] from each point of ``p`` (P, 2) to its nearest point of ``q`` (Q, 2)."""
    return np.min(np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1]), axis=1)


def _pair_min(p: Array) -> float:
    """Least pairwise distance [m] among points ``p`` (P, 2); ``inf`` for fewer than two."""
    if len(p) < 2:
        return math.inf
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def _check_layout(layout: _Layout, side: float, family: str) -> None:
    """Raise ValueError when the starts and goals do not fit the world (``size`` too small)."""
    s, g = layout.starts, layout.goals
    fits = (
        _pair_min(s) >= _START_SPACING
        and _pair_min(g) >= _GOAL_SPACING
        and float(_min_dist(g, s).min()) >= _GOAL_START_SPACING
        and bool(np.all((s >= _START_WALL) & (s <= side - _START_WALL)))
        and bool(np.all((g >= _GOAL_WALL) & (g <= side - _GOAL_WALL)))
    )
    if not fits:
        raise ValueError(
            f"{len(s)} drones and {len(g)} goals do not fit a {side:g} m {family!r} world; "
            "give a larger size (or leave it out)"
        )


# -- zones --------------------------------------------------------------------------------------


def _zone_radii(rng: np.random.Generator, z: int, side: float, fam: _Family, area: float) -> Array:
    """Radii [m] of ``z`` zones, largest first, capped to cover ``fam.coverage`` of ``area``."""
    lo, hi = fam.radius_range
    scale = side / _BASE_SIDE if fam.scale_with_world else 1.0
    if z and fam.scale_with_world:
        # E[r^2] of the unscaled radii: z zones cover z * pi * E[r^2] * scale^2 on average
        mean_sq = (lo**2 + lo * hi + hi**2) / 3.0
        scale = min(scale, math.sqrt(fam.coverage * area / (z * np.pi * mean_sq)))
    radii = rng.uniform(lo, hi, size=z) * scale
    return np.asarray(np.sort(np.round(np.maximum(radii, 1.0), _CM))[::-1], dtype=np.float64)


def _place_zones(
    rng: np.random.Generator, z: int, side: float, fam: _Family, layout: _Layout
) -> tuple[Array, Array]:
    """Rejection-sample ``z`` zones: (z, 2) centres [m] and (z,) radii [m].

    A candidate is kept when it lies ``gap`` inside the bounds, ``gap`` away from every zone
    already placed and clear of the starts and goals.  A zone that finds no place in
    ``_ROUNDS`` rounds is shrunk by 15 % and tried again (down to 1 m).
    """
    radii = _zone_radii(rng, z, side, fam, layout.zone_area)
    centers = np.empty((z, 2))
    for i in range(z):
        r = float(radii[i])
        while True:
            for _ in range(_ROUNDS):
                cand = _round(layout.sample_zone(rng, _BATCH))
                ok = np.all((cand >= r + fam.gap) & (cand <= side - r - fam.gap), axis=1)
                ok &= _min_dist(cand, layout.starts) >= r + _START_CLEAR
                ok &= _min_dist(cand, layout.goals) >= r + _GOAL_CLEAR
                if i:
                    gaps = np.hypot(*(cand[:, None, :] - centers[None, :i, :]).transpose(2, 0, 1))
                    ok &= np.all(gaps >= r + radii[None, :i] + fam.gap, axis=1)
                if ok.any():
                    centers[i] = cand[int(np.argmax(ok))]
                    break
            else:
                if r <= 1.0:
                    raise ValueError(f"cannot fit {z} zones in the world; give a larger size")
                r = max(1.0, round(0.85 * r, _CM))
                continue
            radii[i] = r
            break
    return centers, radii


# -- documents and files ------------------------------------------------------------------------


def _document(
    family: str,
    seed: int,
    side: float,
    fam: _Family,
    layout: _Layout,
    centers: Array,
    radii: Array,
) -> dict[str, Any]:
    n, g = len(layout.starts), len(layout.goals)
    dw, gw = len(str(n)), len(str(g))
    cruise, vmax, amax = fam.limits
    return {
        "name": f"{family}-{n}d{g}g{len(radii)}z-s{seed}",
        "bounds": [0.0, 0.0, side, side],
        "zones": [
            {"center": [float(c[0]), float(c[1])], "radius": float(r)}
            for c, r in zip(centers, radii, strict=True)
        ],
        "drones": [
            {"id": f"D{i + 1:0{dw}d}", "start": [float(p[0]), float(p[1])], "radius": DRONE_RADIUS}
            for i, p in enumerate(layout.starts)
        ],
        "goals": [
            {
                "id": f"G{k + 1:0{gw}d}",
                "position": [float(p[0]), float(p[1])],
                "arrival_radius": ARRIVAL_RADIUS,
            }
            for k, p in enumerate(layout.goals)
        ],
        "limits": {"cruise_speed": cruise, "max_speed": vmax, "max_acceleration": amax},
    }


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """The scenario as a ``swarmsync.scenario/1`` document of plain lists, dicts and floats.

    Keys follow the contract's order; optional keys left unset (``arrival_time``, ``origin``)
    are omitted.  ``parse_scenario(scenario_to_dict(sc)) == sc``.
    """
    doc: dict[str, Any] = {
        "name": sc.name,
        "bounds": [float(v) for v in sc.bounds],
        "zones": [{"center": list(z.center), "radius": z.radius} for z in sc.zones],
        "drones": [{"id": d.id, "start": list(d.start), "radius": d.radius} for d in sc.drones],
        "goals": [
            {"id": g.id, "position": list(g.position), "arrival_radius": g.arrival_radius}
            for g in sc.goals
        ],
        "limits": {
            "cruise_speed": sc.limits.cruise_speed,
            "max_speed": sc.limits.max_speed,
            "max_acceleration": sc.limits.max_acceleration,
        },
    }
    if sc.arrival_time is not None:
        doc["arrival_time"] = sc.arrival_time
    doc["altitude"] = sc.altitude
    if sc.origin is not None:
        doc["origin"] = {"lat": sc.origin.lat, "lon": sc.origin.lon, "alt": sc.origin.alt}
    return doc


_ITEM_LISTS = ("zones", "drones", "goals")


class _FlowMap(dict[str, Any]):
    """A mapping the YAML writer puts on one line (one zone, drone or goal per line)."""


class _Dumper(yaml.SafeDumper):
    """Block style at the top, flow style for lists of numbers and for each item."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _represent_flow_map(dumper: yaml.SafeDumper, data: _FlowMap) -> yaml.Node:
    return dumper.represent_mapping("tag:yaml.org,2002:map", data, flow_style=True)


_Dumper.add_representer(list, _represent_list)
_Dumper.add_representer(_FlowMap, _represent_flow_map)


def _to_yaml(doc: dict[str, Any]) -> str:
    out: dict[str, Any] = {}
    for k, v in doc.items():
        if k in _ITEM_LISTS:
            out[k] = [_FlowMap(it) for it in v]
        elif isinstance(v, dict):  # limits, origin
            out[k] = _FlowMap(v)
        else:
            out[k] = v
    body = yaml.dump(out, Dumper=_Dumper, sort_keys=False, width=1 << 16, allow_unicode=True)
    return "# swarmsync.scenario/1 (units: metres, seconds)\n" + body


def _to_json(doc: dict[str, Any]) -> str:
    lines = []
    for k, v in doc.items():
        key = json.dumps(k)
        if k in _ITEM_LISTS and v:
            items = ",\n".join(f"    {json.dumps(it, allow_nan=False)}" for it in v)
            lines.append(f"  {key}: [\n{items}\n  ]")
        else:
            lines.append(f"  {key}: {json.dumps(v, allow_nan=False)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def write_scenario(sc: Scenario, path: str | Path) -> Path:
    """Write ``sc`` as a scenario file, atomically (a temporary file, then ``os.replace``).

    Parameters
    ----------
    sc:
        The scenario.
    path:
        Destination; ``.yaml`` or ``.yml`` writes YAML (one zone, drone or goal per line),
        ``.json`` writes JSON.  Parent directories are created.

    Returns
    -------
    Path
        ``path``; :func:`~swarmsync.scenario.load_scenario` reads it back equal to ``sc``.

    Raises
    ------
    ValueError
        For any other suffix.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        text = _to_yaml(scenario_to_dict(sc))
    elif suffix == ".json":
        text = _to_json(scenario_to_dict(sc))
    else:
        raise ValueError(f"cannot tell the format of {p.name!r}; use a .yaml, .yml or .json name")
    return write_atomically(p, text, newline=None)
