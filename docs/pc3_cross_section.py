"""How the PC-3 cell's volume sits along the slit: its cross-section A(x) at Table III's positions.

Usage::

    python docs/pc3_cross_section.py RUN.h5 [--spacing 0.1e-6] [--plot a_of_x.png]

Reads the mesh snapshots of ``squeezelab run scenes/pc3_validation.toml`` (output.mesh_interval) and, for the
snapshot nearest each of the four positions of docs/pc3_validation.py, the area A(x) of the cell's section by
the plane x = const. The closed mesh is rasterised along lines in x on a (y, z) grid of the given spacing, each
crossing signed by its triangle's normal, so that every raster node gets its winding number: A(x) is the area
inside the cell at least once (winding 1 or more). Where the membrane has passed through itself a node is
enclosed twice (winding 2) or inside out (winding below 0); those volumes are printed apart, and the occupied
volume plus the first less the second is the mesh's own volume (printed beside it as a check).

Printed per position: the cell's volume before the slit, in it and after it; in the slit, the mean and the
largest A against the slit's section; and the length a cell of this volume would need at that mean fill.
This is the volume budget behind D at position 3: Table III's D = 32.4-32.6 um with H = 5.00 um is a cell wholly
in the 34 um slit, which at the cell's volume needs a mean section of V / D over its whole length.
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import attrs
import h5py
import math

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pc3_validation import RULES, TABLE_III, analyse  # noqa: E402
from plugins.contacts.wall import SoftSphereWallConfig  # noqa: E402

UM = 1e6


@numba.njit(cache=True)
def _winding_lines(x, tri, ny, nz, nx, shift, out):
    """out[w_index, ix] += 1 for every raster node (ix, iy, iz) whose winding number is w (index w + 2, for w
    from -2 to 3; beyond, clipped): the crossings of each x-line (y = iy + shift, z = iz + shift) with the
    triangles, signed by the x-component of their normal, summed along the line from its start."""
    count = np.zeros(ny * nz + 1, np.int64)
    for sweep in range(2):
        if sweep == 1:
            for L in range(ny * nz):
                count[L + 1] += count[L]
            xs = np.empty(count[ny * nz])
            sg = np.empty(count[ny * nz], np.int64)
            fill = count[:ny * nz].copy()
        for t in range(tri.shape[0]):
            a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
            ya, za, yb, zb, yc, zc = x[a, 1], x[a, 2], x[b, 1], x[b, 2], x[c, 1], x[c, 2]
            det = (yb - ya) * (zc - za) - (yc - ya) * (zb - za)      # the normal's x-component, twice
            if det == 0.0:
                continue
            for iz in range(max(0, int(math.ceil(min(za, zb, zc) - shift))),
                            min(nz - 1, int(math.floor(max(za, zb, zc) - shift))) + 1):
                pz = iz + shift
                for iy in range(max(0, int(math.ceil(min(ya, yb, yc) - shift))),
                                min(ny - 1, int(math.floor(max(ya, yb, yc) - shift))) + 1):
                    py = iy + shift
                    l1 = ((py - ya) * (zc - za) - (yc - ya) * (pz - za)) / det
                    l2 = ((yb - ya) * (pz - za) - (py - ya) * (zb - za)) / det
                    l0 = 1.0 - l1 - l2
                    if l0 < 0.0 or l1 < 0.0 or l2 < 0.0:
                        continue
                    L = iz * ny + iy
                    if sweep == 0:
                        count[L + 1] += 1
                    else:
                        xs[fill[L]] = l0 * x[a, 0] + l1 * x[b, 0] + l2 * x[c, 0]
                        sg[fill[L]] = 1 if det > 0.0 else -1
                        fill[L] += 1
    for L in range(ny * nz):
        lo, hi = count[L], count[L + 1]
        if hi - lo < 2:
            continue
        order = np.argsort(xs[lo:hi]) + lo
        w = 0
        for p in range(hi - lo - 1):
            # entering through an outward face (normal against the line's +x) raises the winding by one
            w -= sg[order[p]]
            k = min(max(w, -2), 3) + 2
            for ix in range(max(0, int(math.ceil(xs[order[p]]))), min(nx - 1, int(math.floor(xs[order[p + 1]]))) + 1):
                out[k, ix] += 1


def section_profile(x: np.ndarray, triangles: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(x of each raster plane, A_w there for the winding numbers w = -2 .. 3 [6, planes]) of the closed mesh
    x [n, 3] (m) on planes ``spacing`` apart: A = A_1 + 2 A_2 + ... - A_-1 ... integrates to the mesh's signed
    volume; a surface that passes through itself shows as A_w at w other than 0 and 1."""
    lo = x.min(axis=0) - 2 * spacing
    hi = x.max(axis=0) + 2 * spacing
    nx, ny, nz = (np.ceil((hi - lo) / spacing).astype(int) + 1).tolist()
    out = np.zeros((6, nx), np.int64)
    _winding_lines((x - lo) / spacing, np.ascontiguousarray(triangles, dtype=np.int64), ny, nz, nx, 1.234567e-6, out)
    return lo[0] + np.arange(nx) * spacing, out * spacing ** 2


def self_overlap(area_w: np.ndarray, spacing: float) -> tuple[float, float]:
    """(volume enclosed twice or more, counted once per extra layer: sum over w >= 2 of (w - 1) A_w dx; volume
    inside out: sum over w < 0 of |w| A_w dx) from ``section_profile``'s areas: zero for a membrane that does not
    pass through itself. The occupied volume (w >= 1) plus the first less the second is the mesh's volume."""
    w = np.arange(-2, 4)[:, None]
    return (float(((w[4:] - 1) * area_w[4:]).sum() * spacing), float((-w[:2] * area_w[:2]).sum() * spacing))


def mesh_volume(x: np.ndarray, tri: np.ndarray) -> float:
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="HDF5 output of scenes/pc3_validation.toml")
    p.add_argument("--spacing", type=float, default=0.1e-6, help="raster spacing (m), default 0.1 um")
    p.add_argument("--plot", help="write A(x) at the four positions to this PNG")
    args = p.parse_args(argv)
    r = analyse(args.run)
    mt, cell, _, events = r["_shapes"]
    with h5py.File(args.run, "r") as h5:
        tri = h5["meshes/cell/triangles"][:]
        text = h5["scene"][()]
    scene = tomllib.loads(text.decode() if isinstance(text, bytes) else str(text))
    geometry = scene.get("geometry", {})
    width, depth = float(geometry["constriction_width"]), float(geometry["depth"])
    walls = scene.get("contact", {}).get("soft-sphere-wall")
    listed = "soft-sphere-wall" in scene.get("components", {}).get("contact", [])
    cutoff = float((walls or {}).get("cutoff", attrs.fields(SoftSphereWallConfig).cutoff.default)) if listed else 0.0
    reach = (width - 2 * cutoff) * (depth - 2 * cutoff)
    """The section the vertices reach before the wall contact pushes: the slit less its cut-off on every side (a
    soft bound: pressed, vertices come closer)."""
    xs, xe = r["x_s"], r["x_e"]
    cell_volume = mesh_volume(cell[0], tri)
    slit = width * depth
    print(f"slit {xs * UM:.1f}-{xe * UM:.1f} um, section {width * UM:.2f} x {depth * UM:.2f} = {slit * 1e12:.1f} um^2; "
          f"raster {args.spacing * UM:.2f} um; less the wall cut-off {cutoff * UM:.2f} um: {reach * 1e12:.1f} um^2, "
          f"which a cell of this volume fills over {cell_volume / reach * UM:.1f} um")
    print("| position | rule | snapshot - event (us) | V before / in / after the slit (um^3) | mean A in the slit "
          "(um^2) | largest A in the slit (um^2) at x - x_s (um) | V / mean A (um) | D ours, exp. (um) | "
          "counted twice / inside out (um^3) |")
    print("|---|---|---|---|---|---|---|---|---|")
    profiles = []
    for i, te in enumerate(events):
        if te is None:
            continue
        k = int(np.argmin(np.abs(mt - te)))
        xk = cell[k]
        px, area_w = section_profile(xk, tri, args.spacing)
        area = area_w[3:].sum(axis=0)                      # inside the cell at least once (winding 1 or more)
        dv = area * args.spacing
        before, inside, after = dv[px < xs].sum(), dv[(px >= xs) & (px < xe)].sum(), dv[px >= xe].sum()
        total = mesh_volume(xk, tri)
        twice, inverted = self_overlap(area_w, args.spacing)
        occupied = (px >= xs) & (px < xe) & (area > 0)
        mean_fill = float(area[occupied].mean()) if occupied.any() else 0.0
        in_slit = np.where((px >= xs) & (px < xe), area, -np.inf)
        j = int(np.argmax(in_slit))
        profiles.append((i, px, area))
        print(f"| {i + 1} | {RULES[i]} | {(mt[k] - te) * 1e6:+.1f} | {before * 1e18:.0f} / {inside * 1e18:.0f} / "
              f"{after * 1e18:.0f} (+ {twice * 1e18:.0f} - {inverted * 1e18:.0f} = {(dv.sum() + twice - inverted) * 1e18:.0f}, "
              f"mesh {total * 1e18:.0f}) | {mean_fill * 1e12:.1f} | "
              + (f"{area[j] * 1e12:.1f} at {(px[j] - xs) * UM:+.1f}" if occupied.any() else "–") + " | "
              f"{(total / mean_fill * UM) if mean_fill else float('nan'):.1f} | "
              f"{(xk[:, 0].max() - xk[:, 0].min()) * UM:.2f}, {TABLE_III['b'][i][0]:.2f} | "
              f"{twice * 1e18:.0f} / {inverted * 1e18:.0f} |")
    # the membrane through itself over the whole passage, in every snapshot
    worst = (0.0, None)
    for k in range(len(mt)):
        v = sum(self_overlap(section_profile(cell[k], tri, args.spacing)[1], args.spacing))
        if v > worst[0]:
            worst = (v, k)
    if worst[1] is None or worst[0] < 1e-18:
        print("the cell membrane never passes through itself in the snapshots (less than 1 um^3 counted twice or "
              "inside out)")
    else:
        k = worst[1]
        print(f"largest volume the membrane encloses twice or inside out (it has passed through itself): "
              f"{worst[0] * 1e18:.0f} um^3 ({worst[0] / mesh_volume(cell[k], tri):.1%} of the cell), at centroid - x_s = "
              f"{(cell[k][:, 0].mean() - xs) * UM:+.1f} um (snapshot at {mt[k] * 1e6:.0f} us)")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for i, px, area in profiles:
            ax.plot((px - xs) * UM, area * 1e12, label=f"{i + 1}: {RULES[i]}")
        ax.axhline(slit * 1e12, color="k", lw=0.8, ls="--", label="slit section")
        ax.axhline(reach * 1e12, color="k", lw=0.8, ls=":", label=f"less the {cutoff * UM:g} um wall cut-off")
        ax.set_title("section inside the cell (counted once where the membrane has folded through itself)", fontsize=8)
        ax.axvspan(0, (xe - xs) * UM, color="0.9", zorder=0)
        ax.set_xlabel("x - x_s (um)")
        ax.set_ylabel("cell section A(x) (um^2)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=130)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
