"""Figures of scenarios, plans and tracking results (they read results, never compute them).

Every function imports matplotlib inside itself, so ``import swarmsync`` stays free of it.
``plot_*`` functions draw into ``ax`` when given one, else into a new pyplot figure, and return
the Axes.  ``save_*`` functions build their figures on the Agg canvas without pyplot (nothing
is left open, no display is needed, the global backend is untouched) and return the paths
written.  Nothing here calls ``plt.show()``.

Colours are per drone, by its index in the scenario (``tab10`` up to ten drones, ``tab20``
beyond, cycling), and the same drone has the same colour in every figure.  The figures follow
the reference paper: the map with roadmap, paths and corridors (Figs. 5, 6 and 10), and the
tracking results (Fig. 11 (a)-(f)).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from swarmsync.plan import Plan

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from swarmsync.pipeline import PlanResult
    from swarmsync.roadmap import Roadmap
    from swarmsync.safe_corridors import Corridors
    from swarmsync.scenario import Scenario
    from swarmsync.tracking import TrackResult

__all__ = [
    "plot_accelerations",
    "plot_map",
    "plot_pair_distances",
    "plot_speeds",
    "plot_tracked_pair_distances",
    "plot_tracking_component",
    "plot_tracking_map",
    "save_plan_figures",
    "save_tracking_figures",
]

TrackComponent = Literal["px", "py", "vx", "vy"]
_TRACK_COMPONENTS: tuple[TrackComponent, ...] = ("px", "py", "vx", "vy")
_RGBA = tuple[float, float, float, float]

# Drones beyond which the pair-distance figures show only the closest pairs and an envelope
# (all pairs of 12 drones are 66 lines, still readable in grey; 13 would be 78).
_MANY_DRONES = 12
_SHOWN_PAIRS = 10  # pairs drawn in colour, with a legend entry (tab10 has ten colours)
_LEGEND_DRONES = 12  # beyond, a legend entry per drone would be longer than the axes
_MANY_SAMPLES = 1500  # samples of the pair-distance figures of more than 12 drones

_DPI = 120
_ZONE_FACE = "#f6b8b3"
_ZONE_EDGE = "#c0392b"
_LIMIT_COLOR = "#c0392b"
_TRACKED_STYLE: dict[str, Any] = {"color": "black", "ls": (0, (3, 2)), "lw": 0.9}
_MAP_SIZE = (9.0, 7.2)
_SERIES_SIZE = (9.0, 4.4)
_COMPONENT_SIZE = (9.0, 5.6)


# -- helpers ---------------------------------------------------------------------------------


def _palette(n: int) -> list[_RGBA]:
    """``n`` distinct RGBA colours: tab10 up to ten, tab20 (cycled) beyond.

    Up to nine, tab10's grey is skipped: grey stands for generic entries (corridors, paths).
    """
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    index = [0, 1, 2, 3, 4, 5, 6, 8, 9] if n <= 9 else list(range(n))
    size = int(cmap.N)
    return [tuple(cmap(i % size)) for i in index[:n]]  # type: ignore[misc]


def _drone_colors(scenario: Scenario, ids: Sequence[str]) -> list[_RGBA]:
    """Colour of each drone in ``ids``, keyed by its index in the scenario (else its position)."""
    order = {d: k for k, d in enumerate(scenario.drone_ids)}
    index = [order.get(d, len(order) + k) for k, d in enumerate(ids)]
    pal = _palette(max([len(order), *[i + 1 for i in index]]))
    return [pal[i] for i in index]


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> Axes:
    """``ax`` itself, or the Axes of a new pyplot figure with constrained layout."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new


def _map_size(scenario: Scenario) -> tuple[float, float]:
    """Figure size [in] of a map: the axes about 6.2 in wide at the world's aspect ratio."""
    xmin, ymin, xmax, ymax = scenario.bounds
    height = 6.2 * (ymax - ymin) / (xmax - xmin) + 1.0  # title and x label
    return _MAP_SIZE[0], float(np.clip(height, 3.6, _MAP_SIZE[1] + 1.3))


def _new_map_axes(ax: Axes | None, scenario: Scenario) -> Axes:
    """``ax`` itself, or the Axes of a new pyplot figure sized for the map."""
    if ax is not None:
        return ax
    ax = _new_axes(None, _map_size(scenario))
    ax.set_anchor("W")  # keeps the legend beside a map narrower than its slot
    return ax


def _agg_map_axes(scenario: Scenario) -> tuple[Figure, Axes]:
    """A new Agg figure sized for the map, and its map Axes."""
    fig = _agg_figure(_map_size(scenario))
    ax = fig.add_subplot()
    ax.set_anchor("W")
    return fig, ax


def _agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure on the Agg canvas, not registered with pyplot (nothing to close, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


@contextmanager
def _glyphs_quiet() -> Iterator[None]:
    """Silence matplotlib's warning for each character its font lacks while a figure is
    drawn: ids are free text, and three drones named in Chinese gave a dozen warnings a
    figure (the characters are drawn as boxes)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from font",
                                category=UserWarning)
        yield


def _clipped_out_of_layout(fig: Figure) -> None:
    """Leave out of the layout every line, patch and collection clipped to its Axes: each
    lies within its Axes, which the layout takes in already, so the figure is the same
    pixel for pixel.  The layout (constrained, then "tight") measured them one by one, before
    the Axes took their aspect, when matplotlib cannot yet tell them clipped: a quarter of a
    256-drone map's time."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    for ax in fig.axes:
        for artist in ax.get_children():
            if (isinstance(artist, (Line2D, Patch, Collection)) and artist is not ax.patch
                    and artist.get_clip_on()
                    and (artist.get_clip_box() is not None
                         or artist.get_clip_path() is not None)):
                artist.set_in_layout(False)


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    # "tight": the image takes in every artist, a legend wider than its slot included (a
    # map's legend beside 256 drones' goals lost its last letters at the right edge)
    _clipped_out_of_layout(fig)
    with _glyphs_quiet():
        fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.08)
    fig.clear()  # frees the artists now rather than at garbage collection
    return path


def _sample_times(t_end: float, *, per_second: float = 20.0, minimum: int = 800,
                  maximum: int = 6000) -> np.ndarray:
    """Uniform sample times [s] on [0, t_end], dense enough to show every piece's shape."""
    n = int(np.clip(np.ceil(per_second * t_end), minimum, maximum)) + 1
    return np.linspace(0.0, t_end, n)


def _plan_series(plan: Plan, times: np.ndarray, order: int) -> np.ndarray:
    """(N, T, 2) position (order 0) or derivative of every drone at ``times``."""
    return np.stack([d.trajectory.evaluate(times, order) for d in plan.drones])


def _outside_legend(ax: Axes, handles: Sequence[Artist], **kwargs: Any) -> None:
    """A legend to the right of the axes, clear of the data."""
    ax.legend(handles=list(handles), loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0, fontsize=8, frameon=False, **kwargs)


def _arrival_marker(ax: Axes, t_arrival: float) -> Artist:
    return ax.axvline(t_arrival, color="0.45", ls=":", lw=1.0,
                      label=f"arrival time T = {t_arrival:.1f} s")


def _plan_span(plan: Plan) -> float:
    """End [s] of the time axis of plan figures: a little past arrival, to show the rest."""
    return 1.03 * plan.arrival_time


def _readable_log_axis(ax: Axes) -> None:
    """Log y-axis with plain-number labels at 1, 2, 5 x 10^k."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _drone_handles(ids: Sequence[str], colors: Sequence[Any],
                   labels: Sequence[str] | None = None) -> list[Artist]:
    """One legend line per drone, or none when there are too many drones to list."""
    from matplotlib.lines import Line2D

    if len(ids) > _LEGEND_DRONES:
        return []
    names = labels if labels is not None else ids
    return [Line2D([], [], color=c, lw=2.0, label=n) for n, c in zip(names, colors, strict=True)]


# -- the map ---------------------------------------------------------------------------------


def _draw_map(
    ax: Axes,
    scenario: Scenario,
    roadmap: Roadmap | None,
    paths: Sequence[np.ndarray] | None,
    corridors: Sequence[Corridors] | None,
    plan: Plan | None,
) -> list[Artist]:
    """Draw the map layers; return the legend handles (drones first, then layer kinds)."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Rectangle

    ids = scenario.drone_ids
    colors = _drone_colors(scenario, ids)
    color_of = dict(zip(ids, colors, strict=True))
    xmin, ymin, xmax, ymax = scenario.bounds
    extent = max(xmax - xmin, ymax - ymin)
    kinds: list[Artist] = []

    frame = Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=1.2,
                      edgecolor="black", zorder=1, gid="bounds")
    ax.add_patch(frame)

    if roadmap is not None:
        tri = np.sort(np.asarray(roadmap.triangles), axis=1)
        sides = np.unique(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=0)
        ax.add_collection(LineCollection(roadmap.points[sides], colors="0.55", linewidths=0.5,
                                         zorder=1, gid="triangulation"))
        ax.add_collection(LineCollection(roadmap.nodes[roadmap.edges], colors="#9db4cc",
                                         linewidths=0.4, alpha=0.7, zorder=1, gid="roadmap"))
        kinds += [Line2D([], [], color="0.55", lw=0.6, label="Delaunay triangulation"),
                  Line2D([], [], color="#9db4cc", lw=0.8, label="roadmap edges")]

    label_zones = len(scenario.zones) <= 200
    for k, (c, r) in enumerate(zip(scenario.zone_centers, scenario.zone_radii, strict=True)):
        ax.add_patch(Circle((float(c[0]), float(c[1])), float(r), facecolor=_ZONE_FACE,
                            edgecolor=_ZONE_EDGE, lw=0.8, alpha=0.85, zorder=2,
                            gid=f"zone:{scenario.zone_id(k)}"))
        if label_zones:
            ax.text(float(c[0]), float(c[1]), scenario.zone_id(k), ha="center", va="center",
                    fontsize=7, color="#7b241c", zorder=3)
    if len(scenario.zones):
        kinds.append(Patch(facecolor=_ZONE_FACE, edgecolor=_ZONE_EDGE, label="keep-out zone"))

    if corridors is not None:
        for i, cor in enumerate(corridors):
            col = colors[i % len(colors)]
            polys = PolyCollection(list(cor.corners), facecolors=[(*col[:3], 0.10)],
                                   edgecolors=[(*col[:3], 0.55)], linewidths=0.6, zorder=2,
                                   gid="corridors")
            ax.add_collection(polys)
            # After adding: add_collection would reset a rectangular clip to the axes box.
            polys.set_clip_path(frame)  # corners are stored before the bounds cut them
        kinds.append(Patch(facecolor=(0.5, 0.5, 0.5, 0.15), edgecolor=(0.3, 0.3, 0.3, 0.6),
                           lw=0.6, label="safe flight corridor"))

    if paths is not None:
        for i, p in enumerate(paths):
            p = np.asarray(p)
            ax.plot(p[:, 0], p[:, 1], ls=(0, (4, 2.5)), lw=1.0, marker=".", ms=3,
                    color=colors[i % len(colors)], zorder=4, gid="path")
        kinds.append(Line2D([], [], color="0.3", ls=(0, (4, 2.5)), lw=1.0, marker=".", ms=3,
                            label="roadmap path"))

    drone_labels: list[str] | None = None
    if plan is not None:
        times = _sample_times(plan.arrival_time)
        pos = _plan_series(plan, times, 0)
        plan_colors = [color_of.get(d.id, (0.0, 0.0, 0.0, 1.0)) for d in plan.drones]
        for p, col in zip(pos, plan_colors, strict=True):
            ax.plot(p[:, 0], p[:, 1], color=col, lw=1.8, zorder=5, gid="trajectory",
                    solid_capstyle="round")
        arrivals = np.array([d.arrival_point for d in plan.drones], dtype=float).reshape(-1, 2)
        ax.scatter(arrivals[:, 0], arrivals[:, 1], s=20, c=plan_colors, marker="o",
                   edgecolors="black", linewidths=0.6, zorder=7, gid="arrivals")
        goal_of = {d.id: d.goal for d in plan.drones}
        drone_labels = [f"{i} → {goal_of[i]}" if i in goal_of else i for i in ids]
        kinds += [Line2D([], [], color="0.3", lw=1.8, label="planned trajectory"),
                  Line2D([], [], color="none", marker="o", ms=4.5, mfc="white", mec="black",
                         mew=0.6, label="arrival point")]

    label_drones = len(ids) <= 40
    ax.scatter(scenario.starts[:, 0], scenario.starts[:, 1], s=42, c=colors, marker="o",
               edgecolors="black", linewidths=0.7, zorder=8, gid="starts")
    if label_drones:
        for name, s in zip(ids, scenario.starts, strict=True):
            ax.annotate(name, (float(s[0]), float(s[1])), xytext=(5, -9),
                        textcoords="offset points", fontsize=7.5, zorder=9)
    for g in scenario.goals:
        gx, gy = g.position
        ax.add_patch(Circle((gx, gy), g.arrival_radius, fill=False, ls=":", lw=0.9,
                            edgecolor="black", zorder=6, gid="arrival-ring"))
        ax.plot(gx, gy, marker="*", ms=13, mfc="gold", mec="black", mew=0.7, ls="none",
                zorder=8, gid="goal")
        # a goal near the right edge is labelled on its left: a label past the frame pushed
        # the legend off the figure (256 drones, goals at the edge of the world)
        left = gx > xmax - 0.08 * extent
        ax.annotate(g.id, (gx, gy), xytext=(-7 if left else 7, 6), textcoords="offset points",
                    ha="right" if left else "left", fontsize=8.5, fontweight="bold", zorder=9)
    kinds += [Line2D([], [], color="none", marker="o", ms=6, mfc="white", mec="black",
                     label="start"),
              Line2D([], [], color="none", marker="*", ms=11, mfc="gold", mec="black",
                     label="goal (dotted: arrival radius)")]

    pad = 0.02 * extent
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.tick_params(labelsize=8)
    return [*_drone_handles(ids, colors, drone_labels), *kinds]


def plot_map(
    scenario: Scenario,
    *,
    roadmap: Roadmap | None = None,
    paths: Sequence[np.ndarray] | None = None,
    corridors: Sequence[Corridors] | None = None,
    plan: Plan | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """Draw the world: bounds, keep-out zones, and any planning layers given.

    Layers, bottom to top: the Delaunay triangulation and roadmap edges (``roadmap``), keep-out
    zones as filled discs labelled ``Z1 ...``, corridors as translucent rectangles, roadmap
    paths as dashed polylines, planned trajectories as solid lines (sampled densely), arrival
    points, starts labelled with drone ids, goals as stars with their ids and a dotted circle of
    their ``arrival_radius``.  One colour per drone.  Equal aspect, axes in metres.

    Parameters
    ----------
    scenario:
        The scenario (bounds, zones, drones, goals), world frame [m].
    roadmap:
        The roadmap (:class:`~swarmsync.roadmap.Roadmap`); draws ``points``/``triangles`` and
        the search edges.
    paths:
        Per drone in scenario order, a (P_i, 2) polyline [m].
    corridors:
        Per drone in scenario order, its :class:`~swarmsync.safe_corridors.Corridors`; the
        (S, 4, 2) ``corners`` are drawn, clipped to the bounds.
    plan:
        A plan whose trajectories are drawn over ``[0, arrival_time]``.
    ax:
        Axes to draw into; a new figure when None.
    title:
        Axes title; defaults to the scenario name (and the arrival time with a plan).

    Returns
    -------
    Axes
        The Axes drawn into.  Zone discs are ``Circle`` patches with ``gid`` ``"zone:Z1"``, ...
    """
    ax = _new_map_axes(ax, scenario)
    handles = _draw_map(ax, scenario, roadmap, paths, corridors, plan)
    if title is None:
        title = scenario.name
        if plan is not None:
            title += f" — {len(plan.drones)} drones, common arrival T = {plan.arrival_time:.1f} s"
    ax.set_title(title, fontsize=10)
    _outside_legend(ax, handles)
    return ax


# -- pair distances --------------------------------------------------------------------------


def _pair_series(
    positions: np.ndarray, radii: np.ndarray, shown: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """The pairs to draw and their distance series.

    Returns ``(pairs (P, 2), distances (P, T) [m], envelope (T,) or None, total pairs)``,
    pairs sorted by their least margin ``min_t |p_i - p_j| - r_i - r_j``.  Up to
    ``_MANY_DRONES`` drones every pair is returned; beyond, only the ``shown`` closest (found
    per sample among each drone's nearest neighbours, exact for equal radii) and the minimum
    distance over all pairs at every sample.
    """
    n, n_t = positions.shape[:2]
    total = n * (n - 1) // 2
    if n <= _MANY_DRONES:
        a, b = np.triu_indices(n, k=1)
        dist = np.linalg.norm(positions[a] - positions[b], axis=2)
        margin = dist.min(axis=1) - radii[a] - radii[b]
        order = np.argsort(margin, kind="stable")
        return np.column_stack([a, b])[order], dist[order], None, total

    from scipy.spatial import cKDTree

    k = min(n, shown + 1)
    envelope = np.empty(n_t)
    keys: list[np.ndarray] = []
    margins: list[np.ndarray] = []
    rows = np.repeat(np.arange(n), k - 1)
    for t in range(n_t):
        pts = positions[:, t]
        d, idx = cKDTree(pts).query(pts, k=k)
        envelope[t] = d[:, 1].min()
        cols = idx[:, 1:].ravel()
        dd = d[:, 1:].ravel()
        # Coincident drones can list a drone as its own neighbour; the distance is right anyway.
        own = cols == rows
        m = np.where(own, np.inf, dd - radii[rows] - radii[cols])
        # A pair among the global `shown` closest is among the `shown` closest at its own
        # closest instant, so keeping only those per sample loses nothing.
        best = np.argsort(m)[: 2 * shown]  # each pair appears twice, as (i, j) and (j, i)
        keys.append(np.minimum(rows[best], cols[best]) * n + np.maximum(rows[best], cols[best]))
        margins.append(m[best])
    key, margin = np.concatenate(keys), np.concatenate(margins)
    order = np.lexsort((margin, key))
    key, margin = key[order], margin[order]
    first = np.ones(len(key), dtype=bool)
    first[1:] = key[1:] != key[:-1]
    key, margin = key[first], margin[first]
    pick = key[np.argsort(margin, kind="stable")[:shown]]
    pairs = np.column_stack([pick // n, pick % n])
    dist = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=2)
    return pairs, dist, envelope, total


def _draw_pair_distances(
    ax: Axes,
    times: np.ndarray,
    positions: np.ndarray,
    radii: np.ndarray,
    ids: Sequence[str],
    t_arrival: float,
    log: bool,
) -> None:
    from matplotlib.lines import Line2D

    if len(ids) > _MANY_DRONES and len(times) > _MANY_SAMPLES:
        # One nearest-neighbour query per sample: bound their number for large fleets.
        step = -(-len(times) // _MANY_SAMPLES)
        times, positions = times[::step], positions[:, ::step]
    pairs, dist, envelope, total = _pair_series(positions, radii, _SHOWN_PAIRS)
    colors = _palette(min(len(pairs), _SHOWN_PAIRS))
    handles: list[Artist] = []
    for m in range(len(pairs) - 1, -1, -1):  # closest pairs drawn last, on top
        a, b = int(pairs[m, 0]), int(pairs[m, 1])
        if m < _SHOWN_PAIRS:
            (line,) = ax.plot(times, dist[m], color=colors[m], lw=1.2, zorder=3,
                              label=f"{ids[a]} – {ids[b]}")
            handles.append(line)
        else:
            ax.plot(times, dist[m], color="0.72", lw=0.7, zorder=2)
    handles.reverse()
    if len(pairs) > _SHOWN_PAIRS:
        handles.append(Line2D([], [], color="0.72", lw=0.7,
                              label=f"other {len(pairs) - _SHOWN_PAIRS} pairs"))
    if envelope is not None:
        # A wide translucent band under the pair lines: the closest pair runs along it.
        (env,) = ax.plot(times, envelope, color="black", lw=3.0, alpha=0.3, zorder=2.5,
                         solid_capstyle="butt", label=f"minimum over all {total} pairs")
        handles.append(env)
        handles.insert(0, Line2D([], [], color="none",
                                 label=f"{_SHOWN_PAIRS} closest of {total} pairs:"))

    sums = radii[pairs[:, 0]] + radii[pairs[:, 1]]
    all_sums = radii[:, None] + radii[None, :]
    if np.ptp(all_sums[np.triu_indices(len(radii), k=1)]) < 1e-9:
        handles.append(ax.axhline(float(sums[0]), color=_LIMIT_COLOR, ls="--", lw=1.2, zorder=5,
                                  label=rf"$r_i + r_j$ = {float(sums[0]):g} m"))
    else:
        for m in range(min(len(pairs), _SHOWN_PAIRS)):
            ax.axhline(float(sums[m]), color=colors[m], ls="--", lw=0.9, zorder=5)
        handles.append(Line2D([], [], color="0.3", ls="--", lw=0.9,
                              label=r"$r_i + r_j$ (pair's colour)"))
    handles.append(_arrival_marker(ax, t_arrival))

    if log:
        _readable_log_axis(ax)
        low = min(float(np.min(dist)), float(np.min(sums)))
        if envelope is not None:
            low = min(low, float(np.min(envelope)))
        ax.set_ylim(bottom=max(low, 1e-3) / 1.6)
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlim(times[0], times[-1])
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"distance $|p_i - p_j|$ [m]")
    ax.grid(True, which="major", alpha=0.3)
    _outside_legend(ax, handles)


def plot_pair_distances(
    scenario: Scenario, plan: Plan, *, ax: Axes | None = None, log: bool = True
) -> Axes:
    """Planned distance between every pair of drones over time, against ``r_i + r_j``.

    The paper's Fig. 11 (f) for the plan.  The ten pairs with the least margin
    ``min_t |p_i - p_j| - r_i - r_j`` are drawn in colour and named in the legend, any other
    pairs in light grey; with more than 12 drones only those ten are drawn, together with the
    minimum over all pairs at every instant (a grey band), and the legend says so.

    Parameters
    ----------
    scenario:
        The scenario the plan was made for (only its name is used).
    plan:
        The plan; radii are the plan's ``DronePlan.radius``.
    ax:
        Axes to draw into; a new figure when None.
    log:
        Logarithmic distance axis (default), so the approach to ``r_i + r_j`` of a few metres
        stays visible next to distances of hundreds of metres.

    Returns
    -------
    Axes
        The Axes drawn into.
    """
    ax = _new_axes(ax, _SERIES_SIZE)
    times = _sample_times(_plan_span(plan))
    radii = np.array([d.radius for d in plan.drones], dtype=float)
    ids = [d.id for d in plan.drones]
    if len(ids) < 2:
        ax.text(0.5, 0.5, "a single drone: no pairs", transform=ax.transAxes, ha="center")
        return ax
    _draw_pair_distances(ax, times, _plan_series(plan, times, 0), radii, ids, plan.arrival_time,
                         log)
    ax.set_title(f"{scenario.name} — planned distance between drones", fontsize=10)
    return ax


# -- speeds and accelerations ---------------------------------------------------------------


def _draw_magnitudes(
    ax: Axes,
    scenario: Scenario,
    plan: Plan,
    order: int,
    limit: float,
    limit_label: str,
    ylabel: str,
    reference: tuple[float, str] | None,
) -> None:
    times = _sample_times(_plan_span(plan))
    mag = np.linalg.norm(_plan_series(plan, times, order), axis=2)
    ids = [d.id for d in plan.drones]
    colors = _drone_colors(scenario, ids)
    many = len(ids) > _LEGEND_DRONES
    for m, c in zip(mag, colors, strict=True):
        ax.plot(times, m, color=c, lw=0.8 if many else 1.3, alpha=0.7 if many else 1.0)
    handles = _drone_handles(ids, colors)
    handles.append(ax.axhline(limit, color=_LIMIT_COLOR, ls="--", lw=1.2, label=limit_label))
    if reference is not None:
        handles.append(ax.axhline(reference[0], color="0.35", ls="-.", lw=0.9,
                                  label=reference[1]))
    handles.append(_arrival_marker(ax, plan.arrival_time))
    ax.set_xlim(times[0], times[-1])
    ax.set_ylim(0.0, 1.12 * max(limit, float(mag.max())))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _outside_legend(ax, handles)


def plot_speeds(scenario: Scenario, plan: Plan, *, ax: Axes | None = None) -> Axes:
    """Planned speed |v(t)| [m/s] of every drone against ``max_speed`` (dashed).

    The scenario's ``cruise_speed`` (the mean speed that set the arrival time) is drawn
    dash-dotted for reference.

    Parameters
    ----------
    scenario:
        The scenario (limits, drone order for colours).
    plan:
        The plan.
    ax:
        Axes to draw into; a new figure when None.

    Returns
    -------
    Axes
        The Axes drawn into.
    """
    ax = _new_axes(ax, _SERIES_SIZE)
    lim = scenario.limits
    _draw_magnitudes(ax, scenario, plan, 1, lim.max_speed, f"max_speed = {lim.max_speed:g} m/s",
                     r"speed $|v|$ [m/s]",
                     (lim.cruise_speed, f"cruise_speed = {lim.cruise_speed:g} m/s"))
    ax.set_title(f"{scenario.name} — planned speed", fontsize=10)
    return ax


def plot_accelerations(scenario: Scenario, plan: Plan, *, ax: Axes | None = None) -> Axes:
    """Planned acceleration magnitude |a(t)| [m/s^2] of every drone against ``max_acceleration``.

    Parameters
    ----------
    scenario:
        The scenario (limits, drone order for colours).
    plan:
        The plan.
    ax:
        Axes to draw into; a new figure when None.

    Returns
    -------
    Axes
        The Axes drawn into.
    """
    ax = _new_axes(ax, _SERIES_SIZE)
    a_max = scenario.limits.max_acceleration
    _draw_magnitudes(ax, scenario, plan, 2, a_max, f"max_acceleration = {a_max:g} m/s²",
                     r"acceleration $|a|$ [m/s²]", None)
    ax.set_title(f"{scenario.name} — planned acceleration", fontsize=10)
    return ax


def save_plan_figures(
    scenario: Scenario, result_or_plan: PlanResult | Plan, out_dir: str | Path
) -> list[Path]:
    """Write the plan's figures as PNG into ``out_dir`` (created if needed).

    Files: ``map.png`` (:func:`plot_map`, with roadmap, paths and corridors when given a
    :class:`~swarmsync.pipeline.PlanResult`, else the plan alone), ``distances.png``
    (:func:`plot_pair_distances`), ``speeds.png`` (:func:`plot_speeds`), at 120 dpi.

    Parameters
    ----------
    scenario:
        The scenario planned.
    result_or_plan:
        ``plan_detailed``'s result or a bare :class:`~swarmsync.plan.Plan`.
    out_dir:
        Output folder.

    Returns
    -------
    list of Path
        The files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    layers: tuple[Any, ...] = (None, None, None)
    if isinstance(result_or_plan, Plan):
        plan = result_or_plan
    else:
        plan = result_or_plan.plan
        layers = (result_or_plan.roadmap, result_or_plan.paths, result_or_plan.corridors)
    written = []
    fig, ax = _agg_map_axes(scenario)
    plot_map(scenario, roadmap=layers[0], paths=layers[1], corridors=layers[2], plan=plan, ax=ax)
    written.append(_save(fig, out / "map.png", _DPI))
    fig = _agg_figure(_SERIES_SIZE)
    plot_pair_distances(scenario, plan, ax=fig.add_subplot())
    written.append(_save(fig, out / "distances.png", _DPI))
    fig = _agg_figure(_SERIES_SIZE)
    plot_speeds(scenario, plan, ax=fig.add_subplot())
    written.append(_save(fig, out / "speeds.png", _DPI))
    return written


# -- tracking (paper Fig. 11) ----------------------------------------------------------------


def plot_tracking_map(
    scenario: Scenario, plan: Plan, track: TrackResult, *, ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """Planned (solid, per drone colour) and tracked (black dashed) trajectories on the map.

    The paper's Fig. 11 (a).  Tracked final positions are marked with a cross.

    Parameters
    ----------
    scenario:
        The scenario.
    plan:
        The plan that was tracked.
    track:
        The closed-loop result (``positions`` (N, T, 2) [m]).
    ax:
        Axes to draw into; a new figure when None.
    title:
        Axes title; a default names the plant.

    Returns
    -------
    Axes
        The Axes drawn into.
    """
    from matplotlib.lines import Line2D

    ax = _new_map_axes(ax, scenario)
    handles = _draw_map(ax, scenario, None, None, None, plan)
    for p in track.positions:
        ax.plot(p[:, 0], p[:, 1], zorder=6, gid="tracked", **_TRACKED_STYLE)
    ends = track.positions[:, -1]
    ax.plot(ends[:, 0], ends[:, 1], ls="none", marker="x", ms=5, mew=1.0, color="black",
            zorder=9)
    handles.insert(len(handles) - 2, Line2D([], [], marker="x", ms=5, mew=1.0,
                                            label=f"tracked (MPC, {track.plant})",
                                            **_TRACKED_STYLE))
    err = max((d.max_position_error for d in track.drones), default=float("nan"))
    ax.set_title(title if title is not None else
                 f"(a) planned vs tracked trajectories — max position error {err:.2f} m",
                 fontsize=10)
    _outside_legend(ax, handles)
    return ax


_COMPONENTS: dict[str, tuple[str, int, str, str]] = {
    # component: (attribute stem, axis, quantity label, unit)
    "px": ("positions", 0, "x position $p_x$", "m"),
    "py": ("positions", 1, "y position $p_y$", "m"),
    "vx": ("velocities", 0, "x velocity $v_x$", "m/s"),
    "vy": ("velocities", 1, "y velocity $v_y$", "m/s"),
}


def plot_tracking_component(
    scenario: Scenario,
    track: TrackResult,
    component: TrackComponent,
    *,
    ax: Axes | None = None,
    error_ax: Axes | None = None,
) -> Axes:
    """One component (``px``, ``py``, ``vx`` or ``vy``) over time, planned vs tracked.

    The paper's Fig. 11 (b)-(e).  Planned values are solid in each drone's colour, tracked ones
    black dashed; since the two usually coincide at this scale, the tracking error
    (tracked − planned) is drawn in a second panel ``error_ax``.

    Parameters
    ----------
    scenario:
        The scenario (drone order for colours).
    track:
        The closed-loop result (``times`` (T,) [s], ``positions``/``ref_positions`` (N, T, 2)
        [m], ``velocities``/``ref_velocities`` (N, T, 2) [m/s]).
    component:
        Which component to draw.
    ax, error_ax:
        Axes for the values and for the error.  When both are None a new figure gets both,
        the error panel below (``ax.figure.axes[1]``); when only ``ax`` is given the error is
        not drawn.

    Returns
    -------
    Axes
        The Axes of the values.
    """
    from matplotlib.lines import Line2D

    if component not in _COMPONENTS:
        raise ValueError(f"component must be one of {sorted(_COMPONENTS)}, got {component!r}")
    stem, axis, quantity, unit = _COMPONENTS[component]
    if ax is None and error_ax is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=_COMPONENT_SIZE, layout="constrained")
        ax, error_ax = _value_and_error_axes(fig)
    elif ax is None:
        raise ValueError("give ax together with error_ax")
    tracked = getattr(track, stem)[:, :, axis]
    planned = getattr(track, "ref_" + stem)[:, :, axis]
    times = track.times
    colors = _drone_colors(scenario, track.drone_ids)
    for c, ref, got in zip(colors, planned, tracked, strict=True):
        ax.plot(times, ref, color=c, lw=1.8)
        ax.plot(times, got, **_TRACKED_STYLE)
    ax.set_ylabel(f"{quantity} [{unit}]")
    ax.set_xlim(times[0], times[-1])
    ax.grid(True, alpha=0.3)
    handles = [*_drone_handles(track.drone_ids, colors),
               Line2D([], [], color="0.4", lw=1.8, label="planned"),
               Line2D([], [], label="tracked", **_TRACKED_STYLE)]
    letter = "bcde"[_TRACK_COMPONENTS.index(component)]
    ax.set_title(f"({letter}) {quantity}: planned vs tracked ({track.plant} plant)", fontsize=10)
    if error_ax is not None:
        err = tracked - planned
        for c, e in zip(colors, err, strict=True):
            error_ax.plot(times, e, color=c, lw=0.8)
        error_ax.axhline(0.0, color="0.3", lw=0.6)
        peak = float(np.max(np.abs(err))) if err.size else 0.0
        error_ax.set_ylabel(f"error [{unit}]")
        error_ax.set_xlabel("time t [s]")
        error_ax.set_xlim(times[0], times[-1])
        error_ax.grid(True, alpha=0.3)
        error_ax.set_title(f"tracking error (tracked − planned), max |error| = {peak:.3g} {unit}",
                           loc="left", fontsize=8.5)
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel("time t [s]")
    _outside_legend(ax, handles)
    return ax


def _value_and_error_axes(fig: Figure) -> tuple[Axes, Axes]:
    grid = fig.add_gridspec(2, 1, height_ratios=(3, 1.3))
    top = fig.add_subplot(grid[0])
    return top, fig.add_subplot(grid[1], sharex=top)


def plot_tracked_pair_distances(
    scenario: Scenario,
    track: TrackResult,
    *,
    ax: Axes | None = None,
    log: bool = True,
    arrival_time: float | None = None,
) -> Axes:
    """Tracked distance between every pair of drones over time, against ``r_i + r_j``.

    The paper's Fig. 11 (f); like :func:`plot_pair_distances`, with the same rule for many
    drones.

    Parameters
    ----------
    scenario:
        The scenario: drone radii by id (the track holds none).
    track:
        The closed-loop result.
    ax:
        Axes to draw into; a new figure when None.
    log:
        Logarithmic distance axis (default).
    arrival_time:
        The plan's arrival time [s], marked by a dotted line; by default the end of the
        simulation less its settle time.

    Returns
    -------
    Axes
        The Axes drawn into.
    """
    ax = _new_axes(ax, _SERIES_SIZE)
    radius_of = {d.id: float(d.radius) for d in scenario.drones}
    ids = list(track.drone_ids)
    if len(ids) < 2:
        ax.text(0.5, 0.5, "a single drone: no pairs", transform=ax.transAxes, ha="center")
        return ax
    radii = np.array([radius_of.get(i, 0.0) for i in ids])
    t_arrival = (float(track.times[-1]) - track.options.settle_time if arrival_time is None
                 else arrival_time)
    _draw_pair_distances(ax, track.times, track.positions, radii, ids, t_arrival, log)
    ax.set_title(r"(f) tracked distance between drones — min $|p_i - p_j|\,/\,(r_i + r_j)$ = "
                 f"{track.min_separation_ratio:.2f}", fontsize=10)
    return ax


def save_tracking_figures(
    scenario: Scenario, plan: Plan, track_result: TrackResult, out_dir: str | Path
) -> list[Path]:
    """Write the tracking figures (the paper's Fig. 11 (a)-(f)) as PNG into ``out_dir``.

    Files: ``tracking_map.png`` (a), ``tracking_px.png`` (b), ``tracking_py.png`` (c),
    ``tracking_vx.png`` (d), ``tracking_vy.png`` (e), ``tracking_distances.png`` (f), at
    120 dpi.

    Parameters
    ----------
    scenario:
        The scenario.
    plan:
        The plan that was tracked.
    track_result:
        :func:`swarmsync.tracking.simulate`'s result for ``plan``.
    out_dir:
        Output folder (created if needed).

    Returns
    -------
    list of Path
        The files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    fig, ax = _agg_map_axes(scenario)
    plot_tracking_map(scenario, plan, track_result, ax=ax)
    written.append(_save(fig, out / "tracking_map.png", _DPI))
    for comp in _TRACK_COMPONENTS:
        fig = _agg_figure(_COMPONENT_SIZE)
        top, bottom = _value_and_error_axes(fig)
        plot_tracking_component(scenario, track_result, comp, ax=top, error_ax=bottom)
        written.append(_save(fig, out / f"tracking_{comp}.png", _DPI))
    fig = _agg_figure(_SERIES_SIZE)
    plot_tracked_pair_distances(scenario, track_result, ax=fig.add_subplot(),
                                arrival_time=plan.arrival_time)
    written.append(_save(fig, out / "tracking_distances.png", _DPI))
    return written
