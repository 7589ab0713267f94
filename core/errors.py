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


class SimulationError(RuntimeError):
    """A run that cannot go on (blow-up, broken invariant); the message says what and where."""


class FieldError(ValueError):
    """Raised by a config validator; the scene loader adds the table path to make a SceneError."""

    def __init__(self, field: str, value, allowed: str):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"{field} = {value!r}: {allowed}")
