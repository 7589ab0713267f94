"""``squeezelab bench squeeze``: the study's whole case (warm-up, velocity targeting, passage), wall time
and the time per coupled step split by operation."""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from plugins import SCENE_DIR

SCENE = SCENE_DIR / "study_squeeze.toml"

GROUPS = {"fluid": ("fluid", "fluid-stability"),
          "membranes": ("zero-forces", "membrane-forces", "integrate", "membrane-check", "nucleus-containment"),
          "contact": ("wall-repulsion", "contact-morse", "contact-soft-sphere-pair", "contact-membrane-self",
                      "contact-nucleus-tether"),
          "coupling": ("friction-coupling", "peskin-spread", "peskin-advect"),
          "damage": ("pores-md-cgmd", "pores-cgmd", "pores-threshold"),
          "reporters": ("squeeze-crossings", "series", "keep-good-state", "mesh-snapshots")}


def add_arguments(p):
    from core.scene import add_override_arguments
    p.add_argument("scene", nargs="?", default=str(SCENE), help="scene file (default: scenes/study_squeeze.toml)")
    add_override_arguments(p, "override a scene value")
    p.add_argument("--json", action="store_true")


def measure(scene_path=SCENE, overrides=()) -> dict:
    from core.registry import default_registry
    from core.runner import Runner
    from core.scene import load_scene
    from core.threads import partitions
    reg = default_registry()
    # no periodic flush inside a timed stage (a checkpointed write every output.flush_interval of wall time)
    # unless the caller sets one: the timed run writes its file once at the start and once at the end
    from core.scene import override_paths
    quiet_output = [] if any("output.flush_interval" in override_paths(o) for o in overrides) else \
        ["output.flush_interval=1e9"]
    scene = load_scene(str(scene_path), reg, list(overrides) + quiet_output)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        _compile_every_kernel(Runner(scene, reg, os.path.join(tmp, "pre.h5"), quiet=True))
    t_compile = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        runner = Runner(scene, reg, os.path.join(tmp, "bench.h5"), quiet=True)
        runner.sim.profile = True
        with _CompileWatch() as compiled:
            t0 = time.perf_counter()
            code = runner.execute()
            wall = time.perf_counter() - t0
        attrs = {**runner.sim.derived(), **runner.out.attrs}    # the passages' forces are the protocol's derived
    sim = runner.sim
    stages = [{"stage": label, "steps": n, "seconds": sec} for label, n, sec in runner.stages]
    coupled_steps = sum(s["steps"] for s in stages if s["stage"].startswith("passage"))
    coupled_time = sum(s["seconds"] for s in stages if s["stage"].startswith("passage"))
    # each operation's time within the passages (the coupled steps), from the per-stage profile
    op = _operation_time(runner, lambda label: label.startswith("passage"))
    fluid_only_steps = sum(s["steps"] for s in stages if "warm-up" in s["stage"])
    t_fluid_only = sum(s["seconds"] for s in stages if "warm-up" in s["stage"]) / max(fluid_only_steps, 1)
    # the fluid's own operations within the warm-ups (the warm-up step also holds the series and the checks)
    warm = _operation_time(runner, lambda label: "warm-up" in label)
    t_fluid_op = sum(warm.get(n, 0.0) for n in GROUPS["fluid"]) / max(fluid_only_steps, 1)
    split = {}
    for g, names in GROUPS.items():
        split[g] = 1e3 * sum(op.get(n, 0.0) for n in names) / max(coupled_steps, 1)
    named = {n for names in GROUPS.values() for n in names}
    split["other"] = 1e3 * sum(v for k, v in op.items() if k not in named) / max(coupled_steps, 1)
    # what the timed operations leave out: the step loop, the progress display, the stop checks
    split["loop"] = max(1e3 * coupled_time / max(coupled_steps, 1) - sum(split.values()), 0.0)
    per_op = {k: 1e3 * v / max(coupled_steps, 1) for k, v in sorted(op.items(), key=lambda kv: -kv[1])}
    return {"scene": str(scene_path), "overrides": list(overrides), "exit_code": code,
            "threads": partitions(), "threads_fewest_active": attrs.get("threads_fewest_active", partitions()),
            "threads_changes": int(attrs.get("threads_changes", 0)),
            "compile_seconds": t_compile, "compiled_in_timed_run_seconds": compiled["seconds"],
            "compiled_in_timed_run": sorted(compiled["kernels"]), "wall_seconds": wall,
            "stages": stages, "coupled_steps": coupled_steps,
            "coupled_step_ms": 1e3 * coupled_time / max(coupled_steps, 1),
            "fluid_only_step_ms": 1e3 * t_fluid_only, "warmup_fluid_ms": 1e3 * t_fluid_op,
            "coupled_step_split_ms": split,
            "operation_ms_per_coupled_step": per_op,
            "passage_body_forces": [float(f) for f in attrs.get("passage_body_forces", [])],
            "passage_average_velocities": [float(v) for v in attrs.get("passage_average_velocities", [])],
            "vertices": {m.name: m.n for m in sim.components["membrane_model"].membranes},
            "lattice": list(sim.components["flow_solver"].geometry.shape)}


def _operation_time(runner, stage_wanted) -> dict[str, float]:
    """Each operation's seconds within the stages whose label ``stage_wanted`` accepts: the differences of the
    cumulative per-stage profile (``runner.stage_operation_time``)."""
    out: dict[str, float] = {}
    before: dict[str, float] = {}
    for (label, _, _), cum in zip(runner.stages, runner.stage_operation_time):
        if stage_wanted(label):
            for k, v in cum.items():
                out[k] = out.get(k, 0.0) + v - before.get(k, 0.0)
        before = cum
    return out


def _compile_every_kernel(runner) -> None:
    """Compile (or load from the cache) every kernel the timed run calls, on a throwaway runner: two steps
    (the fluid and the first step's operations), then every operation twice, in the reverse order of a step,
    as core/compile_ahead.py's helper does. Two steps alone left out the operations first due later (the
    membrane check, the pores, the flow checks, the containment) and the runner's own (the series, the good
    state): on a cold cache their compiling went into the timed warm-up and passage. An operation that fails
    on this state is left to the timed run."""
    sim = runner.sim
    sim.run(steps=2)
    for _ in range(2):
        for op in reversed(sim.operations):
            try:
                op.action(sim)
            except Exception:
                pass


class _CompileWatch:
    """numba's compile events while the timed run runs: what the pre-run did not reach ({'seconds', 'kernels'})."""

    def __enter__(self):
        from numba.core import event
        found = {"seconds": 0.0, "kernels": set()}
        depth = [0]
        starts = []

        class Listener(event.Listener):
            def on_start(self, ev):
                starts.append(time.perf_counter())
                depth[0] += 1

            def on_end(self, ev):
                depth[0] -= 1
                dt = time.perf_counter() - starts.pop()
                if depth[0] == 0:
                    found["seconds"] += dt
                f = ev.data["dispatcher"].py_func
                found["kernels"].add(f"{f.__module__}.{f.__qualname__}")

        self._listener = Listener()
        event.register("numba:compile", self._listener)
        return found

    def __exit__(self, *exc):
        from numba.core import event
        event.unregister("numba:compile", self._listener)
        return False


def run(args) -> int:
    res = measure(args.scene, args.set)
    import sys
    if res["compiled_in_timed_run_seconds"] > 0.05:
        print(f"warning: {res['compiled_in_timed_run_seconds']:.2f} s of compiling fell into the timed run ("
              + ", ".join(res["compiled_in_timed_run"]) + "): its figures include it", file=sys.stderr)
    if res["threads_changes"]:
        print(f"warning: the run's threads went down to {res['threads_fewest_active']} of {res['threads']} "
              f"{res['threads_changes']} time(s) (another process was busy, core/threads.py): the figures are "
              "not those of an idle machine", file=sys.stderr)
    if args.json:
        print(json.dumps(res))
        return 0 if res["exit_code"] == 0 else 3
    v = res["vertices"]
    print(f"{Path(res['scene']).name}: lattice {tuple(res['lattice'])}, "
          + " + ".join(f"{n} {k}" for k, n in v.items()) + f" vertices, {res['threads']} thread(s)")
    print(f"  whole case {res['wall_seconds']:.1f} s (kernels compiled/loaded beforehand in "
          f"{res['compile_seconds']:.1f} s), exit code {res['exit_code']}")
    for s in res["stages"]:
        print(f"  {s['stage']:<16} {s['steps']:>6} steps {s['seconds']:7.2f} s "
              f"({1e3 * s['seconds'] / max(s['steps'], 1):.3f} ms/step)")
    for f, u in zip(res["passage_body_forces"], res["passage_average_velocities"]):
        print(f"  body force {f:.5g} N/m^3 -> average cell velocity {u:.4g} m/s")
    print(f"  coupled step {res['coupled_step_ms']:.3f} ms (a warm-up step {res['fluid_only_step_ms']:.3f} ms, "
          f"its fluid {res['warmup_fluid_ms']:.3f} ms): "
          + ", ".join(f"{k} {t:.3f}" for k, t in res["coupled_step_split_ms"].items()) + " ms")
    print("  by operation (ms per coupled step): "
          + ", ".join(f"{k} {t:.3f}" for k, t in res["operation_ms_per_coupled_step"].items()))
    return 0 if res["exit_code"] == 0 else 3
