"""The grid-refinement chart (plugins/data/grid_chart.csv, docs/img/grid_chart.png) from finished V2/L2/W2 runs.

The ladder is the 0.5, 0.4 and 0.3 um grids at one lattice relaxation time (tau 0.59: the time step scaled by
dx^2 from 7.5 ns at 0.5 um), with the mesh refined with the grid at 0.3 um; its errors are taken against the
finest point (6000 vertices at 0.3 um), in the format of `squeezelab chart`, so `[fidelity] chart =
"study-grid"` can choose from it and `squeezelab reproduce` states each case's distance from that point.

Each point is one `squeezelab reproduce --cases V2-L2-W2` output folder at the setting's grid, time step and
vertex count (`--setting NAME --set fluid.precision=f32`, or the same values with `--set`), run on one thread
(NUMBA_NUM_THREADS=1) so the wall times compare, given as NAME=FOLDER:

    python docs/grid_chart.py v3000-dx0.5-dt7.5ns=RUN05 v3000-dx0.4-dt4.8ns=RUN04 \\
        v6000-dx0.3-dt2.7ns=RUN03 -o DIR

The folder's V2/L2/W2 run must have the setting's grid spacing, time step and vertex count (checked). A wall
time is the whole case's, velocity-targeting passages included.

A point can be added to a chart already built, without its reference's run, with ``--add-to CHART.csv``: the
chart's rows are kept as they are, the new points' errors are taken against the reference row's stored
observables, and only grid_chart.csv is written (the figure is the full build's and is not redrawn):
    python docs/grid_chart.py v3000-dx0.4-dt9.6ns=RUN04B --add-to plugins/data/grid_chart.csv -o DIR
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from pathlib import Path

REFERENCE = "v6000-dx0.3-dt2.7ns"
PRECISION = "f32"
"""The ladder's precision: every point's run must have it (checked), and each row's changes carry it."""


def v2_run(folder: Path) -> Path:
    """The one V2/L2/W2 output file of a reproduce folder (an error if there are none or several)."""
    h5s = sorted((Path(folder) / "cases").glob("V2-L2-W2-*.h5"))
    if len(h5s) != 1:
        sys.exit(f"error: {Path(folder) / 'cases'} holds {len(h5s)} V2-L2-W2 runs; one is wanted")
    return h5s[0]


def point(name: str, folder: Path) -> tuple[dict, Path]:
    """(the summary row of V2/L2/W2, its h5) in a reproduce output folder, checked against SETTINGS[name]."""
    import h5py

    from plugins.study.chart import SETTINGS
    if name not in SETTINGS:
        sys.exit(f"error: {name!r} is not a chart setting; allowed: {', '.join(SETTINGS)}")
    summary = folder / "summary.csv"
    if not summary.exists():
        sys.exit(f"error: {summary} not found (a `squeezelab reproduce` output folder is wanted)")
    with open(summary, newline="") as f:
        row = next((r for r in csv.DictReader(f) if r["case"] == "V2-L2-W2"), None)
    if row is None or row["status"] != "finished":
        sys.exit(f"error: {summary} has no finished V2-L2-W2 row")
    run = v2_run(folder)
    with h5py.File(run, "r") as h5:
        a = dict(h5.attrs)
    want = SETTINGS[name][1]
    have = {"units.grid_spacing": float(a["grid_spacing"]), "units.time_step": float(a["time_step"]),
            "membrane_model.cell.vertices": int(a["cell_vertices"])}
    precision = a["precision"].decode() if isinstance(a.get("precision"), bytes) else str(a.get("precision"))
    if precision != PRECISION:
        sys.exit(f"error: {run} ran in {precision}; the ladder is {PRECISION} (--set fluid.precision={PRECISION})")
    for key, value in want.items():
        if key in have and not math.isclose(have[key], value, rel_tol=1e-9):
            sys.exit(f"error: {run} has {key} = {have[key]:g}, setting {name!r} has {value:g}")
    return {"case": name, "status": "finished", "wall_time_s": float(row["wall_time_s"])}, run


def plot_ladder(crows: list[dict], paths: dict, extra: dict, out: Path) -> Path:
    """Each observable against the grid spacing, the finest point's +-5 % band shaded; ``extra``: runs shown
    as open markers only (e.g. the 0.3 um grid with the 0.4 um grid's 3000 vertices: the mesh alone)."""
    from plugins.study.chart import OBSERVABLES, observables
    from plugins.study.plot import _figure, _save
    import h5py
    fig = _figure(figsize=(11, 6.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    scale = {"D_at_x_m": 1e6, "H_at_x_m": 1e6}
    unit = {"D_at_x_m": " (um)", "H_at_x_m": " (um)", "velocity_at_x_m": " (m/s)"}
    ref = next(r for r in crows if r["reference"])

    def dx_of(path):
        with h5py.File(path, "r") as h5:
            return float(h5.attrs["grid_spacing"]) * 1e6, int(h5.attrs["cell_vertices"])

    pts = sorted((dx_of(paths[r["setting"]]) + (r,) for r in crows), key=lambda p: -p[0])
    for ax, (key, title) in zip(axes, OBSERVABLES):
        k = scale.get(key, 1.0)
        ax.axhspan(ref[key] * k * 0.95, ref[key] * k * 1.05, color="tab:green", alpha=0.15,
                   label="finest point +-5 %")
        ax.plot([p[0] for p in pts], [p[2][key] * k for p in pts], "o-", color="tab:blue")
        for dx, nv, r in pts:
            ax.annotate(f"{nv} v", (dx, r[key] * k), fontsize=7, xytext=(4, 3), textcoords="offset points")
        for label, path in extra.items():
            dx, nv = dx_of(path)
            ax.scatter([dx], [observables(path)[key] * k], facecolors="none", edgecolors="tab:red", zorder=3,
                       label=f"{label} ({nv} v)")
        ax.invert_xaxis()
        ax.set_xlabel("grid spacing dx (um)")
        ax.set_ylabel(title + unit.get(key, ""))
        ax.grid(alpha=0.3)
    axes[-1].axis("off")
    axes[-1].legend(*axes[0].get_legend_handles_labels(), loc="lower left", fontsize=8)
    axes[-1].text(0, 0.95, "V2/L2/W2 compound cell, tau 0.59, f32,\nthe mesh refined with the grid;\n"
                  "finest point: " + ref["label"].split(", f32")[0].replace(", dt", ",\ndt") + "\n"
                  f"({ref['wall_time_s']:.0f} s on one thread)", va="top", fontsize=9)
    fig.suptitle("grid refinement")
    return _save(fig, out / "grid_chart.png")


def ladder_label(setting: str) -> str:
    """A ladder row's label: its setting's, with the precision and the one thread every point ran on."""
    from plugins.study.chart import SETTINGS
    return SETTINGS[setting][0] + f", {PRECISION}, 1 thread"


def added_rows(chart: Path, rows: list[dict], paths: dict) -> list[dict]:
    """The rows of ``chart`` (a grid_chart.csv) with ``rows`` added, the new ones' errors against the chart's
    reference row; a setting the chart already has is an error (rebuild the chart to replace a point)."""
    from plugins.study.chart import OBSERVABLES, SETTINGS, observables, relative_error
    if not chart.exists():
        sys.exit(f"error: {chart} not found (--add-to takes a grid_chart.csv that docs/grid_chart.py wrote)")
    with open(chart, newline="") as f:
        old = list(csv.DictReader(f))
    keys = [k for k, _ in OBSERVABLES]
    crows = []
    for n, r in enumerate(old, start=2):
        try:
            if r.get("setting") not in SETTINGS:
                raise ValueError(f"setting {r.get('setting')!r} is not one of this code's chart settings")
            crows.append({"setting": r["setting"], "label": r["label"], "wall_time_s": float(r["wall_time_s"]),
                          "reference": {"True": True, "False": False}[r["reference"]]}
                         | {k: float(r[k]) for k in keys} | {f"error_{k}": float(r[f"error_{k}"]) for k in keys})
        except (KeyError, ValueError, TypeError) as e:
            sys.exit(f"error: {chart} line {n} is not a grid chart row of docs/grid_chart.py ({e!s})")
    ref = next((r for r in crows if r["reference"]), None)
    if ref is None:
        sys.exit(f"error: {chart} has no reference row")
    for r in rows:
        if any(c["setting"] == r["case"] for c in crows):
            sys.exit(f"error: {chart} already has {r['case']!r}; rebuild the chart to replace it")
        obs = observables(paths[r["case"]])
        crows.append({"setting": r["case"], "label": ladder_label(r["case"]), "wall_time_s": r["wall_time_s"],
                      "reference": False}
                     | {k: obs[k] for k in keys} | {f"error_{k}": relative_error(obs[k], ref[k]) for k in keys})
    return crows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("points", nargs="+", metavar="NAME=FOLDER")
    p.add_argument("--reference", default=REFERENCE)
    p.add_argument("--mesh-check", action="append", default=[], metavar="LABEL=FOLDER",
                   help="a V2/L2/W2 run shown on the figure only (not a chart row)")
    p.add_argument("--add-to", default=None, metavar="CHART.csv",
                   help="add the points to this chart, against its stored reference row (the figure is not redrawn)")
    p.add_argument("-o", "--output", default="grid_chart")
    args = p.parse_args(argv)
    from plugins.study.chart import chart_rows, write_chart_csv
    rows, paths = [], {}
    for item in args.points:
        name, _, folder = item.partition("=")
        r, h5 = point(name, Path(folder))
        rows.append(r)
        paths[name] = h5
    if args.add_to:
        if args.mesh_check or args.reference != REFERENCE:
            sys.exit("error: --add-to keeps the chart's reference and figure; --reference and --mesh-check are "
                     "for a full build")
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        crows = added_rows(Path(args.add_to), rows, paths)
        final = out / "grid_chart.csv"
        os.replace(write_chart_csv(crows, out, extra_changes={"fluid.precision": PRECISION}), final)
        _print_rows(crows)
        print(f"wrote {final} (the figure is not redrawn)", file=sys.stderr)
        return 0
    if args.reference not in paths:
        sys.exit(f"error: the reference {args.reference!r} is not among the points")
    extra = {}
    for item in args.mesh_check:
        label, _, folder = item.partition("=")
        extra[label] = v2_run(folder)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    crows = chart_rows(rows, paths, args.reference)
    for r in crows:
        r["label"] = ladder_label(r["setting"])
    csv_path = write_chart_csv(crows, out, extra_changes={"fluid.precision": PRECISION})
    final = out / "grid_chart.csv"
    os.replace(csv_path, final)
    png = plot_ladder(crows, paths, extra, out)
    _print_rows(crows)
    print(f"wrote {final}, {png}", file=sys.stderr)
    return 0


def _print_rows(crows: list[dict]) -> None:
    from plugins.study.chart import OBSERVABLES
    for r in crows:
        print(f"{r['label']:<64} {r['wall_time_s']:7.1f} s  "
              + ("(reference) " + ", ".join(f"{k} {r[k]:.5g}" for k, _ in OBSERVABLES) if r["reference"] else
                 ", ".join(f"{k} {r[k]:.5g} ({r['error_' + k]:.2%})" for k, _ in OBSERVABLES)))


if __name__ == "__main__":
    sys.exit(main())
