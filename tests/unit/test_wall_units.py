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


@pytest.mark.parametrize("shifted", [False, True])
def test_the_wall_force_against_its_law_and_the_shifted_force_continuous_at_the_cut_off(make_sim, shifted):
    """One vertex at distances d from a slab's wall: F = n a d^-(n+1) (Eq. 26), less n a r_cut^-(n+1) when
    ``shifted``, along the wall normal, zero beyond r_cut. Just inside r_cut the shifted force is about
    zero; Eq. 26's is n a r_cut^-(n+1) there."""
    import numpy as np
    from plugins.contacts.wall import add_wall_repulsion
    a, n, rc = 5e-24, 1.2, 1e-7
    sim = make_sim({"components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean",
                                   "contact": "soft-sphere-wall"},
                    "geometry": {"length": 8e-6, "height": 8e-6, "depth": 8e-6},
                    "membrane_model": {"cell": {"vertices": 50, "radius": 2e-6, "center": [4e-6, 4e-6, 4e-6]}},
                    "contact": {"strength": a, "exponent": n, "cutoff": rc, "min_distance": 1e-9,
                                "shifted": shifted}})
    wall = sim.components["contact"]
    walls, dx = wall.geometry.walls, sim.units.grid_spacing
    lower = min(p[1] for p in walls.planes if p[0] == 1)         # the slab's lower wall, y = lower
    f_cut = n * a * rc ** (-n - 1)
    for d in (0.3e-7, 0.6e-7, 0.9e-7, rc * (1 - 1e-6), rc * (1 + 1e-6), 2e-7):
        p = np.array([4e-6, lower + d, 4e-6])
        x = ((p - wall.origin) / dx)[None, :]
        f = np.zeros((1, 3))
        dist = add_wall_repulsion(x, wall.origin, dx, walls.planes, walls.segments, walls.boxes, walls.period, a, n,
                                  rc, 1e-9, wall.h, 1.0, wall.force_at_cutoff, f, 1)
        assert dist == pytest.approx(d, rel=1e-6)
        expected = (n * a * dist ** (-n - 1) - (f_cut if shifted else 0.0)) if dist < rc else 0.0
        assert f[0, 1] == pytest.approx(expected, rel=1e-6, abs=1e-12 * f_cut), d    # pushes away from the wall
        assert f[0, 0] == 0.0 and f[0, 2] == 0.0
        if d == rc * (1 - 1e-6):
            assert f[0, 1] < 1e-5 * f_cut if shifted else f[0, 1] == pytest.approx(f_cut, rel=1e-5)


def test_the_guard_reads_the_shifted_force(make_sim):
    """The guard's floor-force ratio is F(floor) / F_pressing for Eq. 26's force and (F(floor) - F(r_cut)) /
    F_pressing for the shifted one; a shifted force with its floor at or beyond the cut-off is refused."""
    from core.errors import SceneError
    a, n, rc, floor = 5e-24, 1.2, 1e-7, 5e-8
    base = {"components": {"flow_solver": "lbm-d3q19", "geometry": "slab", "membrane_model": "oif-neohookean",
                           "contact": "soft-sphere-wall"},
            "fluid": {"driving": {"mode": "body_force", "body_force": [1e7, 0.0, 0.0]}},
            "geometry": {"length": 8e-6, "height": 8e-6, "depth": 8e-6},
            "membrane_model": {"cell": {"vertices": 50, "radius": 2e-6, "center": [4e-6, 4e-6, 4e-6]}}}
    ratios = {}
    for shifted in (False, True):
        sim = make_sim({**base, "contact": {"strength": a, "exponent": n, "cutoff": rc, "min_distance": floor,
                                            "shifted": shifted}})
        (hold,) = [lim for lim in sim.components["contact"].stability_limits() if "pressing" in lim.quantity]
        ratios[shifted] = hold.value
    force = lambda r: n * a * r ** (-n - 1)
    assert ratios[True] / ratios[False] == pytest.approx((force(floor) - force(rc)) / force(floor), rel=1e-9)
    with pytest.raises(SceneError, match="contact.shifted = True: the shifted force needs min_distance < cutoff"):
        make_sim({**base, "contact": {"cutoff": 4e-8, "min_distance": floor, "shifted": True}})
