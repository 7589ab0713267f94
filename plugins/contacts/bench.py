"""``squeezelab bench wall``: the wall contact's kernel alone on the study's channel, for a cell far from the
walls (at x0) and the same cell pressed into the slit, where its vertices within the cut-off also take the
six distances of their gradient (plugins/contacts/wall.py, flowsolvers/wall_distance.py)."""
from __future__ import annotations

import json
import time

import numpy as np

from core.errors import SceneError


def add_arguments(p):
    p.add_argument("--repeats", type=int, default=400, help="calls per timing (default 400; best of 5 timings)")
    p.add_argument("--json", action="store_true")


def measure(repeats: int = 400) -> dict:
    import numba

    from core.registry import default_registry
    from core.scene import load_scene
    from core.simulation import Simulation
    from plugins import SCENE_DIR
    from core.threads import partitions
    from plugins.contacts.wall import SoftSphereWall, add_wall_repulsion
    reg = default_registry()
    sim = Simulation(load_scene(SCENE_DIR / "study_squeeze.toml", reg), reg)
    wall = next(c for c in sim.all_components() if isinstance(c, SoftSphereWall))
    walls, cfg = wall.geometry.walls, wall.cfg
    x0 = wall.model.membranes[0].x.copy()                 # the cell at its release point (lattice units)
    c = x0.mean(axis=0)
    middle = 0.5 * sim.scene.configs["geometry"].length / sim.units.grid_spacing   # the slit's middle, x_m
    squeezed = x0.copy()                                  # stretched along the slit, its height cut to 0.4 x
    squeezed[:, 0] = middle + (x0[:, 0] - c[0]) * 1.6
    squeezed[:, 1] = c[1] + (x0[:, 1] - c[1]) * 0.4
    out = {"threads": int(numba.get_num_threads()), "vertices": int(x0.shape[0]), "repeats": repeats}
    for name, x in (("at_x0", x0), ("in_the_slit", squeezed)):
        f = np.zeros_like(x)
        args = (x, wall.origin, sim.units.grid_spacing, walls.planes, walls.segments, walls.boxes, walls.period,
                cfg.strength, cfg.exponent, cfg.cutoff, cfg.min_distance, wall.h, wall.force_to_lattice,
                wall.force_at_cutoff, f, partitions())
        add_wall_repulsion(*args)                         # compiled (or loaded) before the timing
        f[:] = 0.0
        dmin = add_wall_repulsion(*args)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(repeats):
                add_wall_repulsion(*args)
            times.append((time.perf_counter() - t0) / repeats * 1e6)
        out[name] = {"us_per_call": min(times), "median_us": float(np.median(times)),
                     "within_cutoff": int((np.abs(f).sum(axis=1) > 0).sum()), "min_distance_m": float(dmin)}
    return out


def run(args) -> int:
    if args.repeats < 1:
        raise SceneError("--repeats", args.repeats, "must be at least 1")
    res = measure(args.repeats)
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"wall contact kernel, study channel, {res['vertices']}-vertex cell, {res['threads']} thread(s), best of 5 x "
          f"{res['repeats']} calls:")
    for name, label in (("at_x0", "at x0"), ("in_the_slit", "pressed into the slit")):
        r = res[name]
        print(f"  {label}: {r['us_per_call']:.1f} us per call (median {r['median_us']:.1f}), {r['within_cutoff']} "
              f"vertices within the cut-off, closest {r['min_distance_m']:.3g} m")
    return 0
