"""The compile-ahead helper (core/compile_ahead.py): on an empty cache it compiles the flow solver's kernel and the
main stage's; it starts only when it can help, and the run stops it when the run ends."""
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


def start_as_the_run_does(then: str, *args: str) -> subprocess.CompletedProcess:
    """In a new Python process (numba's threads not started, as in ``squeezelab run``): load the small study
    scene, ``start`` the helper for it as the handle ``h``, then run the code ``then`` (sys.argv[3:]: ``args``)."""
    code = ("import sys, json; from core import compile_ahead; from core.registry import default_registry; "
            "from core.scene import load_scene; compile_ahead.usable_cpus = lambda: 2; "
            "scene = load_scene(sys.argv[1], default_registry(), json.loads(sys.argv[2])); "
            "h = compile_ahead.start(sys.argv[1], json.loads(sys.argv[2]), scene)\n" + then)
    return subprocess.run([sys.executable, "-c", code, str(SCENE), json.dumps(SMALL), *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=900)


def test_the_helper_fills_an_empty_cache_with_the_flow_solvers_and_the_main_stage_kernels(tmp_path, monkeypatch):
    """``start`` as ``squeezelab run`` calls it (the loaded scene given, in a process whose numba threads have not
    started: a fork): the helper exits 0, leaves in the empty cache the flow solver's kernel (compiled from the
    scene alone, ``ComponentSpec.compile_ahead``) and the cell's kernels, and writes its marker. Then, the
    marker removed, the other way (no scene: a new Python process) loads them all and writes it again, after
    which ``start`` launches nothing."""
    cache = tmp_path / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    monkeypatch.setenv("SQUEEZELAB_CACHE_DIR", str(tmp_path / "root"))
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    monkeypatch.setenv(compile_ahead.ENV, "1")
    out = start_as_the_run_does("print(type(h).__name__, h.wait(600))")
    assert out.stdout.split() == ["_Forked", "0"], (out.stdout, out.stderr[-2000:])
    cached = {p.name.split("-")[0] for p in cache.rglob("*.nbi")}
    # what the cell's release calls first (one thread: the serial membrane forces), the friction exchange, the
    # contacts, the step
    for kernel in ("forces.add_edges_and_wings", "kernels.friction_delta4", "wall.add_wall_repulsion",
                   "pair.add_pair_repulsion", "integrator.leapfrog"):
        assert any(name.startswith(kernel) for name in cached), (kernel, sorted(cached))
    # the flow solver's generated kernel, compiled before the scene was built
    assert any("stream_collide" in name for name in cached), sorted(cached)
    assert not list(cache.rglob("*.claim"))
    m = compile_ahead.marker(SCENE, SMALL)
    assert m.is_file()
    m.unlink()
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 2)
    proc = compile_ahead.start(SCENE, SMALL)
    assert isinstance(proc, subprocess.Popen) and proc.wait(timeout=600) == 0
    assert m.is_file()
    assert compile_ahead.start(SCENE, SMALL) is None     # done: the next run of this scene starts no helper


def test_the_helper_starts_only_when_it_can_help(tmp_path, monkeypatch):
    from core.registry import default_registry
    from core.scene import load_scene
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv(compile_ahead.ENV, "1")
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 2)
    assert compile_ahead.wanted(SCENE, []) == compile_ahead.marker(SCENE, [])
    monkeypatch.setenv(compile_ahead.ENV, "0")           # switched off
    assert compile_ahead.wanted(SCENE, []) is None
    assert compile_ahead.start(SCENE, []) is None
    monkeypatch.setenv(compile_ahead.ENV, "1")
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 1)      # one CPU: nothing to run it on
    assert compile_ahead.wanted(SCENE, []) is None
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 2)
    scene = load_scene(SCENE, default_registry())
    assert 0 < compile_ahead.lattice_nodes(scene) < compile_ahead.MAX_NODES
    assert compile_ahead.wanted(SCENE, [], scene) is not None
    big = load_scene(SCENE, default_registry(), ["units.grid_spacing=1e-7", "units.time_step=1e-10"])
    assert compile_ahead.lattice_nodes(big) > compile_ahead.MAX_NODES    # 0.1 um: 1.5e7 nodes
    assert compile_ahead.wanted(SCENE, [], big) is None
    m = compile_ahead.marker(SCENE, [])
    m.parent.mkdir(parents=True)
    m.write_text("done\n")                               # compiled ahead before, in this cache
    assert compile_ahead.wanted(SCENE, []) is None
    assert compile_ahead.wanted(SCENE, ["fluid.precision=f32"]) is not None  # another scene: other kernels
    monkeypatch.setenv("NUMBA_NUM_THREADS", "7")
    assert compile_ahead.wanted(SCENE, []) is not None   # other threads: the parallel kernels differ
    monkeypatch.delenv("NUMBA_CACHE_DIR")                # no cache folder to share
    assert compile_ahead.wanted(SCENE, []) is None


def test_the_run_starts_the_helper_for_its_scene_and_stops_it_at_the_end(tmp_path, monkeypatch):
    from core.cli import main
    calls = []

    def fake_start(scene_path, overrides, scene=None):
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


def test_a_helper_stopped_while_compiling_leaves_no_temporary_folder_and_no_marker(tmp_path, monkeypatch):
    import time
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))       # empty: the helper compiles for long
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    monkeypatch.setenv(compile_ahead.ENV, "1")
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 2)
    proc = compile_ahead.start(SCENE, SMALL)
    assert proc is not None
    deadline = time.monotonic() + 120
    while not list(tmp.glob("squeezelab-ahead-*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert list(tmp.glob("squeezelab-ahead-*")), "the helper did not get to building the scene"
    compile_ahead.stop(proc)
    assert proc.returncode == 143                        # its SIGTERM handler: a clean exit
    assert not list(tmp.glob("squeezelab-ahead-*"))
    assert not compile_ahead.marker(SCENE, SMALL).exists()


def test_stop_ends_a_helper_that_is_still_compiling():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    compile_ahead.stop(proc)
    assert proc.poll() is not None
    compile_ahead.stop(proc)                             # a helper already gone: nothing to do
    compile_ahead.stop(None)


@pytest.mark.parametrize("value", ["0", "off", "False"])
def test_the_switch_reads_the_usual_spellings_of_off(monkeypatch, tmp_path, value):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compile_ahead, "usable_cpus", lambda: 4)
    monkeypatch.setenv(compile_ahead.ENV, value)
    assert compile_ahead.wanted(SCENE, []) is None


def test_a_forked_helper_stopped_while_compiling_exits_143_and_leaves_no_claim(tmp_path, monkeypatch):
    """The fork (as ``squeezelab run`` starts it), stopped while compiling the LB kernel: its SIGTERM handler
    ends it cleanly, the claims it held are gone, and it wrote no marker."""
    cache = tmp_path / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    monkeypatch.setenv(compile_ahead.ENV, "1")
    out = start_as_the_run_does(
        "import time, pathlib; end = time.monotonic() + 60\n"
        "while not list(pathlib.Path(sys.argv[3]).rglob('*.claim')) and time.monotonic() < end:\n"
        "    time.sleep(0.02)\n"
        "compile_ahead.stop(h); print(type(h).__name__, h.returncode)", str(cache))
    assert out.stdout.split() == ["_Forked", "143"], (out.stdout, out.stderr[-2000:])
    assert not list(cache.rglob("*.claim")) and not list(cache.rglob("*.tmp"))
    assert not compile_ahead.marker(SCENE, SMALL).exists()
