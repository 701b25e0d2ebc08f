"""Animations of a plan (and of its tracked flight) as GIF or MP4.

:func:`animate` draws the map (bounds, keep-out zones, goals with their arrival rings, starts,
each drone's planned trajectory faintly) and, frame by frame, every drone's safety disc of
radius r_i to scale, a marker on it (the disc is a few pixels on a large map), the trail it
has flown and a clock.  With a tracking result, the tracked position is a second marker (a
black cross).  Frames are uniform in simulated time from 0 to the end of the flight (the
arrival time, or the tracking's last sample if later): the flight is compressed into
``duration`` seconds of video at ``fps`` frames per second (default 150 frames, 10 fps).

Frames are blitted: the static map is drawn once, and each frame restores it and draws only
the moving artists (matplotlib's ``Animation.save`` would redraw the whole figure, layout and
tick labels included, two or three times per frame: over ten times slower here).  GIFs are encoded
by Pillow with one palette for all frames; MP4s (H.264, yuv420p) by the ffmpeg binary of the
optional package imageio-ffmpeg.  :func:`make_animation` gives the same animation as a
blitted ``FuncAnimation`` for notebooks and windows.

matplotlib is imported inside the functions, so ``import swarmsync.animation`` stays free of
it; figures are built on the Agg canvas without pyplot.

:func:`load_tracked_paths` reads the time series of ``swarmsync simulate`` (``tracking.csv``;
given ``tracking.json``, the ``tracking.csv`` beside it).
"""

from __future__ import annotations

import csv
import math
import os
import uuid
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from swarmsync.errors import SwarmsyncError
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario

if TYPE_CHECKING:
    from matplotlib.animation import FuncAnimation
    from matplotlib.axes import Axes

__all__ = [
    "TrackedPaths",
    "TrackingFileError",
    "animate",
    "load_tracked_paths",
    "make_animation",
]

_DEFAULT_FRAMES = 150  # with fps 10: a 15 s clip
_TRAIL_SUBSTEPS = 4  # trail vertices per frame interval: smooth trails at little cost
_WIDTH_PX = 640
_LEGEND_DRONES = 12  # beyond, a legend entry per drone would cover the map
_ZONE_FACE = "#f6b8b3"
_ZONE_EDGE = "#c0392b"


class TrackingFileError(SwarmsyncError, ValueError):
    """A tracking time series file is unreadable or not in the ``tracking.csv`` layout."""

    def __init__(self, message: str, *, source: str) -> None:
        self.message = message
        self.source = source
        super().__init__(f"{source}: {message}")


class _Tracked(Protocol):
    """Anything with tracked positions: :class:`TrackedPaths` or a ``TrackResult``."""

    @property
    def drone_ids(self) -> tuple[str, ...]: ...

    @property
    def times(self) -> np.ndarray: ...

    @property
    def positions(self) -> np.ndarray: ...


@dataclass(frozen=True)
class TrackedPaths:
    """Tracked positions of a fleet, as read from ``tracking.csv``.

    Attributes
    ----------
    drone_ids:
        (N,) drone ids; the first axis of ``positions``.
    times:
        (T,) increasing sample times [s].
    positions:
        (N, T, 2) tracked positions [m], world frame.
    """

    drone_ids: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray


def load_tracked_paths(path: str | Path) -> TrackedPaths:
    """Read the tracked positions from ``tracking.csv`` (columns ``t, drone, x, y, ...``).

    Parameters
    ----------
    path:
        ``tracking.csv``, or ``tracking.json`` (its figures hold no time series: the
        ``tracking.csv`` in the same folder is read).

    Raises
    ------
    TrackingFileError
        If the file is missing or not a tracking time series (every drone must have the same
        sample times).
    """
    p = Path(path)
    if p.suffix.lower() == ".json":
        if p.name.lower() != "tracking.json":
            raise TrackingFileError("is not a tracking file; give the tracking.csv (or "
                                    "tracking.json) of swarmsync simulate", source=str(p))
        p = p.with_name("tracking.csv")
    source = str(p)
    try:
        with p.open(encoding="utf-8-sig", newline="") as fh:  # (-sig: a byte-order mark too)
            rows = list(csv.DictReader(fh))
            fields = set(rows[0]) if rows else set()
    except FileNotFoundError:
        raise TrackingFileError("file not found; run swarmsync simulate first or check the path",
                                source=source) from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise TrackingFileError(f"is not a readable CSV file ({e})", source=source) from None
    missing = {"t", "drone", "x", "y"} - fields
    if missing:
        raise TrackingFileError(
            f"has no column(s) {', '.join(sorted(missing))}; give the tracking.csv of "
            "swarmsync simulate", source=source)
    series: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    try:
        for row in rows:
            series[row["drone"]].append((float(row["t"]), float(row["x"]), float(row["y"])))
    except (TypeError, ValueError):
        raise TrackingFileError("holds a value that is not a number in t, x or y",
                                source=source) from None
    arrays = {k: np.array(v, dtype=float) for k, v in series.items()}
    times = next(iter(arrays.values()))[:, 0]
    for drone, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise TrackingFileError(f"drone {drone!r} has a non-finite value", source=source)
        if arr.shape[0] != times.shape[0] or not np.array_equal(arr[:, 0], times):
            raise TrackingFileError(f"drone {drone!r} has other sample times than the first "
                                    "drone; every drone must share them", source=source)
    if times.shape[0] > 1 and not np.all(np.diff(times) > 0):
        raise TrackingFileError("sample times must increase", source=source)
    return TrackedPaths(drone_ids=tuple(arrays), times=times,
                        positions=np.stack([a[:, 1:3] for a in arrays.values()]))


def _draw_static(ax: Axes, scenario: Scenario, plan: Plan, colors: list[Any],
                 times: np.ndarray) -> None:
    """The map that does not move: bounds, zones, planned trajectories, goals, starts."""
    from matplotlib.patches import Circle, Rectangle

    xmin, ymin, xmax, ymax = scenario.bounds
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=1.0,
                           edgecolor="black"))
    for c, r in zip(scenario.zone_centers, scenario.zone_radii, strict=True):
        ax.add_patch(Circle((float(c[0]), float(c[1])), float(r), facecolor=_ZONE_FACE,
                            edgecolor=_ZONE_EDGE, lw=0.7, alpha=0.85))
    for d, col in zip(plan.drones, colors, strict=True):
        p = d.trajectory.evaluate(times)
        ax.plot(p[:, 0], p[:, 1], color=col, lw=0.8, alpha=0.3)
    for g in scenario.goals:
        gx, gy = g.position
        ax.add_patch(Circle((gx, gy), g.arrival_radius, fill=False, ls=":", lw=0.8,
                            edgecolor="black"))
        ax.plot(gx, gy, marker="*", ms=11, mfc="gold", mec="black", mew=0.6, ls="none")
        if len(scenario.goals) <= 40:
            ax.annotate(g.id, (gx, gy), xytext=(6, 5), textcoords="offset points", fontsize=7,
                        fontweight="bold")
    ax.scatter(scenario.starts[:, 0], scenario.starts[:, 1], s=18, facecolors="white",
               edgecolors="black", linewidths=0.6, zorder=3)
    pad = 0.02 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7)


def _imageio_ffmpeg() -> Any:
    """The imageio_ffmpeg module, or an :class:`OptionalDependencyError` naming it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        from swarmsync.tracking import OptionalDependencyError

        raise OptionalDependencyError("imageio-ffmpeg", "video",
                                      "writing an MP4 animation") from None
    return imageio_ffmpeg


def _tracked_at(tracking: _Tracked, plan: Plan, times: np.ndarray) -> np.ndarray:
    """(N, F, 2) tracked positions [m] of the plan's drones at ``times`` (NaN: not shown)."""
    index = {d: k for k, d in enumerate(tracking.drone_ids)}
    t = np.asarray(tracking.times, dtype=float)
    pos = np.asarray(tracking.positions, dtype=float)
    out = np.full((len(plan.drones), len(times), 2), np.nan)
    for i, d in enumerate(plan.drones):
        k = index.get(d.id)
        if k is not None and len(t):
            out[i, :, 0] = np.interp(times, t, pos[k, :, 0])
            out[i, :, 1] = np.interp(times, t, pos[k, :, 1])
            out[i, (times < t[0]) | (times > t[-1])] = np.nan  # no hold outside the record
    return out


class _Scene:
    """The figure of an animation: a static map and the artists that move, frame by frame.

    The moving artists are marked animated, so a full draw paints only the static map; each
    frame then restores that background and draws the moving artists over it (blitting), over ten
    times faster than redrawing the figure, its layout and its tick labels.
    """

    def __init__(self, scenario: Scenario, plan: Plan, tracking: _Tracked | None,
                 n_frames: int, dpi: int) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import EllipseCollection, LineCollection
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D

        from swarmsync.plotting import _drone_colors

        t_end = float(plan.arrival_time)
        if tracking is not None and len(tracking.times):
            t_end = max(t_end, float(np.asarray(tracking.times)[-1]))
        self.n_frames = n_frames
        self.frame_times = np.linspace(0.0, t_end, n_frames)
        fine_times = np.linspace(0.0, t_end, _TRAIL_SUBSTEPS * (n_frames - 1) + 1)
        self._fine = np.stack([d.trajectory.evaluate(fine_times) for d in plan.drones])
        self._here = self._fine[:, ::_TRAIL_SUBSTEPS]  # (N, F, 2) at the frame times
        radii = np.array([d.radius for d in plan.drones], dtype=float)
        colors = _drone_colors(scenario, [d.id for d in plan.drones])

        xmin, ymin, xmax, ymax = scenario.bounds
        # 640 px wide, both sides multiples of 16 (H.264 macro blocks; no rescaling by ffmpeg)
        height_px = int(np.clip(_WIDTH_PX * (ymax - ymin) / (xmax - xmin) + 48, 240, 1280))
        height_px = max(16, round(height_px / 16) * 16)
        self.fig = Figure(figsize=(_WIDTH_PX / dpi, height_px / dpi), dpi=dpi,
                          layout="constrained")
        FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_subplot()
        _draw_static(ax, scenario, plan, colors, fine_times)

        self._trails = LineCollection([], colors=colors, linewidths=1.6, zorder=4)
        ax.add_collection(self._trails)
        self._discs = EllipseCollection(
            2 * radii, 2 * radii, np.zeros_like(radii), units="xy", offsets=self._here[:, 0],
            offset_transform=ax.transData, facecolors=[(*c[:3], 0.35) for c in colors],
            edgecolors=colors, linewidths=0.8, zorder=5)
        ax.add_collection(self._discs)
        self._markers = ax.scatter(self._here[:, 0, 0], self._here[:, 0, 1], s=22, c=colors,
                                   edgecolors="black", linewidths=0.5, zorder=6)
        self.artists: list[Any] = [self._trails, self._discs, self._markers]
        handles = []
        if len(plan.drones) <= _LEGEND_DRONES:
            handles = [Line2D([], [], color=c, lw=1.6, marker="o", ms=4, mec="black", mew=0.5,
                              label=f"{d.id} → {d.goal}")
                       for d, c in zip(plan.drones, colors, strict=True)]
        handles.append(Line2D([], [], color="none", marker="o", ms=5, mfc="0.75", mec="black",
                              mew=0.5, label="disc: safety radius (to scale)"))
        self._tracked = None
        self._tracked_markers = None
        if tracking is not None:
            self._tracked = _tracked_at(tracking, plan, self.frame_times)
            self._tracked_markers = ax.scatter(
                self._tracked[:, 0, 0], self._tracked[:, 0, 1], s=26, marker="x", c="black",
                linewidths=1.0, zorder=7)
            self.artists.append(self._tracked_markers)
            handles.append(Line2D([], [], color="none", marker="x", ms=5, mec="black",
                                  label="tracked"))
        ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8)
        self._clock = ax.text(0.99, 0.01, "", transform=ax.transAxes, ha="right", va="bottom",
                              fontsize=9, family="monospace", zorder=8,
                              bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.8})
        self.artists.append(self._clock)
        ax.set_title(f"{scenario.name} — {len(plan.drones)} drones, common arrival "
                     f"T = {plan.arrival_time:.1f} s", fontsize=9)
        for artist in self.artists:
            artist.set_animated(True)

    def update(self, f: int) -> list[Any]:
        """Set the moving artists to frame ``f``; return them."""
        k = f * _TRAIL_SUBSTEPS + 1
        self._trails.set_segments(list(self._fine[:, :k]))
        self._discs.set_offsets(self._here[:, f])
        self._markers.set_offsets(self._here[:, f])
        if self._tracked_markers is not None and self._tracked is not None:
            self._tracked_markers.set_offsets(self._tracked[:, f])
        self._clock.set_text(f"t = {self.frame_times[f]:6.1f} s")
        return self.artists

    def frames(self) -> Iterator[np.ndarray]:
        """Render every frame: (H, W, 3) uint8 RGB arrays, in order."""
        from swarmsync.plotting import _glyphs_quiet

        canvas = self.fig.canvas
        with _glyphs_quiet():
            canvas.draw()  # the static map, with the layout settled once
        self.fig.set_layout_engine("none")
        background = canvas.copy_from_bbox(self.fig.bbox)  # type: ignore[attr-defined]
        for f in range(self.n_frames):
            canvas.restore_region(background)  # type: ignore[attr-defined]
            for artist in self.update(f):
                self.fig.draw_artist(artist)
            yield np.array(canvas.buffer_rgba())[:, :, :3]  # type: ignore[attr-defined]

    def close(self) -> None:
        self.fig.clear()  # frees the artists now rather than at garbage collection


def _n_frames(fps: int, duration: float | None) -> int:
    if fps <= 0:
        raise ValueError(f"fps must be a positive number of frames per second, got {fps}")
    if duration is None:
        return _DEFAULT_FRAMES
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    return max(2, round(duration * fps))


def make_animation(
    scenario: Scenario,
    plan: Plan,
    *,
    tracking: _Tracked | None = None,
    fps: int = 10,
    duration: float | None = None,
    dpi: int = 80,
) -> FuncAnimation:
    """The same animation as a matplotlib ``FuncAnimation`` (blitted), for display.

    Use it in a notebook (``anim.to_jshtml()``) or save it with any matplotlib writer;
    :func:`animate` writes files faster.  Parameters as in :func:`animate`.
    """
    from matplotlib.animation import FuncAnimation

    scene = _Scene(scenario, plan, tracking, _n_frames(fps, duration), dpi)
    return FuncAnimation(scene.fig, scene.update, frames=scene.n_frames,
                         init_func=lambda: scene.update(0), interval=1000.0 / fps, blit=True,
                         repeat=False)


def animate(
    scenario: Scenario,
    plan: Plan,
    out_path: str | Path,
    *,
    tracking: _Tracked | None = None,
    fps: int = 10,
    duration: float | None = None,
    dpi: int = 80,
) -> Path:
    """Render the flight of ``plan`` over ``scenario`` to a GIF or MP4 file.

    Parameters
    ----------
    scenario:
        The scenario (bounds, zones, goals, starts), world frame [m].
    plan:
        The plan whose drones are animated; colours follow the scenario's drone order, as in
        :mod:`swarmsync.plotting`.
    out_path:
        ``.gif`` (Pillow) or ``.mp4`` (H.264 through imageio-ffmpeg); written to a temporary
        file in the same folder and renamed into place.
    tracking:
        Tracked positions to show as a second marker: a :class:`TrackedPaths` (see
        :func:`load_tracked_paths`) or a :class:`~swarmsync.tracking.TrackResult`.
    fps:
        Frames per second of the video.
    duration:
        Length [s] of the video; the flight is compressed into it.  Default: 150 frames
        (15 s at 10 fps).
    dpi:
        Resolution [dots per inch]; the video is 640 pixels wide at any dpi (a higher dpi
        means smaller text, as the figure is 640 / dpi inches wide).

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    ValueError
        On an unknown file suffix or non-positive ``fps``, ``duration`` or ``dpi``.
    OptionalDependencyError
        If an MP4 is asked for and imageio-ffmpeg is not installed.
    """
    out = Path(out_path)
    kind = out.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise ValueError(f"{out}: unknown animation format {out.suffix!r}; use .gif or .mp4")
    n_frames = _n_frames(fps, duration)
    if dpi <= 0:
        raise ValueError(f"dpi must be positive, got {dpi}")
    ffmpeg = _imageio_ffmpeg() if kind == ".mp4" else None  # fail before rendering anything

    scene = _Scene(scenario, plan, tracking, n_frames, dpi)
    out.parent.mkdir(parents=True, exist_ok=True)
    # the suffix stays last: ffmpeg picks the container by it
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp{out.suffix}")
    try:
        if ffmpeg is None:
            _write_gif(scene, tmp, fps)
        else:
            _write_mp4(scene, tmp, fps, ffmpeg)
        tmp.replace(out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        scene.close()
    return out


def _write_gif(scene: _Scene, path: Path, fps: int) -> None:
    from PIL import Image

    frames = scene.frames()
    images = [Image.fromarray(f) for f in frames]
    # One palette for every frame, from the last (all trails drawn): no colour flicker, and
    # mapping to a fixed palette is much faster than quantising each frame on its own.
    # (Maximum coverage keeps small features such as the goal stars close to their colour.)
    palette = images[-1].quantize(colors=255, method=Image.Quantize.MAXCOVERAGE)
    indexed = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    indexed[0].save(path, format="GIF", save_all=True, append_images=indexed[1:],
                    duration=round(1000 / fps), loop=0)


def _write_mp4(scene: _Scene, path: Path, fps: int, ffmpeg: Any) -> None:
    height, width = scene.fig.canvas.get_width_height()[::-1]
    writer = ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                 pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                                 macro_block_size=16, ffmpeg_log_level="error")
    writer.send(None)  # starts ffmpeg
    try:
        for frame in scene.frames():
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()
