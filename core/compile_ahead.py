"""Compiling ahead: on a cold kernel cache, a helper process compiles the main stage's kernels while the run
compiles and runs its warm-up.

numba compiles a kernel at its first call, and its compiling is Python work that holds one core. A run's
first steps are the flow alone (the warm-up); the membrane, coupling, contact and check kernels are first
called when the cell is released, seconds later. So ``start`` launches, beside a run, a process that builds
the same scene and calls every operation but the flow solver's twice, with their results thrown away: its
compiled kernels land in the shared cache (``core/kernel_cache.py``; numba writes each entry to a temporary
file and renames it), and the run loads what is there when it gets to them. A kernel the helper has not
finished is compiled by the run itself as before. The run never waits for the helper, and the helper is
stopped when the run ends, so the result is the run's own work either way.

Started only when it can help: ``squeezelab run`` of a scene on a machine with two or more CPUs, the numba
cache keyed (``NUMBA_CACHE_DIR`` set), and no marker that this scene's kernels were compiled ahead in this
cache before (``<cache>/compiled-ahead/<digest of the scene>``, written by the helper when it is done).
``SQUEEZELAB_COMPILE_AHEAD=0`` switches it off (the test suite does, tests/conftest.py).

Measured with ``squeezelab bench compile``: README, Performance, "Compile time".

As with any cache (core/kernel_cache.py): a kernel loaded from the cache and one compiled in the process can
differ in the last digits of a result, so a first run's last digits depend on which of its kernels the helper
finished first.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

ENV = "SQUEEZELAB_COMPILE_AHEAD"
SKIPPED_ROLES = ("fluid",)
"""The roles the helper does not call: the run compiles the flow solver's kernel for its warm-up itself."""


def marker(scene_path: Path, overrides: list[str]) -> Path | None:
    """The file that says this scene's kernels were compiled ahead in this cache (None: no keyed cache)."""
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache:
        return None
    try:
        text = Path(scene_path).read_bytes()
    except OSError:
        return None
    key = hashlib.sha256(text + json.dumps([list(overrides), os.environ.get("NUMBA_NUM_THREADS", "")]).encode())
    return Path(cache) / "compiled-ahead" / key.hexdigest()[:16]


def wanted(scene_path: Path, overrides: list[str]) -> bool:
    """Whether a helper would help: switched on, two or more CPUs, a keyed cache, and no marker yet."""
    if os.environ.get(ENV, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    if (os.cpu_count() or 1) < 2:
        return False
    m = marker(scene_path, overrides)
    return m is not None and not m.exists()


def start(scene_path: Path, overrides: list[str]) -> subprocess.Popen | None:
    """Launch the helper for the scene (as ``squeezelab run`` loads it) when ``wanted``; None otherwise or when
    it cannot be started. Its output is discarded: it is best effort, and the run reports everything itself."""
    scene_path = Path(scene_path).resolve()
    if not wanted(scene_path, overrides):
        return None
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env[ENV] = "0"                                   # the helper starts no helper of its own
    code = "import sys, json; from core.compile_ahead import helper; helper(sys.argv[1], json.loads(sys.argv[2]))"
    try:
        return subprocess.Popen([sys.executable, "-c", code, str(scene_path), json.dumps(list(overrides))],
                                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        return None


def stop(proc: subprocess.Popen | None) -> None:
    """End the helper if it is still compiling (the run it served is over)."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def helper(scene_path: str, overrides: list[str]) -> None:
    """In the helper process: build the scene as a run does and call each operation outside SKIPPED_ROLES twice
    (some operations call a kernel from their second call on, e.g. the two-step fluid velocity), in the order
    of a time step; then write the marker. Errors end the helper quietly: the run meets them itself."""
    import tempfile

    from core.registry import default_registry
    from core.runner import Runner
    from core.scene import load_scene

    registry = default_registry()
    scene = load_scene(scene_path, registry, overrides)
    with tempfile.TemporaryDirectory(prefix="squeezelab-ahead-") as tmp:
        sim = Runner(scene, registry, Path(tmp) / "ahead.h5", quiet=True).sim
        for _ in range(2):
            for op in sim.operations:
                if op.role in SKIPPED_ROLES:
                    continue
                try:
                    op.action(sim)
                except Exception:         # a check that fails on the unreleased state, and the like
                    pass
    m = marker(Path(scene_path), overrides)
    if m is not None:
        m.parent.mkdir(parents=True, exist_ok=True)
        m.write_text(scene_path + "\n")
