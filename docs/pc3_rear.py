"""What holds the PC-3 cell's rear back in the slit: the membrane's sliding on the walls, its stretch and the
fluid around it, at one of Table III's positions (default 3, the centroid at x_m).

Usage::

    python docs/pc3_rear.py RUN.h5 [--position 3] [--plot rear.png] [--passage]

It reads any squeeze run with fluid snapshots (scenes/study_squeeze.toml as well: the positions are then its
own x_s, x_m crossings by the same rules).

RUN.h5 is ``squeezelab run scenes/pc3_validation.toml ... --set output.fluid_snapshots=true`` (the fluid's
velocity and density with every mesh snapshot). For the snapshot nearest the position (docs/pc3_validation.py's
events), along the slit in bins of one grid spacing in x, it prints:

* the cell's vertices that lie against the slit's walls (nearer than 1 um to the walls y = y_lo, y_hi), their
  x-velocity (central difference of the snapshots either side) against U, the velocity of the centroid of the
  cell's volume (the mean of its vertices' velocities is printed beside it; the two differ where the volume
  moves into a part of the cell that holds few vertices): a membrane that slides with the cell moves at U;
  one that is left behind on the walls moves slower and is stretched between them and the rest of the cell;
* the areal strain of their triangles (the mesh's per-triangle ``areal_strain``);
* the fluid: the mean x-velocity over the slit's section (its flux over the section), split into the nodes
  inside the cell (winding number above 1/2) and outside it, the x-velocity at the first fluid node off the
  walls, and the pressure c_s^2 (rho - rho_ref) averaged over the section, rho_ref the
  mean density over the fluid (LB's pressure is c_s^2 rho up to a constant);
* the mean x-velocity of all the fluid inside the cell against U: for a membrane that lets no fluid through
  they are equal (the volume's centroid moves with the fluid it encloses); the excess is the through-flow's
  first moment, (1/V) times the integral of x (u - v).n over the membrane;
* the pressure drop over the slit and the mean velocity in its middle, beside the same at the release
  (x_0: the cell before the slit, the flow of the warm-up);
* the outline of the rear: the smallest x of the cell's vertices in the middle plane of the slit
  (|y - y_c| < one grid spacing), in bins of one grid spacing in z.

With ``--passage``, for every mesh snapshot (no fluid needed): the membrane area on the slit walls (triangles
whose centroid is in the slit within 1 um of a wall), its mean areal strain against the rest of the cell's,
and the share of the pore area (``pore_area``, where the scene has a pore model) that lies on it.
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from membranes.forces import winding_numbers  # noqa: E402
from pc3_validation import RULES, analyse  # noqa: E402

UM = 1e6
NEAR_WALL = 1e-6
"""A vertex within this of a slit wall (y) lies against it (m)."""


def slit_walls(solid: np.ndarray, origin, dx: float, i: int) -> tuple[float, float, float, float]:
    """(y_lo, y_hi, z_lo, z_hi) of the fluid at x-plane i: halfway bounce-back puts each wall half a spacing
    beyond the last fluid node."""
    fy = np.nonzero(~solid[i].all(axis=1))[0]
    fz = np.nonzero(~solid[i].all(axis=0))[0]
    return (origin[1] + (fy[0] - 0.5) * dx, origin[1] + (fy[-1] + 0.5) * dx,
            origin[2] + (fz[0] - 0.5) * dx, origin[2] + (fz[-1] + 0.5) * dx)


def on_slit_walls(points: np.ndarray, xs: float, xe: float, y_lo: float, y_hi: float) -> np.ndarray:
    """Which points [m, 3] (vertices, or triangle centroids) lie in the slit (x_s <= x < x_e) within NEAR_WALL of
    one of its walls y = y_lo, y_hi."""
    return ((points[:, 0] >= xs) & (points[:, 0] < xe)
            & (np.minimum(points[:, 1] - y_lo, y_hi - points[:, 1]) < NEAR_WALL))


def pressure(rho: np.ndarray, fluid: np.ndarray, cs2: float) -> np.ndarray:
    """c_s^2 (rho - rho_ref), rho_ref the mean density over the fluid nodes (Pa; LB's pressure up to a constant)."""
    return cs2 * (rho - rho[fluid].mean())


def volume_and_centroid(x: np.ndarray, tri: np.ndarray) -> tuple[float, np.ndarray]:
    """(V, centroid of the enclosed volume) of the closed mesh x [n, 3], tri [t, 3] (divergence theorem over
    the tetrahedra from the origin)."""
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    v6 = np.einsum("ij,ij->i", a, np.cross(b, c))
    volume = v6.sum() / 6.0
    return float(volume), ((a + b + c) * v6[:, None]).sum(axis=0) / (24.0 * volume)


def inside_cell(points: np.ndarray, x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Which points [m, 3] lie inside the closed mesh (winding number above 1/2)."""
    w = np.empty(len(points))
    winding_numbers(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(x),
                    np.ascontiguousarray(tri, dtype=np.int64), w)
    return w > 0.5


def slit_flow(p, u, fluid, xn, xs, xe, dx) -> tuple[float, float]:
    """(drop of the pressure p (``pressure``) from the slit's first to its last plane of nodes, mean x-velocity
    in its middle plane) of one fluid snapshot."""
    i1, i2 = int(np.argmin(np.abs(xn - (xs + 0.5 * dx)))), int(np.argmin(np.abs(xn - (xe - 0.5 * dx))))
    im = int(np.argmin(np.abs(xn - 0.5 * (xs + xe))))
    return float(p[i1][fluid[i1]].mean() - p[i2][fluid[i2]].mean()), float(u[im][..., 0][fluid[im]].mean())


def scene_units(text) -> tuple[float, float]:
    """(grid spacing, time step) in SI of the run's scene text (the defaults of core.units where it gives none)."""
    import attrs

    from core.units import UnitSystem
    units = tomllib.loads(text.decode() if isinstance(text, bytes) else str(text)).get("units", {})
    fields = attrs.fields(UnitSystem)
    return (float(units.get("grid_spacing", fields.grid_spacing.default)),
            float(units.get("time_step", fields.time_step.default)))


def wall_membrane_passage(path: str) -> int:
    """Print, per mesh snapshot, the cell membrane on the slit walls: its area, its areal strain against the
    rest's (area-weighted means) and its share of the pore area."""
    with h5py.File(path, "r") as h5:
        m = h5["meshes"]
        labels, times = list(m["label"].asstr()[()]), m["time"][:]
        tri = m["cell/triangles"][:]
        positions, strain = m["cell/positions"], m["cell/areal_strain"]
        pores = m["cell/pore_area"] if "pore_area" in m["cell"] else None
        if "fluid/solid" not in h5:
            print(f"{path}: no /fluid/solid (output.fields = true writes it when the run ends)", file=sys.stderr)
            return 1
        solid = h5["fluid/solid"][()]
        origin = np.asarray(h5["fluid"].attrs["origin"], float)
        text = h5["scene"][()]
        dx = scene_units(text)[0]
        xs, xe = float(h5.attrs["x_s"]), float(h5.attrs["x_e"])
        xn = origin[0] + dx * np.arange(solid.shape[0])
        y_lo, y_hi, _, _ = slit_walls(solid, origin, dx, int(np.argmin(np.abs(xn - 0.5 * (xs + xe)))))
        print("| t (us) | mark | centroid - x_s (um) | membrane on the walls (um^2, share) | its areal strain | the "
              "rest's | its share of the pore area (total um^2) |")
        print("|---|---|---|---|---|---|---|")
        for k in range(len(times)):
            x = positions[k]
            c = x[tri].mean(axis=1)
            area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1)
            on = on_slit_walls(c, xs, xe, y_lo, y_hi)
            e = strain[k]
            mean = lambda sel: float((e[sel] * area[sel]).sum() / area[sel].sum()) if sel.any() else float("nan")  # noqa
            pa = pores[k] if pores is not None else None
            share = (f"{pa[on].sum() / pa.sum():.0%} ({pa.sum() * 1e12:.0f})" if pa is not None and pa.sum() > 0
                     else "–")
            print(f"| {times[k] * 1e6:.1f} | {labels[k]} | {(x[:, 0].mean() - xs) * UM:+.2f} | {area[on].sum() * 1e12:.0f} "
                  f"({area[on].sum() / area.sum():.0%}) | {mean(on):.2f} | {mean(~on):.2f} | {share} |")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="HDF5 output of scenes/pc3_validation.toml with output.fluid_snapshots = true")
    p.add_argument("--position", type=int, default=3, choices=(1, 2, 3, 4), help="Table III's position")
    p.add_argument("--plot", help="write the profiles along the slit to this PNG")
    p.add_argument("--passage", action="store_true", help="the membrane on the walls in every mesh snapshot")
    args = p.parse_args(argv)
    if args.passage:
        return wall_membrane_passage(args.run)
    r = analyse(args.run)
    mt, cell, _, events = r["_shapes"]
    te = events[args.position - 1]
    if te is None:
        print(f"{args.run}: position {args.position} ({RULES[args.position - 1]}) is not reached", file=sys.stderr)
        return 1
    with h5py.File(args.run, "r") as h5:
        missing = [f for f in ("fluid_velocity", "fluid_density") if f not in h5["meshes"]]
        if missing:
            print(f"{args.run}: no /meshes/{' or /meshes/'.join(missing)} (run with --set output.fluid_snapshots=true"
                  "; the density is stored since 24 December 2026)", file=sys.stderr)
            return 1
        if "fluid/solid" not in h5:
            print(f"{args.run}: no /fluid/solid (output.fields = true writes it when the run ends)", file=sys.stderr)
            return 1
        times = h5["meshes/time"][:]
        k = int(np.argmin(np.abs(times - te)))
        kk = [max(0, k - 1), min(len(times) - 1, k + 1)]             # the snapshots either side
        x = h5["meshes/cell/positions"][k]
        xa, xb = h5["meshes/cell/positions"][kk[0]], h5["meshes/cell/positions"][kk[1]]
        ta, tb = times[kk[0]], times[kk[1]]
        strain = h5["meshes/cell/areal_strain"][k]
        tri = h5["meshes/cell/triangles"][:]
        u = h5["meshes/fluid_velocity"][k].astype(np.float64)
        rho = h5["meshes/fluid_density"][k].astype(np.float64)
        labels = list(h5["meshes/label"].asstr()[()])
        k0 = labels.index("x_0") if "x_0" in labels else 0
        u0 = h5["meshes/fluid_velocity"][k0].astype(np.float64)
        rho0 = h5["meshes/fluid_density"][k0].astype(np.float64)
        solid = h5["fluid/solid"][()]
        origin = np.asarray(h5["fluid"].attrs["origin"], float)
        dx, dt = scene_units(h5["scene"][()])
    cs2 = dx * dx / (3.0 * dt * dt)
    xs, xe = r["x_s"], r["x_e"]
    v = (xb - xa) / (tb - ta)                                     # vertex velocities (m/s)
    U_vertices = float(v[:, 0].mean())
    U = float((volume_and_centroid(xb, tri)[1][0] - volume_and_centroid(xa, tri)[1][0]) / (tb - ta))
    if abs(U) * (tb - ta) > dx:
        print(f"warning: the velocities are secants over {(tb - ta) * 1e6:.1f} us, in which the cell moves "
              f"{abs(U) * (tb - ta) * UM:.1f} um (more than a grid spacing): a smaller output.mesh_interval "
              "gives local ones", file=sys.stderr)
    nx = solid.shape[0]
    xn = origin[0] + dx * np.arange(nx)
    i_mid = int(np.argmin(np.abs(xn - 0.5 * (xs + xe))))
    y_lo, y_hi, z_lo, z_hi = slit_walls(solid, origin, dx, i_mid)
    y_c = 0.5 * (y_lo + y_hi)
    fluid = ~solid
    p_field, p0 = pressure(rho, fluid, cs2), pressure(rho0, fluid, cs2)
    on_wall = on_slit_walls(x, xs, xe, y_lo, y_hi)
    centroid_tri = x[tri].mean(axis=1)
    tri_on_wall = on_slit_walls(centroid_tri, xs, xe, y_lo, y_hi)
    rear, front = float(x[:, 0].min()), float(x[:, 0].max())
    print(f"{args.run}: position {args.position} ({RULES[args.position - 1]}), snapshot at {times[k] * 1e6:.1f} us "
          f"(velocities from {ta * 1e6:.1f} and {tb * 1e6:.1f} us)")
    print(f"slit x = {(xs) * UM:.1f}-{xe * UM:.1f} um, walls y = {y_lo * UM:.2f}, {y_hi * UM:.2f} um, z = {z_lo * UM:.2f}, "
          f"{z_hi * UM:.2f} um; cell x = {rear * UM:.2f}-{front * UM:.2f} um")
    print(f"U, the velocity of the cell's volume centroid: {U * 1e3:.1f} mm/s (mean of the vertices' velocities "
          f"{U_vertices * 1e3:.1f} mm/s)")
    # all the fluid inside the cell against U
    lo = np.maximum(np.floor((x.min(axis=0) - origin) / dx).astype(int), 0)
    hi = np.minimum(np.ceil((x.max(axis=0) - origin) / dx).astype(int) + 1, solid.shape)
    idx = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(solid.shape, bool)           # the fluid nodes inside the cell (none beyond its box)
    inside[idx[:, 0], idx[:, 1], idx[:, 2]] = inside_cell(origin + dx * idx, x, tri)
    inside &= fluid
    enclosed = int(inside.sum())
    u_in = float(u[..., 0][inside].mean())
    volume = volume_and_centroid(x, tri)[0]
    print(f"fluid inside the cell ({enclosed} nodes, {enclosed * dx ** 3 / volume:.2f} of its volume): "
          f"mean u_x {u_in * 1e3:.1f} mm/s = {u_in / U:.2f} U")
    dp, um = slit_flow(p_field, u, fluid, xn, xs, xe, dx)
    dp0, um0 = slit_flow(p0, u0, fluid, xn, xs, xe, dx)
    print(f"the slit: pressure drop {dp:.0f} Pa, mean velocity in its middle {um * 1e3:.1f} mm/s; at the release "
          f"(x_0, the cell before the slit) {dp0:.0f} Pa and {um0 * 1e3:.1f} mm/s")
    print(f"{on_wall.sum()} of {len(x)} cell vertices lie in the slit within {NEAR_WALL * UM:g} um of a wall (y)")
    planes = np.nonzero((xn >= xs) & (xn < xe))[0]
    print("| x - x_s (um) | vertices on the walls | their v_x / U | areal strain of their triangles, mean (max) | "
          "fluid flux / section / U | fluid inside the cell: share of the section, mean u_x / U | fluid outside: "
          "share, mean u_x / U | u_x first node off the walls / U | p, section mean (Pa) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for b in xn[planes] - 0.5 * dx:
        sel = on_wall & (x[:, 0] >= b) & (x[:, 0] < b + dx)
        tsel = tri_on_wall & (centroid_tri[:, 0] >= b) & (centroid_tri[:, 0] < b + dx)
        i = int(np.argmin(np.abs(xn - (b + 0.5 * dx))))
        f = fluid[i]
        flux = float(u[i][..., 0][f].mean())
        fy = np.nonzero(f.any(axis=1))[0]
        first = np.concatenate([u[i, fy[0], :, 0][f[fy[0]]], u[i, fy[-1], :, 0][f[fy[-1]]]]).mean()
        pm = float(p_field[i][f].mean())
        fi, fo = f & inside[i], f & ~inside[i]
        ui = float(u[i][..., 0][fi].mean()) if fi.any() else float("nan")
        uo = float(u[i][..., 0][fo].mean()) if fo.any() else float("nan")
        vx = float(v[sel, 0].mean()) if sel.any() else float("nan")
        es = (float(strain[tsel].mean()), float(strain[tsel].max())) if tsel.any() else (float("nan"),) * 2
        rows.append((b + 0.5 * dx - xs, sel.sum(), vx / U, es[0], es[1], flux / U, first / U, pm, ui / U, uo / U,
                     fi.sum() / f.sum()))
        print(f"| {(b + 0.5 * dx - xs) * UM:.1f} | {sel.sum()} | {vx / U:.2f} | {es[0]:.2f} ({es[1]:.2f}) | "
              f"{flux / U:.2f} | {fi.sum() / f.sum():.2f}, {ui / U:.2f} | {fo.sum() / f.sum():.2f}, {uo / U:.2f} | "
              f"{first / U:.2f} | {pm:.0f} |")
    rows = np.array(rows)
    full = rows[:, 10] > 0.5
    if full.any():
        print(f"where the cell holds more than half of the slit's section ({full.sum() * dx * UM:g} um of the slit): fluid inside "
              f"the cell {np.nanmean(rows[full, 8]):.2f} U, the membrane on the walls {np.nanmean(rows[full, 2]):.2f} U, "
              f"the fluid outside the cell {np.nanmean(rows[full, 9]):.2f} U, all the fluid {rows[full, 5].mean():.2f} U, "
              f"the first node off the walls {rows[full, 6].mean():.2f} U")
    # pressure along the channel's axis before and after the cell
    axis_p = np.array([p_field[i][fluid[i]].mean() for i in range(nx)])
    before = int(np.argmin(np.abs(xn - (rear - 1.5 * dx))))
    after = int(np.argmin(np.abs(xn - (front + 1.5 * dx))))
    print(f"pressure (section mean) 1.5 um behind the rear {axis_p[before]:.0f} Pa, 1.5 um ahead of the front "
          f"{axis_p[after]:.0f} Pa: {axis_p[before] - axis_p[after]:.0f} Pa across the cell")
    mid = np.abs(x[:, 1] - y_c) < dx
    print(f"rear outline in the slit's middle plane (|y - y_c| < {dx * UM:g} um): z (um) -> smallest x - x_s (um)")
    zb = np.arange(np.floor(z_lo / dx) * dx, z_hi, dx)
    outline = []
    for z0 in zb:
        s = mid & (x[:, 2] >= z0) & (x[:, 2] < z0 + dx)
        if s.any():
            outline.append(((z0 + 0.5 * dx) * UM, (x[s, 0].min() - xs) * UM))
    print("  " + ", ".join(f"{z:.1f}: {xr:.1f}" for z, xr in outline))
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axs = plt.subplots(1, 3, figsize=(11, 3.4))
        xb_ = rows[:, 0] * UM
        axs[0].plot(xb_, rows[:, 2], "o-", label="membrane on the walls: v_x / U")
        axs[0].plot(xb_, rows[:, 5], "s-", label="fluid flux / section / U")
        axs[0].plot(xb_, rows[:, 6], "^-", label="fluid, first node off the walls / U")
        axs[0].plot(xb_, rows[:, 8], "v-", label="fluid inside the cell / U")
        axs[0].axhline(1.0, color="k", lw=0.6)
        axs[0].set_xlabel("x - x_s (um)")
        axs[0].set_ylabel("x-velocity / U (the volume centroid's)")
        axs[0].legend(fontsize=7)
        axs[1].plot(xb_, rows[:, 3], "o-", label="mean")
        axs[1].plot(xb_, rows[:, 4], "s-", label="largest")
        axs[1].set_xlabel("x - x_s (um)")
        axs[1].set_ylabel("areal strain of the membrane on the walls")
        axs[1].legend(fontsize=7)
        axs[2].plot((xn - xs) * UM, [p0[i][fluid[i]].mean() for i in range(nx)], "--", color="0.5",
                    label="at the release (cell before the slit)")
        axs[2].plot((xn - xs) * UM, axis_p, "-", label="at this position")
        axs[2].axvspan((rear - xs) * UM, (front - xs) * UM, color="0.85", label="the cell")
        axs[2].axvline(0, color="k", lw=0.6)
        axs[2].axvline((xe - xs) * UM, color="k", lw=0.6)
        axs[2].set_xlabel("x - x_s (um)")
        axs[2].set_ylabel("pressure, section mean (Pa)")
        axs[2].legend(fontsize=7)
        fig.suptitle(f"{Path(args.run).name}: position {args.position}, {RULES[args.position - 1]}", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=130)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
