"""How much fluid crosses the cell membrane during a squeeze passage, from squeeze runs' HDF5 output.

Usage::

    python docs/membrane_leak.py RUN.h5 [RUN.h5 ...] [-o table.md]

For each run, one row. The passage is the time after the x_0 mark (the cell released after the warm-up; during
the warm-up the flow is established without the coupling, so the fluid runs through the cell) up to the x_f
mark, or to the run's end if the run failed. The columns are:

* the friction exchange and zeta. With no friction coupling the columns stay empty.
* "through / V": the fluid that crossed the membrane inwards during the passage, as a multiple of the cell
  volume. It is the time integral of the series ``membrane_through_flow``, i.e. half of the surface integral
  of |(u - v) . n|.
* "net / V": the time integral of ``membrane_leak_rate``. This is the volume change the slip alone would have
  caused, without the volume modulus holding the cell's volume.
* "peak through": the largest ``membrane_through_flow`` from x_s (the centroid entering the constriction)
  on, divided by pi a^2 times the average cell velocity (before x_s the largest value is the release's
  transient, the flow of the warm-up being stopped by the membrane). That product is the volume rate the
  cell's cross-section sweeps: 0.1 means that a tenth of the fluid the cell sweeps passes through its
  membrane instead of around it.
* the fluid field: the largest node-to-node zig-zag of the velocity (a period-2 mode, which the stencil
  cannot see) and the largest fluid speed;
* the cell's and the nucleus's volume drift (their extremes), the average velocity, D and H at x_m, the
  largest areal strain at x_m, the maximum porosity and C/C_b after 30 s.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

_trapezoid = getattr(np, "trapezoid", None) or np.trapz     # numpy >= 2 renamed it


def _mark(f, label: str):
    labels = [x.decode() if isinstance(x, bytes) else str(x) for x in f["meshes/label"][:]]
    times = f["meshes/time"][:]
    hits = [t for lab, t in zip(labels, times) if lab == label]
    return (float(hits[0]), labels.index(label)) if hits else (None, None)


def leak_row(path: str) -> dict:
    with h5py.File(path, "r") as f:
        s = f["series"]
        t = s["time"][:]
        a = dict(f.attrs)
        t0, _ = _mark(f, "x_0")
        tf, _ = _mark(f, "x_f")
        tm, im = _mark(f, "x_m")
        t0 = t[0] if t0 is None else t0
        tf = t[-1] if tf is None else tf
        sel = (t > t0) & (t <= tf)          # after the release: in the warm-up the fluid runs through the cell
        v0 = float(a.get("cell_reference_volume", s["cell_volume"][0]))
        radius = (3.0 * v0 / (4.0 * np.pi)) ** (1.0 / 3.0)
        row = {"run": Path(path).stem, "exchange": a.get("friction_exchange", ""),
               "zeta (kg/s)": a.get("friction_coefficient", np.nan),
               "average velocity (m/s)": a.get("average_cell_velocity", np.nan),
               "passed": tf is not None and _mark(f, "x_f")[0] is not None}
        if "membrane_through_flow" in s:
            th, net = s["membrane_through_flow"][:][sel], s["membrane_leak_rate"][:][sel]
            ts = t[sel]
            row["through / V"] = float(_trapezoid(th, ts)) / v0
            row["net / V"] = float(_trapezoid(net, ts)) / v0
            u = row["average velocity (m/s)"] if row["average velocity (m/s)"] > 0 else float(
                np.mean(s["cell_velocity"][:][sel]))
            ts_, _ = _mark(f, "x_s")
            inside = ts >= (ts_ if ts_ is not None else t0)
            row["peak through / (pi a^2 U)"] = float(th[inside].max()) / (np.pi * radius**2 * u)
        if "odd_even_velocity" in s:
            row["largest zig-zag (m/s)"] = float(s["odd_even_velocity"][:][sel].max())
            row["largest fluid speed (m/s)"] = float(s["max_velocity"][:][sel].max())
        vol = s["cell_volume"][:][sel] / v0 - 1.0
        row["volume drift"] = (float(vol.min()), float(vol.max()))
        if "nucleus_volume" in s:
            vn = s["nucleus_volume"][:][sel] / float(a.get("nucleus_reference_volume", s["nucleus_volume"][0])) - 1.0
            row["nucleus volume drift"] = (float(vn.min()), float(vn.max()))
        if tm is not None:
            row["D at x_m (um)"] = float(np.interp(tm, t, s["cell_axial_length"][:])) * 1e6
            row["H at x_m (um)"] = float(np.interp(tm, t, s["cell_height"][:])) * 1e6
            row["max areal strain at x_m"] = float(f["meshes/cell/areal_strain"][im].max())
        row["max porosity"] = a.get("max_porosity", np.nan)
        row["C/C_b (30 s)"] = a.get("concentration_ratio_final", np.nan)
    return row


def _fmt(v) -> str:
    if isinstance(v, tuple):
        return f"{v[0]:+.2%} / {v[1]:+.2%}"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def table(rows: list[dict]) -> str:
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("-o", "--output")
    args = p.parse_args(argv)
    missing = [r for r in args.runs if not Path(r).is_file()]
    if missing:
        print(f"error: no such file: {', '.join(missing)}", file=sys.stderr)
        return 2
    text = table([leak_row(r) for r in args.runs])
    print(text)
    if args.output:
        Path(args.output).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
