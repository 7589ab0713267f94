"""`squeezelab stability-map --quick`: the methods are run where they fail, and the pre-run guard is held
to what the runs did: no point that blew up or lost its physics passes the guard."""
import csv
import subprocess
import sys

import pytest

from plugins import stability_map as S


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


def test_classify_reads_the_runtime_messages():
    assert S.classify("the flow blew up (NaN/Inf in the velocity) by step 10") == "blew up"
    assert S.classify("lattice Mach number 0.4 > fluid.max_mach = 0.35 at step 9") == "blew up"
    assert S.classify("at step 5: the cell volume drifted by -2.0%") == "lost physics"
    assert S.classify("at step 9: 3 nucleus vertices are outside the cell membrane") == "lost physics"
