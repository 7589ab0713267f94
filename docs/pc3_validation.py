"""D and H of the PC-3 validation run at the four positions of Table III (Biomicrofluidics 15, 044102, Sec. V A).

Usage::

    python docs/pc3_validation.py /tmp/pc3/pc3.h5 [-o table.md] [--plot shapes.png]

Reads the HDF5 output of ``squeezelab run scenes/pc3_validation.toml`` and prints (and with ``-o``
writes) a Markdown table of our axial length D (x-extent of the cell) and height H (y-extent) next to
Table III's experiment (b) and the study's sudden-constriction simulation (d), plus the run's numbers
(velocity iterations, volume drifts, wall time).

The four positions. The paper shows them only as snapshots (Fig. 4) and gives no coordinates; this
script fixes them, before looking at our numbers, by events of the passage:

* position 1, "before entry": the cell front (its largest vertex x) reaches the slit entry x_s. Table
  III's values there (D 20.2-20.4 um > 17.8 um, H 17.0-17.2 um) say the cell is still outside but already
  drawn towards the slit; the front touching x_s is the last moment it is wholly outside.
* position 2, "entering": the centroid reaches x_s (the study's x_s snapshot): about half the cell is in.
* position 3, "inside": the centroid reaches x_m, the middle of the slit (the study's x_m snapshot). The
  study reports D largest near x_m (Sec. V C), and Table III's H = 5.00 um (the slit width) with
  D = 32.4-32.6 um < 34 um says the whole cell is in the slit there; the script prints the rear and the
  front at that moment so this can be checked.
* position 4, "after exit": the rearmost vertex passes x_e (the study's stop rule, x_f): the last state
  the study simulates ("we do not model the cell recovery"), so its last snapshot.

Events 2 and 3: the centroid's crossing of x_s and x_m, interpolated linearly in the series
(output.series_interval). Event 4: the reporter's x_f snapshot (the stop rule is checked every
reporter.sample_interval); without one (a failed run), the rear's crossing in the mesh snapshots. Event 1
needs the front, which only the mesh snapshots hold: its time is interpolated linearly between the two
snapshots around the crossing (output.mesh_interval). D and H at every event are interpolated linearly in
time from the series. A failed run has no x_f: the positions it did not reach are listed as such.
"""
from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np

# Table III: (D, H) in um at positions 1-4
TABLE_III = {
    "b": [(19.73, 16.14), (25.15, 13.47), (32.57, 5.00), (19.76, 11.79)],   # experiment
    "c": [(20.15, 17.04), (24.37, 13.84), (32.38, 4.98), (18.93, 10.47)],   # gradual constriction
    "d": [(20.43, 17.14), (24.39, 13.89), (32.44, 4.98), (18.95, 10.48)],   # sudden constriction
    "e": [(20.37, 17.24), (24.31, 13.93), (32.39, 4.97), (18.97, 10.49)],   # smaller off-centre nucleus
}
RULES = ["front reaches x_s", "centroid at x_s", "centroid at x_m", "rear passes x_e (x_f)"]
UM = 1e6


def _crossing_time(t, y, level):
    """First time y(t) reaches level (linear interpolation between samples); None if never."""
    above = np.nonzero(y >= level)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(t[0])
    f = (level - y[k - 1]) / (y[k] - y[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def analyse(path: str) -> dict:
    with h5py.File(path, "r") as h5:
        a = dict(h5.attrs)
        if "scene" in h5 and "target_velocity" not in a:   # a failed run records no protocol attributes
            import tomllib
            text = h5["scene"][()]
            text = text.decode() if isinstance(text, bytes) else str(text)
            a["target_velocity"] = tomllib.loads(text).get("protocol", {}).get("target_velocity", 0.0)
        s = {k: h5["series"][k][:] for k in h5["series"]}
        m = h5["meshes"]
        mt = m["time"][:]
        labels = [x.decode() if isinstance(x, bytes) else str(x) for x in m["label"][:]]
        cell = m["cell/positions"][:]
        nuc = m["nucleus/positions"][:] if "nucleus" in m else None
    xs, xm, xe = float(a["x_s"]), float(a["x_m"]), float(a["x_e"])
    # the last passage starts at the last "x_0" mark (earlier passages were rewound and forgotten)
    t0 = max(t for t, lab in zip(mt, labels) if lab == "x_0") if "x_0" in labels else float(mt[0])
    keep = s["time"] >= t0
    t = s["time"][keep]
    cx, D, H = s["cell_centroid_x"][keep], s["cell_axial_length"][keep], s["cell_height"][keep]
    km = mt >= t0
    mt, cell = mt[km], cell[km]
    if nuc is not None:
        nuc = nuc[km]             # the same snapshots as the cell's (it was left unfiltered: drawn too early)
    labels = [lab for lab, k in zip(labels, km) if k]
    front, rear = cell[:, :, 0].max(axis=1), cell[:, :, 0].min(axis=1)

    events = [_crossing_time(mt, front, xs), _crossing_time(t, cx, xs), _crossing_time(t, cx, xm)]
    t_f = [tt for tt, lab in zip(mt, labels) if lab == "x_f"]
    events.append(float(t_f[-1]) if t_f else _crossing_time(mt, rear, xe))

    rows = []
    for i, te in enumerate(events):
        if te is None:
            rows.append(None)
            continue
        rows.append({
            "time": te,
            "centroid": float(np.interp(te, t, cx)),
            "D": float(np.interp(te, t, D)),
            "H": float(np.interp(te, t, H)),
            "front": float(np.interp(te, mt, front)),
            "rear": float(np.interp(te, mt, rear)),
        })

    out = {"attrs": a, "x_s": xs, "x_m": xm, "x_e": xe, "rows": rows, "t0": t0}
    for name in ("cell", "nucleus"):
        v = s.get(f"{name}_volume")
        if v is not None and f"{name}_reference_volume" in a:
            drift = v[keep] / float(a[f"{name}_reference_volume"]) - 1.0
            out[f"{name}_drift_max"] = float(drift[np.argmax(np.abs(drift))])
            out[f"{name}_drift_end"] = float(drift[-1])
    if "min_wall_distance" in s:
        out["min_wall_distance"] = float(s["min_wall_distance"][keep].min())
    out["largest_D"] = (float(D.max()), float(np.interp(t[np.argmax(D)], t, cx)))
    out["H_min"] = float(H.min())
    out["passage_time"] = float(t[-1] - t0)
    out["_shapes"] = (mt, cell, nuc, events)
    return out


def markdown(r: dict, study: str = "d") -> str:
    a = r["attrs"]
    um = lambda v: f"{v * UM:.2f}"  # noqa: E731
    lines = [f"| position | rule | D ours (µm) | D exp. (b) | D study ({study}) | H ours (µm) | H exp. (b) | "
             f"H study ({study}) | centroid − x_s (µm) | rear − x_s, front − x_e (µm) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for i, (row, rule) in enumerate(zip(r["rows"], RULES)):
        (db, hb), (dd, hd) = TABLE_III["b"][i], TABLE_III[study][i]
        if row is None:
            lines.append(f"| {i + 1} | {rule} | not reached | {db:.2f} | {dd:.2f} | – | {hb:.2f} | {hd:.2f} "
                         "| – | – |")
            continue
        lines.append(f"| {i + 1} | {rule} | **{um(row['D'])}** | {db:.2f} | {dd:.2f} | **{um(row['H'])}** | "
                     f"{hb:.2f} | {hd:.2f} | {um(row['centroid'] - r['x_s'])} | "
                     f"{um(row['rear'] - r['x_s'])}, {um(row['front'] - r['x_e'])} |")
    f = np.atleast_1d(a.get("passage_body_forces", [a.get("body_force", np.nan)]))
    v = np.atleast_1d(a.get("passage_average_velocities", [a.get("average_cell_velocity", np.nan)]))
    vel = lambda vv: f"{vv * 1e3:.1f} mm/s" if vv > 0 else "not reached (the centroid never passed x_e)"  # noqa: E731
    it = ", ".join(f"{ff:.4g} N/m³ → {vel(vv)}" for ff, vv in zip(f, v))
    done = a.get("status", "?") == "finished"
    lines += [
        "",
        f"* x_s, x_m, x_e = {um(r['x_s'])}, {um(r['x_m'])}, {um(r['x_e'])} µm; status `{a.get('status', '?')}`, "
        f"{int(a.get('steps', 0))} steps of {float(a.get('time_step', np.nan)):.3g} s (warm-up "
        f"{int(a.get('warmup_steps', 0))}), wall time {float(a.get('wall_time', np.nan)):.0f} s",
    ]
    if not done and "failure" in a:
        lines.append(f"* failure (at step {int(a.get('failed_at_step', -1))}; the file holds the last good state): "
                     f"{a['failure']}")
    lines += [
        f"* passages (body force → average cell velocity over the slit): {it}",
        f"* average cell velocity {vel(float(a.get('average_cell_velocity', 0.0)))} "
        f"(target {float(a.get('target_velocity', 0)) * 1e3:.0f} mm/s); last passage recorded over "
        f"{r['passage_time'] * 1e6:.0f} µs from x_0" + (" to x_f" if done else " to the last good state"),
        f"* volume drift over the passage (largest |ΔV/V0|, at the end): cell "
        f"{r.get('cell_drift_max', np.nan):+.2%}, {r.get('cell_drift_end', np.nan):+.2%}; nucleus "
        f"{r.get('nucleus_drift_max', np.nan):+.2%}, {r.get('nucleus_drift_end', np.nan):+.2%}",
        f"* largest D {um(r['largest_D'][0])} µm at centroid − x_s = {um(r['largest_D'][1] - r['x_s'])} µm; "
        f"smallest H {um(r['H_min'])} µm; closest vertex-wall distance {um(r.get('min_wall_distance', np.nan))} µm",
    ]
    return "\n".join(lines) + "\n"


def plot(r: dict, path: str):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    mt, cell, nuc, events = r["_shapes"]
    xs, xe = r["x_s"] * UM, r["x_e"] * UM
    a = r["attrs"]
    W = float(a.get("effective_width", 21e-6)) * UM
    wsq = float(a.get("effective_constriction_width", 5e-6)) * UM
    b = float(a.get("channel_low_y", 0.0)) * UM             # the lower wall (0 before 22 December 2026)
    lo, hi = b + 0.5 * (W - wsq), b + 0.5 * (W + wsq)
    fig, axs = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, (ax, te) in enumerate(zip(axs, events)):
        ax.plot([0, xs, xs, xe, xe, 100], [b, b, lo, lo, b, b], "k", lw=1)
        ax.plot([0, xs, xs, xe, xe, 100], [b + W, b + W, hi, hi, b + W, b + W], "k", lw=1)
        if te is not None:
            k = int(np.argmin(np.abs(mt - te)))
            ax.scatter(cell[k, :, 0] * UM, cell[k, :, 1] * UM, s=0.3, c="0.4")
            if nuc is not None:
                ax.scatter(nuc[k, :, 0] * UM, nuc[k, :, 1] * UM, s=0.3, c="tab:blue")
            ax.set_title(f"position {i + 1}: {RULES[i]} (snapshot t = {mt[k] * 1e6:.0f} µs)", fontsize=9)
        else:
            ax.set_title(f"position {i + 1}: {RULES[i]}: not reached", fontsize=9)
        ax.set_aspect("equal")
        ax.set_ylim(b, b + W)
        ax.set_ylabel("y (µm)")
    axs[-1].set_xlabel("x (µm)")
    axs[-1].set_xlim(0, float(a.get("effective_length", 96e-6)) * UM)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("h5", help="output of squeezelab run scenes/pc3_validation.toml")
    p.add_argument("-o", "--output", help="write the Markdown table here too")
    p.add_argument("--plot", help="write the cell shapes at the four positions (x-y projection) to this image")
    p.add_argument("--study", choices=["c", "d", "e"], default="d",
                   help="which of the study's simulations to list beside ours (default d: sudden constriction)")
    args = p.parse_args(argv)
    r = analyse(args.h5)
    md = markdown(r, args.study)
    sys.stdout.write(md)
    if args.output:
        with open(args.output, "w") as fh:
            fh.write(md)
    if args.plot:
        plot(r, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
