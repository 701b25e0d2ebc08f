"""Crazyswarm / uav_trajectories polynomial CSV: one file per drone, exact.

The format (read by Crazyswarm's ``uav_trajectory.Trajectory.loadcsv`` and uploaded to the
Crazyflie's polynomial trajectory planner) is a header line and one row per piece::

    duration,x^0,x^1,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7

``duration`` [s] is the piece's length ``h``; each axis is a polynomial of degree 7 in the
piece-local time ``s = t - t0`` in [0, h] seconds (not the normalised ``tau``), coefficients
in ascending powers.  A Bezier piece of degree ``n <= 7`` *is* such a polynomial, so the
conversion is exact: Bernstein to power basis in ``tau``, then ``a_k / h^k`` for ``s``
(:func:`bezier_to_monomial`), higher powers 0.  ``z`` is the constant flight altitude and
``yaw`` is 0.

Positions are the plan's world-frame metres, unshifted; the Crazyflie stores coefficients as
32-bit floats, so a world hundreds of metres across loses about 1e-4 m on board (shift the
plan near the origin first if that matters).
"""

from __future__ import annotations

from functools import lru_cache
from math import comb
from pathlib import Path

import numpy as np

from swarmsync.bezier import BezierTrajectory
from swarmsync.export._common import (
    DEFAULT_ALTITUDE,
    ExportError,
    file_stems,
    output_dir,
    write_text,
)
from swarmsync.plan import Plan
from swarmsync.scenario import Scenario

__all__ = [
    "CRAZYSWARM_HEADER",
    "MAX_DEGREE",
    "bernstein_to_monomial",
    "bezier_to_monomial",
    "crazyswarm_rows",
    "write_crazyswarm",
]

MAX_DEGREE = 7  # the Crazyflie firmware's poly4d pieces are degree 7 per axis
CRAZYSWARM_HEADER = "duration," + ",".join(
    f"{axis}^{k}" for axis in ("x", "y", "z", "yaw") for k in range(MAX_DEGREE + 1)
)


@lru_cache(maxsize=16)
def bernstein_to_monomial(n: int) -> np.ndarray:
    """(n + 1, n + 1) integer matrix ``M`` with ``sum_i B_{i,n}(tau) c_i = sum_k (M c)_k tau^k``.

    ``M[k, i] = C(n, k) C(k, i) (-1)^(k - i)`` for ``i <= k``, else 0 (expand
    ``(1 - tau)^(n - i)`` binomially); the entries are small integers, exact in floating point.
    """
    mat = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for i in range(k + 1):
            mat[k, i] = comb(n, k) * comb(k, i) * (-1) ** (k - i)
    mat.setflags(write=False)
    return mat


def bezier_to_monomial(trajectory: BezierTrajectory) -> np.ndarray:
    """Power-basis coefficients of every piece in piece-local time: (K, n + 1, 2).

    ``p(t0 + s) = sum_k a[k] s^k`` for ``s`` in [0, h] seconds, ``a[k]`` in [m / s^k].
    """
    n = trajectory.degree
    h = np.diff(trajectory.breaks)  # (K,)
    tau_coeffs = np.einsum("ki,pid->pkd", bernstein_to_monomial(n), trajectory.control_points)
    scale = h[:, None] ** -np.arange(n + 1, dtype=float)[None, :]  # (K, n + 1): 1 / h^k
    return tau_coeffs * scale[:, :, None]


def crazyswarm_rows(trajectory: BezierTrajectory, altitude: float) -> np.ndarray:
    """The CSV rows of one trajectory: (K, 33) array ``[h, x^0..x^7, y^0..y^7, z^0..z^7, 0...]``.

    Raises
    ------
    ExportError
        If the trajectory's degree exceeds :data:`MAX_DEGREE`.
    """
    n = trajectory.degree
    if n > MAX_DEGREE:
        raise ExportError(
            f"Crazyswarm pieces are polynomials of degree <= {MAX_DEGREE}; this plan's pieces "
            f"have degree {n}; plan with a lower degree"
        )
    coeffs = bezier_to_monomial(trajectory)
    rows = np.zeros((trajectory.n_pieces, 1 + 4 * (MAX_DEGREE + 1)))
    rows[:, 0] = np.diff(trajectory.breaks)
    rows[:, 1 : 2 + n] = coeffs[:, :, 0]
    rows[:, 9 : 10 + n] = coeffs[:, :, 1]
    rows[:, 17] = altitude
    return rows


def write_crazyswarm(
    plan: Plan,
    out: str | Path,
    scenario: Scenario | None = None,
    *,
    altitude: float | None = None,
) -> list[Path]:
    """Write one uav_trajectories CSV per drone: ``OUT/<drone id>.csv``.

    Parameters
    ----------
    plan:
        The plan; every drone's trajectory must be of degree <= 7.
    out:
        Folder to write into (created if missing).
    scenario:
        Supplies the flight altitude (``scenario.altitude``); optional.
    altitude:
        Flight altitude [m] (the constant ``z``); overrides the scenario's.  Default: the
        scenario's altitude, else 30 m.

    Returns
    -------
    list of Path
        The files written, in plan order.  Ids are cleaned into file names
        (:func:`~swarmsync.export._common.file_stems`).

    Raises
    ------
    ExportError
        If a trajectory's degree exceeds 7, or ``out`` is a file.
    """
    folder = output_dir(out)
    if altitude is None:
        altitude = scenario.altitude if scenario is not None else DEFAULT_ALTITUDE
    tables = [crazyswarm_rows(d.trajectory, float(altitude)) for d in plan.drones]
    written = []
    for stem, rows in zip(file_stems([d.id for d in plan.drones]), tables, strict=True):
        # repr() is the shortest text that reads back as the same double: the file is exact.
        lines = [",".join(repr(float(v)) for v in row) for row in rows]
        written.append(write_text(folder / f"{stem}.csv",
                                  "\n".join([CRAZYSWARM_HEADER, *lines]) + "\n"))
    return written
