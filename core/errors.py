"""Errors shown to users: they name the scene path, the value and what is allowed."""
from __future__ import annotations


class SceneError(ValueError):
    """Bad scene input.

    ``path`` is the TOML path of the offending entry (``geometry.constriction_width``),
    ``value`` what was given and ``allowed`` what would be accepted.
    """

    def __init__(self, path: str, value, allowed: str, hint: str | None = None):
        self.path = path
        self.value = value
        self.allowed = allowed
        self.hint = hint
        msg = f"{path} = {value!r}: {allowed}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


BLEW_UP = "blew up"
"""Outcome of a run stopped by a blow-up: NaN/Inf, a lattice Mach number or a vertex speed out of range, a
growing period-2 mode."""
LOST_PHYSICS = "lost physics"
"""Outcome of a run stopped with finite numbers that no longer describe the physics (an edge over-stretched,
the volume drifted, a vertex in a wall, the nucleus out of the cell, a target not reached)."""


class SimulationError(RuntimeError):
    """A run that cannot go on (blow-up, broken invariant); the message says what and where, ``outcome``
    which of the two kinds it is (BLEW_UP or LOST_PHYSICS: the stability map counts them apart)."""

    def __init__(self, message: str, outcome: str = LOST_PHYSICS):
        if outcome not in (BLEW_UP, LOST_PHYSICS):
            raise ValueError(f"outcome must be {BLEW_UP!r} or {LOST_PHYSICS!r}, not {outcome!r}")
        super().__init__(message)
        self.outcome = outcome


class FieldError(ValueError):
    """Raised by a config validator; the scene loader adds the table path to make a SceneError."""

    def __init__(self, field: str, value, allowed: str):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"{field} = {value!r}: {allowed}")


class WorkerLostError(RuntimeError):
    """A worker process of a sweep stopped abruptly (killed by a signal, or by the system for lack of memory)
    while it ran a task; what had finished is kept."""
