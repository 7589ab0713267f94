"""core.output.MeshRecorder with output.fluid_snapshots: the fluid fields go with every mesh snapshot, and a
resumed output keeps one entry per snapshot in each fluid dataset, also when the file it resumes was written
with fewer fluid fields (before the density was stored)."""
import types

import h5py
import numpy as np

from core.output import MeshRecorder


class _Field:
    def __init__(self, value):
        self._value = value

    def value(self):
        return self._value


def _sim(rng):
    sim = types.SimpleNamespace(time=0.0)
    mesh = types.SimpleNamespace(meshes=lambda: {"cell": {"triangles": np.array([[0, 1, 2]]),
                                                         "positions": rng.random((3, 3))}})
    sim.all_components = lambda: [mesh]
    sim.fields = lambda: {"velocity": _Field(rng.random((2, 3, 4, 3))), "density": _Field(1000 + rng.random((2, 3, 4)))}
    return sim


def _record(rec, sim, times):
    for t in times:
        sim.time = t
        rec.sample()


def test_velocity_and_density_go_with_every_snapshot_and_load_back(tmp_path):
    sim = _sim(np.random.default_rng(0))
    rec = MeshRecorder(sim, 1, fluid=True)
    _record(rec, sim, (1.0, 2.0))
    with h5py.File(tmp_path / "a.h5", "w") as h5:
        rec.write(h5)
    with h5py.File(tmp_path / "a.h5") as h5:
        g = h5["meshes"]
        assert g["fluid_velocity"].shape == (2, 2, 3, 4, 3) and g["fluid_density"].shape == (2, 2, 3, 4)
        assert g["fluid_density"].attrs["unit"] == "kg/m^3"
        resumed = MeshRecorder(sim, 1, fluid=True)
        resumed.load(g, 2, rec.layout())
    assert [sorted(f) for f in resumed.fluid_frames] == [["density", "velocity"]] * 2
    assert np.array_equal(resumed.fluid_frames[1]["density"], rec.fluid_frames[1]["density"])


def test_a_resumed_file_without_the_density_keeps_its_fields(tmp_path, capsys):
    sim = _sim(np.random.default_rng(1))
    old = MeshRecorder(sim, 1, fluid=True)
    old.fluid = ["velocity"]                          # a file written before the density was stored
    _record(old, sim, (1.0, 2.0))
    with h5py.File(tmp_path / "old.h5", "w") as h5:
        old.write(h5)
    resumed = MeshRecorder(sim, 1, fluid=True)
    with h5py.File(tmp_path / "old.h5") as h5:
        resumed.load(h5["meshes"], 2, old.layout())
    assert "hold no fluid density" in capsys.readouterr().err
    _record(resumed, sim, (3.0,))
    with h5py.File(tmp_path / "new.h5", "w") as h5:
        resumed.write(h5)
    with h5py.File(tmp_path / "new.h5") as h5:
        g = h5["meshes"]
        assert len(g["time"]) == 3 and g["fluid_velocity"].shape[0] == 3 and "fluid_density" not in g


def test_a_second_snapshot_at_the_same_time_holds_the_state_now():
    """A mark at the time of the last snapshot (a regular sample, or a passage's x_0 again after a rewind, a
    rescaled flow and a re-warm-up) keeps one snapshot, labelled, holding the state now: before, the first
    one's positions and fluid were kept, so x_0 of a rerun passage showed the flow of the force it left."""
    from core.output import SeriesRecorder
    from core.simulation import Observable
    now = {"x": np.zeros((3, 3)), "u": np.zeros((2, 3, 4, 3))}
    sim = types.SimpleNamespace(time=0.0)
    mesh = types.SimpleNamespace(meshes=lambda: {"cell": {"triangles": np.array([[0, 1, 2]]), "positions": now["x"]}})
    sim.all_components = lambda: [mesh]
    sim.fields = lambda: {"velocity": _Field(now["u"])}
    rec = MeshRecorder(sim, 1, fluid=True)
    _record(rec, sim, (1.0, 2.0))
    now["x"], now["u"] = now["x"] + 1.0, now["u"] + 3.0     # the state changes, the time does not
    rec.sample(label="x_0")
    assert rec.time == [1.0, 2.0] and rec.label == ["", "x_0"]
    assert np.all(rec.frames[-1]["cell"]["positions"] == 1.0) and np.all(rec.frames[0]["cell"]["positions"] == 0.0)
    assert np.all(rec.fluid_frames[-1]["velocity"] == 3.0)
    state = {"v": 1.0}
    sim.units = types.SimpleNamespace(from_lattice=lambda v, q: v)
    sim.observables = lambda: {"v": Observable(lambda: state["v"], "dimensionless", "")}
    series = SeriesRecorder(sim, 1)
    series.sample()
    state["v"] = 2.0                                 # the flow rescaled at the same time
    series.sample()
    assert series.time == [2.0] and series.values["v"] == [2.0]
