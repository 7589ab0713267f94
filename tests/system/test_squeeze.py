"""A short squeeze of the compound cell through the study's constriction (coarse cell mesh), end to end:
velocity targeting, the physics of Fig. 6(a)-(c), volumes, containment and the mesh snapshots."""
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from core.runner import Runner
from core.scene import load_scene
from membranes import forces as F
from plugins.protocols import SqueezePassage

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"


def test_secant_step_is_exact_for_a_linear_law():
    """V(f) = a f + b: the first step assumes proportionality, the secant step then lands on the target."""
    protocol = SqueezePassage.__new__(SqueezePassage)
    a, b = 3e-9, -0.05
    protocol.passages = [(1e8, a * 1e8 + b)]
    f1 = protocol.next_force(0.4)
    assert f1 == pytest.approx(1e8 * 0.4 / (a * 1e8 + b))
    protocol.passages.append((f1, a * f1 + b))
    assert a * protocol.next_force(0.4) + b == pytest.approx(0.4, rel=1e-12)


@pytest.fixture(scope="module")
def squeeze_run(registry, tmp_path_factory):
    scene = tomllib.loads(SCENE.read_text())
    scene["membrane_model"]["cell"]["vertices"] = 500           # coarse cell (250-vertex nucleus)
    scene["protocol"].update(target_velocity=0.44, velocity_tolerance=0.04)
    scene["output"].update(mesh_interval=0.0, fields=False, fluid_snapshots=True, series_interval=1e-7)
    scene["reporter"] = {"sample_interval": 1e-7}               # the series and the crossings on the same steps
    out = tmp_path_factory.mktemp("squeeze") / "squeeze.h5"
    runner = Runner(load_scene(scene, registry), registry, out, quiet=True)
    assert runner.execute() == 0
    return runner, h5py.File(out, "r")


def test_the_body_force_is_iterated_to_the_target_velocity(squeeze_run):
    runner, h5 = squeeze_run
    v = h5.attrs["passage_average_velocities"]
    f = h5.attrs["passage_body_forces"]
    assert len(v) >= 2                                          # the first guess was off by more than 4 %
    assert abs(v[-1] / 0.44 - 1) <= 0.04
    assert h5.attrs["average_cell_velocity"] == pytest.approx(v[-1])
    assert f[-1] > f[0]                                         # faster needs a stronger force
    # the recorded series belong to the last passage only: the centroid passes x_s once
    x = h5["series/cell_centroid_x"][:]
    assert np.sum(np.diff(np.sign(x - h5.attrs["x_s"])) > 0) == 1
    # the other reading of the average velocity: the centroid's travel over the whole passage (x_0 to x_f),
    # against the recorded series from the release (the end of the warm-up; a re-warm-up keeps that clock)
    t = h5["series/time"][:]
    i0 = int(np.searchsorted(t, h5.attrs["warmup_time"]))
    whole = (x[-1] - x[i0]) / (t[-1] - t[i0])
    assert h5.attrs["passage_average_cell_velocity"] == pytest.approx(whole, rel=0.03)
    assert h5.attrs["velocity_reading"] == "transit"
    # the sample at the release (x_0) is the last passage's, the rescaled flow (it was the first force's)
    assert t[i0] == pytest.approx(h5.attrs["warmup_time"])
    assert h5["series/body_force"][i0] == pytest.approx(f[-1], rel=1e-12)
    assert h5["series/body_force"][i0 - 1] == pytest.approx(f[0], rel=1e-12)    # the warm-up's, the first force


def test_passage_follows_the_study_fig6(squeeze_run):
    """A qualitative check of the passage's shape, in the sense of the study's Fig. 6(a)-(c): the cell slows at
    the entrance and speeds up inside, lengthens and flattens. The factors (0.99, 1.3, 1.8 D0, 0.75 H0) are
    thresholds chosen for this check, not values read from Fig. 6; the independent bounds are the slit's
    width (H cannot fall below the 5 um gap less the wall cut-offs), the 1 % volumes the study relies on,
    and the nucleus inside the cell. The quantitative comparison with Table III is docs/validation.md's."""
    runner, h5 = squeeze_run
    s = h5["series"]
    x, v = s["cell_centroid_x"][:], s["cell_velocity"][:]
    D, H = s["cell_axial_length"][:], s["cell_height"][:]
    xs, xe = h5.attrs["x_s"], h5.attrs["x_e"]
    moving = x > x[0] + 0.5e-6
    x, v, D, H = x[moving], v[moving], D[moving], H[moving]
    before = x < xs - 3e-6
    entrance = (x > xs - 3e-6) & (x < xs + 1e-6)
    inside = (x > xs + 2e-6) & (x < xe - 2e-6)
    # Fig. 6(a): the cell slows at the entrance and speeds up inside the constriction
    assert v[entrance].min() < 0.99 * v[before].max()
    assert v[inside].max() > 1.3 * v[entrance].min()
    # Fig. 6(b), (c): the cell lengthens (D up) and flattens (H down) inside
    D0, H0 = 12e-6, 12e-6
    assert D[inside].max() > 1.8 * D0
    assert H[inside].min() < 0.75 * H0
    assert H[inside].min() > 4.5e-6                             # not thinner than the 5 um gap allows
    # volumes within 1 % through the passage (the study relies on it); nucleus inside the cell
    for m in ("cell", "nucleus"):
        vol = s[f"{m}_volume"][:]
        assert np.abs(vol / vol[0] - 1).max() < 0.01
    cell, nucleus = runner.sim.components["membrane_model"].membranes
    w = np.empty(nucleus.n)
    F.winding_numbers(nucleus.x, cell.x, cell.triangles, w)
    assert np.all(w > 0.5)
    assert s["min_wall_distance"][:].min() > 0


def test_the_volumes_transit_velocity_is_its_centroids_crossings_of_the_constriction(squeeze_run):
    """The second reading of the transit velocity, by the centroid of the cell's volume: (x_e - x_s) over the
    time between its crossings of x_s and x_e, interpolated between samples, recomputed here from the recorded
    series of that centroid (the series and the reporter sample the same steps)."""
    runner, h5 = squeeze_run
    s = h5["series"]
    t, xv = s["time"][:], s["cell_volume_centroid_x"][:]
    xs, xe = h5.attrs["x_s"], h5.attrs["x_e"]
    i0 = int(np.searchsorted(t, h5.attrs["warmup_time"]))           # the last passage's samples
    t, xv = t[i0:], xv[i0:]

    def crossing(x):
        k = int(np.argmax(xv >= x))
        return t[k - 1] + (x - xv[k - 1]) / (xv[k] - xv[k - 1]) * (t[k] - t[k - 1])
    v = (xe - xs) / (crossing(xe) - crossing(xs))
    assert h5.attrs["volume_centroid_average_cell_velocity"] == pytest.approx(v, rel=1e-6)
    # the cell's volume reaches x_s before its vertex mean does: the membrane's rear is held back
    assert h5.attrs["time_at_x_s"] > crossing(xs)


def test_mesh_snapshots_at_the_study_positions(squeeze_run):
    runner, h5 = squeeze_run
    labels = [b.decode() if isinstance(b, bytes) else b for b in h5["meshes/label"][:]]
    for key in ("x_0", "x_s", "x_m", "x_e", "x_f"):
        assert key in labels
    t = h5["meshes/time"][:]
    assert np.all(np.diff(t) > 0)
    pos = h5["meshes/cell/positions"][:]
    strain = h5["meshes/cell/areal_strain"][:]
    assert pos.shape == (len(t), 500, 3) and strain.shape == (len(t), len(h5["meshes/cell/triangles"]))
    cx = pos.mean(axis=1)[:, 0]
    i_s, i_e = labels.index("x_s"), labels.index("x_e")
    assert cx[i_s] >= h5.attrs["x_s"] and cx[i_e] >= h5.attrs["x_e"]
    assert np.abs(strain[labels.index("x_0")]).max() < 1e-9       # unstrained at release
    assert strain[labels.index("x_m")].max() > 0.5                 # stretched inside
    xmf = Path(h5.filename).with_name("squeeze.meshes.xmf").read_text()
    assert xmf.count('CollectionType="Spatial"') == len(t) and "areal_strain" in xmf


def test_fluid_snapshots_conserve_mass_and_show_the_pressure_drop(squeeze_run):
    """output.fluid_snapshots keeps the velocity and the density with every mesh snapshot. The density's
    integral over the fluid is the fluid's mass at every snapshot (LB conserves it: the fluid_mass series at
    the release), and the pressure before the constriction exceeds the pressure after it (the body force
    drives the flow through the narrower section)."""
    runner, h5 = squeeze_run
    g = h5["meshes"]
    rho, u = g["fluid_density"][()], g["fluid_velocity"][()]
    assert g["fluid_density"].attrs["unit"] == "kg/m^3" and g["fluid_velocity"].attrs["unit"] == "m/s"
    shape = tuple(h5.attrs["grid_shape"])
    assert rho.shape == (len(g["time"]),) + shape and u.shape == rho.shape + (3,)
    fluid = ~runner.sim.fields()["solid"].value()
    dx = runner.sim.units.grid_spacing
    mass = h5["series/fluid_mass"][0]
    for r in rho:
        assert (r[fluid].astype(np.float64).sum() * dx ** 3) == pytest.approx(mass, rel=1e-5)
    x = (np.arange(shape[0]) + 0.5) * dx
    xs, xe = h5.attrs["x_s"], h5.attrs["x_e"]
    before, after = np.abs(x - (xs - 2e-6)).argmin(), np.abs(x - (xe + 2e-6)).argmin()
    for r in rho:
        assert r[before][fluid[before]].mean() > r[after][fluid[after]].mean()
