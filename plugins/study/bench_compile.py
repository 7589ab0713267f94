"""``squeezelab bench compile``: how long a scene's first run spends compiling numba kernels, on an empty
kernel cache, kernel by kernel (issue 15 item 4's measure: the main job's first run on a fresh machine).

The run goes in a child process whose cache root (``SQUEEZELAB_CACHE_DIR``) is a new empty folder, so
nothing compiled before is loaded and the user's own cache is not touched. numba reports every compilation
as a ``numba:compile`` event (numba.core.event); a kernel that calls another compiles the callee inside its
own compilation, so each kernel is charged its time less that of the compilations nested in it (the
"exclusive" time), and the total is the time of the outermost ones: the wall time the run spent in the
compiler. Waiting for a kernel another process is compiling (the compile-ahead helper, core/compile_claims.py)
is not compiling: it is reported on its own (``waited_seconds``), also where a callee is waited for inside a
kernel's compilation.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from core.scene import UNSET_PREFIX
from plugins import SCENE_DIR

SCENE = SCENE_DIR / "study_squeeze.toml"
MARK = "compile-probe: "
"""Prefix of the child's one line of results on stderr."""


def add_arguments(p):
    from core.scene import add_override_arguments
    p.add_argument("scene", nargs="?", default=str(SCENE), help="scene file (default: scenes/study_squeeze.toml)")
    add_override_arguments(p, "override a scene value")
    p.add_argument("--top", type=int, default=15, help="kernels listed (default 15)")
    p.add_argument("--timeout", type=float, default=3600.0, help="seconds the run may take (default 3600)")
    p.add_argument("--json", action="store_true")


def probe(argv: list[str]) -> None:
    """In the child: run ``squeezelab run ARGV`` and write the compile events' totals to stderr."""
    from numba.core import event

    stack: list[list] = []
    exclusive: Counter = Counter()
    count: Counter = Counter()
    outer = [0.0]

    from core.compile_claims import WAITED

    class Listener(event.Listener):
        def on_start(self, ev):
            f = ev.data["dispatcher"].py_func
            stack.append([f"{f.__module__}.{f.__qualname__}", time.perf_counter(), 0.0, WAITED[0]])

        def on_end(self, ev):
            name, t0, nested, w0 = stack.pop()
            dt = time.perf_counter() - t0 - (WAITED[0] - w0)    # less the waits for a callee another compiles
            exclusive[name] += dt - nested
            count[name] += 1
            if stack:
                stack[-1][2] += dt
            else:
                outer[0] += dt

    event.register("numba:compile", Listener())
    from core.cli import main
    from core.threads import partitions         # the pool the kernels were compiled for, not the active count
    t0 = time.perf_counter()
    code = main(["-q", "run", *argv])
    wall = time.perf_counter() - t0
    kernels = [{"kernel": n, "seconds": t, "compilations": count[n]} for n, t in exclusive.most_common()]
    print(MARK + json.dumps({"exit_code": code, "wall_seconds": wall, "compile_seconds": outer[0],
                             "waited_seconds": WAITED[0],
                             "threads": partitions(), "kernels": kernels}), file=sys.stderr)


def measure(scene=str(SCENE), overrides=(), timeout: float | None = 3600.0) -> dict:
    """The first run of ``scene`` on an empty cache, in a child process: its compile time by kernel."""
    with tempfile.TemporaryDirectory(prefix="squeezelab-compile-") as tmp:
        env = dict(os.environ, SQUEEZELAB_CACHE_DIR=str(Path(tmp) / "cache"))
        env.pop("NUMBA_CACHE_DIR", None)           # the keyed cache under the empty root
        root = Path(__file__).resolve().parents[2]
        if (root / "core").is_dir():               # a source checkout: the child imports this code
            env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        argv = [scene, "-o", str(Path(tmp) / "run.h5")] + [
            a for kv in overrides for a in (("--unset", kv[len(UNSET_PREFIX):]) if kv.startswith(UNSET_PREFIX)
                                            else ("--set", kv))]
        code = ("import sys; from plugins.study.bench_compile import probe; probe(sys.argv[1:])")
        try:
            proc = subprocess.run([sys.executable, "-c", code, *argv], env=env, capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired:
            return _no_result(scene, overrides, 3, [f"the run did not end within --timeout = {timeout:g} s: "
                                                    "it was stopped"])
    line = next((ln for ln in reversed(proc.stderr.splitlines()) if ln.startswith(MARK)), None)
    said = [ln for ln in proc.stderr.splitlines() if not ln.startswith(MARK)]
    if line is None:                              # the child died (killed, crashed): what it said, no timing
        return _no_result(scene, overrides, proc.returncode or 3,
                          said[-20:] + [f"(the child process ended with exit code {proc.returncode} before "
                                        "reporting)"])
    res = json.loads(line[len(MARK):])
    res.update(scene=scene, overrides=list(overrides), messages=said[-20:])
    return res


def _no_result(scene, overrides, exit_code: int, messages: list[str]) -> dict:
    """measure()'s answer for a run that gave no timing: its exit code and what was said."""
    return {"scene": scene, "overrides": list(overrides), "exit_code": exit_code, "messages": messages,
            "kernels": [], "compile_seconds": float("nan")}


def run(args) -> int:
    if not args.timeout > 0:
        from core.errors import SceneError
        raise SceneError("--timeout", args.timeout, "must be a number of seconds > 0")
    res = measure(args.scene, args.set, args.timeout)
    if res["exit_code"] != 0:            # the run's own message (bad input: exit code 2), not a timing
        print("\n".join(res["messages"]), file=sys.stderr)
        print(f"bench compile: the run of {res['scene']} ended with exit code {res['exit_code']}", file=sys.stderr)
        return res["exit_code"]
    if args.json:
        print(json.dumps(res))
        return 0
    k = res["kernels"]
    print(f"{Path(res['scene']).name}, first run on an empty cache, {res['threads']} thread(s): "
          f"{res['compile_seconds']:.1f} s compiling ({len(k)} kernels) and {res['waited_seconds']:.1f} s waiting "
          f"for kernels another process was compiling, of {res['wall_seconds']:.1f} s")
    for r in k[:args.top]:
        print(f"  {r['seconds']:6.2f} s  {r['kernel']}" + (f" (x{r['compilations']})" if r["compilations"] > 1 else ""))
    rest = sum(r["seconds"] for r in k[args.top:])
    if rest:
        print(f"  {rest:6.2f} s  the other {len(k) - args.top}")
    return 0
