"""A cell squeezing through the channel's constriction: what the squeeze reporter reads.

Records the centre velocity, the axial length D and the height H of the cell (its extents in x and
y, the study's Fig. 1(d)), the smallest vertex-wall distance, and when the centroid passes x_s, x_m
(the constriction's middle) and x_e. The average cell velocity has two readings: "transit", (x_e - x_s)
over the time between those two crossings, and "passage", the centroid's travel from the passage's start
(x_0) to the last sample over that time (the study: "the distance passed by the cell during squeezing
time"). A crossing's time is interpolated between the two samples around it. Beside these, the transit
velocity of the cell's volume: the same reading by the centroid of the enclosed volume (the centroid above is
the vertex mean, as on the study's platform; in the slit the vertices on the walls hold it back).
``passed()`` reads the study's stop rule: the rearmost cell vertex is past x_e (plus a margin; the state
there is the study's x_f).

The reporter only reads. The passage and the velocity targeting that decide when to stop, rewind and
rescale the force are the run protocol ``squeeze-passage`` (plugins/protocols.py), which uses these
readings (core.protocols.PassageReporter).
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core.errors import BLEW_UP, SceneError, SimulationError
from core.scene import positive, quantity
from core.simulation import Observable, Operation
from flowsolvers.wall_distance import smallest_wall_distance


@attrs.frozen(kw_only=True)
class SqueezeConfig:
    MOVED = {k: f"[protocol] {k} (with [components] protocol = \"squeeze-passage\")"
             for k in ("target_velocity", "velocity_tolerance", "max_iterations", "max_passage_time", "exit_margin")}
    """Keys this table had before the passage moved to the run protocol (plugins/protocols.py)."""

    sample_interval: float = quantity(1e-7, "time", "time between two checks of the crossings (and of the passage's "
                                      "end)", check=positive)


class SqueezeObservables:
    def __init__(self, cfg: SqueezeConfig, context):
        self.model = context.component("membrane_model")
        self.geometry = context.component("flow_solver").geometry
        d = self.geometry.description
        if "constriction_start" not in d:
            raise SceneError("components.reporter", "squeeze", "needs the 'channel' geometry (a constriction)")
        self.units = context.units
        dx = self.units.grid_spacing
        ox = self.geometry.origin[0]
        # constriction ends in lattice x coordinates
        self.x_s = (d["constriction_start"] - ox) / dx
        self.x_e = (d["constriction_end"] - ox) / dx
        self.interval = self.units.steps(cfg.sample_interval)
        self.x_m = 0.5 * (self.x_s + self.x_e)
        self.cfg = cfg
        self.cell = self.model.membranes[0]
        self.crossing = {"x_s": None, "x_m": None, "x_e": None}
        self.volume_crossing = {"x_s": None, "x_e": None}
        """The same by the centroid of the cell's volume (Membrane.volume_centroid), and its last sample."""
        self.volume_latest = None
        self.release = None
        """(time s, centroid x lattice) at the passage's start; ``latest``: the same at the last sample."""
        self.latest = None

    def velocity(self) -> float:
        return float(self.cell.v[:, 0].mean())

    def axial_length(self) -> float:
        return float(np.ptp(self.cell.x[:, 0]))

    def height(self) -> float:
        return float(np.ptp(self.cell.x[:, 1]))

    def depth(self) -> float:
        return float(np.ptp(self.cell.x[:, 2]))

    def min_wall_distance(self) -> float:
        """Smallest distance (m) of any membrane vertex to the walls."""
        return min(smallest_wall_distance(self.geometry, m.x, self.model.origin, self.model.units.grid_spacing)
                   for m in self.model.membranes)

    def passed(self, margin: float = 0.0) -> bool:
        """The study's stop rule: the whole cell has left the constriction (plus ``margin``, lattice units)."""
        return float(self.cell.x[:, 0].min()) > self.x_e + margin

    def start_passage(self, sim):
        """A passage starts from the state now (x_0): the crossings of a passage before are forgotten."""
        self.crossing = {k: None for k in self.crossing}
        self.volume_crossing = {k: None for k in self.volume_crossing}
        self.release = self.latest = (sim.time, self.centroid_x())
        self.volume_latest = (sim.time, float(self.cell.volume_centroid()[0]))
        sim.notify("mark", label="x_0")

    def where(self) -> str:
        """The centroid's position in words (for a message)."""
        return f"centroid at {self.centroid_x() * self.units.grid_spacing + self.geometry.origin[0]:.3g} m"

    def centroid_x(self) -> float:
        return float(self.cell.centroid()[0])

    def sample(self, sim):
        """Record the crossings of x_s, x_m and x_e: the time at which the centroid reached each, interpolated
        linearly between this sample and the one before (a sample's time alone resolves the transit, about
        900 samples at V2 on 0.5 um, only to a sample)."""
        cx = self.centroid_x()
        before, self.latest = self.latest, (sim.time, cx)
        for key in _record_crossings(self.crossing, self._ends(), before, self.latest):
            sim.notify("mark", label=key)
        vx = float(self.cell.volume_centroid()[0])
        before, self.volume_latest = self.volume_latest, (sim.time, vx)
        _record_crossings(self.volume_crossing, self._ends(), before, self.volume_latest)
        if not np.isfinite(cx):
            raise SimulationError(f"at step {sim.step}: the cell blew up (NaN positions); lower units.time_step "
                                  "or the driving force", BLEW_UP)

    def _ends(self) -> dict:
        return {"x_s": self.x_s, "x_m": self.x_m, "x_e": self.x_e}

    def snapshot(self) -> dict:
        """The crossing times of the passage under way, its start and its last sample."""
        return {"crossing": dict(self.crossing), "release": self.release, "latest": self.latest,
                "volume_crossing": dict(self.volume_crossing), "volume_latest": self.volume_latest}

    def restore(self, snap: dict):
        self.crossing = dict(snap["crossing"])
        self.release, self.latest = snap.get("release"), snap.get("latest")
        if "volume_crossing" in snap:
            self.volume_crossing = dict(snap["volume_crossing"])
            self.volume_latest = snap.get("volume_latest")
        else:
            # a checkpoint written before the volume's reading existed: an end its centroid has passed already
            # was crossed unrecorded (NaN: the reading is not measured in this passage); the others are to come
            vx = float(self.cell.volume_centroid()[0])
            ends = self._ends()
            self.volume_crossing = {k: (math.nan if vx >= ends[k] else None) for k in ("x_s", "x_e")}
            self.volume_latest = None

    def average_velocity(self, reading: str = "transit") -> float:
        """m/s, 0 until measured. "transit": (x_e - x_s) / (time between the centroid passing x_s and x_e);
        "passage": the centroid's travel from the passage's start to the last sample over that time; "volume":
        the transit reading by the centroid of the cell's volume (NaN where a run resumed from a checkpoint
        written before that reading existed had its volume's centroid past x_s or x_e already)."""
        if reading == "volume":
            ts, te = self.volume_crossing["x_s"], self.volume_crossing["x_e"]
            if (ts is not None and math.isnan(ts)) or (te is not None and math.isnan(te)):
                return math.nan              # resumed from a checkpoint without it, past an end (restore)
            if ts is None or te is None or te <= ts:
                return 0.0
            return (self.x_e - self.x_s) * self.units.grid_spacing / (te - ts)
        if reading == "passage":
            if self.release is None or self.latest is None or self.latest[0] <= self.release[0]:
                return 0.0
            return (self.latest[1] - self.release[1]) * self.units.grid_spacing / (self.latest[0] - self.release[0])
        ts, te = self.crossing["x_s"], self.crossing["x_e"]
        if ts is None or te is None or te <= ts:
            return 0.0
        return (self.x_e - self.x_s) * self.units.grid_spacing / (te - ts)

    def operations(self):
        return [Operation("squeeze-crossings", "reporter", self.sample, interval=self.interval)]

    def observables(self):
        dx = self.units.grid_spacing
        return {
            "cell_velocity": Observable(self.velocity, "velocity", "centre velocity: mean x-velocity of the cell's "
                                                                   "vertices"),
            "cell_axial_length": Observable(self.axial_length, "length", "D: extent of the cell in x"),
            "cell_height": Observable(self.height, "length", "H: extent of the cell in y"),
            "cell_depth": Observable(self.depth, "length", "extent of the cell in z"),
            "min_wall_distance": Observable(lambda: self.min_wall_distance() / dx, "length",
                                            "smallest vertex-wall distance"),
        }

    def summary(self) -> list[str]:
        """Both readings, each named: with ``protocol.velocity_reading = "passage"`` the target is for the second,
        and the transit reading alone, as this line gave before, read like a missed target."""
        line = f"average cell velocity {self.average_velocity():.4g} m/s over the constriction (transit)"
        passage = self.average_velocity("passage")
        if passage > 0.0:
            line += f", {passage:.4g} m/s over the passage"
        volume = self.average_velocity("volume")
        if volume > 0.0:
            line += f"; the cell's volume: {volume:.4g} m/s over the constriction (its centroid's transit)"
        elif math.isnan(volume):
            line += ("; the cell's volume: not measured (resumed from a checkpoint written before that reading, "
                     "its centroid past x_s)")
        return [line]

    def derived(self):
        dx = self.units.grid_spacing
        ox = self.geometry.origin[0]
        out = {"x_s": self.x_s * dx + ox, "x_m": self.x_m * dx + ox, "x_e": self.x_e * dx + ox,
               "average_cell_velocity": self.average_velocity(),
               "passage_average_cell_velocity": self.average_velocity("passage"),
               "volume_centroid_average_cell_velocity": self.average_velocity("volume")}
        for k, t in self.crossing.items():
            out[f"time_at_{k}"] = t if t is not None else -1.0   # -1: not reached
        return out


def _record_crossings(crossing: dict, ends: dict, before, now) -> list[str]:
    """Enter in ``crossing`` the time each end in it (x_s, x_m, x_e: lattice x) was first reached, interpolated
    linearly between the samples ``before`` and ``now`` (time s, position); returns the ends reached now."""
    reached = []
    t_now, x_now = now
    for key in crossing:
        x = ends[key]
        if crossing[key] is None and x_now >= x:
            t = t_now
            if before is not None and before[1] < x and t_now > before[0]:
                t = before[0] + (x - before[1]) / (x_now - before[1]) * (t_now - before[0])
            crossing[key] = t
            reached.append(key)
    return reached


def make_squeeze(cfg, context):
    return SqueezeObservables(cfg, context)
