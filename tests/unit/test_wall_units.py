"""Eq. 26's wall constant in the study's units [F][L]^2.2 and its SI value."""
import pytest

from core.errors import FieldError
from core.units import UnitSystem
from plugins.contacts.wall import STUDY_A, SoftSphereWallConfig


def test_study_wall_constant_converts_with_its_fractional_exponent():
    """a = 0.0005 [F][L]^2.2 with [F] = 1e-9 N, [L] = 1e-6 m (Eq. 2): 5e-13 N x 10^-13.2 m^2.2."""
    by_hand = 0.0005 * 1e-9 * 10.0 ** -13.2          # 3.1548e-26 N m^2.2
    assert by_hand == pytest.approx(3.1548e-26, rel=1e-4)
    assert STUDY_A == pytest.approx(by_hand, rel=1e-12)
    assert UnitSystem().strength_from_model_units(0.0005, 1.2) == pytest.approx(by_hand, rel=1e-12)
    # the slip the scenes once made: "10 x" as 0.005 [F][L]^2, where [L]^2 instead of [L]^2.2 is 10^1.2 more
    assert 0.005 * 1e-9 * (1e-6) ** 2 / by_hand == pytest.approx(10 * 10 ** 1.2, rel=1e-12)
    # other model units: [F] = 1e-12 N, [L] = 1e-7 m
    assert UnitSystem(force_scale=1e-12, length_scale=1e-7).strength_from_model_units(2.0, 1.2) == pytest.approx(
        2.0 * 1e-12 * 10.0 ** -15.4, rel=1e-12)


def test_wall_strength_is_given_once():
    with pytest.raises(FieldError, match="strength_model"):
        SoftSphereWallConfig(strength=5e-24, strength_model=0.079)
    with pytest.raises(FieldError, match="strength_model"):
        SoftSphereWallConfig(strength_model=-1.0)


def test_scene_wall_in_model_units_builds_the_same_force(make_sim):
    """The same wall stated in SI and in model units gives the same a."""
    base = {"components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean",
                           "contact": "soft-sphere-wall"},
            "geometry": {"length": 8e-6, "height": 8e-6, "depth": 8e-6},
            "membrane_model": {"cell": {"vertices": 50, "radius": 2e-6, "center": [4e-6, 4e-6, 4e-6]}}}
    si = make_sim({**base, "contact": {"strength": 5e-24}}).components["contact"]
    model = make_sim({**base, "contact": {"strength_model": 5e-24 / STUDY_A * 0.0005}}).components["contact"]
    default = make_sim(base).components["contact"]
    assert model.cfg.strength == pytest.approx(si.cfg.strength, rel=1e-12)
    assert si.strength_multiple == pytest.approx(158.489, rel=1e-4)
    assert default.cfg.strength == pytest.approx(3.1548e-26, rel=1e-4)
