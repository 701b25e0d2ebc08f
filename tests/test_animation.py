"""Animations: real GIF and MP4 files, tracked positions read back, matplotlib imported lazily."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import swarmsync.pipeline
import swarmsync.scenario
from swarmsync.animation import (
    TrackedPaths,
    TrackingFileError,
    animate,
    load_tracked_paths,
    make_animation,
)
from swarmsync.errors import SwarmsyncError
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario


@pytest.fixture(scope="module")
def plan(paper_result: swarmsync.pipeline.PlanResult) -> Plan:
    """The paper plan, planned once per session (``paper`` and ``paper_result`` are in
    conftest.py)."""
    return paper_result.plan


def _write_tracking_csv(plan: Plan, path: Path, offset: float = 0.5, dt: float = 0.5) -> None:
    """A tracking.csv in the layout of ``swarmsync simulate``: the plan shifted by ``offset``."""
    times = np.arange(0.0, plan.arrival_time + 2.0, dt)
    lines = ["t,drone,x,y,vx,vy,x_ref,y_ref,vx_ref,vy_ref"]
    for d in plan.drones:
        p, v = d.trajectory.evaluate(times), d.trajectory.evaluate(times, 1)
        for t, (x, y), (vx, vy) in zip(times, p, v, strict=True):
            lines.append(f"{t:.4f},{d.id},{x + offset:.6f},{y:.6f},{vx:.6f},{vy:.6f},"
                         f"{x:.6f},{y:.6f},{vx:.6f},{vy:.6f}")
    path.write_text("\n".join(lines) + "\n")


def _check_gif(path: Path, frames: int) -> None:
    from PIL import Image

    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert getattr(im, "n_frames", 1) == frames > 1
        assert im.size[0] == 640 and im.size[1] % 16 == 0


def test_animate_writes_a_valid_gif(paper: Scenario, plan: Plan, tmp_path: Path) -> None:
    out = animate(paper, plan, tmp_path / "anim" / "paper.gif", fps=10, duration=0.5)
    assert out == tmp_path / "anim" / "paper.gif"
    _check_gif(out, 5)
    assert [p.name for p in out.parent.iterdir()] == ["paper.gif"]  # no temporary left


def test_animate_draws_tracked_positions_from_tracking_csv(
    paper: Scenario, plan: Plan, tmp_path: Path
) -> None:
    _write_tracking_csv(plan, tmp_path / "tracking.csv")
    (tmp_path / "tracking.json").write_text("{}")
    tracked = load_tracked_paths(tmp_path / "tracking.json")  # reads the CSV beside it
    assert tracked.drone_ids == tuple(d.id for d in plan.drones)
    assert tracked.positions.shape == (len(plan.drones), len(tracked.times), 2)
    np.testing.assert_allclose(tracked.positions[0, 0], plan.drones[0].trajectory.evaluate(0.0)[0]
                               + [0.5, 0.0], atol=1e-6)
    out = animate(paper, plan, tmp_path / "tracked.gif", tracking=tracked, fps=5, duration=0.8)
    _check_gif(out, 4)


def test_tracked_markers_follow_the_tracking_not_the_plan(paper: Scenario, plan: Plan) -> None:
    from swarmsync.animation import _Scene

    times = np.array([0.0, plan.arrival_time])
    shift = np.array([0.0, 7.0])
    pos = np.stack([d.trajectory.evaluate(times) + shift for d in plan.drones])
    tracked = TrackedPaths(drone_ids=tuple(d.id for d in plan.drones[:2]), times=times,
                           positions=pos[:2])
    scene = _Scene(paper, plan, tracked, 3, 80)
    try:
        scene.update(2)
        offsets = np.asarray(scene.artists[3].get_offsets())
        np.testing.assert_allclose(offsets[:2], pos[:2, -1])
        assert np.all(np.isnan(offsets[2:]))  # drones without a record are not drawn
    finally:
        scene.close()


def test_mp4_is_written_when_imageio_ffmpeg_is_installed(
    paper: Scenario, plan: Plan, tmp_path: Path
) -> None:
    pytest.importorskip("imageio_ffmpeg")
    out = animate(paper, plan, tmp_path / "paper.mp4", fps=10, duration=0.5)
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp"


def test_mp4_without_imageio_ffmpeg_is_a_clear_error(
    paper: Scenario, plan: Plan, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(SwarmsyncError, match=r"imageio-ffmpeg.*swarmsync\[video\]"):
        animate(paper, plan, tmp_path / "paper.mp4")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("kwargs", [{"fps": 0}, {"duration": -1.0}, {"dpi": 0}])
def test_bad_settings_are_refused(paper: Scenario, plan: Plan, tmp_path: Path,
                                  kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        animate(paper, plan, tmp_path / "a.gif", **kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"use \.gif or \.mp4"):
        animate(paper, plan, tmp_path / "a.avi")


def test_make_animation_is_a_blitted_funcanimation(paper: Scenario, plan: Plan) -> None:
    from matplotlib.animation import FuncAnimation

    anim = make_animation(paper, plan, fps=10, duration=0.3)
    assert isinstance(anim, FuncAnimation)
    assert anim._blit  # type: ignore[attr-defined]
    anim._fig.clear()  # type: ignore[attr-defined]


def test_bad_tracking_files_are_named_errors(tmp_path: Path) -> None:
    with pytest.raises(TrackingFileError, match="not found"):
        load_tracked_paths(tmp_path / "tracking.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,drone,x\n0,D1,1\n")
    with pytest.raises(TrackingFileError, match="no column"):
        load_tracked_paths(bad)
    bad.write_text("t,drone,x,y\n0,D1,1,oops\n")
    with pytest.raises(TrackingFileError, match="not a number"):
        load_tracked_paths(bad)
    bad.write_text("t,drone,x,y\n0,D1,1,2\n1,D1,1,2\n0,D2,1,2\n")
    with pytest.raises(TrackingFileError, match="sample times"):
        load_tracked_paths(bad)
    # any other JSON file (a plan, say) was once read as the tracking.csv beside it
    (tmp_path / "tracking.csv").write_text("t,drone,x,y\n0,D1,1,2\n")
    with pytest.raises(TrackingFileError, match="not a tracking file"):
        load_tracked_paths(tmp_path / "plan.json")
    assert load_tracked_paths(tmp_path / "tracking.json").drone_ids == ("D1",)


def test_a_tracking_csv_with_a_byte_order_mark_reads(tmp_path: Path) -> None:
    path = tmp_path / "tracking.csv"
    path.write_bytes("\ufefft,drone,x,y\n0,D1,1,2\n1,D1,3,4\n".encode())  # spreadsheets do
    tracked = load_tracked_paths(path)
    assert tracked.drone_ids == ("D1",) and tracked.positions[0, 1].tolist() == [3.0, 4.0]


def test_importing_animation_does_not_import_matplotlib() -> None:
    out = subprocess.run(
        [sys.executable, "-c",
         "import swarmsync.animation, sys; print('matplotlib' in sys.modules)"],
        capture_output=True, text=True, check=True,
    )
    assert out.stdout.strip() == "False"


@pytest.mark.slow
def test_the_paper_scenario_renders_with_default_settings(
    paper: Scenario, plan: Plan, tmp_path: Path
) -> None:
    _check_gif(animate(paper, plan, tmp_path / "paper.gif"), 150)


def test_cli_animate_with_tracking_and_input_errors(plan: Plan, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from swarmsync.cli import app
    from swarmsync.plan import save_plan

    paper_yaml = Path(swarmsync.scenario.__file__).parent / "scenarios" / "paper.yaml"
    plan_file = save_plan(plan, tmp_path / "plan.json")
    _write_tracking_csv(plan, tmp_path / "tracking.csv")
    runner = CliRunner()
    base = ["animate", str(paper_yaml), str(plan_file)]
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "a.gif"), "--tracking",
                              str(tmp_path / "tracking.csv"), "--duration", "0.4"])
    assert res.exit_code == 0, res.output
    _check_gif(tmp_path / "a.gif", 4)
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "a.webm")])
    assert res.exit_code == 2 and ".gif" in res.output
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "b.gif"), "--tracking",
                              str(tmp_path / "none.csv")])
    assert res.exit_code == 2 and "none.csv" in res.output and "Traceback" not in res.output
