import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from core.units import DIMENSIONS, UnitSystem


def test_study_scales_give_table_ii_lb_values():
    """Eq. 2 of the study: Table II's physical values map onto its 'LB value' column."""
    u = UnitSystem.from_study()
    assert u.mass_scale == pytest.approx(1e-15)
    assert u.to_model(1000.0, "density") == pytest.approx(1.0)
    assert u.to_model(1e-3, "dynamic_viscosity") == pytest.approx(1.0)
    assert u.to_model(7e-4, "surface_tension") == pytest.approx(0.7)   # k_s, N/m
    assert u.to_model(5e-18, "energy") == pytest.approx(0.005)         # k_b, N m
    assert u.to_model(900.0, "pressure") == pytest.approx(0.9)         # k_v, N/m^2
    assert u.to_model(1e-14, "energy") == pytest.approx(10.0)          # Morse epsilon, J
    assert u.to_model(2e6, "frequency") == pytest.approx(2.0)          # Morse alpha, 1/m ~ 1/[L]
    assert u.to_model(1e-8, "time") == pytest.approx(0.01)             # the time step


def test_relaxation_time_of_the_study():
    """nu = 1e-6 m^2/s, dt = 1e-8 s, dx = 1e-6 m: tau = 3 nu dt/dx^2 + 1/2 = 0.53."""
    from flowsolvers.lattice import relaxation_time, time_step_for
    assert relaxation_time(UnitSystem(), 1e-6) == pytest.approx(0.53)      # the study's tau for water (Sec. III A)
    assert time_step_for(0.03, 1e-6, 1e-6) == pytest.approx(1e-8)


def test_lattice_units_are_dx_dt_and_unit_density():
    u = UnitSystem(grid_spacing=0.5e-6, time_step=2.5e-9)
    assert u.to_lattice(0.5e-6, "length") == pytest.approx(1.0)
    assert u.to_lattice(2.5e-9, "time") == pytest.approx(1.0)
    assert u.to_lattice(1000.0, "density") == pytest.approx(1.0)
    assert u.to_lattice(1.0, "velocity") == pytest.approx(2.5e-9 / 0.5e-6)


@given(value=st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
       quantity=st.sampled_from(sorted(DIMENSIONS)),
       dx=st.floats(min_value=1e-8, max_value=1e-4), dt=st.floats(min_value=1e-10, max_value=1e-5))
def test_round_trips(value, quantity, dx, dt):
    u = UnitSystem(grid_spacing=dx, time_step=dt)
    assert u.from_lattice(u.to_lattice(value, quantity), quantity) == pytest.approx(value, rel=1e-12, abs=1e-300)
    assert u.from_model(u.to_model(value, quantity), quantity) == pytest.approx(value, rel=1e-12, abs=1e-300)


def test_force_density_conversion_is_consistent_with_force_over_volume():
    u = UnitSystem(grid_spacing=0.5e-6, time_step=3e-9)
    f_si = 1e-12  # N on one lattice cell
    fd = f_si / u.grid_spacing**3
    assert u.to_lattice(fd, "force_density") == pytest.approx(u.to_lattice(f_si, "force"))
    assert math.isclose(u.to_lattice(np.array([fd]), "force_density")[0], u.to_lattice(f_si, "force"))
