"""`squeezelab stability-map --quick`: the methods are run where they fail, and the pre-run guard is held
to what the runs did: no point that blew up or lost its physics passes the guard."""
import csv
import subprocess
import sys

import pytest

from plugins.study import stability_map as S


@pytest.fixture(scope="module")
def quick_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    r = subprocess.run([sys.executable, "-m", "core.cli", "stability-map", "--quick", "-o", str(out)],
                       capture_output=True, text=True, timeout=900)
    with open(out / "stability_map.csv") as f:
        rows = list(csv.DictReader(f))
    return r, rows, out


def test_no_unstable_point_passes_the_guard(quick_map):
    r, rows, out = quick_map
    assert r.returncode == 0, r.stdout + r.stderr
    ran = [row for row in rows if row["outcome"] in S.OUTCOMES]
    unstable = [row for row in ran if row["outcome"] != "stable"]
    assert unstable and all(row["guard"] == "refuses" for row in unstable)
    assert "0 of them passed by the guard" in r.stdout
    assert (out / "stability_map.png").stat().st_size > 10_000


def test_every_quick_family_brackets_a_failure(quick_map):
    """Each family has a run that went through and one that failed, so the map locates the edge."""
    _, rows, _ = quick_map
    for fam in S.QUICK_FAMILIES:
        outcomes = {row["outcome"] for row in rows if row["family"] == fam}
        assert "stable" in outcomes and outcomes & {"blew up", "lost physics"}, (fam, outcomes)


def test_the_refusals_name_the_parameter_the_family_sweeps(quick_map):
    _, rows, _ = quick_map
    expect = {"lb": ("units.time_step", "fluid.driving"), "integrator": ("membrane_model.cell.volume",),
              "friction": ("fluid_coupling.scale",), "friction-mass": ("fluid_coupling.scale",)}
    for row in rows:
        if row["family"] in expect and row["outcome"] != "stable" and row["guard"] == "refuses":
            assert set(row["guard_fails"].split(";")) & set(expect[row["family"]]), row


def test_each_failure_says_its_outcome(registry, tmp_path):
    """The map counts a run by the outcome its failure carries (core.errors), not by its message's words: a
    flow driven far too hard blows up (lattice Mach), and the output file records it."""
    import h5py

    from core.runner import Runner
    from core.scene import load_scene
    scene = {"units": {"time_step": 1e-8, "grid_spacing": 1e-6},
             "components": {"flow_solver": "lbm-d3q19", "geometry": "slab"},
             "geometry": {"length": 4e-6, "height": 16e-6, "depth": 2e-6},
             "fluid": {"driving": {"mode": "body_force", "body_force": [3e11, 0.0, 0.0]},
                       "stability_check_interval": 10},
             "run": {"steps": 3000, "warmup": {"enabled": False}}}
    assert Runner(load_scene(scene, registry), registry, tmp_path / "f.h5", quiet=True).execute() == 3
    with h5py.File(tmp_path / "f.h5") as h5:
        assert h5.attrs["failure_outcome"] == "blew up" and "Mach" in h5.attrs["failure"]


