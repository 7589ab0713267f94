"""The compile-ahead helper (core/compile_ahead.py): on an empty cache it compiles the main stage's kernels, not
the flow solver's; it starts only when it can help, and the run stops it when the run ends."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core import compile_ahead
from plugins import SCENE_DIR

ROOT = Path(__file__).resolve().parents[2]
SCENE = SCENE_DIR / "study_squeeze.toml"
SMALL = ["membrane_model.cell.vertices=200", "membrane_model.nucleus.vertices=100"]
"""The study case with a coarse cell: the kernels' types do not depend on the vertex count."""


def test_the_helper_fills_an_empty_cache_with_the_main_stage_kernels_and_leaves_the_flow_solver_to_the_run(tmp_path):
    cache = tmp_path / "numba"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), SQUEEZELAB_CACHE_DIR=str(tmp_path / "root"),
               PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    code = "import sys, json; from core.compile_ahead import helper; helper(sys.argv[1], json.loads(sys.argv[2]))"
    proc = subprocess.run([sys.executable, "-c", code, str(SCENE), json.dumps(SMALL)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    cached = {p.name.split("-")[0] for p in cache.rglob("*.nbi")}
    # what the cell's release calls first: the membrane forces, the friction exchange, the contacts, the step
    for kernel in ("forces.add_stretching", "kernels.friction_delta4", "wall.add_wall_repulsion",
                   "pair.add_pair_repulsion", "integrator.leapfrog"):
        assert any(name.startswith(kernel) for name in cached), (kernel, sorted(cached))
    # the flow solver's generated kernel is the run's own (it needs it first, for the warm-up)
    assert not any("stream_collide" in name for name in cached), sorted(cached)
    env_marker = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1")
    probe = ("import sys, json; from core.compile_ahead import marker; "
             "print(marker(sys.argv[1], json.loads(sys.argv[2])))")
    out = subprocess.run([sys.executable, "-c", probe, str(SCENE), json.dumps(SMALL)], env=env_marker,
                         capture_output=True, text=True, check=True).stdout.strip()
    assert Path(out).is_file()                   # done: the next run of this scene starts no helper


def test_the_helper_starts_only_when_it_can_help(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv(compile_ahead.ENV, "1")
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert compile_ahead.wanted(SCENE, [])
    monkeypatch.setenv(compile_ahead.ENV, "0")           # switched off
    assert not compile_ahead.wanted(SCENE, [])
    assert compile_ahead.start(SCENE, []) is None
    monkeypatch.setenv(compile_ahead.ENV, "1")
    monkeypatch.setattr(os, "cpu_count", lambda: 1)      # one CPU: nothing to run it on
    assert not compile_ahead.wanted(SCENE, [])
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    m = compile_ahead.marker(SCENE, [])
    m.parent.mkdir(parents=True)
    m.write_text("done\n")                               # compiled ahead before, in this cache
    assert not compile_ahead.wanted(SCENE, [])
    assert compile_ahead.wanted(SCENE, ["fluid.precision=f32"])   # another scene: other kernels
    monkeypatch.delenv("NUMBA_CACHE_DIR")                # numba's cache beside the sources: not shared
    assert not compile_ahead.wanted(SCENE, [])


def test_the_run_starts_the_helper_for_its_scene_and_stops_it_at_the_end(tmp_path, monkeypatch):
    from core.cli import main
    calls = []

    def fake_start(scene_path, overrides):
        calls.append(("start", Path(scene_path).name, list(overrides)))
        return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])

    def fake_stop(proc):
        calls.append(("stop", proc.poll()))
        proc.kill()
        proc.wait()

    monkeypatch.setattr(compile_ahead, "start", fake_start)
    monkeypatch.setattr(compile_ahead, "stop", fake_stop)
    scene = tmp_path / "slab.toml"
    scene.write_text('[units]\ntime_step = 1e-8\ngrid_spacing = 1e-6\n[components]\nflow_solver = "lbm-d3q19"\n'
                     'geometry = "slab"\n[geometry]\nlength = 4e-6\nheight = 8e-6\ndepth = 2e-6\n[run]\nsteps = 5\n'
                     '[run.warmup]\nenabled = false\n')
    assert main(["-q", "run", str(scene), "-o", str(tmp_path / "o.h5"), "--set", "run.steps=6"]) == 0
    assert calls == [("start", "slab.toml", ["run.steps=6"]), ("stop", None)]   # stopped while still running


def test_stop_ends_a_helper_that_is_still_compiling():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    compile_ahead.stop(proc)
    assert proc.poll() is not None
    compile_ahead.stop(proc)                             # a helper already gone: nothing to do
    compile_ahead.stop(None)


@pytest.mark.parametrize("value", ["0", "off", "False"])
def test_the_switch_reads_the_usual_spellings_of_off(monkeypatch, tmp_path, value):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    monkeypatch.setenv(compile_ahead.ENV, value)
    assert not compile_ahead.wanted(SCENE, [])
