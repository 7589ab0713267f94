"""``squeezelab plot``: PNG figures of a squeeze run, read from its HDF5 output (h5py + matplotlib only).

* ``PREFIX_profiles.png``, the study's Fig. 6(a)-(c): centre velocity, axial length D and height H of
  the cell against its centroid position x, after the cell's release at x_0; the constriction shaded.
* ``PREFIX_outlines.png``, Fig. 5: the cell and nucleus outlines in the mid-plane z = z_c at the
  labelled snapshots x_s, x_m, x_e, x_f, with the channel walls; the cell coloured by areal strain.

The file is in SI units (see ``core/output.py``); the axes show µm and mm/s. Registered as a command
(``squeezelab_commands``, plugins/plugin.py); the sweeps draw their figures with its helpers.
"""
from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np

from core.errors import SceneError

POSITIONS = ("x_s", "x_m", "x_e", "x_f")
PROFILE_SERIES = ("time", "cell_centroid_x", "cell_velocity", "cell_axial_length", "cell_height")
UM, MM_S = 1e6, 1e3          # m -> µm, m/s -> mm/s
MEMBRANE_COLOURS = {"cell": "tab:blue", "nucleus": "tab:red"}


class PlotError(SceneError):
    """A file that cannot be plotted; shown by the CLI as ``error: ...`` with exit code 2."""

    def __init__(self, message: str):
        ValueError.__init__(self, message)
        self.path, self.value, self.allowed, self.hint = "plot", None, message, None


# --------------------------------------------------------------------------------------------- geometry
def plane_section(positions: np.ndarray, triangles: np.ndarray, z0: float):
    """Where the plane z = z0 cuts a triangulated surface.

    Returns ``(segments, index)``: segments [s, 2, 2] (x-y endpoints) and the triangle each comes from.
    For an outward-oriented closed surface the segments run counter-clockwise seen from +z, so the
    shoelace sum over them is the enclosed area. A vertex exactly on the plane counts as above it.
    """
    x = np.asarray(positions, dtype=np.float64)[np.asarray(triangles)]   # [t, 3, 3]
    d = x[..., 2] - z0                                                    # [t, 3]
    a, b = np.array([0, 1, 2]), np.array([1, 2, 0])                       # the edges a -> b
    above = d >= 0
    cut = above[:, a] != above[:, b]                                      # [t, 3]; two per cut triangle
    hit = np.nonzero(cut.any(axis=1))[0]
    if hit.size == 0:
        return np.zeros((0, 2, 2)), np.zeros(0, dtype=np.int64)
    xh, dh, ch = x[hit], d[hit], cut[hit]
    da, db = dh[:, a], dh[:, b]
    s = np.divide(da, da - db, out=np.zeros_like(da), where=ch)
    p = xh[:, a] + s[..., None] * (xh[:, b] - xh[:, a])                   # [h, 3, 3] edge crossings
    seg = p[ch].reshape(-1, 2, 3)[..., :2]
    # orient along e_z x n (counter-clockwise around an outward normal n)
    n = np.cross(xh[:, 1] - xh[:, 0], xh[:, 2] - xh[:, 0])
    tangent = np.stack([-n[:, 1], n[:, 0]], axis=1)
    flip = np.einsum("ij,ij->i", seg[:, 1] - seg[:, 0], tangent) < 0
    seg[flip] = seg[flip][:, ::-1]
    return seg, hit


def enclosed_area(segments: np.ndarray) -> float:
    """Shoelace area of a closed outline given as oriented segments (any order)."""
    p, q = segments[:, 0], segments[:, 1]
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


# ------------------------------------------------------------------------------------------------ input
def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _attr(h5, name):
    v = h5.attrs.get(name)
    return None if v is None else (_text(v) if isinstance(v, (bytes, str)) else float(np.asarray(v).ravel()[0]))


def _walls(h5, attrs: dict):
    """(W, W_sq, taper, y of the lower wall) of a channel, or None when the run had no channel."""
    try:
        scene = tomllib.loads(_text(h5["scene"][()])) if "scene" in h5 else {}
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        scene = {}
    geometry = scene.get("geometry")
    kind = attrs.get("geometry") or scene.get("components", {}).get("geometry")
    if not isinstance(geometry, dict) or kind != "channel":
        return None
    # the walls the fluid saw (voxelised, like x_s and x_e) when recorded, else the scene's values
    W = attrs.get("effective_width") or geometry.get("width")
    W_sq = attrs.get("effective_constriction_width") or geometry.get("constriction_width")
    if W is None or W_sq is None:
        return None
    # the lower wall's y (0 before the channel was centred on the scene's centre line, 22 December 2026)
    return float(W), float(W_sq), float(geometry.get("taper_length", 0.0)), float(attrs.get("channel_low_y", 0.0))


def read_run(path) -> dict:
    """Everything the figures need from a squeeze run's HDF5 file (SI units)."""
    import h5py
    path = Path(path)
    if path.is_dir():
        raise PlotError(f"{path}: is a folder; give the HDF5 output of `squeezelab run` (OUT.h5)")
    if not path.is_file():
        raise PlotError(f"{path}: no such file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as e:
        raise PlotError(f"{path}: not a readable HDF5 file ({e})") from None
    with h5:
        if "series" not in h5 or not isinstance(h5["series"], h5py.Group):
            raise PlotError(f"{path}: has no /series group (is it the output of `squeezelab run`?)")
        missing = [k for k in PROFILE_SERIES if k not in h5["series"]]
        if missing:
            raise PlotError(f"{path}: /series lacks {', '.join(missing)} (the squeeze reporter's series; "
                            "was the run a squeeze scene with a cell?)")
        series = {k: np.asarray(h5["series"][k][()], dtype=np.float64).reshape(-1) for k in PROFILE_SERIES}
        empty = [k for k in PROFILE_SERIES if not np.isfinite(series[k]).any()]
        if empty:            # a figure of nothing (exit 0) said less than this
            raise PlotError(f"{path}: /series/{empty[0]} holds no finite sample"
                            f"{' (and ' + ', '.join(empty[1:]) + ')' if len(empty) > 1 else ''}: nothing to plot")
        attrs = {k: _attr(h5, k) for k in h5.attrs}
        run = {"path": path, "series": series, "attrs": attrs, "walls": _walls(h5, attrs),
               "snapshots": [], "release_time": None}
        if "meshes" in h5 and "label" in h5["meshes"] and "time" in h5["meshes"]:
            g = h5["meshes"]
            labels = [_text(v) for v in g["label"][()]]
            times = np.asarray(g["time"][()], dtype=np.float64)
            if "x_0" in labels:
                run["release_time"] = float(times[labels.index("x_0")])
            names = [n for n in g if isinstance(g[n], h5py.Group) and {"positions", "triangles"} <= set(g[n])]
            names.sort(key=lambda n: (n != "cell", n))
            for label in POSITIONS:
                if label not in labels:
                    continue
                k = labels.index(label)
                meshes = {}
                for n in names:
                    strain = g[n]["areal_strain"][k] if "areal_strain" in g[n] else None
                    meshes[n] = (np.asarray(g[n]["positions"][k]), np.asarray(g[n]["triangles"][()]), strain)
                if meshes:
                    run["snapshots"].append((label, float(times[k]), meshes))
    return run


# ----------------------------------------------------------------------------------------------- output
def _figure(**kw):
    """A matplotlib Figure on the Agg canvas (no pyplot, no global backend state)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise PlotError('plots need matplotlib: pip install -e ".[plot]"') from None
    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    """Write the PNG atomically: a temporary name in the same folder, then a rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fig.savefig(tmp, format="png", dpi=150)
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:                 # the folder is not one (a file in its place): nothing was written
            pass
        raise PlotError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def _constriction(ax, attrs: dict, labels: bool):
    xs, xm, xe = (attrs.get(k) for k in ("x_s", "x_m", "x_e"))
    if xs is not None and xe is not None:
        ax.axvspan(xs * UM, xe * UM, color="0.85", zorder=0)
    for name, x in (("x_s", xs), ("x_m", xm), ("x_e", xe)):
        if x is None:
            continue
        ax.axvline(x * UM, color="0.3", ls=":", lw=1)
        if labels:
            ax.annotate(f"${name[0]}_{name[2]}$", (x * UM, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(0, 2), textcoords="offset points", ha="center", va="bottom")


def released(run: dict) -> dict:
    """The profile series from the cell's release (the "x_0" snapshot) on; all of them without one."""
    s, t0 = run["series"], run["release_time"]
    if t0 is None:
        return s
    keep = s["time"] >= t0 - 1e-9 * abs(t0)
    if not keep.any():
        raise PlotError(f"{run['path']}: no series samples after the cell's release at t = {t0:.4g} s")
    return {k: v[keep] for k, v in s.items()}


def velocity_title(attrs: dict) -> str:
    """The profiles' title: the average cell velocity in the reading the target was for
    (``velocity_reading``, protocol.velocity_reading: 'transit' over the constriction, or 'passage'), the target
    and a run that did not finish."""
    v, target = attrs.get("average_cell_velocity"), attrs.get("target_velocity") or 0.0
    t_e = attrs.get("time_at_x_e")                   # -1: the centroid never reached x_e
    reached = v is not None and v > 0 and (t_e is None or t_e >= 0.0)
    reading = str(attrs.get("velocity_reading", "transit"))
    if reading == "passage":                         # the reading the target was for (protocol.velocity_reading)
        v = attrs.get("passage_average_cell_velocity")
        reached = v is not None and v > 0
    if not reached:
        title = ("average cell velocity: not measured (no passage recorded)" if reading == "passage"
                 else "average cell velocity: not reached (the centroid did not pass x_s to x_e)")
    else:
        title = f"average cell velocity {v * MM_S:.0f} mm/s" + (" (passage reading)" if reading == "passage" else "")
    if target > 0:
        title += f" (target {target * MM_S:.0f} mm/s)"
    status = attrs.get("status")
    if status and status != "finished":
        title += f" [run {status}]"
    return title


def plot_profiles(run: dict, out: Path) -> Path:
    """Fig. 6(a)-(c): centre velocity, D and H against the cell centroid x, after the release at x_0."""
    s, attrs = released(run), run["attrs"]
    x = s["cell_centroid_x"] * UM
    fig = _figure(figsize=(6.4, 7.2), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("cell_velocity", MM_S, "centre velocity (mm/s)"),
            ("cell_axial_length", UM, "axial length D (µm)"),
            ("cell_height", UM, "height H (µm)"))
    for i, (ax, (key, scale, ylabel)) in enumerate(zip(axes, rows)):
        _constriction(ax, attrs, labels=i == 0)
        ax.plot(x, s[key] * scale, color="tab:blue", lw=1.5)
        ax.set_ylabel(ylabel)
        ax.text(0.01, 0.95, f"({'abc'[i]})", transform=ax.transAxes, ha="left", va="top")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("cell centroid x (µm)")
    title = velocity_title(attrs)
    fig.suptitle(f"{run['path'].name}: {title}")
    return _save(fig, out)


def plot_outlines(run: dict, out: Path) -> Path:
    """Fig. 5: cell and nucleus outlines in the mid-plane at x_s, x_m, x_e, x_f, with the channel walls."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    snaps = run["snapshots"]
    attrs, walls = run["attrs"], run["walls"]
    sections = []
    for label, t, meshes in snaps:
        ref = meshes.get("cell", next(iter(meshes.values())))
        z0 = float(ref[0][:, 2].mean())
        xc = float(ref[0][:, 0].mean())
        cut = {n: plane_section(pos, tri, z0) + (strain,) for n, (pos, tri, strain) in meshes.items()}
        sections.append((label, t, z0, xc, cut))
    strains = np.concatenate([np.asarray(c["cell"][2])[c["cell"][1]] for *_, c in sections
                              if "cell" in c and c["cell"][2] is not None] or [np.zeros(0)])
    norm = None
    if strains.size:
        lo, hi = np.percentile(strains, [1, 99])
        from matplotlib.colors import Normalize
        norm = Normalize(lo, hi if hi > lo else lo + 1e-6)
        extend = {(False, False): "neither", (True, False): "min", (False, True): "max", (True, True): "both"}[
            (bool(strains.min() < norm.vmin), bool(strains.max() > norm.vmax))]

    xs, xe = attrs.get("x_s"), attrs.get("x_e")
    fig = _figure(figsize=(7.0, 1.2 + 1.9 * len(sections)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(sections), 1, sharex=True, squeeze=False)[:, 0])
    mappable = None
    for ax, (label, t, z0, xc, cut) in zip(axes, sections):
        if walls is not None and xs is not None and xe is not None:
            W, W_sq, T, b = (v * UM for v in walls)
            y_in = 0.5 * (W - W_sq)
            x0, x1 = xs * UM, xe * UM
            for poly in ([(x0 - T, b), (x0, b + y_in), (x1, b + y_in), (x1 + T, b)],
                         [(x0 - T, b + W), (x0, b + W - y_in), (x1, b + W - y_in), (x1 + T, b + W)]):
                ax.add_patch(Polygon(poly, closed=True, facecolor="0.75", edgecolor="0.4", lw=0.8, zorder=0))
            ax.axhline(b, color="0.4", lw=1.2)
            ax.axhline(b + W, color="0.4", lw=1.2)
        for name, (seg, tri, strain) in cut.items():
            if not len(seg):
                continue
            if name == "cell" and strain is not None and norm is not None:
                lc = LineCollection(seg * UM, array=np.asarray(strain)[tri], cmap="viridis", norm=norm, lw=1.8)
                mappable = lc
            else:
                lc = LineCollection(seg * UM, colors=MEMBRANE_COLOURS.get(name, "tab:green"), lw=1.5)
            ax.add_collection(lc)
        ax.set_aspect("equal")
        ax.autoscale_view()
        if walls is not None:
            ax.set_ylim((walls[3] - 0.5e-6) * UM, (walls[3] + walls[0]) * UM + 0.5)
        ax.set_ylabel("y (µm)")
        ax.set_title(f"${label[0]}_{label[2]}$: t = {t * UM:.1f} µs, cell centroid x = {xc * UM:.1f} µm, "
                     f"section z = {z0 * UM:.1f} µm", fontsize=9)
    axes[-1].set_xlabel("x (µm)")
    left = min(ax.get_xlim()[0] for ax in axes)
    right = max(ax.get_xlim()[1] for ax in axes)
    if walls is not None and xs is not None:
        left, right = min(left, xs * UM - walls[2] * UM - 2), max(right, xe * UM + walls[2] * UM + 2)
    axes[0].set_xlim(left, right)
    handles = [Line2D([], [], color=MEMBRANE_COLOURS.get(n, "tab:green"), label=n) for n in sections[0][4]]
    if mappable is not None:
        handles[0].set(color=mappable.cmap(0.5), label="cell (coloured by areal strain)")
        fig.colorbar(mappable, ax=list(axes), label="areal strain (A − A₀)/A₀", extend=extend,
                     shrink=0.8, aspect=40, pad=0.02)
    fig.suptitle(f"{run['path'].name}: cell shapes in the mid-plane")
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9, frameon=False)
    return _save(fig, out)


def plot_run(path, prefix=None, notes=None, overwrite: bool = True) -> list[Path]:
    """Both figures of a squeeze run; returns the PNGs written. ``notes`` collects what was skipped. Without
    ``overwrite`` (the CLI's default) an existing figure is not replaced: a PlotError names it."""
    run = read_run(path)
    _figure()                                    # fail early, and clearly, without matplotlib
    p = Path(path)
    prefix = str(prefix) if prefix is not None else str(p.with_suffix("") if p.suffix == ".h5" else p)
    targets = [Path(prefix + "_profiles.png")] + ([Path(prefix + "_outlines.png")] if run["snapshots"] else [])
    parent = targets[0].parent
    if parent.exists() and not parent.is_dir():
        raise PlotError(f"cannot write {targets[0]}: {parent} is a file, not a folder")
    there = [str(t) for t in targets if t.exists()]
    if there and not overwrite:
        raise PlotError(f"{' and '.join(there)} exist: give another -o prefix, or --overwrite to replace them")
    status = run["attrs"].get("status")
    if notes is not None and status and status != "finished":
        why = run["attrs"].get("failure")
        at = run["attrs"].get("failed_at_step")
        notes.append(f"{p} holds a run that is {status}" + (f" (at step {at}: {why})" if why else "")
                     + "; the figures show what it recorded up to the state it holds")
    written = [plot_profiles(run, targets[0])]
    if run["snapshots"]:
        written.append(plot_outlines(run, targets[1]))
    elif notes is not None:
        notes.append(f"{p}: no outlines, /meshes has no snapshots labelled {', '.join(POSITIONS)}")
    return written


def add_arguments(p):
    p.add_argument("file", metavar="OUT.h5", help="HDF5 output of `squeezelab run`")
    p.add_argument("-o", "--prefix", help="figure path prefix: PREFIX_profiles.png, PREFIX_outlines.png "
                   "(default: OUT without .h5)")
    p.add_argument("--overwrite", action="store_true", help="replace figures that exist (else refused, nothing "
                                                            "written)")


def run(args) -> int:
    """``squeezelab plot OUT.h5``: print the PNGs written; notes (a failed run, no snapshots) on stderr."""
    import sys
    notes = []
    for path in plot_run(args.file, args.prefix, notes, overwrite=args.overwrite):
        print(path)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    return 0
