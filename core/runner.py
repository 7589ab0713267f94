"""One run of a scene: warm-up, main run (or a component's own protocol), output.

``Runner`` is what ``squeezelab run`` uses and what sweeps (``reproduce``) reuse in other processes.
A component may take over the main run by providing ``drive(runner)``: the squeeze reporter does, to
iterate the body force until the cell's average velocity hits its target. Components with ``finish(sim)``
are called once the run is over (post-processing such as the drug loading over 30 s).

Checkpoints. Every flush of the output (``output.flush_interval``), an interruption and a failure write
/checkpoint: the snapshot of every component, the last good state, and where the run stands (its
*position*: the phase, the stage and its first step, the state of the stage's stop check, the driver's
own state, the recorders' lengths and the output attributes). Checkpoints are taken at step boundaries
(``Simulation.run``'s ``after_step``, not inside the stop check), after the reporters and the stage's stop
check of that step, so every ``due(step)`` picks up where it left off; Ctrl-C only asks the run to stop at the next boundary. ``Runner.resume(OUT.h5)`` rebuilds the
run from the file and ``run()`` continues it: the same operations at the same steps, so the result is
bit-identical to a run straight through (with the same NUMBA_NUM_THREADS: the threaded membrane and
coupling kernels sum per-thread buffers, whose order depends on the thread count; and with kernels that came
the same way, compiled or loaded from the cache, core.kernel_cache).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

from core import console
from core.errors import SceneError, SimulationError
from core.simulation import ROLES, Operation, Simulation

CHECKPOINT_FORMAT = 1
COMPILE_NOTICE_S = 3.0
"""A stage's first step that takes longer than this (wall seconds) is said to be compiling the kernels."""


class Progress:
    """A progress bar on a terminal, plain log lines every few seconds otherwise."""

    def __init__(self, label: str, total: int | None, log_interval: float = 5.0, stream=None, plain: bool = False):
        self.stream = stream or sys.stderr
        self.label = label
        self.total = total
        self.log_interval = log_interval
        self.t0 = time.perf_counter()
        self.last_log = self.t0
        self.bar = None
        self.taken0 = 0
        self.eta = True
        if self.stream.isatty() and not plain:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, desc=label, unit="step", file=self.stream, dynamic_ncols=True,
                                mininterval=0.5)
            except ImportError:  # pragma: no cover - tqdm is a dependency
                self.bar = None

        self._first_done = threading.Event()
        self._compile_said = False
        self._said_lock = threading.Lock()
        threading.Thread(target=self._watch_first_step, daemon=True).start()

    def _say(self, msg: str):
        try:
            if self.bar is not None:
                self.bar.write(msg, file=self.stream)
            else:
                print(msg, file=self.stream, flush=True)
        except ValueError:                # the stage ended and closed its stream meanwhile
            pass

    def _watch_first_step(self):
        """A first step that takes long is numba compiling the kernels (37 s for the study's case on a first
        run): say so, and again every 10 s, so that a first run is not silent."""
        wait = COMPILE_NOTICE_S
        while not self._first_done.wait(wait):
            with self._said_lock:
                if self._first_done.is_set():
                    return
                self._compile_said = True
                self._say(f"[{self.label}] step 1 still running after {time.perf_counter() - self.t0:.0f} s: numba "
                          "is compiling the kernels (on a first run only; they are cached for the next ones)")
            wait = 10.0

    def __call__(self, sim, taken: int, target: int | None):
        if taken == 1 and not self._first_done.is_set():
            with self._said_lock:
                self._first_done.set()
                said = self._compile_said
            if said:
                self._say(f"[{self.label}] kernels compiled: step 1 took {time.perf_counter() - self.t0:.0f} s")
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
        self._first_done.set()
        if self.bar is not None:
            self.bar.close()
        dt = time.perf_counter() - self.t0
        print(f"[{self.label}] {taken} steps in {dt:.1f} s ({taken / max(dt, 1e-9):.0f} steps/s), "
              f"t = {sim.time:.4e} s", file=self.stream, flush=True)


def _changed_paths(a: dict, b: dict, prefix: str = "") -> list[str]:
    """The TOML paths whose values differ between two scene dicts."""
    out = []
    for k in sorted(set(a) | set(b)):
        path = f"{prefix}{k}"
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _changed_paths(va, vb, path + ".")
        elif va != vb:
            out.append(path)
    return out


STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
"""Signals that stop a run at the end of the step under way, writing the state reached (exit 128 + the
signal's number: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)."""
INTERRUPTED_EXIT_CODES = tuple(128 + int(s) for s in STOP_SIGNALS)
"""Exit codes of ``Runner.execute`` for a run stopped by one of STOP_SIGNALS: a sweep stops at them."""


class Runner:
    """Builds the simulation and its recorders for one scene and runs it to the end."""

    def __init__(self, scene, registry, out_path, quiet: bool = False):
        from core.output import MeshRecorder, OutputFile, SeriesRecorder
        self.scene = scene
        self.quiet = quiet
        self.case = ""
        """A name the log lines and plain progress lines start with (a sweep's case; '' for a single run)."""
        self.progress_interval = scene.run.progress_interval
        """Wall-clock seconds between two plain progress lines (run.progress_interval unless a caller sets it)."""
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
        # where the run stood when the good state was kept (right after it, in the same reporter pass)
        sim.add_operation(Operation("keep-good-position", "reporter", self._keep_good_position,
                                    interval=sim.steps_for(o.good_state_interval)))
        self.out = OutputFile(self.out_path, sim, self.series, self.meshes if self.meshes else None)
        self.solver = sim.components.get("flow_solver")
        self.stages: list[tuple[str, int, float]] = []
        """(label, steps, wall seconds) of every stage run so far."""
        self.stage_operation_time: list[dict] = []
        """``sim.operation_time`` (cumulative) at the end of each stage of ``stages``: with ``sim.profile``
        on, the time of each operation within a stage is the difference to the stage before."""
        # the position of the run (what a checkpoint records besides the components' snapshots)
        self.phase = "start"
        """'start', 'warm-up', 'main' (run.steps/duration/until_steady) or 'drive' (a component's drive)."""
        self.driver_index: int | None = None
        self.driver_state = None
        """A driver sets it to a callable returning where it stands (a tree: dicts, lists, arrays, scalars);
        ``resumed_driver_state()`` gives that back in a resumed run."""
        self.rewinds = 0
        self._stage: dict | None = None
        self._resume: dict | None = None
        self._stop_requested = False
        self._stopped_at: int | None = None
        self.good_position = self.position(checked=False)
        """The position that goes with ``sim.last_good``."""

    # stages ----------------------------------------------------------------------------------------
    def stage(self, label: str, *, steps=None, duration=None, until=None, check_interval: int = 1,
              roles=ROLES, max_steps=None, eta: bool = True, until_state: dict | None = None) -> int:
        """Run one stage with a progress display; returns its number of steps. The stop check ``until``
        runs every ``check_interval`` steps counted from the stage's first step; ``until_state`` is the
        check's own state (a dict of scalars), kept in checkpoints. The output (with a checkpoint) is
        rewritten every output.flush_interval s. In a resumed run the stage the checkpoint was taken in
        goes on from where it stopped."""
        sim = self.sim
        limits = [n for n in (steps, sim.steps_for(duration) if duration else None, max_steps) if n]
        total = min(limits) if limits else None
        if total is None and until is None:
            raise SceneError("run", None, "no stop condition: give steps, duration or a steadiness criterion")
        start, checked = sim.step, True
        resume = self._resume_stage(label)
        if resume is not None:
            start, checked = resume["start"], resume["checked"]
            if until_state is not None:
                until_state.update(resume["until_state"] or {})
        self._stage = {"label": label, "start": start, "until_state": until_state, "keeps": "reporter" in roles}
        done = sim.step - start

        def check_due(s) -> bool:
            return until is not None and s.step > start and (s.step - start) % check_interval == 0

        if not checked and check_due(sim) and until(sim):    # the check the checkpoint was taken before
            return done

        def stop_check(s) -> bool:
            return check_due(s) and until(s)

        remaining = None if total is None else total - done
        if remaining is not None and remaining <= 0:
            return done
        stream = open(os.devnull, "w") if self.quiet or console.verbosity() < console.NORMAL else None
        prog = Progress(f"{self.case} {label}".strip(), remaining, self.progress_interval, stream=stream,
                        plain=bool(self.case))
        prog.eta = eta
        taken = {"n": 0}

        def cb_count(s, t, tgt):
            taken["n"] = t
            prog(s, t, tgt)

        t0 = time.perf_counter()
        try:
            n = sim.run(steps=remaining, until=stop_check if until is not None else None, check_interval=1,
                        roles=roles, on_progress=cb_count, after_step=self._at_boundary)
        finally:
            self.stages.append((label, taken["n"], time.perf_counter() - t0))
            self.stage_operation_time.append(dict(sim.operation_time))    # cumulative (``sim.profile``)
            prog.close(sim, taken["n"])
            if stream is not None:
                stream.close()
        return done + n

    @property
    def stage_label(self) -> str:
        """The label of the stage under way (or last run): 'warm-up', 'run', 'passage 2', ..."""
        return self._stage["label"] if self._stage is not None else ""

    def _at_boundary(self, sim):
        """After a step, its reporters and the stage's stop check: a consistent state. Stop here when asked
        (Ctrl-C, ``on_step``), else flush the output with a checkpoint when output.flush_interval has passed:
        preferably at a step where the good state was just kept, which the checkpoint then shares."""
        try:
            self.on_step(sim)
            if self._stop_requested:
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            self._stopped_at = sim.step          # a checkpoint of this very state can be written
            raise
        interval = self.scene.output.flush_interval
        waited = self.out.seconds_since_flush()
        if waited >= interval:
            shared = sim.last_good["step"] == sim.step and self.good_position["stage"] is not None \
                and self.good_position["stage"]["label"] == self._stage["label"]
            if shared or not self._stage["keeps"] or waited >= 2 * interval:
                self.out.flush("running", fields=False, checkpoint=self.checkpoint())

    def on_step(self, sim):
        """Called at every step boundary of every stage (after the stage's stop check); nothing by default.
        A subclass may raise KeyboardInterrupt here: the run then stops as on Ctrl-C."""

    def warm_up(self, roles=("fluid", "reporter"), label: str = "warm-up") -> int:
        """Run the flow alone until steady (run.warmup); an error if it is not steady in max_time."""
        w = self.scene.run.warmup
        reached = {"steady": False}
        pred = self.solver.steady_state(w.tolerance)

        def until(s):
            reached["steady"] = pred(s)
            return reached["steady"]

        n = self.stage(label, until=until, check_interval=self.sim.steps_for(w.check_interval), roles=roles,
                       max_steps=self.sim.steps_for(w.max_time), eta=False, until_state=getattr(pred, "state", None))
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
        self.rewinds += 1

    def log(self, msg: str):
        if not self.quiet:
            console.info(f"[{self.case}] {msg}" if self.case else msg)

    # the whole run ---------------------------------------------------------------------------------
    def run(self) -> str:
        """Warm-up and main run; returns the final status ('finished'). Raises SimulationError or
        KeyboardInterrupt after writing the output (see ``execute`` for the handling ``run`` uses).
        A resumed runner (``Runner.resume``) skips what was done before its checkpoint."""
        sim, run_cfg = self.sim, self.scene.run
        resumed = self._resume["phase"] if self._resume is not None else "start"
        if self._resume is None:
            self.out.flush("running", fields=False, checkpoint=self.checkpoint())
        if resumed in ("start", "warm-up") and run_cfg.warmup.enabled and hasattr(self.solver, "steady_state"):
            self.phase = "warm-up"
            n = self.warm_up()
            self.out.attrs.update(warmup_steps=n, warmup_time=n * self.scene.units.time_step, warmup_converged=True)
        drivers = self._drivers()
        if run_cfg.steps or run_cfg.duration or run_cfg.until_steady:
            self.phase = "main"
            until = self.solver.steady_state(run_cfg.warmup.tolerance) if run_cfg.until_steady else None
            self.stage("run", steps=run_cfg.steps or None, duration=run_cfg.duration or None, until=until,
                       check_interval=sim.steps_for(run_cfg.warmup.check_interval),
                       until_state=getattr(until, "state", None))
        elif drivers:
            first = self._resume["driver"] if resumed == "drive" else 0
            for i, d in enumerate(drivers):
                if i < first:
                    continue
                self.phase, self.driver_index, self.driver_state = "drive", i, None
                self.out.attrs.update(d.drive(self) or {})
                self.driver_state = None
        self._resume = None
        self.phase = "finish"
        for c in sim.all_components():      # post-processing at the end of the run (e.g. drug loading)
            if hasattr(c, "finish"):
                c.finish(sim)
        self.out.flush("finished")
        return "finished"

    def has_work(self) -> bool:
        """The scene asks for something to run: a warm-up, a stop condition of the main run (steps, duration,
        until_steady) or a component that drives its own protocol (e.g. the squeeze passage)."""
        run = self.scene.run
        warmup = run.warmup.enabled and hasattr(self.solver, "steady_state")
        return bool(warmup or run.steps or run.duration or run.until_steady or self._drivers())

    def describe(self) -> str:
        """``Simulation.describe`` and the run's protocol: the warm-up, then the main run or the drivers."""
        run, plan = self.scene.run, []
        if run.warmup.enabled and hasattr(self.solver, "steady_state"):
            plan.append(f"warm-up of the flow alone until steady (tolerance {run.warmup.tolerance:g}, at most "
                        f"{run.warmup.max_time:g} s)")
        if run.steps or run.duration or run.until_steady:
            stops = [f"{run.steps} steps"] * bool(run.steps) + [f"{run.duration:g} s"] * bool(run.duration) + \
                ["until steady"] * run.until_steady
            plan.append("main run: " + ", ".join(stops) + " (the first reached)")
        else:
            plan += [f"{type(d).__name__}.drive (a component's own protocol)" for d in self._drivers()]
        plan += [f"{type(c).__name__}.finish (after the run)" for c in self.sim.all_components() if hasattr(c, "finish")]
        return self.sim.describe() + "\nthe run:\n" + "\n".join(f"  {i}. {p}" for i, p in enumerate(plan, 1))

    def _drivers(self) -> list:
        """The components that drive their own protocol (``drive(runner)``, e.g. the squeeze passage)."""
        return [c for c in self.sim.all_components() if hasattr(c, "drive")]

    def execute(self) -> int:
        """``run()`` with the exit codes of ``squeezelab run``: 0, 3 (failure; last good state written),
        130 (interrupted; the state reached written; 143 for SIGTERM, 129 for SIGHUP, handled the same). The
        first Ctrl-C stops the run at the end of the step under way (a second one at once); the file then holds a checkpoint to resume from."""
        sim = self.sim
        previous = {}
        stopped_by = {"signal": signal.SIGINT}
        if threading.current_thread() is threading.main_thread():
            def on_signal(signum, frame):
                stopped_by["signal"] = signum
                if self._stop_requested:
                    raise KeyboardInterrupt
                self._stop_requested = True
                print(f"stopping at the end of this step ({signal.Signals(signum).name}; Ctrl-C again to stop at "
                      "once)", file=sys.stderr, flush=True)
            # SIGTERM (schedulers, `timeout`) and SIGHUP (a closed terminal) stop the run as Ctrl-C does
            for sig in STOP_SIGNALS:
                previous[sig] = signal.signal(sig, on_signal)
        try:
            self.run()
        except KeyboardInterrupt:
            consistent = self._stopped_at == sim.step      # stopped at a step boundary, not inside a step
            checkpoint = self.checkpoint() if consistent else self.good_checkpoint()
            self.out.flush("interrupted", checkpoint=checkpoint)
            if checkpoint is None:
                note = " (no checkpoint: it was interrupted inside a step, after a rewind)"
            else:
                note = (" and a checkpoint of it" if consistent else
                        f" and a checkpoint of the last good state (step {checkpoint['step']})") + \
                    f": continue with `squeezelab run --resume {self.out_path}`"
            name = signal.Signals(stopped_by["signal"]).name
            print(f"interrupted ({name}) at step {sim.step}; {self.out_path} holds the state reached{note}",
                  file=sys.stderr)
            return 128 + int(stopped_by["signal"])
        except SimulationError as e:
            failed_at = sim.step
            checkpoint = self.good_checkpoint()
            sim.restore(sim.last_good)
            self.out.attrs["failed_at_step"] = failed_at
            self.out.attrs["failure"] = str(e)
            self.out.attrs["failure_outcome"] = e.outcome          # 'blew up' or 'lost physics' (core.errors)
            self.out.flush("failed", checkpoint=checkpoint)
            print(f"error: {e}\n{self.out_path} holds the last good state, at step {sim.step} (status 'failed')",
                  file=sys.stderr)
            return 3
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.out.close()
        return 0

    # checkpoints -----------------------------------------------------------------------------------
    def position(self, checked: bool = True) -> dict:
        """Where the run stands now (a tree for the checkpoint). ``checked``: the stage's stop check of this
        step has been done (at a step boundary), or not yet (in the reporters, where the good state is kept)."""
        st = self._stage
        if st is not None:
            st = {"label": st["label"], "start": st["start"],
                  "until_state": dict(st["until_state"]) if st["until_state"] is not None else None}
        return {"phase": self.phase, "driver": self.driver_index, "stage": st, "checked": checked,
                "driver_state": self.driver_state() if self.driver_state is not None else None,
                "series_samples": len(self.series.time), "mesh_snapshots": len(self.meshes.time),
                "mesh_layout": self.meshes.layout(), "attrs": dict(self.out.attrs), "rewinds": self.rewinds}

    def _keep_good_position(self, sim):
        self.good_position = self.position(checked=False)

    def _checkpoint(self, state: dict, position: dict) -> dict:
        import numba
        return {"format": CHECKPOINT_FORMAT, "numba_threads": int(numba.get_num_threads()),
                "scene_source": self.sim.scene.source,
                "step": state["step"], "phase": position["phase"],
                "stage": position["stage"]["label"] if position["stage"] else "",
                "components": [f"{type(c).__module__}.{type(c).__qualname__}" for c in self.sim.all_components()],
                "wall_time": self.sim.wall_time, "state": state, "position": position,
                "good_state": self.sim.last_good, "good_position": self.good_position}

    def checkpoint(self) -> dict:
        """The checkpoint of the state now (taken at a step boundary, or between stages)."""
        return self._checkpoint(self.sim.snapshot(), self.position(checked=True))

    def good_checkpoint(self) -> dict | None:
        """A checkpoint of the last good state (a failed run, or one stopped in the middle of a step); None
        when the run was rewound since (the recorders no longer hold what was recorded up to it)."""
        if self.good_position["rewinds"] != self.rewinds:
            return None
        return self._checkpoint(self.sim.last_good, self.good_position)

    def resumed_driver_state(self):
        """For a component's ``drive``: the state it kept in ``driver_state`` when the checkpoint this run
        resumes from was taken (once), or None (a fresh start)."""
        res = self._resume
        if res is None or res["phase"] != "drive" or res["driver"] != self.driver_index:
            return None
        state, res["driver_state"] = res["driver_state"], None
        return state

    def _resume_stage(self, label: str) -> dict | None:
        res = self._resume
        if res is None or res["stage"] is None:
            return None
        st = res["stage"]
        if st["label"] != label:
            raise RuntimeError(f"the checkpoint was taken in stage {st['label']!r}, but the resumed run reached "
                               f"{label!r} first")
        res["stage"] = None
        return {"start": st["start"], "checked": res["checked"], "until_state": st["until_state"]}

    @classmethod
    def resume(cls, path, registry, out_path=None, quiet: bool = False, overrides=()) -> "Runner":
        """A runner that continues the run of the output file ``path`` from its checkpoint (the scene is
        the file's /scene); ``run()``/``execute()`` then write to ``out_path`` (default: ``path``).
        ``overrides`` (``PATH=VALUE``) change settings that may change mid-run (``mid_run`` fields: stop
        conditions, failure thresholds); any other change is refused, naming it. SceneError when the file
        cannot be resumed (not an output, finished, no checkpoint)."""
        import tomllib

        import h5py
        import numba

        from core.checkpoint import read_tree
        from core.scene import changed_settings, load_scene, mid_run_settings
        path = Path(path)
        if not path.is_file():
            raise SceneError("--resume", str(path), "file not found")
        try:
            h5 = h5py.File(path, "r")
        except OSError as e:
            raise SceneError("--resume", str(path), f"is not a readable HDF5 file ({e})") from None
        with h5:
            status = h5.attrs.get("status", "")
            status = status.decode() if isinstance(status, bytes) else str(status)
            if "scene" not in h5:
                raise SceneError("--resume", str(path), "is not a squeezelab output file (no /scene)")
            if status == "finished":
                raise SceneError("--resume", str(path), "is a finished run (status 'finished'): there is nothing "
                                 "to resume")
            if "checkpoint" not in h5:
                raise SceneError("--resume", str(path), f"holds no checkpoint (/checkpoint; status '{status}'), so "
                                 "it cannot be resumed: run the scene again")
            ck = read_tree(h5["checkpoint"])
            if ck.get("format") != CHECKPOINT_FORMAT:
                raise SceneError("--resume", str(path), f"has a checkpoint of format {ck.get('format')!r}; this "
                                 f"version reads format {CHECKPOINT_FORMAT}")
            text = h5["scene"][()].decode()
            taken = ck.get("scene_source")
            if taken is not None and taken != text:
                changed = _changed_paths(tomllib.loads(taken), tomllib.loads(text))
                raise SceneError("--resume", str(path), "has a /scene that differs from the one its checkpoint was "
                                 f"taken with ({', '.join(changed) or 'formatting only'}): resuming would mix two "
                                 "sets of parameters; run the edited scene from the start instead")
            scene = load_scene(tomllib.loads(text), registry)
            changes = []
            if overrides:
                changed = load_scene(tomllib.loads(text), registry, list(overrides))
                changes = changed_settings(scene, changed)
                refused = [c[0] for c in changes if not c[1]]
                if refused:
                    raise SceneError("--set", ", ".join(refused), "cannot change when a run is resumed (its state so "
                                     "far was computed with the old value; run the scene again with it). Settings "
                                     "that can: " + ", ".join(mid_run_settings(scene)))
                scene = changed
            runner = cls(scene, registry, out_path if out_path is not None else path, quiet=quiet)
            names = [f"{type(c).__module__}.{type(c).__qualname__}" for c in runner.sim.all_components()]
            if list(ck["components"]) != names:
                raise SceneError("--resume", str(path), "has a checkpoint of other components than its scene builds "
                                 "now (written by another version of squeezelab or its plugins?)")
            threads = int(numba.get_num_threads())
            if ck["numba_threads"] != threads:
                print(f"warning: {path} was written with NUMBA_NUM_THREADS={ck['numba_threads']}, this run has "
                      f"{threads} threads: the threaded kernels then sum in another order and the result is not "
                      "bit-identical to a run straight through (set NUMBA_NUM_THREADS="
                      f"{ck['numba_threads']} for that)", file=sys.stderr, flush=True)
            pos = ck["position"]
            runner.series.load(h5["series"], pos["series_samples"])
            runner.meshes.load(h5.get("meshes"), pos["mesh_snapshots"], pos["mesh_layout"])
        sim = runner.sim
        sim.restore(ck["state"])
        sim.last_good = ck["good_state"]
        sim.wall_time = ck["wall_time"]
        runner.good_position = ck["good_position"]
        runner.out.attrs = dict(pos["attrs"])
        if changes:
            said = "; ".join(f"{p} {old!r} -> {new!r} at step {sim.step}" for p, _, old, new in changes)
            before = runner.out.attrs.get("resume_changes", "")
            runner.out.attrs["resume_changes"] = f"{before}; {said}" if before else said
            runner.log(f"changed on resume: {said}")
        runner.rewinds = pos["rewinds"]
        runner.phase = pos["phase"]
        runner._resume = pos
        runner.log(f"resuming {path} at step {sim.step} ({pos['phase']}"
                   + (f", {pos['stage']['label']}" if pos["stage"] else "") + ")")
        return runner
