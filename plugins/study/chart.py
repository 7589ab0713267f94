"""``squeezelab chart``: speed against accuracy for the study's V2/L2/W2 compound case.

Each setting changes one fidelity knob of the study's choice (2000 cell vertices, 1 µm grid, float64,
delta4 friction coupling, TRT): the cell mesh (500-3000 vertices), the grid spacing (1, 0.75, 0.5 µm,
with the time step scaled by dx^2 so the lattice relaxation time, and so the flow physics, stays the
same; one setting at 3 x that time step), the precision, the coupling (linear-stencil friction, Peskin
IBM) and the collision (BGK). The error of each observable the study reports (maximum porosity, D and H
at x_m, centre velocity at x_m, C/C_b at 30 s) is taken against the reference setting (``--reference``;
default v3000-dx0.5, the finest of the one-knob settings), and plotted against the wall time of the whole
case. A setting on a finer grid than the reference (the grid ladder's 0.4 and 0.3 um points) is measured
against a coarser answer: its "error" is its distance from the reference, and the run says so. Runs are
cached like the reproduction's (``DIR/cases``).
"""
from __future__ import annotations

import csv
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from core import console
from core.scene import set_path
from plugins.study import reproduce as R

STUDY = "study"
OBSERVABLES = (("max_porosity", "maximum porosity"), ("D_at_x_m", "D at x_m"), ("H_at_x_m", "H at x_m"),
               ("velocity_at_x_m", "centre velocity at x_m"), ("concentration_ratio_30s", "C/C_b at 30 s"))


def _dx(dx: float, time_step: float | None = None) -> dict:
    """The grid spacing dx with the study's time step scaled by dx^2 (the lattice relaxation time of the
    study's 1e-8 s at 1 um, tau = 0.53), or with ``time_step``."""
    return {"units.grid_spacing": dx, "units.time_step": 1e-8 * (dx / 1e-6) ** 2 if time_step is None else time_step}


SETTINGS = {  # name -> (label, scene changes on the V2/L2/W2 case)
    STUDY: ("the study's choice: 2000 v, 1 um", {}),
    "v500": ("500 vertices", {"membrane_model.cell.vertices": 500}),
    "v1000": ("1000 vertices", {"membrane_model.cell.vertices": 1000}),
    "v1500": ("1500 vertices", {"membrane_model.cell.vertices": 1500}),
    "v3000": ("3000 vertices", {"membrane_model.cell.vertices": 3000}),
    "dx0.75": ("dx 0.75 um", _dx(0.75e-6)),
    "dx0.5": ("dx 0.5 um", _dx(0.5e-6)),
    "f32": ("float32", {"fluid.precision": "f32"}),
    "bgk": ("BGK", {"components.collision": "bgk", "collision": None}),
    "linear": ("friction, linear stencil", {"fluid_coupling.stencil": "trilinear"}),
    "peskin": ("Peskin IBM", {"components.fluid_coupling": "peskin-ibm", "fluid_coupling": None}),
    "v3000-dx0.75": ("3000 vertices, dx 0.75 um", {"membrane_model.cell.vertices": 3000, **_dx(0.75e-6)}),
    "v3000-dx0.5": ("3000 vertices, dx 0.5 um", {"membrane_model.cell.vertices": 3000, **_dx(0.5e-6)}),
    # the same grid and mesh at 3 x the time step (tau 0.59, near the 0.60 of W1 and W2-fine's 0.6 um at
    # 1.2e-8 s): the 0.5 um sweep's setting, converged in the time step (README, "The 0.5 um sweep at 3 x
    # the time step")
    "v3000-dx0.5-dt7.5ns": ("3000 vertices, dx 0.5 um, dt 7.5 ns (tau 0.59)",
                            {"membrane_model.cell.vertices": 3000, **_dx(0.5e-6, 7.5e-9)}),
    # the grid-refinement ladder at the same tau 0.59 (dt scaled by dx^2 from 7.5 ns at 0.5 um), with the
    # mesh refined with the grid at 0.3 um (edges about 1 dx; 3000 vertices there are 1.4 dx): the 0.4 um
    # sweep's setting and the finest point measured (README, "Grid convergence")
    "v3000-dx0.4-dt4.8ns": ("3000 vertices, dx 0.4 um, dt 4.8 ns (tau 0.59)",
                            {"membrane_model.cell.vertices": 3000, **_dx(0.4e-6, 4.8e-9)}),
    "v6000-dx0.3-dt2.7ns": ("6000 vertices, dx 0.3 um, dt 2.7 ns (tau 0.59)",
                            {"membrane_model.cell.vertices": 6000, **_dx(0.3e-6, 2.7e-9)}),
    # the 0.4 um grid at 2 x that time step (tau 0.68): V2's observables within 0.09 % of dt 4.8 ns in half the
    # steps (README, "The 0.4 um sweep at 2 x the time step"); the converged sweep's setting
    "v3000-dx0.4-dt9.6ns": ("3000 vertices, dx 0.4 um, dt 9.6 ns (tau 0.68)",
                            {"membrane_model.cell.vertices": 3000, **_dx(0.4e-6, 9.6e-9)}),
}
FULL_REFERENCE = "v3000-dx0.5"
QUICK_SETTINGS = (STUDY, "v500", "v1000", "f32", "v3000")
QUICK_REFERENCE = "v3000"


def _spacing(name: str) -> float:
    """The grid spacing (m) of a chart setting: its change, or the study's 1 um."""
    return float(SETTINGS[name][1].get("units.grid_spacing", 1e-6))


def setting_scene(name: str) -> dict:
    scene = R.case_scene("V2-L2-W2")
    for path, value in SETTINGS[name][1].items():
        set_path(scene, path, value)
    return scene


def observables(path) -> dict:
    """The study's observables of one finished run (SI), from the cell's release on."""
    import h5py

    from plugins.study.plot import read_run, released
    run = read_run(path)
    s = released(run)
    x_m = float(run["attrs"]["x_m"])
    order = np.argsort(s["cell_centroid_x"])
    at_xm = lambda key: float(np.interp(x_m, s["cell_centroid_x"][order], s[key][order]))  # noqa: E731
    with h5py.File(path, "r") as h5:
        a = h5.attrs
        return {"max_porosity": float(a["max_porosity"]) if "max_porosity" in a else np.nan,
                "D_at_x_m": at_xm("cell_axial_length"), "H_at_x_m": at_xm("cell_height"),
                "velocity_at_x_m": at_xm("cell_velocity"),
                "concentration_ratio_30s": (float(a["concentration_ratio_final"])
                                            if "concentration_ratio_final" in a else np.nan)}


def pareto(times, errors) -> np.ndarray:
    """Mask of the points no other point beats in both wall time and error."""
    t, e = np.asarray(times, float), np.asarray(errors, float)
    keep = np.isfinite(t) & np.isfinite(e)
    front = np.zeros(len(t), bool)
    for i in np.nonzero(keep)[0]:
        dominated = keep & (t <= t[i]) & (e <= e[i]) & ((t < t[i]) | (e < e[i]))
        front[i] = not dominated.any()
    return front


def relative_error(value: float, reference: float) -> float:
    """A chart's error column: |value - reference| / |reference| (NaN for a zero reference)."""
    return abs(value - reference) / abs(reference) if reference else np.nan


def chart_rows(rows: list[dict], paths: dict, reference: str) -> list[dict]:
    ok = {r["case"]: r for r in rows if r["status"] == "finished"}
    if reference not in ok:
        return []
    ref = observables(paths[reference])
    out = []
    for name, r in ok.items():
        obs = observables(paths[name])
        row = {"setting": name, "label": SETTINGS[name][0], "wall_time_s": r["wall_time_s"],
               "reference": name == reference}
        for key, _ in OBSERVABLES:
            row[key] = obs[key]
            row[f"error_{key}"] = relative_error(obs[key], ref[key])
        out.append(row)
    return out


def write_chart(crows: list[dict], out_dir: Path) -> tuple[Path, Path]:
    """chart.csv (the format core/fidelity.py reads) and chart.png (errors against wall time)."""
    return write_chart_csv(crows, out_dir), plot_chart(crows, out_dir)


def write_chart_csv(crows: list[dict], out_dir: Path, extra_changes: dict | None = None) -> Path:
    """chart.csv; each row's ``changes`` are its setting's (SETTINGS) plus ``extra_changes`` (what every run of
    the chart had beyond its setting, e.g. the grid ladder's float32)."""
    out_dir = Path(out_dir)
    csv_path = out_dir / "chart.csv"
    keys = ["setting", "label", "wall_time_s", "reference"] + [k for k, _ in OBSERVABLES] + [f"error_{k}" for k, _ in OBSERVABLES]
    tmp = csv_path.with_name(csv_path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys + ["pareto_" + k for k, _ in OBSERVABLES] + ["changes"])
        w.writeheader()
        fronts = {k: pareto([r["wall_time_s"] for r in crows], [r[f"error_{k}"] if not r["reference"] else np.nan
                                                                for r in crows]) for k, _ in OBSERVABLES}
        for i, r in enumerate(crows):
            # the scene changes that make the setting: what [fidelity] mode = "auto" applies (core/fidelity.py)
            w.writerow(r | {"pareto_" + k: bool(fronts[k][i]) for k, _ in OBSERVABLES}
                       | {"changes": json.dumps(SETTINGS[r["setting"]][1] | (extra_changes or {}))})
    os.replace(tmp, csv_path)
    return csv_path


def plot_chart(crows: list[dict], out_dir: Path) -> Path:
    from matplotlib.ticker import FuncFormatter, NullFormatter

    from plugins.study.plot import _figure, _save
    fig = _figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    others = [r for r in crows if not r["reference"]]
    for ax, (key, title) in zip(axes, OBSERVABLES):
        t = np.array([r["wall_time_s"] for r in others])
        e = np.array([max(r[f"error_{key}"], 1e-5) for r in others])
        front = pareto(t, e)
        ax.scatter(t, e, color="0.5", zorder=2)
        order = np.argsort(t[front])
        ax.plot(t[front][order], e[front][order], color="tab:red", lw=1, zorder=1, label="Pareto front")
        for r, ti, ei in zip(others, t, e):
            ax.annotate(r["label"], (ti, ei), fontsize=6, xytext=(3, 2), textcoords="offset points")
            if r["setting"] == STUDY:
                ax.scatter([ti], [ei], s=90, facecolors="none", edgecolors="tab:blue", zorder=3,
                           label="the study's choice")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        lo, hi = np.nanmin(t), np.nanmax(t)
        ax.set_xticks([v for v in (5, 10, 20, 50, 100, 200, 500, 1000, 2000) if lo / 1.5 <= v <= hi * 1.5])
        ax.set_xlabel("wall time of the whole case (s)")
        ax.set_ylabel("relative error")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    ref = next((r["label"] for r in crows if r["reference"]), "?")
    axes[-1].axis("off")
    axes[-1].text(0, 0.9, f"V2/L2/W2 compound cell\nerrors against: {ref}\n(its own wall time: "
                  f"{next((r['wall_time_s'] for r in crows if r['reference']), np.nan):.0f} s)", va="top")
    fig.suptitle("speed against accuracy")
    return _save(fig, Path(out_dir) / "chart.png")


def add_arguments(p):
    p.add_argument("--quick", action="store_true",
                   help=f"a few settings ({', '.join(QUICK_SETTINGS)}), errors against {QUICK_REFERENCE}")
    p.add_argument("--settings", default=None, help="comma-separated subset of: " + ", ".join(SETTINGS))
    p.add_argument("--reference", default=None, help="the setting errors are taken against (default: "
                                                     f"{FULL_REFERENCE}, or {QUICK_REFERENCE} with --quick)")
    p.add_argument("--jobs", type=int, default=1, help="settings run in parallel on local processes")
    p.add_argument("-o", "--output", default="chart", help="output folder (default ./chart)")


def run(args) -> int:
    from core.cli import jobs_option, names_option
    jobs_option(args.jobs)
    names = names_option("--settings", args.settings, QUICK_SETTINGS if args.quick else SETTINGS, SETTINGS)
    reference = args.reference or (QUICK_REFERENCE if args.quick else FULL_REFERENCE)
    names_option("--reference", reference, (), SETTINGS)
    if reference not in names:
        names = names + (reference,)
    ref_dx = _spacing(reference)
    finer = [n for n in names if _spacing(n) < ref_dx]
    if finer:
        console.warn(f"{', '.join(finer)} run on a finer grid than the reference {reference} "
                     f"({ref_dx * 1e6:g} um): their errors are their distance from a coarser answer, not their "
                     f"error; give the finest as --reference for that")
    from core.cli import output_folder
    out_dir = output_folder("-o", args.output)
    t0 = time.perf_counter()
    log = console.info
    scenes = {n: setting_scene(n) for n in names}
    rows = R.run_cases(out_dir, scenes, args.jobs, None, (), log)
    paths = {n: out_dir / "cases" / f"{n}-{R.scene_hash(scenes[n])}.h5" for n in names}
    crows = chart_rows(rows, paths, reference)
    if not crows:
        print(f"error: the reference setting {reference!r} did not finish; no chart", file=sys.stderr)
        return 3
    csv_path, png = write_chart(crows, out_dir)
    for r in crows:
        errs = ", ".join(f"{k} {r['error_' + k]:.2%}" for k, _ in OBSERVABLES)
        print(f"{r['label']:<32} {r['wall_time_s']:7.1f} s  {'(reference)' if r['reference'] else errs}")
    print(f"wrote {csv_path}, {png} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0
