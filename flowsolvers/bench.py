"""``squeezelab bench lbm``: million lattice-node updates per second of the stream-collide step."""
from __future__ import annotations

import json
import os
import time

import numpy as np


def add_arguments(p):
    p.add_argument("--shape", default="64,64,64", help="NX,NY,NZ lattice nodes (default 64,64,64)")
    p.add_argument("--collision", default="bgk", choices=["bgk", "trt"])
    p.add_argument("--precision", default="f64", choices=["f64", "f32"])
    p.add_argument("--streaming", default="aa", choices=["two-array", "aa"],
                   help="two population arrays (pull) or the in-place AA pattern (one array)")
    p.add_argument("--steps", type=int, default=0, help="steps per repeat (default: about 0.3 s worth)")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def measure(shape, collision="bgk", precision="f64", steps=0, repeats=7, streaming="aa"):
    """Median MLUPS over ``repeats`` after JIT warm-up, on a periodic box of ``shape`` (x, y, z); with
    ``streaming`` 'aa' the in-place pair of steps (an even number of steps per repeat)."""
    from flowsolvers import kernels
    from flowsolvers.collision import BGKCollision, TRTCollision
    nx, ny, nz = shape
    dtype = {"f64": np.float64, "f32": np.float32}[precision]
    coll = BGKCollision() if collision == "bgk" else TRTCollision()
    wp, wm = coll.relaxation_rates(0.53)
    f = np.zeros((19, nz, ny, nx), dtype)
    mask = np.ones((nz, ny, nx), dtype)
    args = (mask, dtype(wp), dtype(wm), dtype(1e-6), dtype(0), dtype(0))
    if streaming == "aa":
        kern = kernels.InPlaceStreamCollide(precision, (nz, ny, nx))
        state = {"parity": 0}

        def step():
            state["parity"] = kern(f, state["parity"], *args)
        g = None
    else:
        g = np.zeros_like(f)
        kern = kernels.StreamCollide(precision, (nz, ny, nx))
        pair = [f, g]

        def step():
            kern(pair[0], pair[1], *args)
            pair.reverse()
    threads = kern.threads
    for _ in range(4):  # JIT compile (or cache load) and warm the caches
        step()
    t0 = time.perf_counter()
    step()
    step()
    one = 0.5 * (time.perf_counter() - t0)
    n = steps or max(4, int(0.3 / max(one, 1e-6)))
    n += n % 2
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            step()
        dt = time.perf_counter() - t0
        rates.append(nx * ny * nz * n / dt / 1e6)
    return {"mlups": float(np.median(rates)), "mlups_min": float(np.min(rates)), "mlups_max": float(np.max(rates)),
            "shape": [nx, ny, nz], "collision": collision, "precision": precision, "threads": threads,
            "steps_per_repeat": n, "repeats": repeats, "block_length": kernels.block_length(nx),
            "streaming": streaming, "unrolled_copies": bool(kern.unroll),
            "bytes_per_node": (1 if g is None else 2) * 19 * np.dtype(dtype).itemsize,
            "numba_num_threads_env": os.environ.get("NUMBA_NUM_THREADS")}


def run(args) -> int:
    from core.errors import SceneError
    try:
        shape = tuple(int(s) for s in args.shape.split(","))
        if len(shape) != 3 or min(shape) < 1:
            raise ValueError
    except ValueError:
        raise SceneError("--shape", args.shape, "must be three positive integers NX,NY,NZ") from None
    if args.steps < 0:
        raise SceneError("--steps", args.steps, "must be a number of steps >= 1 (or 0: about 0.3 s worth)")
    if args.repeats < 1:
        raise SceneError("--repeats", args.repeats, "must be at least 1")
    import math

    from flowsolvers.geometry import BYTES_PER_NODE, refuse_beyond_memory
    refuse_beyond_memory("--shape", args.shape, math.prod(shape) * BYTES_PER_NODE,    # as `run` refuses a lattice
                         f"makes {math.prod(shape):.4g} nodes")
    res = measure(shape, args.collision, args.precision, args.steps, args.repeats, args.streaming)
    if args.steps and res["steps_per_repeat"] != args.steps:
        import sys
        print(f"note: --steps {args.steps} is timed as {res['steps_per_repeat']}: an even count, so that the "
              "in-place pattern's two steps are timed alike", file=sys.stderr)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"lbm D3Q19 {res['collision']} {res['precision']} {res['streaming']} shape {tuple(res['shape'])} "
              f"threads {res['threads']}: {res['mlups']:.1f} MLUPS (min {res['mlups_min']:.1f}, "
              f"max {res['mlups_max']:.1f}, {res['repeats']} repeats of {res['steps_per_repeat']} steps)")
    return 0
