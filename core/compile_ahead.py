"""Compiling ahead: on a cold kernel cache, a helper process compiles kernels on a second core while the run
compiles what it needs first and runs its warm-up.

numba compiles a kernel at its first call, and its compiling is Python work that holds one core. A run first
builds its scene (the set-up kernels: bounce-back links, wall distances, containment), then runs the flow
alone (the warm-up: the LB kernel and the series' kernels), and calls the membrane, coupling, contact and
check kernels when the cell is released, seconds later. So ``start`` launches, beside a run, a helper that
first compiles what a component can compile from the scene alone (``ComponentSpec.compile_ahead``: the flow
solver's LB kernel, from the grid and the argument types, while the run builds its scene), then builds the
same scene and calls every operation but the flow solver's twice, in the reverse order of a time step, with
their results thrown away. Its kernels land in the shared cache (``core/kernel_cache.py``), and the two
processes share the work through compile claims (core/compile_claims.py): a kernel one of them is
compiling, the other does not compile again. The run waits for it and loads it; the helper puts the
operation off and calls the others first. The run meets the cell's kernels in time-step order and the
helper in the reverse, so they meet in the middle. The helper is stopped when the run ends.

On Linux the helper is a fork of the run (taken when the run's scene is loaded and numba's threads have not
started: no second import, about 2 s sooner), elsewhere a new Python process.

Started only when it can help: ``squeezelab run`` of a scene with two or more CPUs this process may run on,
a numba cache folder (``NUMBA_CACHE_DIR``, set by core/kernel_cache.py), a lattice of at most MAX_NODES
nodes (the helper builds the whole scene, fluid included, so it doubles the memory), and no marker that this
scene's kernels were compiled ahead in this cache before (``<cache>/compiled-ahead/<digest>``, the digest of
the scene file, its --set values, the thread count and the Python, numba and CPU it was compiled for; the
helper writes it only when every operation it called ran). ``SQUEEZELAB_COMPILE_AHEAD=0`` switches it off
(the test suite does, tests/conftest.py).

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
"""The roles whose operations the helper does not call (the flow solver's kernel is compiled from the scene,
``ComponentSpec.compile_ahead``; stepping the helper's fluid would only cost time)."""
MAX_NODES = 4_000_000
"""Largest lattice (nodes, from [geometry] length x width or height x depth / dx^3) the helper is started for:
about 0.6 GB of populations in float64, which the helper holds a second copy of."""


def marker(scene_path: Path, overrides: list[str]) -> Path | None:
    """The file that says this scene's kernels were compiled ahead in this cache (None: no cache folder)."""
    import platform

    import numba
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache:
        return None
    try:
        text = Path(scene_path).read_bytes()
    except OSError:
        return None
    toolchain = [sys.version, numba.__version__, platform.machine(), platform.processor()]
    key = hashlib.sha256(text + json.dumps([list(overrides), os.environ.get("NUMBA_NUM_THREADS", ""),
                                            toolchain]).encode())
    return Path(cache) / "compiled-ahead" / key.hexdigest()[:16]


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity, e.g. under taskset or a batch scheduler), else all."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def lattice_nodes(scene) -> float:
    """The lattice's node count from the scene's [geometry] extents and grid spacing (0 if it has none)."""
    cfg = scene.configs.get("geometry") if scene is not None else None
    if cfg is None:
        return 0.0
    cross = [getattr(cfg, name, None) for name in ("width", "height")]
    extents = [getattr(cfg, "length", None), next((c for c in cross if c), None), getattr(cfg, "depth", None)]
    if not all(isinstance(e, (int, float)) and e > 0 for e in extents):
        return 0.0
    dx = scene.units.grid_spacing
    return extents[0] * extents[1] * extents[2] / dx ** 3


def wanted(scene_path: Path, overrides: list[str], scene=None) -> Path | None:
    """The marker the helper is to write, when a helper would help (switched on, two or more usable CPUs, a
    cache folder, a lattice of at most MAX_NODES, no marker yet); None otherwise."""
    if os.environ.get(ENV, "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    if usable_cpus() < 2 or lattice_nodes(scene) > MAX_NODES:
        return None
    m = marker(scene_path, overrides)
    return m if m is not None and not m.exists() else None


def start(scene_path: Path, overrides: list[str], scene=None):
    """Launch the helper for the scene (as ``squeezelab run`` loads it; ``scene`` the loaded one) when
    ``wanted``; None otherwise or when it cannot be started. On Linux, with the scene given and numba's threads
    not yet started, it is a fork of this process (no second import, about 2 s sooner); else a new Python
    process. Its output is discarded: it is best effort, and the run reports everything itself. The handle
    has Popen's ``poll``, ``terminate``, ``wait`` and ``kill``."""
    try:
        scene_path = Path(scene_path).resolve()
        m = wanted(scene_path, overrides, scene)
        if m is None:
            return None
        if scene is not None and _can_fork():
            return _fork(scene_path, overrides, scene, m)
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        # the code this process runs: appended, so that an environment that finds it elsewhere keeps doing so
        env["PYTHONPATH"] = (env["PYTHONPATH"] + os.pathsep + root) if env.get("PYTHONPATH") else root
        env[ENV] = "0"                                   # the helper starts no helper of its own
        code = ("import sys, json; from core.compile_ahead import helper; "
                "sys.exit(1 if helper(sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]) else 0)")
        # -P: not the current folder first on the path (a user's core/ or json.py there)
        return subprocess.Popen([sys.executable, "-P", "-c", code, str(scene_path), json.dumps(list(overrides)),
                                 str(m)], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
    except Exception:         # best effort: a run is never stopped by its helper
        return None


def _can_fork() -> bool:
    """A fork is safe: Linux, this process has one thread, and numba's thread pool has not started (a fork
    copies no threads, and a lock another thread held would stay held in the child)."""
    import threading
    if not sys.platform.startswith("linux") or not hasattr(os, "fork") or threading.active_count() != 1:
        return False
    par = sys.modules.get("numba.np.ufunc.parallel")
    return not getattr(par, "_is_initialized", False)


class _Forked:
    """The forked helper's handle, with the part of Popen's interface ``stop`` and the tests use."""

    def __init__(self, pid: int):
        self.pid = pid
        self.returncode = None

    def poll(self):
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:
                self.returncode = -1
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None):
        import time
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired("compile-ahead helper", timeout)
            time.sleep(0.02)
        return self.returncode

    def terminate(self):
        self._signal(15)

    def kill(self):
        self._signal(9)

    def _signal(self, sig: int):
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass


def _fork(scene_path: Path, overrides: list[str], scene, marker_path: Path) -> _Forked:
    parent = os.getpid()
    pid = os.fork()
    if pid:
        return _Forked(pid)
    code = 1                                   # the child: never returns into the run's code
    try:
        import signal
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # stopped by the run
        signal.signal(signal.SIGINT, signal.SIG_IGN)              # the run's Ctrl-C is the run's
        from core.compile_claims import forget_inherited
        forget_inherited()
        try:                                   # end with the run even if it is killed (Linux)
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)     # PR_SET_PDEATHSIG
        except Exception:
            pass
        if os.getppid() != parent:
            raise SystemExit(143)
        os.setsid()
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        try:                                   # the run's files are the run's
            for fd in sorted(int(f) for f in os.listdir("/proc/self/fd") if int(f) > 2):
                try:
                    os.close(fd)
                except OSError:
                    pass
        except OSError:
            os.closerange(3, 1024)
        sys.stdin, sys.stdout, sys.stderr = (open(0, closefd=False), open(1, "w", closefd=False),
                                             open(2, "w", closefd=False))
        os.environ[ENV] = "0"
        code = 1 if helper(str(scene_path), list(overrides), str(marker_path), scene=scene) else 0
    except SystemExit as e:
        code = 0 if e.code is None else (e.code if isinstance(e.code, int) else 1)
    except BaseException:
        code = 1
    finally:
        try:
            from core.compile_claims import release_all
            release_all()
        finally:
            os._exit(code)


def stop(proc) -> None:
    """End the helper if it is still compiling (the run it served is over)."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def helper(scene_path: str, overrides: list[str], marker_path: str, scene=None) -> int:
    """In the helper process. First the components' kernels that can be compiled from the scene alone
    (``ComponentSpec.compile_ahead``: the flow solver's, which the run needs right after building its scene);
    then build the scene as a run does (the set-up kernels the run is compiling are waited for, core/
    compile_claims.py) and call each operation outside SKIPPED_ROLES twice, in the reverse order of a time
    step (the run meets them in time-step order from the cell's release on: the two meet in the middle; some
    operations call a kernel from their second call on, e.g. the two-step fluid velocity), the warm-up's
    (core.runner.WARMUP_ROLES: the run meets those first and compiles them while the helper compiles the
    cell's) last. An operation whose kernel another process is compiling is put off (claims in 'skip'
    mode), and called again in the next pass, the last one waiting. Then, if every call ran, write the
    marker. An operation that fails on the unreleased state is skipped: the run meets it itself. Returns the
    number of operations that raised."""
    import signal
    import tempfile

    from core import compile_claims
    from core.registry import default_registry
    from core.runner import WARMUP_ROLES, Runner
    from core.scene import load_scene
    from core.simulation import BuildContext

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))     # stopped by the run: clean up the temporary folder
    registry = default_registry()
    if scene is None:
        scene = load_scene(scene_path, registry, overrides)
    failed = 0
    compile_claims.set_mode("skip")
    context = BuildContext(scene, registry)
    for kind, chosen in scene.components.items():
        for name in (chosen if isinstance(chosen, tuple) else (chosen,)):
            spec = registry.get(kind, name)
            if spec.compile_ahead is not None:
                config = scene.configs[kind][name] if isinstance(chosen, tuple) else scene.configs[kind]
                try:
                    spec.compile_ahead(config, context)
                except Exception:        # claimed by the run, or types it cannot foresee: the run's own
                    pass
    with tempfile.TemporaryDirectory(prefix="squeezelab-ahead-") as tmp:
        compile_claims.set_mode("wait")
        sim = Runner(scene, registry, Path(tmp) / "ahead.h5", quiet=True).sim
        compile_claims.set_mode("skip")
        # the run compiles the warm-up's kernels itself (it meets them first): the helper takes them last
        ops = [op for op in reversed(sim.operations) if op.role not in SKIPPED_ROLES]
        ops = [op for op in ops if op.role not in WARMUP_ROLES] + [op for op in ops if op.role in WARMUP_ROLES]
        calls = [0] * len(ops)                               # calls that ran; -1: it failed
        for want, mode in ((1, "skip"), (2, "skip"), (2, "wait")):   # the last: what was put off, waited for
            compile_claims.set_mode(mode)
            for i, op in enumerate(ops):
                while 0 <= calls[i] < want:
                    skips = compile_claims.SKIPS[0]
                    try:
                        op.action(sim)
                        calls[i] += 1
                    except Exception:
                        if compile_claims.SKIPS[0] == skips:   # not put off: it fails on this state
                            failed += 1
                            calls[i] = -1
                        break
    compile_claims.release_all()
    if not failed:
        m = Path(marker_path)
        m.parent.mkdir(parents=True, exist_ok=True)
        m.write_text(scene_path + "\n")
    return failed
