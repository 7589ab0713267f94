"""The squeeze reporter's readings on a cell moving at a known speed (no fluid), and what a resume from a file
written before a reading existed gets: the series NaN up to the resume, the volume's transit not measured."""
import math
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from plugins.reporters.squeeze import SqueezeObservables


class Cell:
    """A cell whose vertex mean is at x and whose volume's centroid leads it by ``lead``."""

    def __init__(self, lead: float):
        self.x0, self.lead = 0.0, lead

    def centroid(self):
        return np.array([self.x0, 0.0, 0.0])

    def volume_centroid(self):
        return np.array([self.x0 + self.lead, 0.0, 0.0])


class Sim:
    def __init__(self):
        self.time, self.step, self.marks = 0.0, 0, []

    def notify(self, event, label):
        self.marks.append(label)


def reporter(lead=2.0):
    r = SqueezeObservables.__new__(SqueezeObservables)      # the readings alone: no scene to build
    r.x_s, r.x_e, r.x_m = 10.0, 20.0, 15.0
    r.units = SimpleNamespace(grid_spacing=1e-6)
    r.cell = Cell(lead)
    r.crossing = {"x_s": None, "x_m": None, "x_e": None}
    r.volume_crossing = {"x_s": None, "x_e": None}
    r.release = r.latest = r.volume_latest = None
    return r


def move(r, sim, t0, t1, speed=3.0, dt=0.3):
    """The cell at x = speed * t (lattice units per second), sampled every dt from t0 to t1."""
    for t in np.arange(t0, t1, dt):
        sim.time = float(t)
        r.cell.x0 = speed * t
        r.sample(sim)


def test_both_transits_are_the_cells_speed_and_the_marks_follow_the_vertex_mean():
    r, sim = reporter(), Sim()
    r.start_passage(sim)
    move(r, sim, 0.1, 9.0)
    assert r.average_velocity() == pytest.approx(3e-6, rel=1e-12)            # 3 spacings of 1 um per s
    assert r.average_velocity("volume") == pytest.approx(3e-6, rel=1e-12)
    assert sim.marks == ["x_0", "x_s", "x_m", "x_e"]
    # the volume, 2 spacings ahead, crosses x_s 2/3 s before the vertex mean
    assert r.crossing["x_s"] - r.volume_crossing["x_s"] == pytest.approx(2.0 / 3.0, rel=1e-12)


@pytest.mark.parametrize("resume_at, measured", [(2.0, True), (3.6, False)])
def test_a_checkpoint_without_the_volume_reading_leaves_it_unmeasured_past_an_end(resume_at, measured):
    """A checkpoint of the code before the volume's reading has no volume crossings. Resumed before the volume
    reaches x_s, the reading is measured from the resume on; resumed after (x = 10.8 + 2 lead > x_s), it is NaN
    and the summary says so (it was the time of the first sample after the resume, 1.8 x the speed)."""
    r, sim = reporter(), Sim()
    r.start_passage(sim)
    move(r, sim, 0.1, resume_at)
    old = {k: v for k, v in r.snapshot().items() if not k.startswith("volume")}
    again = reporter()
    again.cell.x0 = r.cell.x0
    again.restore(old)
    move(again, Sim(), resume_at, 9.0)
    v = again.average_velocity("volume")
    if measured:
        assert v == pytest.approx(3e-6, rel=1e-12)
    else:
        assert math.isnan(v)
        assert "not measured" in again.summary()[0]
    assert again.average_velocity() == pytest.approx(3e-6, rel=1e-12)         # the vertex mean's, as before


def test_a_series_the_file_lacks_is_nan_up_to_the_resume(registry, tmp_path, capsys):
    from core.runner import Runner
    from core.scene import load_scene
    from tests.system.test_threads import coupled_scene
    runner = Runner(load_scene(coupled_scene(), registry), registry, tmp_path / "new.h5", quiet=True)
    names = list(runner.series.values)
    assert "cell_volume_centroid_x" in names
    with h5py.File(tmp_path / "old.h5", "w") as h5:
        g = h5.create_group("series")
        g["time"] = np.arange(4.0)
        for n in names:
            if n != "cell_volume_centroid_x":
                g[n] = np.ones(4)
    with h5py.File(tmp_path / "old.h5") as h5:
        runner.series.load(h5["series"], 3)
    assert np.isnan(runner.series.values["cell_volume_centroid_x"]).all()
    assert len(runner.series.values["cell_volume_centroid_x"]) == 3
    assert runner.series.values["cell_volume"] == [1.0, 1.0, 1.0]
    assert "/series/cell_volume_centroid_x" in capsys.readouterr().err
