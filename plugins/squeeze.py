"""A cell squeezing through the channel's constriction: observables, stop rule and velocity target.

Records the centre velocity, the axial length D and the height H of the cell (its extents in x and
y, the study's Fig. 1(d)), the smallest vertex-wall distance, and when the centroid passes x_s, x_m
(the constriction's middle) and x_e; the average cell velocity is (x_e - x_s) over the time between
those two crossings. ``passed(sim)`` is the study's stop rule: true once the rearmost cell vertex is
past x_e + exit_margin (the state there is the study's x_f).

With ``target_velocity`` the reporter runs the passage itself (``drive``): the study adjusts the body
force until the average velocity hits V1/V2/V3. We do the same by secant iteration on whole passages:
after each passage the state goes back to the end of the warm-up, the flow is scaled to the new force
(exact for Stokes flow, so the re-warm-up is short) and the passage is run again, until the average
velocity is within ``velocity_tolerance`` of the target. The first correction assumes V proportional to
the force; later ones use the secant through the last two passages.
"""
from __future__ import annotations

import attrs
import numpy as np

from core.errors import BLEW_UP, SceneError, SimulationError
from core.scene import in_range, non_negative, positive, quantity
from core.simulation import Observable, Operation


@attrs.frozen(kw_only=True)
class SqueezeConfig:
    sample_interval: float = quantity(1e-7, "time", "time between two checks of the crossings", check=positive)
    exit_margin: float = quantity(0.0, "length", "the run may stop once the rearmost vertex is this far past x_e",
                                  check=non_negative)
    target_velocity: float = quantity(0.0, "velocity", "average cell velocity over the constriction to reach by "
                                      "adjusting the body force (0: keep the scene's force, run one passage)",
                                      check=non_negative)
    velocity_tolerance: float = quantity(0.03, None, "relative tolerance of the average velocity",
                                         check=in_range(0.0, 0.5, lo_open=True))
    max_iterations: int = quantity(5, None, "passages tried to reach the target velocity", check=positive)
    max_passage_time: float = quantity(1e-3, "time", "give up when the cell has not passed after this long "
                                       "(stuck in the constriction)", check=positive)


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
        self.margin = cfg.exit_margin / dx
        self.interval = max(1, int(round(cfg.sample_interval / self.units.time_step)))
        self.x_m = 0.5 * (self.x_s + self.x_e)
        self.cfg = cfg
        self.cell = self.model.membranes[0]
        self.solver = context.component("flow_solver")
        self.crossing = {"x_s": None, "x_m": None, "x_e": None}
        self.iterations: list[tuple[float, float]] = []

    def velocity(self) -> float:
        return float(self.cell.v[:, 0].mean())

    def axial_length(self) -> float:
        return float(np.ptp(self.cell.x[:, 0]))

    def height(self) -> float:
        return float(np.ptp(self.cell.x[:, 1]))

    def min_wall_distance(self) -> float:
        """Smallest distance (m) of any membrane vertex to the walls."""
        return float(min(self.geometry.signed_distance(self.model.positions_si(m)).min() for m in self.model.membranes))

    def passed(self, sim=None) -> bool:
        """The study's stop rule: the whole cell has left the constriction (plus the margin)."""
        return float(self.cell.x[:, 0].min()) > self.x_e + self.margin

    def centroid_x(self) -> float:
        return float(self.cell.centroid()[0])

    def sample(self, sim):
        cx = self.centroid_x()
        for key, x in (("x_s", self.x_s), ("x_m", self.x_m), ("x_e", self.x_e)):
            if self.crossing[key] is None and cx >= x:
                self.crossing[key] = sim.time
                sim.notify("mark", label=key)
        if not np.isfinite(cx):
            raise SimulationError(f"at step {sim.step}: the cell blew up (NaN positions); lower units.time_step "
                                  "or the driving force", BLEW_UP)

    def snapshot(self) -> dict:
        """The crossing times of the passage under way and the (force, velocity) of the passages before."""
        return {"crossing": dict(self.crossing), "iterations": [tuple(p) for p in self.iterations]}

    def restore(self, snap: dict):
        self.crossing = dict(snap["crossing"])
        self.iterations = [tuple(p) for p in snap["iterations"]]

    # the passage, with the velocity target ------------------------------------------------------------
    def _passage(self, runner, label: str, resume: bool = False) -> float:
        sim = runner.sim
        if not resume:                # a resumed passage has its crossings and its x_0 snapshot already
            self.crossing = {k: None for k in self.crossing}
            sim.notify("mark", label="x_0")
        n_max = sim.steps_for(self.cfg.max_passage_time)
        n = runner.stage(label, until=self.passed, check_interval=self.interval, max_steps=n_max, eta=False)
        if not self.passed():
            raise SimulationError(f"the cell has not left the constriction after reporter.max_passage_time = "
                                  f"{self.cfg.max_passage_time:g} s ({n} steps; centroid at "
                                  f"{self.centroid_x() * self.units.grid_spacing + self.geometry.origin[0]:.3g} m)"
                                  ": raise the driving force or max_passage_time")
        sim.notify("mark", label="x_f")
        return self.average_velocity()

    def drive(self, runner) -> dict:
        """Run the passage (secant iteration on the body force when target_velocity is set); returns the
        attributes to record: the target and whether it was met (the force and velocity of each passage are
        in derived()).

        Where the run stands (the state at the end of the warm-up, the passage, re-warm-up or passage) is
        kept in ``runner.driver_state`` for checkpoints; a resumed run continues from it."""
        sim, solver, cfg = runner.sim, self.solver, self.cfg
        force_si = lambda: float(solver.derived()["body_force"])  # noqa: E731
        pos = runner.resumed_driver_state()
        resumed = pos is not None
        if pos is None:
            pos = {"start": sim.snapshot(), "iteration": 0, "phase": "passage"}
            self.iterations = []
        start, it0, phase0 = pos["start"], pos["iteration"], pos["phase"]
        runner.driver_state = lambda: dict(pos)
        for it in range(it0, cfg.max_iterations):
            here = resumed and it == it0          # the checkpoint was taken in this iteration
            if it and not (here and phase0 == "passage"):
                if not here:
                    f_next = self._next_force(cfg.target_velocity)
                    passages = self.iterations
                    runner.rewind(start)
                    self.iterations = passages    # the rewind restored this reporter too: keep the passages
                    solver.scale_flow(f_next / self.iterations[0][0])
                pos.update(iteration=it, phase="re-warm-up")
                runner.warm_up(roles=("fluid",), label=f"re-warm-up {it}")
                sim.step = start["step"]          # the re-warm-up stands in for the warm-up: same clock
            pos.update(iteration=it, phase="passage")
            v = self._passage(runner, f"passage {it + 1}", resume=here and phase0 == "passage")
            self.iterations.append((force_si(), v))
            runner.log(f"passage {it + 1}: body force {force_si():.5g} N/m^3 -> average cell velocity "
                       f"{v:.4g} m/s" + (f" (target {cfg.target_velocity:.4g})" if cfg.target_velocity else ""))
            if not cfg.target_velocity or abs(v / cfg.target_velocity - 1.0) <= cfg.velocity_tolerance:
                break
        if cfg.target_velocity and abs(v / cfg.target_velocity - 1.0) > cfg.velocity_tolerance:
            raise SimulationError(f"the average cell velocity {v:.4g} m/s is not within reporter.velocity_tolerance "
                                  f"= {cfg.velocity_tolerance:g} of the target {cfg.target_velocity:g} m/s after "
                                  f"reporter.max_iterations = {cfg.max_iterations} passages")
        # the passages' forces and velocities are in derived(), written with every flush
        return {"target_velocity": cfg.target_velocity, "target_met": True}

    def _next_force(self, target: float) -> float:
        """Secant step on V(f); the first step (or a degenerate secant) assumes V proportional to f."""
        (f1, v1) = self.iterations[-1]
        if len(self.iterations) >= 2:
            f0, v0 = self.iterations[-2]
            if v1 != v0 and (v1 - v0) / (f1 - f0) > 0:
                return f1 + (target - v1) * (f1 - f0) / (v1 - v0)
        if v1 <= 0:
            raise SimulationError("the cell did not move through the constriction: raise the body force")
        return f1 * target / v1

    def average_velocity(self) -> float:
        """(x_e - x_s) / (time between the centroid passing x_s and x_e), in m/s; 0 until both are passed."""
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
            "min_wall_distance": Observable(lambda: self.min_wall_distance() / dx, "length",
                                            "smallest vertex-wall distance"),
        }

    def summary(self) -> list[str]:
        return [f"average cell velocity {self.average_velocity():.4g} m/s"]

    def derived(self):
        dx = self.units.grid_spacing
        ox = self.geometry.origin[0]
        out = {"x_s": self.x_s * dx + ox, "x_m": self.x_m * dx + ox, "x_e": self.x_e * dx + ox,
               "average_cell_velocity": self.average_velocity()}
        for k, t in self.crossing.items():
            out[f"time_at_{k}"] = t if t is not None else -1.0   # -1: not reached
        if self.iterations:     # the passages so far: kept in the file of a failed run too
            f, v = np.array(self.iterations, dtype=float).T
            out.update(passage_body_forces=f, passage_average_velocities=v)
        return out


def make_squeeze(cfg, context):
    return SqueezeObservables(cfg, context)
