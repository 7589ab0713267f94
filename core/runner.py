"""One run of a scene: warm-up, main run (or a component's own protocol), output.

``Runner`` is what ``squeezelab run`` uses and what sweeps (``reproduce``) reuse in other processes.
A component may take over the main run by providing ``drive(runner)``: the squeeze reporter does, to
iterate the body force until the cell's average velocity hits its target. Components with ``finish(sim)``
are called once the run is over (post-processing such as the drug loading over 30 s).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from core.errors import SimulationError
from core.simulation import ROLES, Operation, Simulation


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



class Runner:
    """Builds the simulation and its recorders for one scene and runs it to the end."""

    def __init__(self, scene, registry, out_path, quiet: bool = False):
        from core.output import MeshRecorder, OutputFile, SeriesRecorder
        self.scene = scene
        self.quiet = quiet
        self.out_path = Path(out_path)
        self.sim = sim = Simulation(scene, registry)
        self.series = SeriesRecorder(sim, sim.steps_for(scene.output.series_interval))
        sim.add_operation(Operation("series", "reporter", self.series.sample, interval=self.series.interval))
        o = scene.output
        self.meshes = MeshRecorder(sim, sim.steps_for(o.mesh_interval) if o.mesh_interval else 0, o.fluid_snapshots)
        if self.meshes:
            if o.mesh_interval:
                sim.add_operation(Operation("mesh-snapshots", "reporter", self.meshes.sample,
                                            interval=self.meshes.interval))
            sim.subscribe("mark", lambda s, label="": self.meshes.sample(s, label))
        sim.keep_good_state(sim.steps_for(o.good_state_interval))
        self.out = OutputFile(self.out_path, sim, self.series, self.meshes if self.meshes else None)
        self.solver = sim.components.get("flow_solver")
        self.stages: list[tuple[str, int, float]] = []
        """(label, steps, wall seconds) of every stage run so far."""

    # stages ----------------------------------------------------------------------------------------
    def stage(self, label: str, *, steps=None, duration=None, until=None, check_interval: int = 1,
              roles=ROLES, max_steps=None, eta: bool = True) -> int:
        """Run one stage with a progress display; the output is rewritten every output.flush_interval s."""
        stream = open("/dev/null", "w") if self.quiet else None
        target = steps or (self.sim.steps_for(duration) if duration else None) or max_steps
        prog = Progress(label, target, self.scene.run.progress_interval, stream=stream)
        prog.eta = eta
        flush_every = self.scene.output.flush_interval

        def cb(s, taken, tgt):
            prog(s, taken, tgt)
            if taken % 100 == 0:
                self.out.maybe_flush(flush_every)

        taken = {"n": 0}

        def cb_count(s, t, tgt):
            taken["n"] = t
            cb(s, t, tgt)

        t0 = time.perf_counter()
        try:
            n = self.sim.run(steps=steps, duration=duration, until=until, check_interval=check_interval,
                             roles=roles, max_steps=max_steps, on_progress=cb_count)
        finally:
            self.stages.append((label, taken["n"], time.perf_counter() - t0))
            prog.close(self.sim, taken["n"])
            if stream is not None:
                stream.close()
        return n

    def warm_up(self, roles=("fluid", "reporter"), label: str = "warm-up") -> int:
        """Run the flow alone until steady (run.warmup); an error if it is not steady in max_time."""
        w = self.scene.run.warmup
        reached = {"steady": False}
        pred = self.solver.steady_state(w.tolerance)

        def until(s):
            reached["steady"] = pred(s)
            return reached["steady"]

        n = self.stage(label, until=until, check_interval=self.sim.steps_for(w.check_interval), roles=roles,
                       max_steps=self.sim.steps_for(w.max_time), eta=False)
        self.log(f"{label}: {'steady' if reached['steady'] else 'NOT steady'} after {n} steps "
                 f"({n * self.scene.units.time_step:.4e} s)")
        if not reached["steady"]:
            raise SimulationError(f"the flow was not steady after run.warmup.max_time = {w.max_time:g} s "
                                  f"({n} steps); raise run.warmup.max_time or run.warmup.tolerance")
        return n

    def rewind(self, snap: dict):
        """Go back to a snapshot of the state and forget what was recorded after it."""
        self.sim.restore(snap)
        self.series.truncate(self.sim.time)
        self.meshes.truncate(self.sim.time)

    def log(self, msg: str):
        if not self.quiet:
            print(msg, file=sys.stderr, flush=True)

    # the whole run ---------------------------------------------------------------------------------
    def run(self) -> str:
        """Warm-up and main run; returns the final status ('finished'). Raises SimulationError or
        KeyboardInterrupt after writing the output (see ``execute`` for the handling ``run`` uses)."""
        sim, run_cfg = self.sim, self.scene.run
        self.out.flush("running", fields=False)
        if run_cfg.warmup.enabled and hasattr(self.solver, "steady_state"):
            n = self.warm_up()
            self.out.attrs.update(warmup_steps=n, warmup_time=n * self.scene.units.time_step, warmup_converged=True)
        drivers = [c for c in sim.all_components() if hasattr(c, "drive")]
        if run_cfg.steps or run_cfg.duration or run_cfg.until_steady:
            until = self.solver.steady_state(run_cfg.warmup.tolerance) if run_cfg.until_steady else None
            self.stage("run", steps=run_cfg.steps or None, duration=run_cfg.duration or None, until=until,
                       check_interval=sim.steps_for(run_cfg.warmup.check_interval))
        elif drivers:
            for d in drivers:
                self.out.attrs.update(d.drive(self) or {})
        for c in sim.all_components():      # post-processing at the end of the run (e.g. drug loading)
            if hasattr(c, "finish"):
                c.finish(sim)
        self.out.flush("finished")
        return "finished"

    def execute(self) -> int:
        """``run()`` with the exit codes of ``squeezelab run``: 0, 3 (failure; last good state written),
        130 (interrupted; the state reached written)."""
        sim = self.sim
        try:
            self.run()
        except KeyboardInterrupt:
            self.out.flush("interrupted")
            print(f"interrupted at step {sim.step}; {self.out_path} holds the state reached", file=sys.stderr)
            return 130
        except SimulationError as e:
            failed_at = sim.step
            sim.restore(sim.last_good)
            self.out.attrs["failed_at_step"] = failed_at
            self.out.attrs["failure"] = str(e)
            self.out.flush("failed")
            print(f"error: {e}\n{self.out_path} holds the last good state, at step {sim.step} (status 'failed')",
                  file=sys.stderr)
            return 3
        return 0
