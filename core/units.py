"""SI <-> model units <-> lattice units.

Two unit systems meet here:

* the study's *model units* (Eq. 2 of the study): [L] = 1e-6 m, [t] = 1e-6 s, [F] = 1e-9 N, hence
  [M] = [F][t]^2/[L] = 1e-15 kg. Table II's "LB value" column is in these units.
* the *lattice units* the kernels work in: grid spacing dx = 1, time step dt = 1, and the mass unit
  [M](dx/[L])^3 so that a lattice density equals the model density (1 for water at the defaults).

Every quantity crosses the user boundary in SI; conversion happens once, when a simulation is built.
"""
from __future__ import annotations

import math

import attrs

from core.errors import FieldError

# Dimensions as exponents of (length, time, mass).
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "dimensionless": (0, 0, 0),
    "length": (1, 0, 0),
    "area": (2, 0, 0),
    "volume": (3, 0, 0),
    "volume_rate": (3, -1, 0),
    "time": (0, 1, 0),
    "frequency": (0, -1, 0),
    "mass": (0, 0, 1),
    "velocity": (1, -1, 0),
    "acceleration": (1, -2, 0),
    "density": (-3, 0, 1),
    "dynamic_viscosity": (-1, -1, 1),
    "kinematic_viscosity": (2, -1, 0),
    "force": (1, -2, 1),
    "force_density": (-2, -2, 1),
    "pressure": (-1, -2, 1),
    "energy": (2, -2, 1),
    "line_tension": (1, -2, 1),
    "surface_tension": (0, -2, 1),
    "bending_modulus": (2, -2, 1),
    "friction": (0, -1, 1),
    "diffusivity": (2, -1, 0),
    "inverse_length": (-1, 0, 0),
}

SI_UNIT: dict[str, str] = {
    "dimensionless": "1", "length": "m", "area": "m^2", "volume": "m^3", "volume_rate": "m^3/s", "time": "s",
    "frequency": "1/s", "mass": "kg", "velocity": "m/s", "acceleration": "m/s^2",
    "density": "kg/m^3", "dynamic_viscosity": "Pa s", "kinematic_viscosity": "m^2/s",
    "force": "N", "force_density": "N/m^3", "pressure": "Pa", "energy": "J",
    "line_tension": "J/m", "surface_tension": "N/m", "bending_modulus": "N m",
    "friction": "kg/s", "diffusivity": "m^2/s", "inverse_length": "1/m",
    # shown by `squeezelab plugins` and the docs, never converted (no entry in DIMENSIONS):
    "wall_clock": "s (wall clock)", "power_law_strength": "N m^(n+1)",
}


def _positive(instance, attribute, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise FieldError(attribute.name, value, "must be a finite number > 0")


@attrs.frozen(kw_only=True)
class UnitSystem:
    """Scales between SI, the study's model units and lattice units.

    Defaults are the study's Eq. 2 scales with time step 0.01 [t] = 1e-8 s and grid spacing 1 [L].
    """

    length_scale: float = attrs.field(default=1e-6, validator=_positive)
    """[L] in m."""
    time_scale: float = attrs.field(default=1e-6, validator=_positive)
    """[t] in s."""
    force_scale: float = attrs.field(default=1e-9, validator=_positive)
    """[F] in N."""
    time_step: float = attrs.field(default=1e-8, validator=_positive)
    """dt in s."""
    grid_spacing: float = attrs.field(default=1e-6, validator=_positive)
    """dx in m."""

    @classmethod
    def from_study(cls) -> "UnitSystem":
        """The study's Eq. 2 scales, dt = 0.01 [t], dx = 1 [L]."""
        return cls()

    @property
    def mass_scale(self) -> float:
        """[M] = [F][t]^2/[L] in kg (1e-15 kg by default)."""
        return self.force_scale * self.time_scale**2 / self.length_scale

    @property
    def lattice_mass(self) -> float:
        """Lattice mass unit in kg: [M](dx/[L])^3, so lattice density = model density."""
        return self.mass_scale * (self.grid_spacing / self.length_scale) ** 3

    def _factor(self, dims: tuple[int, int, int], lattice: bool) -> float:
        a, b, c = dims
        if lattice:
            return self.grid_spacing**a * self.time_step**b * self.lattice_mass**c
        return self.length_scale**a * self.time_scale**b * self.mass_scale**c

    def to_lattice(self, value, quantity: str):
        """SI value of ``quantity`` (a key of DIMENSIONS) in lattice units."""
        return value / self._factor(DIMENSIONS[quantity], True)

    def from_lattice(self, value, quantity: str):
        """Lattice value of ``quantity`` in SI."""
        return value * self._factor(DIMENSIONS[quantity], True)

    def to_model(self, value, quantity: str):
        """SI value in the study's model units (Table II's "LB value" column)."""
        return value / self._factor(DIMENSIONS[quantity], False)

    def from_model(self, value, quantity: str):
        """Model-unit value (Table II's "LB value") in SI."""
        return value * self._factor(DIMENSIONS[quantity], False)


    def steps(self, seconds: float) -> int:
        """Time steps in ``seconds`` of simulated time, at least 1 (an interval or a duration)."""
        return max(1, int(round(seconds / self.time_step)))

    # strengths of power laws U = a r^-n: a carries [energy][length]^n, with a fractional n
    def strength_to_lattice(self, a: float, exponent: float) -> float:
        """a of U = a r^-n (SI, N m^(n+1)) in lattice units: a / (F_lattice dx^(n+1))."""
        return a / (self.from_lattice(1.0, "force") * self.grid_spacing ** (exponent + 1.0))

    def strength_from_model_units(self, a_model: float, exponent: float) -> float:
        """a given in the model units [F][L]^(n+1) (Eq. 2's [F] = 1e-9 N, [L] = 1e-6 m by default) in SI,
        N m^(n+1): U = a r^-n is an energy [F][L], so a carries [L]^n more. The exponent is fractional (2.2
        for n = 1.2); dropping its 0.2 would make the study's a = 0.0005 16 x too large ((1e-6)^-0.2 = 15.8)."""
        return a_model * self.force_scale * self.length_scale ** (exponent + 1.0)
