"""Checkpoints and resuming: where a run stands, written with every flush, and a run rebuilt from it.

A checkpoint (/checkpoint of the output file, core.checkpoint's trees) holds the snapshot of every
component, the last good state, and the run's *position*: the phase (the run protocol's), the stage and its
first step, whether the stage's stop check of that step was done, the state of that check, the protocol's
own position (``RunProtocol.position()``: e.g. the velocity targeting's passages), the recorders' lengths
and the output attributes. Checkpoints are taken at step boundaries (``Simulation.run``'s ``after_step``),
after the reporters and the stage's stop check of that step, so every ``due(step)`` picks up where it left
off.

``Runner.resume(OUT.h5)`` rebuilds the run from the file: the scene is the file's /scene, the components'
state and the recorders are restored, the protocol is told its position (``resume_at``), and the first
stage the protocol runs again, the one the checkpoint was taken in, goes on from the step it stopped at
(``Resumable.resumed_stage``). The result is bit-identical to a run straight through (same
NUMBA_NUM_THREADS, kernels that came the same way: compiled or loaded from the cache, core.kernel_cache).
"""
from __future__ import annotations

import sys
from pathlib import Path

from core.errors import SceneError
from core.threads import partitions

CHECKPOINT_FORMAT = 2
"""2: the run protocol's position replaced the driver state of format 1."""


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


def _refuse_a_stop_already_passed(changes: list, ck: dict, scene) -> None:
    """A --set run.steps or run.duration below what the main run ("run" stage) has already done: the resumed
    run would stop at once with more steps than it was given. Refused, naming what was done."""
    st = ck["position"].get("stage")
    if not st or st.get("label") != "run":
        return
    done = int(ck["step"]) - int(st["start"])
    dt = scene.units.time_step
    for path, _, _, new in changes:
        if path == "run.steps" and new and new < done:
            raise SceneError("run.steps", new, f"is below the {done} steps the main run has done: give at least "
                                               f"{done}, or resume without changing it")
        if path == "run.duration" and new and new < done * dt * (1 - 1e-12):
            raise SceneError("run.duration", new, f"is below the {done * dt:.6g} s the main run has done: give at "
                                                  "least that, or resume without changing it")


class Resumable:
    """The checkpoint side of ``core.runner.Runner``: its position, its checkpoints, and ``resume``."""

    def position(self, checked: bool = True) -> dict:
        """Where the run stands now (a tree for the checkpoint). ``checked``: the stage's stop check of this
        step has been done (at a step boundary), or not yet (in the reporters, where the good state is kept)."""
        st = self._stage
        if st is not None:
            st = {"label": st["label"], "start": st["start"],
                  "until_state": dict(st["until_state"]) if st["until_state"] is not None else None}
        return {"phase": self.phase, "stage": st, "checked": checked, "protocol": self.protocol.position(),
                "series_samples": len(self.series.time), "mesh_snapshots": len(self.meshes.time),
                "mesh_layout": self.meshes.layout(), "attrs": dict(self.out.attrs), "rewinds": self.rewinds}

    def _keep_good(self, sim):
        """Keep the good state and where the run stands (its position, the recorders' lengths) together. They
        were two operations: a second Ctrl-C between them left a checkpoint of one step's state with the
        position of the good state before, which resumed to series shorter than the straight run's."""
        self._holding_signals = True
        try:
            sim.last_good = sim.snapshot()
            self.good_position = self.position(checked=False)
        finally:
            self._holding_signals = False
        if self._interrupt_pending:
            self._interrupt_pending = False
            raise KeyboardInterrupt

    def keep_good_between_stages(self):
        """Keep the state now as the good state, with no stage under way: where a protocol has changed the state
        outside any stage (the velocity targeting's rewind to the warm-up's end and its rescaled flow). A
        failure or an interruption in the next stage, which keeps no good state of its own (a re-warm-up runs
        the fluid alone), then falls back here with a checkpoint: before, such a file had none, and `run
        --resume` refused it. Resumed from it, the protocol's position starts that stage afresh."""
        stage, self._stage = self._stage, None
        try:
            self._keep_good(self.sim)
        finally:
            self._stage = stage

    def _checkpoint(self, state: dict, position: dict) -> dict:
        return {"format": CHECKPOINT_FORMAT, "numba_threads": partitions(),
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

    def resumed_stage(self, label: str) -> dict | None:
        """For ``stage``: where the stage ``label`` stood when the checkpoint this run resumes from was taken
        (its first step, whether that step's stop check was done, the check's state), once; None otherwise."""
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
    def resume(cls, path, registry, out_path=None, quiet: bool = False, overrides=()):
        """A runner that continues the run of the output file ``path`` from its checkpoint (the scene is
        the file's /scene); ``run()``/``execute()`` then write to ``out_path`` (default: ``path``).
        ``overrides`` (``PATH=VALUE``) change settings that may change mid-run (``mid_run`` fields: stop
        conditions, failure thresholds); any other change is refused, naming it. SceneError when the file
        cannot be resumed (not an output, finished, no checkpoint)."""
        import tomllib

        import h5py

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
                    raise SceneError("--set/--unset", ", ".join(refused), "cannot change when a run is resumed "
                                     "(its state so far was computed with the old value; run the scene again with "
                                     "it). Settings that can: " + ", ".join(mid_run_settings(scene)))
                scene = changed
            _refuse_a_stop_already_passed(changes, ck, scene)
            runner = cls(scene, registry, out_path if out_path is not None else path, quiet=quiet)
            names = [f"{type(c).__module__}.{type(c).__qualname__}" for c in runner.sim.all_components()]
            if list(ck["components"]) != names:
                raise SceneError("--resume", str(path), "has a checkpoint of other components than its scene builds "
                                 "now (written by another version of squeezelab or its plugins?)")
            threads = partitions()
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
        runner.protocol.resume_at(pos["protocol"])
        runner._resume = pos
        runner.log(f"resuming {path} at step {sim.step} ({pos['phase']}"
                   + (f", {pos['stage']['label']}" if pos["stage"] else "") + ")")
        return runner
