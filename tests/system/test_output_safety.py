"""`squeezelab run -o`: an existing output (or the scene file) is never replaced without being asked."""
import subprocess
import sys
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--set", "run.warmup.enabled=false", "--set", "run.steps=5", "--set", "output.fields=true"]


def squeezelab(*args, cwd):
    return subprocess.run([sys.executable, "-m", "core.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def start_run(out: Path, steps: int) -> subprocess.Popen:
    """`squeezelab run` of the channel in the background, returned once its output file exists."""
    import time
    p = subprocess.Popen([sys.executable, "-m", "core.cli", "run", str(ROOT / "scenes" / "channel.toml"), "-o", str(out),
                          "--set", "run.warmup.enabled=false", "--set", f"run.steps={steps}",
                          "--set", "output.fields=false"], cwd=out.parent, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not out.exists() and time.time() - t0 < 200:
        time.sleep(0.1)
    return p


def test_an_existing_output_is_refused_and_kept(tmp_path):
    scene = str(ROOT / "scenes" / "channel.toml")
    out = tmp_path / "out.h5"
    out.write_bytes(b"an earlier result")
    r = squeezelab("run", scene, "-o", str(out), *SHORT, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "exists" in r.stderr and "--overwrite" in r.stderr and "Traceback" not in r.stderr
    assert out.read_bytes() == b"an earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


def test_the_scene_file_is_never_the_output(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((ROOT / "scenes" / "channel.toml").read_text())
    before = scene.read_text()
    for extra in ([], ["--overwrite"]):
        r = squeezelab("run", str(scene), "-o", str(scene), *SHORT, *extra, cwd=tmp_path)
        assert r.returncode == 2 and "scene file itself" in r.stderr, r.stderr
        assert scene.read_text() == before


def test_overwrite_replaces_the_file_and_removes_stale_sidecars(tmp_path):
    scene = str(ROOT / "scenes" / "channel.toml")
    out = tmp_path / "out.h5"
    out.write_bytes(b"old")
    stale = tmp_path / "out.meshes.xmf"
    stale.write_text("<Xdmf/>")                      # a mesh sidecar of the old run; this run writes no meshes
    r = squeezelab("run", scene, "-o", str(out), "--overwrite", *SHORT, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as h5:
        assert h5.attrs["status"] == "finished"
    assert not stale.exists() and (tmp_path / "out.xmf").exists()


def test_sigterm_stops_a_run_like_ctrl_c_and_it_resumes(tmp_path):
    """SIGTERM (what schedulers and `timeout` send): the state reached is written with status interrupted
    and a checkpoint, exit 143, and `--resume` finishes the run."""
    import os
    import signal
    import time
    out = tmp_path / "out.h5"
    p = start_run(out, 20000)
    time.sleep(3.0)
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "SIGTERM" in err and "Traceback" not in err
    with h5py.File(out) as h5:
        assert h5.attrs["status"] == "interrupted"
        step = int(h5["checkpoint"].attrs["step"])
        assert 0 < step < 20000
    r = squeezelab("run", "--resume", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as h5:
        assert h5.attrs["status"] == "finished" and int(h5.attrs["steps"]) == 20000


def test_a_second_run_on_the_same_output_is_refused_while_the_first_writes(tmp_path):
    """Two runs given one -o: the second (even with --overwrite) is refused, exit 2, naming the first run's pid,
    and the first goes on with its file intact (stopped here by SIGTERM); no lock file is left behind."""
    import os
    import signal
    scene = str(ROOT / "scenes" / "channel.toml")
    out = tmp_path / "out.h5"
    first = start_run(out, 1000000)
    assert first.poll() is None, "the first run ended before the second one started"
    second = squeezelab("run", scene, "-o", str(out), "--overwrite", *SHORT, cwd=tmp_path)
    assert first.poll() is None, "the first run ended while the second one was refused"
    assert second.returncode == 2, second.stderr
    assert "being written by another squeezelab run" in second.stderr and f"pid {first.pid}" in second.stderr
    assert "Traceback" not in second.stderr
    os.kill(first.pid, signal.SIGTERM)
    _, err = first.communicate(timeout=300)
    assert first.returncode == 143, err
    with h5py.File(out) as h5:
        assert h5.attrs["status"] == "interrupted" and 0 < int(h5.attrs["steps"]) < 1000000
    assert not (tmp_path / "out.h5.lock").exists() and not (tmp_path / "out.h5.tmp").exists()


def test_an_output_named_as_a_sidecar_or_beside_an_earlier_sidecar_is_refused(tmp_path):
    """`-o r.xmf` wrote the run and then its own sidecar over it (the file ended as XDMF text, exit 0); an OUT.xmf
    left beside a new OUT.h5 (notes, or an earlier run's) was replaced without being asked."""
    scene = str(ROOT / "scenes" / "channel.toml")
    r = squeezelab("run", scene, "-o", str(tmp_path / "r.xmf"), *SHORT, cwd=tmp_path)
    assert r.returncode == 2 and "sidecar" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "r.xmf").exists()
    notes = tmp_path / "side.xmf"
    notes.write_text("my notes")
    r = squeezelab("run", scene, "-o", str(tmp_path / "side.h5"), *SHORT, cwd=tmp_path)
    assert r.returncode == 2 and "side.xmf" in r.stderr and "--overwrite" in r.stderr, r.stderr
    assert notes.read_text() == "my notes" and not (tmp_path / "side.h5").exists()


def test_figures_and_sweep_folders_are_not_replaced_or_misread(tmp_path):
    """`plot` refuses to replace figures that exist (without --overwrite) and names a folder that is a file;
    the sweep commands name an -o that is a file and an empty name list, before anything runs; every help
    text prints."""
    from tests.system.test_plot import write_run
    h5 = write_run(tmp_path / "run.h5")
    png = tmp_path / "run_profiles.png"
    png.write_bytes(b"precious")
    r = squeezelab("plot", str(h5), cwd=tmp_path)
    assert r.returncode == 2 and "--overwrite" in r.stderr and png.read_bytes() == b"precious", r.stderr
    assert squeezelab("plot", str(h5), "--overwrite", cwd=tmp_path).returncode == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "f").write_text("a file")
    for args in (["plot", str(h5), "-o", str(tmp_path / "f" / "x")], ["reproduce", "--cases", "V1", "-o", "f"],
                 ["chart", "--settings", "study", "-o", "f"], ["stability-map", "--families", "lb", "-o", "f"],
                 ["reproduce", "--cases", "", "-o", "d"], ["chart", "--settings", ",", "-o", "d"]):
        r = squeezelab(*args, cwd=tmp_path)
        assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.startswith("error:"), (args, r.stderr)
    assert not (tmp_path / "d").exists()
    for command in ("reproduce", "chart", "stability-map", "run", "plot", "check"):
        r = squeezelab(command, "--help", cwd=tmp_path)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (command, r.stderr)


def test_more_bad_inputs_name_their_field(tmp_path):
    """A nucleus larger than its cell names the nucleus radius (it said `membrane_model.nucleus = None`); a float
    beyond 2^53 is no integer step count; `bench lbm` refuses a lattice beyond the memory; `plot` names a folder."""
    study = str(ROOT / "scenes" / "study_squeeze.toml")
    r = squeezelab("check", study, "--set", "membrane_model.nucleus.radius=7e-6", cwd=tmp_path)
    assert r.returncode == 2 and "membrane_model.nucleus.radius = 7e-06" in r.stderr and "6e-06 m" in r.stderr, r.stderr
    r = squeezelab("check", str(ROOT / "scenes" / "channel.toml"), "--set", "run.steps=1e30", cwd=tmp_path)
    assert r.returncode == 2 and "run.steps" in r.stderr and "integer" in r.stderr, r.stderr
    r = squeezelab("bench", "lbm", "--shape", "100000,100000,100000", cwd=tmp_path)
    assert r.returncode == 2 and "--shape" in r.stderr and "GiB" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = squeezelab("plot", str(tmp_path), cwd=tmp_path)
    assert r.returncode == 2 and "is a folder" in r.stderr, r.stderr
    r = squeezelab("check", str(ROOT / "scenes" / "channel.toml"), "--set", "fluid.density=1e308", cwd=tmp_path)
    assert r.returncode == 2 and "fluid.density = 1e+308" in r.stderr, r.stderr      # it named the viscosity alone


def test_output_fields_false_writes_no_fluid(tmp_path):
    """output.fields = false: no /fluid and no OUT.xmf (the setting was never read: every file had the fields)."""
    scene = str(ROOT / "scenes" / "channel.toml")
    base = ["--set", "run.warmup.enabled=false", "--set", "run.steps=5"]
    for fields, expect in (("false", False), ("true", True)):
        out = tmp_path / f"{fields}.h5"
        r = squeezelab("run", scene, "-o", str(out), *base, "--set", f"output.fields={fields}", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        with h5py.File(out) as h5:
            assert ("fluid" in h5) is expect and "series" in h5
        assert out.with_suffix(".xmf").exists() is expect
