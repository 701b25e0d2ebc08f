"""Figures: files are real PNGs, the map shows every zone, matplotlib is imported lazily."""

from __future__ import annotations

import subprocess
import sys
from itertools import combinations
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

import swarmsync.pipeline
import swarmsync.scenario
from factories import open_field
from swarmsync import plotting
from swarmsync.bezier import BezierTrajectory
from swarmsync.pipeline import PlanResult
from swarmsync.plan import DronePlan, Plan
from swarmsync.scenario import Scenario
from swarmsync.tracking import MpcOptions, TrackResult, simulate

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.lines import Line2D

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return swarmsync.scenario.packaged_scenario("paper")


@pytest.fixture(scope="module")
def result(paper: Scenario) -> PlanResult:
    return swarmsync.pipeline.plan_detailed(paper)


@pytest.fixture(scope="module")
def track(paper: Scenario, result: PlanResult) -> TrackResult:
    # A coarse controller keeps the test fast; the figures only read the time series.
    return simulate(paper, result.plan, options=MpcOptions(rate=5.0, horizon=5))


def _agg_axes() -> Axes:
    """Axes on an Agg canvas, outside pyplot (nothing to close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _data(line: Line2D, axis: str = "y") -> np.ndarray:
    return np.asarray(line.get_ydata() if axis == "y" else line.get_xdata(), dtype=float)


def _assert_pngs(paths: list[Path], names: list[str]) -> None:
    assert [p.name for p in paths] == names
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p
        assert len(data) > 10_000, (p, len(data))


def _straight_plan(sc: Scenario, ends: np.ndarray, duration: float) -> Plan:
    """Every drone flies a straight cubic from its start to ``ends[i]`` in ``duration`` [s]."""
    drones = []
    for d, start, end in zip(sc.drones, sc.starts, ends, strict=True):
        cps = np.linspace(start, end, 4)[None]  # (1, 4, 2)
        drones.append(DronePlan(id=d.id, goal=sc.goals[0].id, radius=d.radius,
                                arrival_point=end, path=np.vstack([start, end]),
                                trajectory=BezierTrajectory(np.array([0.0, duration]), cps)))
    return Plan(scenario=sc.name, arrival_time=duration, drones=tuple(drones))


def test_importing_plotting_does_not_import_matplotlib() -> None:
    out = subprocess.run(
        [sys.executable, "-c",
         "import swarmsync.plotting, sys; print('matplotlib' in sys.modules)"],
        capture_output=True, text=True, check=True,
    )
    assert out.stdout.strip() == "False"


def test_save_plan_figures_from_plan_result(paper: Scenario, result: PlanResult,
                                            tmp_path: Path) -> None:
    paths = plotting.save_plan_figures(paper, result, tmp_path / "figs")
    _assert_pngs(paths, ["map.png", "distances.png", "speeds.png"])


def test_save_plan_figures_from_bare_plan(paper: Scenario, result: PlanResult,
                                          tmp_path: Path) -> None:
    paths = plotting.save_plan_figures(paper, result.plan, tmp_path)
    _assert_pngs(paths, ["map.png", "distances.png", "speeds.png"])


def test_map_has_one_disc_per_zone(paper: Scenario, result: PlanResult) -> None:
    ax = plotting.plot_map(paper, roadmap=result.roadmap, paths=result.paths,
                           corridors=result.corridors, plan=result.plan, ax=_agg_axes())
    zones = [p for p in ax.patches if str(p.get_gid()).startswith("zone:")]
    assert len(zones) == len(paper.zones)
    centers = np.array([p.center for p in zones])  # type: ignore[attr-defined]
    np.testing.assert_allclose(centers, paper.zone_centers)
    labels = {t.get_text() for t in ax.texts}
    assert {paper.zone_id(k) for k in range(len(paper.zones))} <= labels
    assert set(paper.goal_ids) <= labels and set(paper.drone_ids) <= labels
    assert ax.get_aspect() == 1.0


def test_map_without_axes_makes_its_own_figure(paper: Scenario) -> None:
    import matplotlib.pyplot as plt

    ax = plotting.plot_map(paper, title="bare")
    try:
        assert ax.get_title() == "bare"
        assert sum(str(p.get_gid()).startswith("zone:") for p in ax.patches) == len(paper.zones)
    finally:
        plt.close(ax.figure)  # type: ignore[arg-type]


def test_speed_and_acceleration_limits_are_drawn(paper: Scenario, result: PlanResult) -> None:
    ax = plotting.plot_speeds(paper, result.plan, ax=_agg_axes())
    assert paper.limits.max_speed in [_data(line)[0] for line in ax.lines]
    ax = plotting.plot_accelerations(paper, result.plan, ax=_agg_axes())
    assert paper.limits.max_acceleration in [_data(line)[0] for line in ax.lines]


def test_many_drones_show_the_ten_closest_pairs_and_the_envelope() -> None:
    rng = np.random.default_rng(3)
    starts = rng.uniform(10, 390, size=(15, 2))
    sc = open_field([tuple(p) for p in starts], [(200.0, 200.0)])
    plan = _straight_plan(sc, rng.uniform(10, 390, size=(15, 2)), 30.0)
    ax = plotting.plot_pair_distances(sc, plan, ax=_agg_axes())
    box = ax.get_legend()
    assert box is not None
    legend = [t.get_text() for t in box.get_texts()]
    assert "10 closest of 105 pairs:" in legend
    assert "minimum over all 105 pairs" in legend
    shown = {label for label in legend if " – " in label}
    # brute force over the same samples the figure uses: the least distance of every pair
    times = _data(ax.lines[0], "x")
    pos = np.stack([d.trajectory.evaluate(times) for d in plan.drones])
    least = {(a, b): float(np.min(np.linalg.norm(pos[a] - pos[b], axis=1)))
             for a, b in combinations(range(15), 2)}
    closest = sorted(least, key=least.__getitem__)[:10]
    assert shown == {f"{sc.drone_ids[a]} – {sc.drone_ids[b]}" for a, b in closest}
    envelope = next(line for line in ax.lines if str(line.get_label()).startswith("minimum"))
    np.testing.assert_allclose(_data(envelope),
                               np.min([np.linalg.norm(pos[a] - pos[b], axis=1)
                                       for a, b in least], axis=0), rtol=1e-9)


def test_save_tracking_figures(paper: Scenario, result: PlanResult, track: TrackResult,
                             tmp_path: Path) -> None:
    paths = plotting.save_tracking_figures(paper, result.plan, track, tmp_path)
    _assert_pngs(paths, ["tracking_map.png", "tracking_px.png", "tracking_py.png",
                         "tracking_vx.png", "tracking_vy.png", "tracking_distances.png"])


def test_tracking_component_draws_planned_tracked_and_error(paper: Scenario,
                                                           track: TrackResult) -> None:
    top = _agg_axes()
    bottom = top.figure.add_subplot(212)
    plotting.plot_tracking_component(paper, track, "vy", ax=top, error_ax=bottom)
    n = len(track.drone_ids)
    assert len(top.lines) == 2 * n  # planned and tracked per drone
    np.testing.assert_allclose(_data(top.lines[1]), track.velocities[0, :, 1])
    np.testing.assert_allclose(_data(bottom.lines[0]),
                               track.velocities[0, :, 1] - track.ref_velocities[0, :, 1])
    with pytest.raises(ValueError, match="component"):
        plotting.plot_tracking_component(paper, track, "vz", ax=top)  # type: ignore[arg-type]


def test_ids_the_font_lacks_draw_without_a_warning_each(tmp_path: Path) -> None:
    """Drone and goal ids in a script the default font lacks (here Chinese) are drawn as
    boxes, without matplotlib's warning for every character of every figure (three drones
    gave a dozen); other warnings still show."""
    import warnings

    from swarmsync.animation import animate

    sc = swarmsync.scenario.Scenario.model_validate({
        "name": "t", "bounds": [0, 0, 300, 300], "zones": [{"center": [150, 150], "radius": 30}],
        "drones": [{"id": "无人机 1", "start": [20, 20]}, {"id": "D2", "start": [20, 280]}],
        "goals": [{"id": "目标", "position": [280, 280]}]})
    result = swarmsync.pipeline.plan_detailed(sc)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plotting.save_plan_figures(sc, result, tmp_path / "figs")
        animate(sc, result.plan, tmp_path / "a.gif", fps=2, duration=1.0)
        warnings.warn("another warning", UserWarning, stacklevel=1)
    assert [str(w.message) for w in caught] == ["another warning"]


def test_a_wide_legend_stays_in_the_image(tmp_path: Path) -> None:
    """The map's legend (one entry a drone, up to 40 drones) lies beside the axes: with a
    long id it stays whole, with a white margin at the image's right edge (it was cut
    there)."""
    from PIL import Image

    long_id = "north-squadron-drone-with-a-long-name-07"
    sc = swarmsync.scenario.Scenario.model_validate({
        "name": "t", "bounds": [0, 0, 300, 300], "zones": [{"center": [150, 150], "radius": 30}],
        "drones": [{"id": "D1", "start": [20, 20]}, {"id": long_id, "start": [20, 280]}],
        "goals": [{"id": "G1", "position": [280, 280]}]})
    plotting.save_plan_figures(sc, swarmsync.pipeline.plan_detailed(sc), tmp_path)
    image = np.asarray(Image.open(tmp_path / "map.png").convert("L"))
    assert (image[:, -5:] > 250).all()  # nothing drawn in the last columns
    assert (image[:, :-5] < 128).any(axis=0)[-200:].any()  # the legend text comes close to it


def test_artists_clipped_to_the_axes_leave_the_layout_and_the_image_is_the_same(
        paper: Scenario, result: PlanResult, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Lines, patches and collections clipped to their Axes are left out of the layout (it
    measured each); the map comes out the same byte for byte, and the texts stay in it."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.spines import Spine
    from matplotlib.text import Text

    plotting.save_plan_figures(paper, result, tmp_path / "out")
    fig, ax = plotting._agg_map_axes(paper)
    plotting.plot_map(paper, roadmap=result.roadmap, paths=result.paths,
                      corridors=result.corridors, plan=result.plan, ax=ax)
    plotting._clipped_out_of_layout(fig)
    shapes = [a for a in ax.get_children() if isinstance(a, (Line2D, Patch, Collection))
              and not isinstance(a, Spine) and a is not ax.patch]  # (spines are not clipped)
    assert len(shapes) > 20 and not any(a.get_in_layout() for a in shapes)
    assert all(a.get_in_layout() for a in ax.get_children() if isinstance(a, Text))
    monkeypatch.setattr(plotting, "_clipped_out_of_layout", lambda fig: None)
    plotting.save_plan_figures(paper, result, tmp_path / "all")
    for name in ("map.png", "distances.png", "speeds.png"):
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "all" / name).read_bytes()
