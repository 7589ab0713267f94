"""The ``squeezelab`` command: run | plugins | bench (and commands contributed by plugins).

Exit codes: 0 success, 2 bad input (scene, override, option), 3 a run stopped by a failure (blow-up,
broken invariant; the output file holds the last good state), 130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from core.errors import SceneError, SimulationError


class Progress:
    """A progress bar on a terminal, plain log lines every few seconds otherwise."""

    def __init__(self, label: str, total: int | None, log_interval: float = 5.0, stream=None):
        self.stream = stream or sys.stderr
        self.label = label
        self.total = total
        self.log_interval = log_interval
        self.t0 = time.perf_counter()
        self.last_log = self.t0
        self.bar = None
        self.taken0 = 0
        self.eta = True
        if self.stream.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, desc=label, unit="step", file=self.stream, dynamic_ncols=True,
                                mininterval=0.5)
            except ImportError:  # pragma: no cover - tqdm is a dependency
                self.bar = None

    def __call__(self, sim, taken: int, target: int | None):
        if self.bar is not None:
            self.bar.update(1)
            if taken % 200 == 0:
                self.bar.set_postfix_str(f"t={sim.time:.3e} s", refresh=False)
            return
        now = time.perf_counter()
        if taken == 1:  # the first step may include JIT compilation: measure rates from here on
            self.t0, self.last_log, self.taken0 = now, now, 1
            return
        if now - self.last_log >= self.log_interval:
            self.last_log = now
            rate = (taken - self.taken0) / (now - self.t0)
            eta = f", ETA {((target - taken) / rate):.0f} s" if (target and self.eta) else ""
            print(f"[{self.label}] step {sim.step}, t = {sim.time:.4e} s, {rate:.0f} steps/s{eta}",
                  file=self.stream, flush=True)

    def close(self, sim, taken: int):
        if self.bar is not None:
            self.bar.close()
        dt = time.perf_counter() - self.t0
        print(f"[{self.label}] {taken} steps in {dt:.1f} s ({taken / max(dt, 1e-9):.0f} steps/s), "
              f"t = {sim.time:.4e} s", file=self.stream, flush=True)


# ------------------------------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from core.output import OutputFile, SeriesRecorder
    from core.registry import default_registry
    from core.scene import load_scene
    from core.simulation import Operation, Simulation

    registry = default_registry()
    scene = load_scene(args.scene, registry, args.set)
    out_path = Path(args.output) if args.output else Path(Path(args.scene).stem + ".h5")
    sim = Simulation(scene, registry)
    series = SeriesRecorder(sim, sim.steps_for(scene.output.series_interval))
    sim.add_operation(Operation("series", "reporter", series.sample, interval=series.interval))
    sim.keep_good_state(sim.steps_for(scene.output.good_state_interval))
    out = OutputFile(out_path, sim, series)
    solver = sim.components.get("flow_solver")
    run_cfg = scene.run
    flush_every = scene.output.flush_interval

    def progress_cb(prog):
        def cb(s, taken, target):
            prog(s, taken, target)
            if taken % 100 == 0:
                out.maybe_flush(flush_every)
        return cb

    status = "failed"
    try:
        out.flush("running", fields=False)
        if run_cfg.warmup.enabled and hasattr(solver, "steady_state"):
            w = run_cfg.warmup
            reached = {"steady": False}
            pred = solver.steady_state(w.tolerance)

            def until(s):
                reached["steady"] = pred(s)
                return reached["steady"]

            prog = Progress("warm-up", None, run_cfg.progress_interval)
            prog.eta = False  # the warm-up ends when the flow is steady: no ETA
            n = sim.run(until=until, check_interval=sim.steps_for(w.check_interval), roles=("fluid", "reporter"),
                        max_steps=sim.steps_for(w.max_time), on_progress=progress_cb(prog))
            prog.close(sim, n)
            out.attrs["warmup_steps"] = n
            out.attrs["warmup_time"] = n * scene.units.time_step
            out.attrs["warmup_converged"] = reached["steady"]
            print(f"warm-up: {'steady' if reached['steady'] else 'NOT steady'} after {n} steps "
                  f"({n * scene.units.time_step:.4e} s)", file=sys.stderr)
            if not reached["steady"]:
                raise SimulationError(f"the flow was not steady after run.warmup.max_time = {w.max_time:g} s "
                                      f"({n} steps); raise run.warmup.max_time or run.warmup.tolerance")
        if run_cfg.steps or run_cfg.duration or run_cfg.until_steady:
            until = solver.steady_state(run_cfg.warmup.tolerance) if run_cfg.until_steady else None
            target = run_cfg.steps or (sim.steps_for(run_cfg.duration) if run_cfg.duration else None)
            prog = Progress("run", target, run_cfg.progress_interval)
            n = sim.run(steps=run_cfg.steps or None, duration=run_cfg.duration or None, until=until,
                        check_interval=sim.steps_for(run_cfg.warmup.check_interval), on_progress=progress_cb(prog))
            prog.close(sim, n)
        status = "finished"
        out.flush(status)
    except KeyboardInterrupt:
        out.flush("interrupted")
        print(f"interrupted at step {sim.step}; {out_path} holds the state reached", file=sys.stderr)
        return 130
    except SimulationError as e:
        failed_at = sim.step
        sim.restore(sim.last_good)
        out.attrs["failed_at_step"] = failed_at
        out.attrs["failure"] = str(e)
        out.flush("failed")
        print(f"error: {e}\n{out_path} holds the last good state, at step {sim.step} (status 'failed')",
              file=sys.stderr)
        return 3
    d = sim.derived()
    print(f"wrote {out_path} ({sim.step} steps, {sim.wall_time:.1f} s wall): tau = {d.get('relaxation_time', 0):.4f}, "
          f"mean velocity {d.get('mean_velocity', 0):.4g} m/s, Re = {d.get('reynolds_number', 0):.3g}, "
          f"max lattice Mach {d.get('max_lattice_mach', 0):.3g}", file=sys.stderr)
    return 0


def cmd_plugins(args) -> int:
    from core.registry import default_registry
    reg = default_registry()
    rows = [{"kind": s.kind, "name": s.name, "provider": s.provider, "summary": s.summary,
             "citation": s.citation} for s in reg.all()]
    bench = [{"name": b.name, "provider": b.provider, "summary": b.summary} for b in reg.benchmarks.values()]
    if args.json:
        print(json.dumps({"components": rows, "benchmarks": bench}, indent=1))
        return 0
    kind = None
    for r in rows:
        if r["kind"] != kind:
            kind = r["kind"]
            print(f"{kind}:")
        print(f"  {r['name']:<16} [{r['provider']}]  {r['summary']}")
    if bench:
        print("bench targets:")
        for b in bench:
            print(f"  {b['name']:<16} [{b['provider']}]  {b['summary']}")
    return 0


def build_parser():
    from core.registry import default_registry
    p = argparse.ArgumentParser(prog="squeezelab", description="Simulate drug delivery by cell squeezing.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene (TOML, SI units)")
    r.add_argument("scene", help="scene file, e.g. scenes/channel.toml")
    r.add_argument("-o", "--output", help="HDF5 output file (default: <scene name>.h5)")
    r.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scene value by its TOML path, e.g. --set geometry.constriction_width=4.8e-6")
    r.set_defaults(func=cmd_run)

    pl = sub.add_parser("plugins", help="list every registered component")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=cmd_plugins)

    reg = default_registry()
    b = sub.add_parser("bench", help="benchmarks (speed is measured here, never in tests)")
    bsub = b.add_subparsers(dest="target", required=True)
    for spec in reg.benchmarks.values():
        bp = bsub.add_parser(spec.name, help=spec.summary)
        spec.add_arguments(bp)
        bp.set_defaults(func=spec.run)
    for spec in reg.commands.values():
        cp = sub.add_parser(spec.name, help=spec.summary)
        spec.add_arguments(cp)
        cp.set_defaults(func=spec.run)
    return p


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
