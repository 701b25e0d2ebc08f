"""The exception hierarchy of swarmsync.

Every error the library raises on purpose derives from :class:`SwarmsyncError` and carries the
data a caller needs to act on it (which file, field, drone, goal, pair or stage).  The CLI maps
them to exit codes: :class:`ScenarioError` -> 2 (invalid input), :class:`NoPathError` and
:class:`InfeasiblePlanError` -> 3 (no feasible plan), :class:`VerificationError` -> 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = [
    "InfeasiblePlanError",
    "NoPathError",
    "PlanFileError",
    "ScenarioError",
    "SwarmsyncError",
    "VerificationError",
    "Violation",
]


def listed(names: list[str], most: int = 6) -> str:
    """Names for a message: ``"A, B, C"``, or the first ``most`` and how many more."""
    if len(names) <= most:
        return ", ".join(names)
    return f"{', '.join(names[:most])} and {len(names) - most} more"


class SwarmsyncError(Exception):
    """Root of every error swarmsync raises on purpose.

    Errors pickle whole (message, type and every attribute), so that one raised in another
    process (``multiprocessing``, ``concurrent.futures``, dask, ray) arrives as it was
    raised: Python's own pickling calls the constructor with the message alone, which the
    keyword-only arguments refuse (an :class:`InfeasiblePlanError` could not be unpickled)
    or mistake (a :class:`ScenarioError` came back with its source named twice).
    """

    def __reduce__(self) -> tuple[object, ...]:
        return _rebuilt, (type(self), self.args, dict(self.__dict__))


def _rebuilt(cls: type[SwarmsyncError], args: tuple[object, ...],
             state: dict[str, object]) -> SwarmsyncError:
    """The error ``cls`` with exception arguments ``args`` and attributes ``state``, made
    without its constructor (see :meth:`SwarmsyncError.__reduce__`)."""
    error = cls.__new__(cls)
    super(SwarmsyncError, error).__init__(*args)  # (ImportError keeps its message apart)
    error.__dict__.update(state)
    return error


class ScenarioError(SwarmsyncError, ValueError):
    """A scenario file or object is invalid.

    Parameters
    ----------
    message:
        What is wrong and what would fix it.
    source:
        The file the scenario came from, or ``"<scenario>"`` for in-memory data.
    field:
        Dotted path of the offending field (``"drones[2].start"``), or ``""`` for the whole file.
    """

    def __init__(self, message: str, *, source: str = "<scenario>", field: str = "") -> None:
        self.message = message
        self.source = source
        self.field = field
        where = f"{source}: {field}: " if field else f"{source}: "
        super().__init__(where + message)


class PlanFileError(SwarmsyncError, ValueError):
    """A plan file is unreadable or does not follow ``swarmsync.plan/1``."""

    def __init__(self, message: str, *, source: str = "<plan>", field: str = "") -> None:
        self.message = message
        self.source = source
        self.field = field
        where = f"{source}: {field}: " if field else f"{source}: "
        super().__init__(where + message)


class NoPathError(SwarmsyncError):
    """No collision-free path exists for a drone or to a goal.

    Attributes
    ----------
    drone, goal:
        Ids involved (``None`` when the cause is not specific to one).
    zones:
        Ids (``Z<index>``) of the keep-out zones that block the way.
    """

    def __init__(
        self,
        message: str,
        *,
        drone: str | None = None,
        goal: str | None = None,
        zones: Sequence[str] = (),
    ) -> None:
        self.drone = drone
        self.goal = goal
        self.zones = tuple(zones)
        super().__init__(message)


class InfeasiblePlanError(SwarmsyncError):
    """A planning stage found no feasible solution.

    Attributes
    ----------
    stage:
        The pipeline stage that failed (``"assignment"``, ``"initial"``, ``"joint_qp"``...).
    constraint:
        The constraint family that could not be met (``"separation"``, ``"limits"``...), or
        ``"solver"`` when the solver stalled without proving anything.
    drones:
        Ids of the drones involved.
    attempts:
        Why each attempt of the planner's recovery ladder did not plan, in order (empty when
        the error came before any attempt); the message lists them too.
    reason:
        The message without that list (the message itself when there is none): the
        command line prints it first, then the attempts one per line.
    """

    def __init__(
        self,
        message: str,
        *,
        stage: str,
        constraint: str = "",
        drones: Sequence[str] = (),
        attempts: Sequence[str] = (),
        reason: str | None = None,
    ) -> None:
        self.stage = stage
        self.constraint = constraint
        self.drones = tuple(drones)
        self.attempts = tuple(attempts)
        self.reason = message if reason is None else reason
        super().__init__(message)


@dataclass(frozen=True)
class Violation:
    """One failed check of the verifier: its kind, who, when and by how much."""

    kind: str
    message: str
    drones: tuple[str, ...] = ()
    time: float | None = None
    amount: float = 0.0


@dataclass
class VerificationError(SwarmsyncError):
    """A plan failed the independent verifier; ``violations`` lists every failed check."""

    violations: list[Violation] = field(default_factory=list)

    def __str__(self) -> str:
        head = f"plan failed verification ({len(self.violations)} violation(s))"
        lines = [f"  - {v.kind}: {v.message}" for v in self.violations[:10]]
        if len(self.violations) > 10:
            lines.append(f"  ... and {len(self.violations) - 10} more")
        return "\n".join([head, *lines])
