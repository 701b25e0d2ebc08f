"""Sampled states of a plan as one CSV table, ``OUT/samples.csv``.

Columns ``drone, t, x, y, vx, vy, ax, ay``: drone id, time [s], position [m], velocity [m/s]
and acceleration [m/s^2] in the world frame, evaluated exactly from the Bezier pieces.  Rows
run drone by drone in plan order, each at ``t = 0, 1/rate, 2/rate, ...`` and at the drone's
arrival time.  Values are written with 6 decimals (1 µm, 1 µm/s, 1 µm/s^2).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from swarmsync.export._common import output_dir, sample_times, write_text
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario

__all__ = ["SAMPLES_HEADER", "write_csv"]

SAMPLES_HEADER = "drone,t,x,y,vx,vy,ax,ay"


def _field(text: str) -> str:
    """``text`` as one CSV field (RFC 4180 quoting when it holds a comma, quote or newline)."""
    if any(ch in text for ch in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def write_csv(
    plan: Plan,
    out: str | Path,
    scenario: Scenario | None = None,
    *,
    rate: float = 10.0,
) -> list[Path]:
    """Write the sampled states of every drone to ``OUT/samples.csv``.

    Parameters
    ----------
    plan:
        The plan.
    out:
        Folder to write into (created if missing).
    scenario:
        Unused (the table is in the local frame); accepted for a uniform signature.
    rate:
        Samples per second [Hz] (default 10).

    Returns
    -------
    list of Path
        The one file written.
    """
    del scenario  # the table needs nothing from it
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"rate must be a positive finite number of samples per second, got {rate}")
    folder = output_dir(out)

    def table() -> Iterator[str]:
        """The header, then each drone's rows: written as they come, so that a fine rate
        on a large fleet is never in memory whole (64 drones at 1000 Hz: 0.76 GB of text,
        once held at 2.4 GB of memory)."""
        yield SAMPLES_HEADER + "\n"
        for d in plan.drones:
            times = sample_times(float(d.trajectory.breaks[-1]), 1.0 / rate)
            cols = np.column_stack([times, *(d.trajectory.evaluate(times, k) for k in range(3))])
            name = _field(d.id)
            yield "".join(name + "," + ",".join(f"{v:.6f}" for v in row) + "\n" for row in cols)

    return [write_text(folder / "samples.csv", table())]
