"""Closed-loop tracking of a plan by model predictive control (design stage 10).

Each drone is tracked by its own MPC (paper Eq. 20–24).  The prediction model is the planar
triple integrator with state ``x = [p_x, p_y, v_x, v_y, a_x, a_y]`` (position [m], velocity
[m/s], acceleration [m/s^2]) and input jerk ``u`` [m/s^3], discretised exactly (zero-order hold
on the jerk) at the control period ``dt = 1 / rate``.  Over a horizon of ``P = M`` steps the MPC
minimises

    sum_{k=1..P} (w1 |p_k - p_ref,k|^2 + w2 |v_k - v_ref,k|^2)
        + sum_{k=0..P-1} w3 |u_k - u_ref,k|^2 + |x_P - x_ref,P|^2_Pf

subject to the dynamics, the measured initial state, speed and acceleration bounds on the
predicted states ``x_1 .. x_P`` and jerk bounds on the inputs.  ``u_ref`` is the reference's
mean jerk over each period (jerk feed-forward); with ``jerk_feedforward=False`` the input term
is ``w3 |u_k|^2`` as in the paper.  ``Pf`` is the infinite-horizon LQR cost-to-go of the stage
weights (``terminal_cost="lqr"``, the default; ``"none"`` is the paper's cost): the first move
is then the LQR move whenever no bound is active, and large errors close without the overshoot
of a myopic 1 s horizon.

Formulation choices, and why:

- The QP is written in *deviation* coordinates ``dx = x - x_ref``, ``du = u - u_ref``.  The
  numbers the solver sees are tracking errors (centimetres), not map coordinates (hundreds of
  metres), so OSQP's absolute and relative tolerances mean the same thing everywhere on the map.
  The reference's own one-step model residual ``A x_ref,k + B u_ref,k - x_ref,k+1`` enters the
  equality right-hand side, so the model stays exact.
- The QP is sparse (states and inputs are both variables) and is set up once per drone by
  :func:`build_mpc`; every control period :func:`solve_mpc` only updates ``l`` and ``u`` (and
  ``q`` without feed-forward) and warm-starts from the previous solution shifted by one step.
- Speed and acceleration bounds are the octagon circumscribing the disc of radius
  ``bound_scale * limit``: ``|v_x|, |v_y| <= V`` and ``|v_x +- v_y| <= sqrt(2) V`` (same for
  ``a``).  Every state with ``|v| <= V`` satisfies it, so a plan that meets the scenario limits
  is always a feasible reference, and the tracked speed is at most ``V / cos(pi / 8)``
  (``1.082 V``).  Set ``bound_scale = cos(pi / 8)`` to guarantee ``|v| <= V`` at the price of
  clipping a plan that flies at the limit.  Jerk bounds are a box per axis.
- A disturbance observer makes the tracking offset-free: each period the velocity the model
  predicted is compared with the measured one, and the innovation updates an estimate ``d`` of
  the extra acceleration acting on the drone (drag, wind, gusts).  The MPC predicts with
  ``p'' = a + d``; its state ``a`` is then the commanded part, the deviation is taken from
  ``a_ref - d`` (so the terminal cost does not pull against the compensation), and the
  acceleration bound applies to the net acceleration ``a + d``, which is what the plan bounds.
- The bounds only constrain predicted states, never the measured one; if noise or a gust puts
  the state where no admissible jerk can restore the bounds in time, the step is re-solved with
  the state bounds lifted (jerk bounds kept; always feasible) and counted in
  :attr:`TrackResult.n_relaxed`.

Plants (``simulate(..., plant=...)``):

- ``"integrator"``: the triple integrator itself, with a seeded disturbance model: a wind gust
  acceleration that is a first-order Gauss–Markov (Ornstein–Uhlenbeck) process, white process
  noise on the applied jerk, and white measurement noise on position, velocity and acceleration
  (:class:`Disturbances`).
- ``"rotorpy"``: RotorPy's nonlinear quadrotor (``rotorpy.vehicles.multirotor.Multirotor``,
  rotor dynamics, aerodynamic drag on by default) flown by RotorPy's geometric controller
  ``SE3Control`` at ``physics_rate``.  Over each control period the SE3 controller is fed the
  MPC-predicted flat output of the first predicted interval at the scenario altitude, yaw 0:
  position and velocity as predicted (with the estimated disturbance), acceleration and jerk
  as commanded.  SE3Control assumes the body feels only its thrust; the hummingbird's rotor
  drag and inflow grow with the thrust and the tilt, so near 15 m/s only about 40 % of a
  commanded change in acceleration would reach the vehicle.  With
  ``RotorpyOptions.feedforward`` (the default) the flat acceleration therefore carries the
  inverse of the vehicle's own aerodynamic model (still air) and leads by the attitude loop's
  lag; the observer then only estimates the residual (wind, unmodelled transients).  The
  position and velocity the MPC measures are RotorPy's, its acceleration state is its own
  last command.  The disturbance is an Ornstein–Uhlenbeck wind velocity plus the same
  position and velocity measurement noise.  RotorPy is an optional dependency, imported only
  when this plant is asked for.

All drones fly together: every control period each drone's MPC is solved and then the plant
advances the whole fleet, so the tracked separation and clearance are real figures.  The
simulation runs from ``t = 0`` to ``arrival_time + settle_time`` (default 2 s).

A drone *arrives* when it comes within ``arrival_tolerance`` (default 0.5 m) of its arrival
point for good (a drone with time to spare may pass its arrival point on the way and come back
to it: it arrives when it comes back); the planned arrival applies the same rule to the planned
trajectory.
"""

from __future__ import annotations

import io
import json
import math
import multiprocessing
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stdout
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from queue import Empty
from typing import Any, Literal, Protocol

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from swarmsync._checks import (
    argument,
    check,
    flag,
    instance,
    one_of,
    positive,
    real,
    refuse,
    whole,
)
from swarmsync._files import write_atomically
from swarmsync.bezier import BezierTrajectory
from swarmsync.errors import SwarmsyncError
from swarmsync.plan import Plan, finite_or_none
from swarmsync.scenario import Scenario

__all__ = [
    "TRACKING_FORMAT",
    "Disturbances",
    "DroneTracking",
    "MpcOptions",
    "MpcProblem",
    "MpcSolution",
    "OptionalDependencyError",
    "PlantName",
    "RotorpyOptions",
    "TrackResult",
    "build_mpc",
    "early_arrivals",
    "final_arrival",
    "first_arrival",
    "planned_arrival",
    "planned_final_arrival",
    "simulate",
    "solve_mpc",
    "triple_integrator",
    "write_tracking",
]

TRACKING_FORMAT = "swarmsync.tracking/1"

PlantName = Literal["integrator", "rotorpy"]

_N_STATE = 6
_N_INPUT = 2
_SQRT2 = math.sqrt(2.0)
# Rows of the octagon bound: |v_x|, |v_y|, |v_x + v_y|, |v_x - v_y| (then the same for a).
_OCTAGON = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
_OCTAGON_SCALE = np.array([1.0, 1.0, _SQRT2, _SQRT2])
# Drag feed-forward of the rotorpy plant: Newton steps per physics step (warm-started, one
# usually suffices), the force residual [N/kg] at which to stop, the finite-difference probe [N].
_DRAG_NEWTON_STEPS = 3
_DRAG_TOLERANCE = 1e-6
_DRAG_PROBE = 1e-4


class OptionalDependencyError(SwarmsyncError, ImportError):
    """An optional dependency needed by the requested feature is not installed.

    Attributes
    ----------
    package:
        The missing package (``"rotorpy"``).
    extra:
        The swarmsync extra that installs it (``pip install swarmsync[extra]``).
    """

    def __init__(self, package: str, extra: str, feature: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional package {package!r}, which is not installed; "
            f"pip install swarmsync[{extra}]",
            name=package,
        )


# -- settings --------------------------------------------------------------------------------


def _require_positive(owner: str, **values: float) -> None:
    for name, val in values.items():
        if not (math.isfinite(val) and val > 0.0):
            raise ValueError(f"{owner}.{name} must be a positive finite number, got {val!r}")


#: The OSQP settings that :class:`MpcOptions` has fields for, by the field.
_OWN_OSQP_SETTINGS = {"eps_abs": "eps_abs", "eps_rel": "eps_rel", "max_iter": "max_iter",
                      "check_termination": "check_termination", "polishing": "polish",
                      "polish": "polish"}


def _check_osqp_settings(pairs: Any) -> None:
    """Refuse :attr:`MpcOptions.osqp_settings` that OSQP would refuse (or take silently
    wrong: it accepts ``alpha = nan``), by setting up a one-variable program with them."""
    name = "MpcOptions.osqp_settings"
    if not isinstance(pairs, tuple) or not all(
            isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) for p in pairs):
        raise refuse(name, "a tuple of (name, value) pairs", pairs)
    for key, value in pairs:
        if key in _OWN_OSQP_SETTINGS:
            raise refuse(name, f"free of {key!r}", pairs,
                         f"set MpcOptions.{_OWN_OSQP_SETTINGS[key]} instead")
        if key == "verbose":
            raise refuse(name, "free of 'verbose'", pairs, "the library never prints")
        if isinstance(value, float) and not math.isfinite(value):
            raise refuse(name, f"finite numbers ({key!r})", pairs)
    if not pairs:
        return
    one = sp.csc_matrix(np.ones((1, 1)))
    with _osqp_output() as printed:
        try:
            osqp.OSQP().setup(one, np.zeros(1), one, -np.ones(1), np.ones(1), verbose=False,
                              **dict(pairs))
            error = None
        except Exception as e:  # ValueError, TypeError, AssertionError or OSQPException
            error = e
    if error is not None:
        # an OSQPException carries only a code, and OSQP prints the reason on standard
        # output ("ERROR in validate_settings: rho must be positive"): that line is the
        # reason; pybind11's TypeErrors run on for lines (the first is the reason)
        said = [line.split(":", 1)[1].strip() for line in printed
                if line.startswith("ERROR in validate_settings:")]
        reason = said[0] if said else str(error).splitlines()[0] if str(error) else ""
        raise refuse(name, "settings OSQP accepts", pairs,
                     f"OSQP's setup refused them: {reason or type(error).__name__}") from error


@contextmanager
def _osqp_output() -> Iterator[list[str]]:
    """The lines OSQP writes inside the block on this thread (it writes through Python's
    ``sys.stdout``: the reasons its setup refuses a setting); what other threads write
    meanwhile goes on to the stream as it came, so nothing else is held back or lost."""
    lines: list[str] = []
    sink = _ThreadSink(sys.stdout, threading.get_ident())
    try:
        with redirect_stdout(sink):
            yield lines
    finally:
        lines.extend(sink.held.getvalue().splitlines())


class _ThreadSink(io.TextIOBase):
    """A stand-in for ``sys.stdout`` that holds what one thread writes and passes the other
    threads' writes to ``through``."""

    def __init__(self, through: Any, thread: int) -> None:
        self.held = io.StringIO()
        self._through, self._thread = through, thread

    def write(self, text: str) -> int:
        if threading.get_ident() == self._thread or self._through is None:
            return self.held.write(text)
        return int(self._through.write(text) or 0)

    def flush(self) -> None:
        if self._through is not None:
            self._through.flush()


@dataclass(frozen=True)
class Disturbances:
    """The seeded disturbance model of the plants (used when ``simulate(disturbance=True)``).

    Attributes
    ----------
    gust_std:
        Stationary standard deviation [m/s^2] of the gust acceleration per axis (integrator
        plant).  The gust is an Ornstein–Uhlenbeck process, sampled exactly at the control rate.
    gust_tau:
        Correlation time [s] of the gust.
    jerk_noise_std:
        Standard deviation [m/s^3] of white process noise added to the applied jerk per axis and
        control period (integrator plant).
    position_noise_std, velocity_noise_std, acceleration_noise_std:
        Standard deviations of white measurement noise per axis: [m], [m/s], [m/s^2].  The
        rotorpy plant measures position and velocity only (the MPC keeps its own acceleration).
    wind_std:
        Stationary standard deviation [m/s] of the horizontal wind velocity per axis (rotorpy
        plant; RotorPy turns it into aerodynamic forces).  Ornstein–Uhlenbeck as the gust.
    wind_tau:
        Correlation time [s] of the wind.

    The standard deviations are finite and >= 0, the correlation times finite and > 0.
    """

    gust_std: float = 0.05
    gust_tau: float = 2.0
    jerk_noise_std: float = 0.05
    position_noise_std: float = 0.01
    velocity_noise_std: float = 0.005
    acceleration_noise_std: float = 0.01
    wind_std: float = 0.5
    wind_tau: float = 2.0

    def __post_init__(self) -> None:
        std = real(0.0)
        check(self, gust_std=std, gust_tau=positive(), jerk_noise_std=std,
              position_noise_std=std, velocity_noise_std=std, acceleration_noise_std=std,
              wind_std=std, wind_tau=positive())


@dataclass(frozen=True)
class RotorpyOptions:
    """Settings of the RotorPy plant.

    Attributes
    ----------
    vehicle:
        RotorPy parameter set: ``"hummingbird"`` (AscTec Hummingbird, 0.5 kg, the default: it
        can fly the scenario speeds) or ``"crazyflie"`` (30 g; only for slow plans).
    physics_rate:
        Rate [Hz] of the SE3 controller and of the vehicle integration, from 50 to 1000 Hz;
        rounded so that each control period holds a whole number of physics steps.
    aero:
        Whether RotorPy computes aerodynamic forces (parasitic and rotor drag, translational lift).
    feedforward:
        Correct the flat acceleration fed to SE3Control for what SE3Control leaves out (default
        on).  With ``aero``, cancel the aerodynamic force the vehicle's own model predicts (at
        the true velocity, still air, quasi-steady attitude and rotor speeds), so that its force
        command yields the acceleration it means: without it the hummingbird realises only
        about 40 % of a commanded change in acceleration at 12-15 m/s, because its rotor drag
        and inflow grow with the thrust and the tilt, and the MPC's disturbance observer, which
        models drag as a force independent of the command, closes wind errors that much slower
        (velocity errors up to 0.6 m/s on the paper plan).  And feed the acceleration
        ``kd_att / kp_att`` seconds ahead along the commanded jerk, the lag of SE3Control's
        attitude loop (it takes no angular-rate feed-forward).
    """

    vehicle: Literal["hummingbird", "crazyflie"] = "hummingbird"
    physics_rate: float = 100.0
    aero: bool = True
    feedforward: bool = True

    def __post_init__(self) -> None:
        check(self, vehicle=one_of("hummingbird", "crazyflie"),
              physics_rate=real(50.0, 1000.0), aero=flag(), feedforward=flag())


@dataclass(frozen=True)
class MpcOptions:
    """Settings of the MPC tracker and of the closed-loop simulation.

    Attributes
    ----------
    rate:
        Control rate [Hz]; the model is discretised at ``dt = 1 / rate`` (default 20 Hz),
        from 1 to 50 Hz: every drone solves one program a period.
    horizon:
        Prediction and control horizon ``P = M`` [steps] (default 20, i.e. 1 s at 20 Hz),
        from 1 to 50.  The cost grows faster than the two: at 50 Hz and 50 steps the paper's
        plan is tracked in 63 s instead of 2 s, at 100 Hz and 100 steps in 19 minutes.
    position_weight, velocity_weight, input_weight:
        Cost weights w1 (position error, [1/m^2]), w2 (velocity error) and w3 (jerk); the
        paper's 5, 0.1 and 0.01.  Each from 1e-6 to 1e6 (``velocity_weight`` from 0): at 1e300
        the LQR terminal cost has no finite solution.
    jerk_feedforward:
        Penalise the jerk's deviation from the reference jerk (default) instead of the jerk
        itself (the paper's form, which biases tracking wherever the plan has jerk).
    terminal_cost:
        ``"lqr"`` (default) adds the infinite-horizon LQR cost-to-go of the stage weights on
        the last predicted state, so the 1 s horizon does not close large errors with
        overshoot; ``"none"`` is the paper's plain finite-horizon cost.
    observer_gain:
        Gain in [0, 1] of the disturbance observer: each period the estimated extra
        acceleration ``d`` (drag, wind, gusts) moves by ``gain * (v_measured - v_predicted) /
        dt`` and the MPC predicts with it (offset-free tracking).  0 turns it off; the estimate
        is clipped to ``max_disturbance`` per axis.  With it the acceleration bound applies to
        the net acceleration ``a + d`` (what the plan bounds), not to the commanded part ``a``.
    max_disturbance:
        Clip [m/s^2] of the disturbance estimate per axis, > 0.
    bound_scale:
        Factor on the scenario's ``max_speed`` and ``max_acceleration`` to get the MPC bounds
        (see the module notes on the octagon; 1.0 keeps every feasible plan feasible), > 0.
    max_jerk:
        Jerk bound [m/s^3] per axis (the scenario has no jerk limit), > 0.
    eps_abs, eps_rel, max_iter, check_termination, polish:
        OSQP's absolute and relative tolerances, iteration cap, termination-check interval
        [iterations] and solution polishing.  The QP is in deviation coordinates, so the
        tolerances are in metres and m/s of tracking error: at most 0.1 (``eps_abs`` > 0).
        ``max_iter`` is from 25 to 100,000 (the accepted "out of iterations" solutions of a
        handful of ADMM iterations drive the loop unstable: with 5 on the paper's plan the
        drones end tens of metres inside zones), ``check_termination`` from 1 to
        ``max_iter``.
    osqp_settings:
        Further OSQP settings as ``(name, value)`` pairs (e.g. ``(("rho", 0.1),)``), names
        and values as :meth:`osqp.OSQP.setup` takes them (checked when the options are made),
        values finite; not the settings above, nor ``verbose``.
    arrival_tolerance:
        A drone has arrived once within this distance [m] of its arrival point (default 0.5),
        > 0.
    settle_time:
        Simulated time [s] after the plan's arrival time (default 2), from 0 to 60.
    disturbances:
        The disturbance model used when ``simulate(disturbance=True)``.
    rotorpy:
        Settings of the RotorPy plant.
    """

    rate: float = 20.0
    horizon: int = 20
    position_weight: float = 5.0
    velocity_weight: float = 0.1
    input_weight: float = 0.01
    jerk_feedforward: bool = True
    terminal_cost: Literal["lqr", "none"] = "lqr"
    observer_gain: float = 0.3
    max_disturbance: float = 30.0
    bound_scale: float = 1.0
    max_jerk: float = 30.0
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    check_termination: int = 5
    polish: bool = False
    osqp_settings: tuple[tuple[str, Any], ...] = ()
    arrival_tolerance: float = 0.5
    settle_time: float = 2.0
    disturbances: Disturbances = field(default_factory=Disturbances)
    rotorpy: RotorpyOptions = field(default_factory=RotorpyOptions)

    def __post_init__(self) -> None:
        check(self, rate=real(1.0, 50.0), horizon=whole(1, 50),
              position_weight=real(1e-6, 1e6), velocity_weight=real(0.0, 1e6),
              input_weight=real(1e-6, 1e6),
              jerk_feedforward=flag(), terminal_cost=one_of("lqr", "none"),
              observer_gain=real(0.0, 1.0), max_disturbance=positive(), bound_scale=positive(),
              max_jerk=positive(), eps_abs=positive(0.1), eps_rel=real(0.0, 0.1),
              max_iter=whole(25, 100_000),
              check_termination=whole(1, self.max_iter, why="at most max_iter"), polish=flag(),
              arrival_tolerance=positive(), settle_time=real(0.0, 60.0),
              disturbances=instance(Disturbances), rotorpy=instance(RotorpyOptions))
        _check_osqp_settings(self.osqp_settings)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate


# -- the MPC ---------------------------------------------------------------------------------


def triple_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of the planar triple integrator.

    Parameters
    ----------
    dt:
        Sampling period [s].

    Returns
    -------
    a_d, b_d:
        (6, 6) and (6, 2) matrices with ``x_{k+1} = a_d x_k + b_d u_k`` for the state
        ``[p_x, p_y, v_x, v_y, a_x, a_y]`` and the jerk ``u`` held constant over the period.
    """
    axis_a = np.array([[1.0, dt, dt**2 / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    axis_b = np.array([[dt**3 / 6.0], [dt**2 / 2.0], [dt]])
    eye = np.eye(2)
    return np.kron(axis_a, eye), np.kron(axis_b, eye)


def _disturbance_input(dt: float) -> np.ndarray:
    """(6, 2) effect of an acceleration held over ``dt`` on ``[p, v, a]``: it moves p and v."""
    return np.kron(np.array([[dt**2 / 2.0], [dt], [0.0]]), np.eye(2))


@dataclass(frozen=True)
class MpcSolution:
    """One control period's MPC result.

    Attributes
    ----------
    jerk:
        (2,) jerk [m/s^3] to apply over the next period.
    states:
        (P + 1, 6) predicted states ``[p, v, a]`` from the measured one, [m], [m/s], [m/s^2];
        ``a`` is the commanded part of the acceleration (the drone's is ``a + disturbance``).
    inputs:
        (P, 2) predicted jerks [m/s^3].
    status:
        OSQP's status string of the (last) solve.
    relaxed:
        True when the state bounds had to be lifted for this step (see the module notes).
    iterations:
        ADMM iterations of the (last) solve.
    solve_time:
        Wall time [s] of the whole step: vector updates, warm start and solve(s).
    """

    jerk: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    status: str
    relaxed: bool
    iterations: int
    solve_time: float


@dataclass(frozen=True)
class MpcProblem:
    """A drone's MPC QP, set up once on OSQP and then only updated.

    Variables ``z = [dx_0, ..., dx_P, du_0, ..., du_{P-1}]`` (deviations from the reference),
    ``n = 6 (P + 1) + 2 P``.  Constraint rows: ``6 (P + 1)`` dynamics and initial-state
    equalities, ``8 P`` octagon rows on the predicted velocity and acceleration, ``2 P`` jerk
    boxes.  OSQP minimises ``1/2 z^T P z + q^T z`` s.t. ``l <= A z <= u``.

    Attributes
    ----------
    options:
        The settings it was built with.
    max_speed, max_acceleration, max_jerk:
        The bounds in force [m/s], [m/s^2], [m/s^3] (after ``bound_scale``).
    a_d, b_d:
        (6, 6) and (6, 2) prediction model (:func:`triple_integrator`).
    g_d:
        (6, 2) effect on the state of a constant extra acceleration over one period (how the
        estimated disturbance enters the prediction).
    cost:
        (n, n) sparse CSC Hessian ``P``, upper triangle: diagonal stage weights, plus the dense
        6 x 6 LQR block on ``dx_P`` with ``terminal_cost="lqr"``.
    constraints:
        (m, n) sparse CSC constraint matrix ``A``.
    solver:
        The set-up ``osqp.OSQP`` object.
    """

    options: MpcOptions
    max_speed: float
    max_acceleration: float
    max_jerk: float
    a_d: np.ndarray
    b_d: np.ndarray
    g_d: np.ndarray
    cost: sp.csc_matrix
    constraints: sp.csc_matrix
    solver: Any = field(repr=False, compare=False)
    # Working buffers, reused every step: the warm start and the bound vectors.
    _warm: np.ndarray = field(repr=False, compare=False)
    _lower: np.ndarray = field(repr=False, compare=False)
    _upper: np.ndarray = field(repr=False, compare=False)
    _linear: np.ndarray = field(repr=False, compare=False)
    _state_limits: np.ndarray = field(repr=False, compare=False)
    _selector: np.ndarray = field(repr=False, compare=False)

    @property
    def horizon(self) -> int:
        return self.options.horizon

    @property
    def n_variables(self) -> int:
        return _N_STATE * (self.horizon + 1) + _N_INPUT * self.horizon

    @property
    def n_constraints(self) -> int:
        return int(self.constraints.shape[0])


def build_mpc(
    max_speed: float, max_acceleration: float, options: MpcOptions | None = None
) -> MpcProblem:
    """Build one drone's MPC QP and set it up on OSQP (once; :func:`solve_mpc` only updates it).

    Parameters
    ----------
    max_speed:
        Speed limit [m/s] (the scenario's ``limits.max_speed``).
    max_acceleration:
        Acceleration limit [m/s^2] (the scenario's ``limits.max_acceleration``).
    options:
        MPC settings; defaults to ``MpcOptions()``.

    Returns
    -------
    MpcProblem
        The QP, its matrices and the set-up solver.
    """
    opts = options if options is not None else MpcOptions()
    _require_positive("build_mpc", max_speed=max_speed, max_acceleration=max_acceleration)
    horizon = opts.horizon
    a_d, b_d = triple_integrator(opts.dt)
    n_x = _N_STATE * (horizon + 1)
    n_u = _N_INPUT * horizon

    # Cost: 1/2 z^T P z with P = diag(w); x_0 is fixed by the measurement and not weighted.
    w_state = np.array([opts.position_weight] * 2 + [opts.velocity_weight] * 2 + [0.0] * 2)
    diag = np.concatenate(
        [np.zeros(_N_STATE), np.tile(w_state, horizon), np.full(n_u, opts.input_weight)]
    )
    cost = sp.diags(diag, format="lil")
    if opts.terminal_cost == "lqr":
        # The infinite-horizon LQR cost-to-go of the unconstrained error dynamics as terminal
        # cost: without it the 1 s horizon is myopic and large errors are closed with overshoot.
        q_stage = np.diag(w_state)
        r_stage = opts.input_weight * np.eye(_N_INPUT)
        terminal = scipy.linalg.solve_discrete_are(a_d, b_d, q_stage, r_stage)
        cost[n_x - _N_STATE : n_x, n_x - _N_STATE : n_x] = 0.5 * (terminal + terminal.T)
    cost = sp.triu(cost, format="csc")

    # Dynamics and initial state: dx_0 = given; dx_{k+1} - A dx_k - B du_k = residual_k.
    eq_x = sp.kron(sp.eye(horizon + 1), sp.eye(_N_STATE)) - sp.kron(
        sp.eye(horizon + 1, k=-1), sp.csr_matrix(a_d)
    )
    eq_u = sp.vstack(
        [sp.csr_matrix((_N_STATE, n_u)), sp.kron(sp.eye(horizon), sp.csr_matrix(-b_d))]
    )
    # Octagon rows on v and a of the predicted states x_1 .. x_P.
    selector = np.zeros((8, _N_STATE))
    selector[:4, 2:4] = _OCTAGON
    selector[4:, 4:6] = _OCTAGON
    box_x = sp.hstack(
        [
            sp.csr_matrix((8 * horizon, _N_STATE)),
            sp.kron(sp.eye(horizon), sp.csr_matrix(selector)),
            sp.csr_matrix((8 * horizon, n_u)),
        ]
    )
    box_u = sp.hstack([sp.csr_matrix((n_u, n_x)), sp.eye(n_u)])
    constraints = sp.csc_matrix(sp.vstack([sp.hstack([eq_x, eq_u]), box_x, box_u]))

    v_max = opts.bound_scale * float(max_speed)
    a_max = opts.bound_scale * float(max_acceleration)
    state_limits = np.concatenate([v_max * _OCTAGON_SCALE, a_max * _OCTAGON_SCALE])
    n_con = constraints.shape[0]
    lower = np.zeros(n_con)
    upper = np.zeros(n_con)
    m_eq = n_x
    lower[m_eq : m_eq + 8 * horizon] = -np.tile(state_limits, horizon)
    upper[m_eq : m_eq + 8 * horizon] = np.tile(state_limits, horizon)
    lower[m_eq + 8 * horizon :] = -opts.max_jerk
    upper[m_eq + 8 * horizon :] = opts.max_jerk
    linear = np.zeros(n_x + n_u)

    settings: dict[str, Any] = {
        "verbose": False,
        "eps_abs": opts.eps_abs,
        "eps_rel": opts.eps_rel,
        "max_iter": opts.max_iter,
        "check_termination": opts.check_termination,
        "polishing": opts.polish,
        "warm_starting": True,
    }
    settings.update(dict(opts.osqp_settings))
    solver = osqp.OSQP()
    solver.setup(cost, linear, constraints, lower, upper, **settings)
    return MpcProblem(
        options=opts,
        max_speed=v_max,
        max_acceleration=a_max,
        max_jerk=opts.max_jerk,
        a_d=a_d,
        b_d=b_d,
        g_d=_disturbance_input(opts.dt),
        cost=cost,
        constraints=constraints,
        solver=solver,
        _warm=np.zeros(n_x + n_u),
        _lower=lower,
        _upper=upper,
        _linear=linear,
        _state_limits=state_limits,
        _selector=selector,
    )


_ACCEPTED = frozenset(
    {
        osqp.SolverStatus.OSQP_SOLVED,
        osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
    }
)


def solve_mpc(
    problem: MpcProblem,
    state: np.ndarray,
    ref_states: np.ndarray,
    ref_inputs: np.ndarray,
    disturbance: np.ndarray | None = None,
) -> MpcSolution:
    """Solve one control period's MPC: update the QP's vectors, warm-start, solve.

    Parameters
    ----------
    problem:
        The drone's QP from :func:`build_mpc`.
    state:
        (6,) measured state ``[p, v, a]`` [m], [m/s], [m/s^2], world frame.
    ref_states:
        (P + 1, 6) reference states at ``t, t + dt, ..., t + P dt``.
    ref_inputs:
        (P, 2) reference jerk [m/s^3] per period (the mean jerk ``(a_ref,k+1 - a_ref,k) / dt``
        makes the reference's acceleration exact under the model).
    disturbance:
        (2,) estimated extra acceleration [m/s^2] acting on the drone (drag, wind), assumed
        constant over the horizon; None for none.

    Returns
    -------
    MpcSolution
        The jerk to apply and the predicted trajectory.  If even the relaxed QP fails (it should
        not: it is always feasible), the reference jerk clipped to the bounds is returned with
        status ``"failed"``.
    """
    start = time.perf_counter()
    horizon = problem.horizon
    n_x = _N_STATE * (horizon + 1)
    x_ref = np.asarray(ref_states, dtype=float)
    u_ref = np.asarray(ref_inputs, dtype=float)
    if x_ref.shape != (horizon + 1, _N_STATE) or u_ref.shape != (horizon, _N_INPUT):
        raise ValueError(
            f"reference must be ({horizon + 1}, 6) states and ({horizon}, 2) inputs, got "
            f"{x_ref.shape} and {u_ref.shape}"
        )
    lower, upper = problem._lower, problem._upper
    residual = x_ref[:-1] @ problem.a_d.T + u_ref @ problem.b_d.T - x_ref[1:]
    # Under an extra acceleration d the model state a is the commanded part, and following the
    # plan needs a = a_ref - d: measure the deviation from that.  The residual is unchanged (d
    # cancels), and the bounds stay on the net acceleration a + d, which the plan bounds.
    x_model = x_ref
    if disturbance is not None:
        x_model = x_ref.copy()
        x_model[:, 4:6] -= np.asarray(disturbance, dtype=float)
    lower[:_N_STATE] = np.asarray(state, dtype=float) - x_model[0]
    lower[_N_STATE:n_x] = residual.ravel()
    upper[:n_x] = lower[:n_x]
    box = slice(n_x, n_x + 8 * horizon)
    shift = (x_ref[1:] @ problem._selector.T).ravel()
    limits = np.tile(problem._state_limits, horizon)
    lower[box] = -limits - shift
    upper[box] = limits - shift
    jerk_rows = slice(n_x + 8 * horizon, None)
    lower[jerk_rows] = -problem.max_jerk - u_ref.ravel()
    upper[jerk_rows] = problem.max_jerk - u_ref.ravel()
    solver = problem.solver
    if problem.options.jerk_feedforward:
        solver.update(l=lower, u=upper)
    else:
        problem._linear[n_x:] = problem.options.input_weight * u_ref.ravel()
        solver.update(q=problem._linear, l=lower, u=upper)
    solver.warm_start(x=problem._warm)
    res = solver.solve(raise_error=False)
    relaxed = False
    if res.info.status_val not in _ACCEPTED:
        relaxed = True
        lower[box] = -np.inf
        upper[box] = np.inf
        solver.update(l=lower, u=upper)
        res = solver.solve(raise_error=False)
    z = np.asarray(res.x, dtype=float)
    if res.info.status_val in _ACCEPTED and np.all(np.isfinite(z)):
        status = str(res.info.status)
        warm = problem._warm
        # Shift by one period for the next warm start; the last stage repeats.
        warm[: n_x - _N_STATE] = z[_N_STATE:n_x]
        warm[n_x - _N_STATE : n_x] = z[n_x - _N_STATE : n_x]
        warm[n_x:-_N_INPUT] = z[n_x + _N_INPUT :]
        warm[-_N_INPUT:] = z[-_N_INPUT:]
        dx = z[:n_x].reshape(horizon + 1, _N_STATE)
        du = z[n_x:].reshape(horizon, _N_INPUT)
    else:
        status = "failed"
        problem._warm[:] = 0.0
        du = np.clip(u_ref, -problem.max_jerk, problem.max_jerk) - u_ref
        dx = np.zeros((horizon + 1, _N_STATE))
        dx[0] = lower[:_N_STATE]
        for k in range(horizon):
            dx[k + 1] = problem.a_d @ dx[k] + problem.b_d @ du[k] + residual[k]
    inputs = du + u_ref
    return MpcSolution(
        jerk=inputs[0].copy(),
        states=dx + x_model,
        inputs=inputs,
        status=status,
        relaxed=relaxed,
        iterations=int(res.info.iter),
        solve_time=time.perf_counter() - start,
    )


# -- references and arrival ------------------------------------------------------------------


def _reference_states(traj: BezierTrajectory, times: np.ndarray) -> np.ndarray:
    """(T, 6) reference ``[p, v, a]`` at ``times`` [s]; derivatives above the degree are 0."""
    out = np.zeros((len(times), _N_STATE))
    for order in range(3):
        if order <= traj.degree:
            out[:, 2 * order : 2 * order + 2] = traj.evaluate(times, order)
    return out


def first_arrival(
    times: np.ndarray, positions: np.ndarray, point: np.ndarray, tolerance: float
) -> float | None:
    """First time a sampled track comes within ``tolerance`` of ``point``.

    Between samples the track is taken as straight, so the crossing time is exact for a
    piecewise-linear track.

    Parameters
    ----------
    times:
        (T,) increasing sample times [s].
    positions:
        (T, 2) positions [m], world frame.
    point:
        (2,) arrival point [m].
    tolerance:
        Arrival distance [m].

    Returns
    -------
    float or None
        The arrival time [s], or None if the track never comes that close.
    """
    rel = np.asarray(positions, dtype=float) - np.asarray(point, dtype=float)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    inside = np.flatnonzero(dist <= tolerance)
    if inside.size == 0:
        return None
    return _entry(times, rel, int(inside[0]), tolerance)


def final_arrival(
    times: np.ndarray, positions: np.ndarray, point: np.ndarray, tolerance: float
) -> float | None:
    """The time a sampled track comes within ``tolerance`` of ``point`` for good: its entry
    after the last sample outside.

    A track that passes its arrival point on the way and leaves it again has not arrived
    then (:func:`first_arrival` gives that earlier time).  Between samples the track is taken
    as straight, as in :func:`first_arrival`.

    Parameters
    ----------
    times, positions, point, tolerance:
        As in :func:`first_arrival`.

    Returns
    -------
    float or None
        The arrival time [s], or None if the track ends farther than ``tolerance``.
    """
    rel = np.asarray(positions, dtype=float) - np.asarray(point, dtype=float)
    outside = np.flatnonzero(np.hypot(rel[:, 0], rel[:, 1]) > tolerance)
    if outside.size == 0:
        return float(times[0])
    k = int(outside[-1]) + 1
    return None if k == len(rel) else _entry(times, rel, k, tolerance)


def _entry(times: np.ndarray, rel: np.ndarray, k: int, tolerance: float) -> float:
    """The time the straight step from sample ``k - 1`` (outside the disc of radius
    ``tolerance`` about the origin of ``rel``) to sample ``k`` (inside) enters it; the first
    sample's time for ``k = 0``."""
    if k == 0:
        return float(times[0])
    p0, step = rel[k - 1], rel[k] - rel[k - 1]
    a = float(step @ step)
    b = 2.0 * float(p0 @ step)
    c = float(p0 @ p0) - tolerance**2
    # c > 0 (outside at k - 1) and the quadratic is <= 0 at s = 1: the smaller root is the entry.
    s = (-b - math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    s = min(max(s, 0.0), 1.0)
    return float(times[k - 1] + s * (times[k] - times[k - 1]))


def planned_arrival(
    trajectory: BezierTrajectory, point: np.ndarray, tolerance: float, *, step: float = 0.01
) -> float | None:
    """First time a planned trajectory comes within ``tolerance`` of ``point``.

    The curve is sampled every ``step`` seconds and the first crossing refined by bisection on
    the exact curve (to 1e-9 s).

    Parameters
    ----------
    trajectory:
        The planned trajectory.
    point:
        (2,) arrival point [m].
    tolerance:
        Arrival distance [m].
    step:
        Sampling step [s] of the search; a dip into the tolerance disc shorter than this may be
        missed.

    Returns
    -------
    float or None
        The arrival time [s], or None if the trajectory never comes that close.
    """
    _require_positive("planned_arrival", step=step)
    ts, dist = _sampled_distance(trajectory, point, step)
    inside = np.flatnonzero(dist <= tolerance)
    if inside.size == 0:
        return None
    return _planned_entry(trajectory, point, tolerance, ts, int(inside[0]))


def planned_final_arrival(
    trajectory: BezierTrajectory, point: np.ndarray, tolerance: float, *, step: float = 0.01
) -> float | None:
    """The time a planned trajectory comes within ``tolerance`` of ``point`` for good: its
    entry after the last sample outside, refined by bisection (to 1e-9 s).

    A drone with time to spare can pass its arrival point on the way and come back to it
    (256 drones, seed 1: three drones 43-107 s before the common arrival, whose first
    entries made an arrival spread of 105 s); :func:`planned_arrival` gives the first entry.

    Parameters
    ----------
    trajectory, point, tolerance, step:
        As in :func:`planned_arrival`.

    Returns
    -------
    float or None
        The arrival time [s], or None if the trajectory ends farther than ``tolerance``.
    """
    _require_positive("planned_final_arrival", step=step)
    ts, dist = _sampled_distance(trajectory, point, step)
    outside = np.flatnonzero(dist > tolerance)
    if outside.size == 0:
        return float(ts[0])
    k = int(outside[-1]) + 1
    return None if k == len(ts) else _planned_entry(trajectory, point, tolerance, ts, k)


def early_arrivals(plan: Plan, tolerance: float = 0.5, ahead: float = 5.0) -> list[str]:
    """The ids of the drones of ``plan`` that come within ``tolerance`` [m] of where they
    are at the common arrival time ``ahead`` [s] or more before it: drones that reach their
    arrival point early and wait there, or leave it and come back (on minimum jerk, drones
    scheduled to wait on their approach leg did; see
    :attr:`~swarmsync.pipeline.PlannerOptions.acceleration_weight`).  In plan order.
    """
    _require_positive("early_arrivals", tolerance=tolerance, ahead=ahead)
    t_arr = plan.arrival_time
    out = []
    for d in plan.drones:
        point = np.asarray(d.trajectory.evaluate(np.array([t_arr]), 0))[0]
        first = planned_arrival(d.trajectory, point, tolerance)
        if first is not None and first <= t_arr - ahead:
            out.append(d.id)
    return out


def _sampled_distance(trajectory: BezierTrajectory, point: np.ndarray,
                      step: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample times every ``step`` (or less) over the trajectory, and the distances from
    ``point`` there."""
    t0, t1 = float(trajectory.breaks[0]), float(trajectory.breaks[-1])
    ts = np.linspace(t0, t1, max(2, math.ceil((t1 - t0) / step) + 1))
    rel = trajectory.evaluate(ts) - np.asarray(point, dtype=float)
    return ts, np.hypot(rel[:, 0], rel[:, 1])


def _planned_entry(trajectory: BezierTrajectory, point: np.ndarray, tolerance: float,
                   ts: np.ndarray, k: int) -> float:
    """The time the trajectory enters the disc between samples ``k - 1`` (outside) and
    ``k`` (inside), by bisection on the exact curve; the first sample's time for ``k = 0``."""
    if k == 0:
        return float(ts[0])
    target = np.asarray(point, dtype=float)
    lo, hi = float(ts[k - 1]), float(ts[k])
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        d = trajectory.evaluate(mid)[0] - target
        if math.hypot(d[0], d[1]) <= tolerance:
            hi = mid
        else:
            lo = mid
    return hi


# -- plants ----------------------------------------------------------------------------------


class _Plant(Protocol):
    """What the closed loop needs from a plant (all drones at once)."""

    def measure(self) -> np.ndarray:
        """(N, 6) state ``[p, v, a]`` as the MPC sees it."""
        ...

    def truth(self) -> np.ndarray:
        """(N, 6) true ``[p, v, a]`` for logging."""
        ...

    def advance(self, initial: np.ndarray, jerk: np.ndarray, disturbance: np.ndarray) -> None:
        """Fly one control period.

        ``initial`` (N, 6) MPC initial states, ``jerk`` (N, 2) commanded jerk [m/s^3],
        ``disturbance`` (N, 2) the controller's estimate of the extra acceleration [m/s^2].
        """
        ...


def _ou_factor(dt: float, tau: float) -> tuple[float, float]:
    """Exact one-step factors (decay, innovation scale per unit std) of an OU process."""
    phi = math.exp(-dt / tau)
    return phi, math.sqrt(1.0 - phi * phi)


class _IntegratorPlant:
    """The triple integrator with gusts, jerk noise and measurement noise."""

    def __init__(
        self, starts: np.ndarray, dt: float, noise: Disturbances | None, rng: np.random.Generator
    ) -> None:
        self._a_d, self._b_d = triple_integrator(dt)
        # The gust is an extra acceleration held over the period: it moves p and v, not a.
        self._g = _disturbance_input(dt)
        self._x = np.zeros((len(starts), _N_STATE))
        self._x[:, :2] = starts
        self._noise = noise
        self._rng = rng
        self._gust = np.zeros((len(starts), 2))
        if noise is not None:
            self._phi, self._innov = _ou_factor(dt, noise.gust_tau)
            self._gust = rng.normal(0.0, noise.gust_std, size=(len(starts), 2))
            self._meas_std = np.repeat(
                [noise.position_noise_std, noise.velocity_noise_std, noise.acceleration_noise_std],
                2,
            )

    def measure(self) -> np.ndarray:
        if self._noise is None:
            return self._x.copy()
        return self._x + self._rng.normal(0.0, 1.0, size=self._x.shape) * self._meas_std

    def truth(self) -> np.ndarray:
        return self._x.copy()

    def advance(self, initial: np.ndarray, jerk: np.ndarray, disturbance: np.ndarray) -> None:
        u = np.asarray(jerk, dtype=float)
        if self._noise is not None:
            u = u + self._rng.normal(0.0, self._noise.jerk_noise_std, size=u.shape)
        self._x = self._x @ self._a_d.T + u @ self._b_d.T + self._gust @ self._g.T
        if self._noise is not None:
            self._gust = self._phi * self._gust + self._innov * self._rng.normal(
                0.0, self._noise.gust_std, size=self._gust.shape
            )


class _RotorpyPlant:
    """RotorPy multirotors flown by SE3Control along the MPC's first predicted interval.

    With ``RotorpyOptions.feedforward`` the flat acceleration carries the drag feed-forward
    (:meth:`_drag_feedforward`) and the attitude-lag lead (see the option).
    """

    def __init__(
        self,
        starts: np.ndarray,
        altitude: float,
        dt: float,
        settings: RotorpyOptions,
        noise: Disturbances | None,
        rng: np.random.Generator,
        flown: np.ndarray | None = None,
    ) -> None:
        """``flown``: the drones whose vehicles fly (default all); the others stay at their
        starts.  The random draws are the whole fleet's either way."""
        try:
            from rotorpy.controllers.quadrotor_control import SE3Control
            from rotorpy.vehicles.multirotor import Multirotor

            if settings.vehicle == "crazyflie":
                from rotorpy.vehicles.crazyflie_params import quad_params
            else:
                from rotorpy.vehicles.hummingbird_params import quad_params
        except ImportError as e:
            raise OptionalDependencyError("rotorpy", "rotorpy", "the rotorpy plant") from e

        params = dict(quad_params)
        hover = math.sqrt(params["mass"] * 9.81 / (params["num_rotors"] * params["k_eta"]))
        self._dt = dt
        self._substeps = max(1, round(settings.physics_rate * dt))
        self._altitude = float(altitude)
        self._noise = noise
        self._rng = rng
        self._flown = set(range(len(starts)) if flown is None else map(int, flown))
        self._vehicles: dict[int, Any] = {}
        self._controllers: dict[int, Any] = {}
        self._states: list[dict[str, np.ndarray]] = []
        for i, p in enumerate(starts):
            state = {
                "x": np.array([p[0], p[1], self._altitude], dtype=float),
                "v": np.zeros(3),
                "q": np.array([0.0, 0.0, 0.0, 1.0]),
                "w": np.zeros(3),
                "wind": np.zeros(3),
                "rotor_speeds": np.full(params["num_rotors"], hover),
            }
            self._states.append(state)
            if i not in self._flown:
                continue
            self._vehicles[i] = Multirotor(
                params,
                initial_state={k: v.copy() for k, v in state.items()},
                control_abstraction="cmd_motor_speeds",
                aero=settings.aero,
            )
            self._controllers[i] = SE3Control(params)
        self._accel = np.zeros((len(starts), 2))
        self._wind = np.zeros((len(starts), 2))
        self._t = 0.0
        self._drag_feedforward_on = settings.aero and settings.feedforward
        # Warm starts of the feed-forward's thrust solve [N], world frame: hover.
        self._thrust = np.tile([0.0, 0.0, params["mass"] * 9.81], (len(starts), 1))
        self._jacobian = np.tile(np.eye(3), (len(starts), 1, 1))
        # SE3Control's attitude loop (I w' = I (-kp e - kd w)) follows a ramp in the thrust
        # direction kd / kp seconds late, and it takes no angular-rate feed-forward from the
        # jerk: the flat acceleration is fed that much ahead along the commanded jerk.
        ctrl0 = next(iter(self._controllers.values()))
        self._lead = float(ctrl0.kd_att) / float(ctrl0.kp_att) if settings.feedforward else 0.0
        if noise is not None:
            self._phi, self._innov = _ou_factor(dt, noise.wind_tau)
            self._wind = rng.normal(0.0, noise.wind_std, size=(len(starts), 2))

    def truth(self) -> np.ndarray:
        out = np.zeros((len(self._states), _N_STATE))
        for i, st in enumerate(self._states):
            out[i, :2] = st["x"][:2]
            out[i, 2:4] = st["v"][:2]
        out[:, 4:] = self._accel
        return out

    def measure(self) -> np.ndarray:
        out = self.truth()
        if self._noise is not None:
            n = self._noise
            out[:, :2] += self._rng.normal(0.0, n.position_noise_std, size=(len(out), 2))
            out[:, 2:4] += self._rng.normal(0.0, n.velocity_noise_std, size=(len(out), 2))
        return out

    def _aero_force(self, i: int, thrust: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(3,) aerodynamic force [N], world frame, of vehicle ``i`` at ``velocity`` [m/s].

        Quasi-steady: the body is at the attitude SE3Control gives the thrust vector ``thrust``
        [N] (yaw 0), its rotors share ``|thrust|`` equally and it does not rotate; the air is
        taken as still (the wind is the observer's to estimate).  The force is RotorPy's own
        ``Multirotor.compute_body_wrench`` minus the nominal thrust ``k_eta * omega^2``.
        """
        vehicle = self._vehicles[i]
        b3 = thrust / np.linalg.norm(thrust)
        b2 = np.cross(b3, (1.0, 0.0, 0.0))
        b2 /= np.linalg.norm(b2)
        rot = np.column_stack([np.cross(b2, b3), b2, b3])
        n = vehicle.num_rotors
        omega = math.sqrt(float(np.linalg.norm(thrust)) / (n * vehicle.k_eta))
        omega = min(max(omega, vehicle.rotor_speed_min), vehicle.rotor_speed_max)
        body, _ = vehicle.compute_body_wrench(np.zeros(3), np.full(n, omega), rot.T @ velocity)
        return np.asarray(rot @ body - thrust, dtype=float)

    def _drag_feedforward(
        self, i: int, state: dict[str, np.ndarray], flat: dict[str, Any], refresh: bool
    ) -> np.ndarray:
        """(3,) acceleration [m/s^2] to add to the flat ``x_ddot`` so that SE3Control's force
        command yields, under the vehicle's aerodynamic model, the acceleration SE3Control
        means (its PD terms plus ``x_ddot``), instead of that acceleration plus the drag.

        SE3Control sets the thrust vector ``F = m (a + g e3)`` and assumes the body feels ``F``
        only; RotorPy's rotor drag and inflow grow with the rotor speed and the tilt, so at
        15 m/s only about 40 % of a change in ``F`` reaches the net force.  Newton's method
        (finite-difference Jacobian, warm-started from the last substep) solves
        ``F + aero(F) = m (a + g e3)``; the returned ``-aero(F) / m`` makes SE3Control command
        exactly that ``F``.
        """
        ctrl = self._controllers[i]
        mass = ctrl.mass
        target = mass * (
            -ctrl.kp_pos * (state["x"] - flat["x"])
            - ctrl.kd_pos * (state["v"] - flat["x_dot"])
            + flat["x_ddot"]
            + np.array([0.0, 0.0, ctrl.g])
        )
        velocity = state["v"]
        thrust = self._thrust[i]
        aero = self._aero_force(i, thrust, velocity)
        for _ in range(_DRAG_NEWTON_STEPS):
            residual = thrust + aero - target
            if float(np.linalg.norm(residual)) <= _DRAG_TOLERANCE * mass:
                break
            if refresh:
                # The Jacobian changes slowly: computed once per control period (chord method).
                jac = np.eye(3)
                for c in range(3):
                    probe = thrust.copy()
                    probe[c] += _DRAG_PROBE
                    jac[:, c] += (self._aero_force(i, probe, velocity) - aero) / _DRAG_PROBE
                self._jacobian[i] = jac
                refresh = False
            thrust = thrust - np.linalg.solve(self._jacobian[i], residual)
            aero = self._aero_force(i, thrust, velocity)
        self._thrust[i] = thrust
        return -aero / mass

    def advance(self, initial: np.ndarray, jerk: np.ndarray, disturbance: np.ndarray) -> None:
        h = self._dt / self._substeps
        zero = np.zeros(3)
        for i, vehicle in self._vehicles.items():
            ctrl = self._controllers[i]
            st = self._states[i]
            st["wind"] = np.array([self._wind[i, 0], self._wind[i, 1], 0.0])
            p0, v0, a0, j0 = initial[i, :2], initial[i, 2:4], initial[i, 4:6], jerk[i]
            # The MPC predicts the motion under the commanded a0 + j0 s plus the estimated
            # residual d (wind, model error); SE3Control is asked for the commanded part, and
            # the drag feed-forward cancels the drag the vehicle's own model predicts.
            d = disturbance[i]
            for k in range(self._substeps):
                s = k * h
                p = p0 + v0 * s + (a0 + d) * s**2 / 2.0 + j0 * s**3 / 6.0
                flat = {
                    "x": np.append(p, self._altitude),
                    "x_dot": np.append(v0 + (a0 + d) * s + j0 * s**2 / 2.0, 0.0),
                    "x_ddot": np.append(a0 + j0 * (s + self._lead), 0.0),
                    "x_dddot": np.append(j0, 0.0),
                    "x_ddddot": zero,
                    "yaw": 0.0,
                    "yaw_dot": 0.0,
                }
                if self._drag_feedforward_on:
                    flat["x_ddot"] = flat["x_ddot"] + self._drag_feedforward(i, st, flat, k == 0)
                command = ctrl.update(self._t + s, st, flat)
                st = vehicle.step(st, command, h)
            self._states[i] = st
        self._accel = initial[:, 4:6] + jerk * self._dt
        self._t += self._dt
        if self._noise is not None:
            self._wind = self._phi * self._wind + self._innov * self._rng.normal(
                0.0, self._noise.wind_std, size=self._wind.shape
            )


# -- results ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class DroneTracking:
    """One drone's tracking figures.

    Attributes
    ----------
    id:
        Drone id.
    planned_arrival, tracked_arrival:
        Time [s] the planned / tracked position comes within ``arrival_tolerance`` of the
        arrival point for good (:func:`planned_final_arrival`, :func:`final_arrival`); None
        if it ends farther.
    lag:
        ``tracked_arrival - planned_arrival`` [s] (positive: late); None if either is None.
    max_position_error, rms_position_error:
        Max and RMS over the simulation of ``|p - p_ref|`` [m].
    max_velocity_error:
        Max over the simulation of ``|v - v_ref|`` [m/s].
    """

    id: str
    planned_arrival: float | None
    tracked_arrival: float | None
    lag: float | None
    max_position_error: float
    rms_position_error: float
    max_velocity_error: float


@dataclass(frozen=True)
class TrackResult:
    """The outcome of a closed-loop simulation (:func:`simulate`).

    Attributes
    ----------
    scenario:
        Scenario name.
    plant:
        ``"integrator"`` or ``"rotorpy"``.
    disturbance, seed:
        Whether the disturbance model was on, and its seed.
    options:
        The MPC settings used.
    drone_ids:
        (N,) drone ids, in plan order; the first axis of every per-drone array.
    times:
        (T,) sample times [s], every ``dt`` from 0 to at least ``arrival_time + settle_time``.
    positions, velocities:
        (N, T, 2) true positions [m] and velocities [m/s], world frame.
    accelerations:
        (N, T, 2) the model's acceleration state [m/s^2]: the integrator's actuator
        acceleration (gusts act on top of it), or for rotorpy the commanded acceleration (with
        ``RotorpyOptions.feedforward`` drag is compensated and wind acts on top of it; without,
        drag and wind act on top of it).
    ref_positions, ref_velocities:
        (N, T, 2) planned positions [m] and velocities [m/s] at ``times``.
    inputs:
        (N, T, 2) jerk [m/s^3] commanded over ``[t, t + dt]``.
    solve_times:
        (N, T) wall time [s] of each drone's MPC step (update, warm start, solve).
    iterations:
        (N, T) OSQP iterations of each drone's MPC step.
    disturbance_estimates:
        (N, T, 2) the observer's estimate of the extra acceleration [m/s^2] used at each step.
    drones:
        Per-drone figures (:class:`DroneTracking`), in plan order.
    arrival_spread:
        ``max - min`` of the tracked arrival times [s]; None if a drone never arrived.
    planned_arrival_spread:
        The same rule applied to the planned trajectories [s] (the spread the plan itself has).
    min_separation_ratio:
        Min over pairs and samples of ``|p_i - p_j| / (r_i + r_j)``; >= 1 means separated;
        ``inf`` for a single drone.
    min_clearance:
        Min over drones, zones and samples of ``|p - c| - R - r_i`` [m]; >= 0 means clear;
        ``inf`` without zones.
    n_relaxed:
        Number of MPC steps (over all drones) that had to lift the state bounds.
    n_failed:
        Number of MPC steps whose QP failed even relaxed (the reference jerk was applied).
    """

    scenario: str
    plant: str
    disturbance: bool
    seed: int
    options: MpcOptions
    drone_ids: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    ref_positions: np.ndarray
    ref_velocities: np.ndarray
    inputs: np.ndarray
    solve_times: np.ndarray
    iterations: np.ndarray
    disturbance_estimates: np.ndarray
    drones: tuple[DroneTracking, ...]
    arrival_spread: float | None
    planned_arrival_spread: float | None
    min_separation_ratio: float
    min_clearance: float
    n_relaxed: int
    n_failed: int

    @property
    def solve_time_median(self) -> float:
        """Median MPC step time [s] over all drones and steps."""
        return float(np.median(self.solve_times))

    @property
    def solve_time_p99(self) -> float:
        """99th percentile of the MPC step time [s] over all drones and steps."""
        return float(np.percentile(self.solve_times, 99.0))

    def drone(self, drone_id: str) -> DroneTracking:
        """The figures of one drone, by id."""
        for d in self.drones:
            if d.id == drone_id:
                return d
        raise KeyError(drone_id)


def _spread(times: list[float | None]) -> float | None:
    """``max - min`` of arrival times [s], or None if one is missing."""
    known = [t for t in times if t is not None]
    if not known or len(known) < len(times):
        return None
    return float(max(known) - min(known))


def _min_separation_ratio(positions: np.ndarray, radii: np.ndarray) -> float:
    best = math.inf
    for i in range(len(positions) - 1):
        rel = positions[i + 1 :] - positions[i]  # (N - i - 1, T, 2)
        ratio = np.hypot(rel[..., 0], rel[..., 1]) / (radii[i] + radii[i + 1 :])[:, None]
        best = min(best, float(ratio.min()))
    return best


def _min_clearance(
    positions: np.ndarray, radii: np.ndarray, centers: np.ndarray, zone_radii: np.ndarray
) -> float:
    if len(centers) == 0:
        return math.inf
    best = math.inf
    for i in range(len(positions)):
        rel = positions[i][:, None, :] - centers[None, :, :]  # (T, Z, 2)
        gap = np.hypot(rel[..., 0], rel[..., 1]) - zone_radii[None, :] - radii[i]
        best = min(best, float(gap.min()))
    return best


# -- the closed loop -------------------------------------------------------------------------


#: Share of the steps between two calls of :func:`simulate`'s ``progress``.
_PROGRESS_SHARE = 0.01


@dataclass(frozen=True)
class _Loop:
    """What a closed loop is flown from: the same in every process that flies a part of it,
    so that each computes the same references, random draws and plant steps."""

    scenario: Scenario
    plan: Plan
    plant: str
    options: MpcOptions
    disturbance: bool
    seed: int

    def n_steps(self) -> int:
        """Control periods flown: enough samples to reach ``arrival_time + settle_time``
        (the epsilon absorbs rounding)."""
        dt = self.options.dt
        return math.ceil((self.plan.arrival_time + self.options.settle_time) / dt - 1e-9) + 1

    @cached_property
    def references(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """The number of steps, the (N, 2) start positions, and the (N, steps + P, 6)
        reference states and (N, steps + P - 1, 2) reference jerks of every drone (computed
        once: 0.08 s at 64 drones)."""
        opts = self.options
        dt, horizon = opts.dt, opts.horizon
        n_steps = self.n_steps()
        grid = np.arange(n_steps + horizon) * dt
        starts_by_id = {d.id: np.asarray(d.start, dtype=float) for d in self.scenario.drones}
        starts = np.zeros((len(self.plan.drones), 2))
        ref_x = np.zeros((len(self.plan.drones), len(grid), _N_STATE))
        for i, d in enumerate(self.plan.drones):
            ref_x[i] = _reference_states(d.trajectory, grid)
            starts[i] = starts_by_id.get(d.id, ref_x[i, 0, :2])
        ref_u = np.diff(ref_x[:, :, 4:6], axis=1) / dt  # (N, len(grid) - 1, 2)
        return n_steps, starts, ref_x, ref_u


@dataclass(frozen=True)
class _Flown:
    """The record of the drones ``drones`` (indices into the plan), as flown in one loop:
    their rows of the arrays of :class:`TrackResult`, and their relaxed and failed steps."""

    drones: np.ndarray
    truth: np.ndarray
    inputs: np.ndarray
    solve_times: np.ndarray
    iterations: np.ndarray
    estimates: np.ndarray
    n_relaxed: int
    n_failed: int


def _fly(loop: _Loop, drones: np.ndarray,
         progress: Callable[[int, int], None] | None = None) -> _Flown:
    """Fly the closed loop with the MPC of ``drones``; every other drone's plant runs with no
    command.  The drones do not interact (each has its own MPC, the plants are independent
    row by row), and the plant and its random draws are the whole fleet's whichever drones
    are flown: so each drone's record is the same bit for bit as in a loop of the whole
    fleet, which is how :func:`simulate` splits a fleet over processes."""
    opts = loop.options
    dt, horizon = opts.dt, opts.horizon
    n_steps, starts, ref_x, ref_u = loop.references
    n_drones = len(starts)
    limits = loop.scenario.limits
    problems = {int(i): build_mpc(limits.max_speed, limits.max_acceleration, opts)
                for i in drones}
    rng = np.random.default_rng(loop.seed)
    noise = opts.disturbances if loop.disturbance else None
    sim: _Plant
    if loop.plant == "rotorpy":
        sim = _RotorpyPlant(starts, loop.scenario.altitude, dt, opts.rotorpy, noise, rng,
                            flown=drones)
    else:
        sim = _IntegratorPlant(starts, dt, noise, rng)

    truth = np.zeros((n_drones, n_steps, _N_STATE))
    inputs = np.zeros((n_drones, n_steps, _N_INPUT))
    solve_times = np.zeros((n_drones, n_steps))
    iterations = np.zeros((n_drones, n_steps), dtype=int)
    estimates = np.zeros((n_drones, n_steps, _N_INPUT))
    d_hat = np.zeros((n_drones, _N_INPUT))
    d_max = opts.max_disturbance
    model = next(iter(problems.values()))
    a_d, b_d, g_d = model.a_d, model.b_d, model.g_d
    predicted: np.ndarray | None = None
    n_relaxed = n_failed = 0
    report_every = max(1, int(n_steps * _PROGRESS_SHARE))
    for step in range(n_steps):
        truth[:, step] = sim.truth()
        measured = sim.measure()
        if predicted is not None and opts.observer_gain > 0.0:
            innovation = (measured[:, 2:4] - predicted[:, 2:4]) / dt
            d_hat = np.clip(d_hat + opts.observer_gain * innovation, -d_max, d_max)
        estimates[:, step] = d_hat
        for i, problem in problems.items():
            sol = solve_mpc(
                problem,
                measured[i],
                ref_x[i, step : step + horizon + 1],
                ref_u[i, step : step + horizon],
                d_hat[i] if opts.observer_gain > 0.0 else None,
            )
            inputs[i, step] = sol.jerk
            solve_times[i, step] = sol.solve_time
            iterations[i, step] = sol.iterations
            n_relaxed += sol.relaxed
            n_failed += sol.status == "failed"
        # The model's one-step prediction, against which the next measurement is compared
        # (from the measurement itself: the QP meets x_0 = measurement only to its tolerance).
        initial = measured
        predicted = initial @ a_d.T + inputs[:, step] @ b_d.T + d_hat @ g_d.T
        sim.advance(initial, inputs[:, step], d_hat)
        if progress is not None and ((step + 1) % report_every == 0 or step + 1 == n_steps):
            progress(step + 1, n_steps)
    if len(drones) < n_drones:  # (the whole fleet's arrays are its rows already)
        truth, inputs, solve_times = truth[drones], inputs[drones], solve_times[drones]
        iterations, estimates = iterations[drones], estimates[drones]
    return _Flown(drones, truth, inputs, solve_times, iterations, estimates, int(n_relaxed),
                  int(n_failed))


def _fly_part(loop: _Loop, drones: np.ndarray, part: int, queue: Any) -> None:
    """A worker process of :func:`_fly_apart`: fly ``drones``, reporting the steps done and
    then the record (or the exception) on ``queue``, tagged with ``part``."""
    try:
        flown = _fly(loop, drones, lambda done, _: queue.put(("step", part, done)))
    except BaseException as e:  # (the caller raises it)
        queue.put(("error", part, e))
    else:
        queue.put(("done", part, flown))


@contextmanager
def _interrupts_ignored() -> Iterator[None]:
    """SIGINT ignored in the block, when this is the main thread: processes started in it
    keep ignoring it (an ignored signal stays ignored across exec), so that Ctrl-C reaches
    the caller alone and prints no worker's traceback; the caller then ends them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _fly_apart(loop: _Loop, workers: int,
               progress: Callable[[int, int], None] | None) -> list[_Flown]:
    """The closed loop flown by ``workers`` processes, each with the MPC of a contiguous
    share of the drones (an MPC step holds the GIL, so threads would take turns).  Processes
    are spawned, not forked: the caller may run threads (the command line's progress bar
    does).  ``progress`` gets the steps the slowest process has done."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    shares = np.array_split(np.arange(len(loop.plan.drones)), workers)
    procs = [ctx.Process(target=_fly_part, args=(loop, share, k, queue), daemon=True,
                         name=f"swarmsync-tracking-{k}") for k, share in enumerate(shares)]
    with _interrupts_ignored():  # (inherited: Ctrl-C stops this process, which ends them)
        for proc in procs:
            proc.start()
    # the references the caller reads afterwards, made while the processes fly (each was
    # sent its loop as it started, without them)
    _ = loop.references
    done: dict[int, _Flown] = {}
    steps = [0] * workers
    shown = 0
    try:
        while len(done) < workers:
            try:
                kind, part, value = queue.get(timeout=1.0)
            except Empty:
                lost = [p for k, p in enumerate(procs) if k not in done and not p.is_alive()]
                if lost:
                    raise SwarmsyncError(
                        f"a tracking process ended without its result (exit code "
                        f"{lost[0].exitcode}; -9 is a kill, often for want of memory); "
                        f"track in one process (workers=1, --workers 1)") from None
                continue
            if kind == "error":
                raise value
            if kind == "done":
                done[part] = value
            else:
                steps[part] = value
                if progress is not None and min(steps) > shown:
                    shown = min(steps)
                    progress(shown, loop.n_steps())
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()
    return [done[k] for k in range(workers)]


def simulate(
    scenario: Scenario,
    plan: Plan,
    *,
    plant: PlantName = "integrator",
    options: MpcOptions | None = None,
    disturbance: bool = True,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> TrackResult:
    """Track ``plan`` with one MPC per drone, all drones flying together in closed loop.

    Parameters
    ----------
    scenario:
        The scenario the plan was made for: it gives the start positions (drones start at rest
        there; a drone missing from it starts at its trajectory's start), the keep-out zones,
        the speed and acceleration limits and the altitude (rotorpy).
    plan:
        The plan to track.
    plant:
        ``"integrator"`` (triple integrator) or ``"rotorpy"`` (RotorPy's nonlinear quadrotor;
        needs ``pip install swarmsync[rotorpy]``).
    options:
        MPC and simulation settings; defaults to ``MpcOptions()``.
    disturbance:
        Switch the disturbance model (``options.disturbances``) on or off.
    seed:
        Seed of the disturbance model's random generator, an integer >= 0.
    progress:
        Called as ``progress(steps_done, steps)`` after every hundredth of the steps
        (:data:`_PROGRESS_SHARE`) and after the last (a fleet of 64 drones takes about a
        minute: the command line shows a bar with it).  It does not change the result.
    workers:
        Processes that share the drones' MPCs out (an integer >= 1; at most one per drone).
        The result is the same bit for bit whatever their number, solve times aside: the
        drones do not interact, and each process draws the whole fleet's disturbances.  Two
        on two cores track 64 drones in about half the time; each process takes about a
        second to start.  Processes are spawned, so a script that asks for more than one
        must guard its entry point (``if __name__ == "__main__":``).  Inside a daemonic
        process (a ``multiprocessing.Pool`` worker) the loop runs in the process itself.

    Returns
    -------
    TrackResult
        Time series and figures, per drone and for the fleet.

    Raises
    ------
    OptionalDependencyError
        ``plant="rotorpy"`` and RotorPy is not installed.
    TypeError
        ``scenario``, ``plan`` or ``options`` of another type.
    ValueError
        Unknown plant, a plan without drones, or a seed that is not an integer >= 0.
    """
    argument("simulate", "scenario", scenario, Scenario,
             "a Scenario (from load_scenario or parse_scenario)")
    argument("simulate", "plan", plan, Plan, "a Plan (from plan or load_plan)")
    if options is not None:
        argument("simulate", "options", options, MpcOptions, "an MpcOptions or None")
    whole(0, why="numpy's generator takes no negative seed")("seed", seed)
    whole(1, why="the drones' MPCs need a process to run in")("workers", workers)
    flag()("disturbance", disturbance)
    if progress is not None and not callable(progress):
        raise TypeError(f"simulate: progress must be a function (done, total) or None, got "
                        f"{type(progress).__name__}")
    opts = options if options is not None else MpcOptions()
    if plant not in ("integrator", "rotorpy"):
        raise ValueError(f"plant must be 'integrator' or 'rotorpy', got {plant!r}")
    if not plan.drones:
        raise ValueError("the plan has no drones to track")
    loop = _Loop(scenario, plan, plant, opts, disturbance, seed)
    n_drones = len(plan.drones)
    workers = min(workers, n_drones)
    if workers > 1 and not multiprocessing.current_process().daemon:
        parts = _fly_apart(loop, workers, progress)
    else:  # (a daemonic process, a pool's worker, may not start processes: the same here)
        parts = [_fly(loop, np.arange(n_drones), progress)]
    n_steps, _, ref_x, _ = loop.references
    times = np.arange(n_steps) * opts.dt
    # (the processes' shares are contiguous and in order: their rows concatenate)
    truth, inputs, solve_times, iterations, estimates = (
        np.concatenate([getattr(part, name) for part in parts]) if len(parts) > 1
        else getattr(parts[0], name)
        for name in ("truth", "inputs", "solve_times", "iterations", "estimates"))
    n_relaxed = sum(part.n_relaxed for part in parts)
    n_failed = sum(part.n_failed for part in parts)

    positions, velocities = truth[:, :, :2], truth[:, :, 2:4]
    ref_p, ref_v = ref_x[:, :n_steps, :2], ref_x[:, :n_steps, 2:4]
    pos_err = np.linalg.norm(positions - ref_p, axis=2)
    vel_err = np.linalg.norm(velocities - ref_v, axis=2)
    tol = opts.arrival_tolerance
    figures = []
    for i, d in enumerate(plan.drones):
        planned = planned_final_arrival(d.trajectory, d.arrival_point, tol)
        tracked = final_arrival(times, positions[i], d.arrival_point, tol)
        figures.append(
            DroneTracking(
                id=d.id,
                planned_arrival=planned,
                tracked_arrival=tracked,
                lag=None if planned is None or tracked is None else tracked - planned,
                max_position_error=float(pos_err[i].max()),
                rms_position_error=float(np.sqrt(np.mean(pos_err[i] ** 2))),
                max_velocity_error=float(vel_err[i].max()),
            )
        )
    radii = np.array([d.radius for d in plan.drones], dtype=float)
    return TrackResult(
        scenario=plan.scenario,
        plant=plant,
        disturbance=disturbance,
        seed=seed,
        options=opts,
        drone_ids=tuple(d.id for d in plan.drones),
        times=times,
        positions=positions.copy(),
        velocities=velocities.copy(),
        accelerations=truth[:, :, 4:6].copy(),
        ref_positions=ref_p.copy(),
        ref_velocities=ref_v.copy(),
        inputs=inputs,
        solve_times=solve_times,
        iterations=iterations,
        disturbance_estimates=estimates,
        drones=tuple(figures),
        arrival_spread=_spread([f.tracked_arrival for f in figures]),
        planned_arrival_spread=_spread([f.planned_arrival for f in figures]),
        min_separation_ratio=_min_separation_ratio(positions, radii),
        min_clearance=_min_clearance(positions, radii, scenario.zone_centers, scenario.zone_radii),
        n_relaxed=int(n_relaxed),
        n_failed=int(n_failed),
    )


# -- files -----------------------------------------------------------------------------------


def _tracking_document(result: TrackResult) -> dict[str, Any]:
    return {
        "format": TRACKING_FORMAT,
        "scenario": result.scenario,
        "drones": [
            {
                "id": d.id,
                "planned_arrival": finite_or_none(d.planned_arrival),
                "tracked_arrival": finite_or_none(d.tracked_arrival),
                "lag": finite_or_none(d.lag),
                "max_position_error": d.max_position_error,
                "rms_position_error": d.rms_position_error,
                "max_velocity_error": d.max_velocity_error,
            }
            for d in result.drones
        ],
        "fleet": {
            "plant": result.plant,
            "arrival_spread": finite_or_none(result.arrival_spread),
            "planned_arrival_spread": finite_or_none(result.planned_arrival_spread),
            "min_separation_ratio": finite_or_none(result.min_separation_ratio),
            "min_clearance": finite_or_none(result.min_clearance),
            "mpc_solve_time_median": result.solve_time_median,
            "mpc_solve_time_p99": result.solve_time_p99,
            "mpc_relaxed_steps": result.n_relaxed,
            "mpc_failed_steps": result.n_failed,
            "disturbance": result.disturbance,
            "seed": result.seed,
            "rate": result.options.rate,
            "horizon": result.options.horizon,
            "arrival_tolerance": result.options.arrival_tolerance,
        },
    }


def write_tracking(result: TrackResult, out_dir: str | Path) -> list[Path]:
    """Write ``tracking.json`` (figures) and ``tracking.csv`` (time series), atomically.

    ``tracking.csv`` has one row per drone and sample with the columns ``t, drone, x, y, vx, vy,
    x_ref, y_ref, vx_ref, vy_ref`` ([s], id, [m], [m/s]).  Non-finite figures (no arrival, a
    single drone's separation, no zones) are written as JSON ``null``.

    Parameters
    ----------
    result:
        A :func:`simulate` result.
    out_dir:
        Folder to write into (created if missing).

    Returns
    -------
    list of Path
        The two files written.
    """
    out = Path(out_dir)
    json_path = out / "tracking.json"
    csv_path = out / "tracking.csv"
    doc = _tracking_document(result)
    write_atomically(json_path, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    buf = io.StringIO()
    buf.write("t,drone,x,y,vx,vy,x_ref,y_ref,vx_ref,vy_ref\n")
    for i, drone_id in enumerate(result.drone_ids):
        cols = np.column_stack(
            [
                result.positions[i],
                result.velocities[i],
                result.ref_positions[i],
                result.ref_velocities[i],
            ]
        )
        for t, row in zip(result.times, cols, strict=True):
            buf.write(f"{t:.4f},{drone_id},")
            buf.write(",".join(f"{v:.6f}" for v in row))
            buf.write("\n")
    write_atomically(csv_path, buf.getvalue())
    return [json_path, csv_path]
