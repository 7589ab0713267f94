"""`squeezelab plot` on a synthetic squeeze output: both PNGs, the mid-plane section, clear errors."""
import math

import h5py
import numpy as np
import pytest

from core.cli import main
from plugins.study.plot import enclosed_area, plane_section, read_run, released
from membranes.mesh import sphere

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
R_CELL, R_NUCLEUS = 6e-6, 3e-6
W, W_SQ, Z = 15e-6, 4.8e-6, 15e-6
X_0, X_S, X_M, X_E, X_F = 15.3e-6, 23e-6, 32.5e-6, 42e-6, 49e-6

SCENE = f"""
[components]
geometry = "channel"

[geometry]
length = 6.48e-05
width = {W}
depth = {Z}
constriction_length = 1.944e-05
constriction_width = {W_SQ}
"""


def write_run(path, scene=SCENE, series=True, labels=("", "x_0", "x_s", "x_m", "x_e", "x_f")):
    """A squeeze output in the documented layout: a sphere cell (with nucleus) moving along x."""
    cell, nucleus = sphere(400, R_CELL), sphere(200, R_NUCLEUS)
    centres = {"": X_0, "x_0": X_0, "x_s": X_S, "x_m": X_M, "x_e": X_E, "x_f": X_F}
    t_mesh = np.arange(len(labels)) * 1e-5
    c = np.array([[centres[lb], 0.5 * W, 0.5 * Z] for lb in labels])
    with h5py.File(path, "w") as h5:
        h5.attrs.update({"x_s": X_S, "x_m": X_M, "x_e": X_E, "average_cell_velocity": 0.39,
                         "target_velocity": 0.4, "status": "finished", "geometry": "channel"})
        if scene is not None:
            h5.create_dataset("scene", data=scene, dtype=h5py.string_dtype())
        if series:
            t = np.linspace(0.0, t_mesh[-1], 101)
            moving = t >= t_mesh[1]
            x = np.where(moving, np.interp(t, t_mesh[1:], c[1:, 0]), X_0)
            s = h5.create_group("series")
            s["time"] = t
            s["cell_centroid_x"] = x
            s["cell_velocity"] = np.where(moving, 0.4, 0.0)
            s["cell_axial_length"] = 2 * R_CELL + 0.5 * (x - X_0)
            s["cell_height"] = 2 * R_CELL - 0.1 * (x - X_0)
        g = h5.create_group("meshes")
        g["time"] = t_mesh
        g.create_dataset("label", data=np.asarray(labels, dtype=object), dtype=h5py.string_dtype())
        for name, mesh in (("cell", cell), ("nucleus", nucleus)):
            m = g.create_group(name)
            m["triangles"] = mesh.triangles
            m["positions"] = mesh.vertices[None] + c[:, None, :]
            m["areal_strain"] = np.linspace(0, 1, len(labels))[:, None] * np.ones(len(mesh.triangles))
    return path


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000


def test_plot_writes_both_figures(tmp_path, capsys):
    h5 = write_run(tmp_path / "run.h5")
    prefix = tmp_path / "figs" / "study"
    prefix.parent.mkdir()
    assert main(["plot", str(h5), "-o", str(prefix)]) == 0
    out = capsys.readouterr().out.split()
    profiles, outlines = tmp_path / "figs" / "study_profiles.png", tmp_path / "figs" / "study_outlines.png"
    assert out == [str(profiles), str(outlines)]
    assert_png(profiles)
    assert_png(outlines)
    assert not list(tmp_path.glob("figs/*.tmp"))          # written atomically, nothing left over


def test_default_prefix_and_no_channel(tmp_path, capsys):
    h5 = write_run(tmp_path / "run.h5", scene=None)          # no /scene: the walls are skipped
    assert main(["plot", str(h5)]) == 0
    assert_png(tmp_path / "run_profiles.png")
    assert_png(tmp_path / "run_outlines.png")


def test_no_labelled_snapshots_writes_profiles_only(tmp_path, capsys):
    h5 = write_run(tmp_path / "run.h5", labels=("", "x_0", ""))
    assert main(["plot", str(h5)]) == 0
    captured = capsys.readouterr()
    assert captured.out.split() == [str(tmp_path / "run_profiles.png")]
    assert "no outlines" in captured.err and "x_s" in captured.err


def test_profiles_start_at_the_release(tmp_path):
    run = read_run(write_run(tmp_path / "run.h5"))
    assert run["release_time"] == pytest.approx(1e-5)
    s = released(run)
    assert s["time"].min() >= 1e-5 * (1 - 1e-9)
    assert len(s["time"]) < len(run["series"]["time"])       # the warm-up samples are dropped
    assert s["cell_centroid_x"][0] == pytest.approx(X_0)
    assert [lb for lb, *_ in run["snapshots"]] == ["x_s", "x_m", "x_e", "x_f"]
    assert run["walls"] == (W, W_SQ, 0.0, 0.0)          # a file without channel_low_y: the wall at y = 0


@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_section_of_a_sphere_is_its_circle(offset):
    """The plane z = z_c + offset r cuts a sphere in a circle of radius r sqrt(1 - offset^2)."""
    r, centre = 5e-6, np.array([20e-6, 7e-6, 6e-6])
    mesh = sphere(600, r, centre)
    seg, tri = plane_section(mesh.vertices, mesh.triangles, centre[2] + offset * r)
    rho = r * math.sqrt(1 - offset**2)
    assert len(seg) > 20 and len(np.unique(tri)) == len(tri)
    dist = np.linalg.norm(seg.reshape(-1, 2) - centre[:2], axis=1)
    assert dist.max() <= rho * (1 + 1e-9)                    # on chords of the sphere: never outside
    assert dist.min() >= 0.97 * rho                           # within the mesh's chord error
    # a closed outline: every endpoint shared by exactly two segments
    _, counts = np.unique(np.round(seg.reshape(-1, 2) / r, 9), axis=0, return_counts=True)
    assert np.all(counts == 2)
    # oriented counter-clockwise (outward mesh), enclosing the circle's area
    assert enclosed_area(seg) == pytest.approx(math.pi * rho**2, rel=0.03)


def test_plane_missing_the_mesh_gives_no_segments():
    mesh = sphere(100, 1.0)
    seg, tri = plane_section(mesh.vertices, mesh.triangles, 2.0)
    assert seg.shape == (0, 2, 2) and tri.shape == (0,)


def test_missing_file_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "nothing.h5"
    assert main(["plot", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and str(path) in err and "no such file" in err
    assert "Traceback" not in err


def test_not_hdf5_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "text.h5"
    path.write_text("not hdf5")
    assert main(["plot", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and str(path) in err and "HDF5" in err


def test_file_without_series_is_a_clear_error(tmp_path, capsys):
    h5 = write_run(tmp_path / "run.h5", series=False)
    assert main(["plot", str(h5)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and str(h5) in err and "/series" in err
    assert not (tmp_path / "run_profiles.png").exists()


def test_file_without_the_cell_series_names_them(tmp_path, capsys):
    h5 = write_run(tmp_path / "run.h5")
    with h5py.File(h5, "a") as f:
        del f["series/cell_height"], f["series/cell_velocity"]
    assert main(["plot", str(h5)]) == 2
    err = capsys.readouterr().err
    assert str(h5) in err and "cell_velocity" in err and "cell_height" in err


def test_plot_of_a_failed_run_says_what_the_file_holds(tmp_path, capsys, monkeypatch):
    """A failed run: a note with its status, step and failure, and no '0 mm/s' average velocity."""
    from matplotlib.figure import Figure
    h5 = write_run(tmp_path / "run.h5")
    with h5py.File(h5, "r+") as f:
        f.attrs.update({"status": "failed", "failed_at_step": 1234, "failure": "the membranes blew up",
                        "average_cell_velocity": 0.0, "time_at_x_e": -1.0})
    titles = []
    orig = Figure.suptitle
    monkeypatch.setattr(Figure, "suptitle", lambda self, t, *a, **k: (titles.append(t), orig(self, t, *a, **k))[1])
    assert main(["plot", str(h5)]) == 0
    err = capsys.readouterr().err
    assert "failed" in err and "1234" in err and "blew up" in err
    assert "velocity: not reached" in titles[0] and "velocity 0 mm/s" not in titles[0]


def test_the_title_gives_the_velocity_the_target_was_for():
    """With protocol.velocity_reading = "passage" the target is met in the passage reading: the title gives that
    one (it gave the transit reading, 457 mm/s against a target of 400, which read like a 14 % miss)."""
    from plugins.study.plot import velocity_title
    a = {"average_cell_velocity": 0.457, "passage_average_cell_velocity": 0.4003, "target_velocity": 0.4,
         "time_at_x_e": 1e-4, "status": "finished"}
    assert velocity_title(a) == "average cell velocity 457 mm/s (target 400 mm/s)"
    assert velocity_title(a | {"velocity_reading": "passage"}) == \
        "average cell velocity 400 mm/s (passage reading) (target 400 mm/s)"
    assert "not reached" in velocity_title(a | {"time_at_x_e": -1.0})


def test_the_summary_line_names_both_velocity_readings(registry):
    from core.scene import load_scene
    from core.simulation import Simulation
    from plugins import SCENE_DIR
    scene = load_scene(str(SCENE_DIR / "study_squeeze.toml"), registry,
                       ["membrane_model.cell.vertices=300", "membrane_model.nucleus.vertices=150"])
    rep = Simulation(scene, registry).components["reporter"]
    dx = scene.units.grid_spacing
    rep.crossing = {"x_s": 1e-5, "x_m": 3e-5, "x_e": 1e-5 + (rep.x_e - rep.x_s) * dx / 0.457}
    rep.release, rep.latest = (0.0, 10.0), (1e-4, 10.0 + 0.4003 * 1e-4 / dx)
    (line,) = rep.summary()
    assert line == "average cell velocity 0.457 m/s over the constriction (transit), 0.4003 m/s over the passage"


def test_series_with_nothing_to_plot_are_an_error(tmp_path, capsys):
    """Series that are empty or all NaN gave a blank figure and exit 0; a scalar /series raised a TypeError."""
    import h5py
    h5 = write_run(tmp_path / "nan.h5")
    with h5py.File(h5, "r+") as f:
        f["series/cell_height"][...] = np.nan
    assert main(["plot", str(h5)]) == 2
    assert "cell_height holds no finite sample" in capsys.readouterr().err
    assert not (tmp_path / "nan_profiles.png").exists()
    h5 = write_run(tmp_path / "scalar.h5", series=False)
    with h5py.File(h5, "r+") as f:
        f["series"] = 1.0
    assert main(["plot", str(h5)]) == 2
    assert "no /series group" in capsys.readouterr().err
