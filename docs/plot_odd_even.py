"""Figure for docs/validation.md: the period-2 fluid mode in the V1 passage, before and after the cure.

Two runs of the V1 case (one passage at the force the targeting found, 10 x Eq. 19, the odd-even stop
disabled so the mode can be seen), mesh snapshots with the fluid every 1 us:

    squeezelab run scenes/study_squeeze.toml -o fig_current.h5 --set protocol.target_velocity=0.0 \\
        --set "fluid.driving.body_force=[6.2652631578947e7,0.0,0.0]" --set fluid_coupling.fluid_velocity=current \\
        --set fluid.max_odd_even=1000 --set output.mesh_interval=1e-6 --set output.fluid_snapshots=true
    (the same with fluid_coupling.fluid_velocity=two-step -o fig_two-step.h5)

Usage: python docs/plot_odd_even.py fig_current.h5 fig_two-step.h5 [-o docs/img]
Left: u_y across the slit at x = 40 um, z = 8 um, at the snapshot (cell centroid 38-46 um) where the
zig-zag there is largest. Right: the largest node-to-node zig-zag of the fluid velocity and the largest fluid
speed against the cell centroid.
"""
import argparse
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def slit_profile(h5, x=40e-6, z=8e-6):
    """(y in um, u_y in m/s) across the slit at (x, z) at the snapshot with the centroid in 38-46 um and the
    largest zig-zag there, and that centroid."""
    g = h5["fluid"]
    origin, dx = np.asarray(g.attrs["origin"]), float(g.attrs["spacing"])
    i, k = int(round((x - origin[0]) / dx)), int(round((z - origin[2]) / dx))
    solid = g["solid"][()]
    fluid_y = np.nonzero(~solid[i, :, k])[0]
    t_mesh = h5["meshes/time"][()]
    t_s, cx_s = h5["series/time"][()], h5["series/cell_centroid_x"][()]
    cx = np.interp(t_mesh, t_s, cx_s)
    best = None
    for s in np.nonzero((cx >= 38e-6) & (cx <= 46e-6))[0]:
        uy = h5["meshes/fluid_velocity"][s, i, :, k, 1]
        zz = np.abs(np.diff(uy[fluid_y], 2)).max() if len(fluid_y) > 2 else 0.0
        if best is None or zz > best[0]:
            best = (zz, s, uy)
    _, s, uy = best
    y = origin[1] + dx * np.arange(solid.shape[1])
    return y[fluid_y] * 1e6, uy[fluid_y], cx[s] * 1e6


def main():
    p = argparse.ArgumentParser()
    p.add_argument("current")
    p.add_argument("two_step")
    p.add_argument("-o", "--out", default="docs/img")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    for path, label, colour in ((a.current, "u(t) (study's platform)", "tab:red"),
                                (a.two_step, "(u(t) + u(t - dt)) / 2", "tab:blue")):
        with h5py.File(path) as h5:
            y, uy, cx = slit_profile(h5)
            ax1.plot(y, uy, "o-", color=colour, label=f"{label}, centroid {cx:.1f} um")
            s = h5["series"]
            c = s["cell_centroid_x"][()] * 1e6
            ax2.semilogy(c, s["odd_even_velocity"][()], color=colour, label=f"zig-zag, {label}")
            ax2.semilogy(c, s["max_velocity"][()], color=colour, ls=":", label=f"max |u|, {label}")
    ax1.set_xlabel("y (um) across the slit, x = 40 um, z = 8 um")
    ax1.set_ylabel("u_y (m/s)")
    ax1.axhline(0.0, color="0.6", lw=0.8)
    ax1.legend(fontsize=8)
    ax1.set_title("V1, 10 x Eq. 19: fluid velocity across the 5-node slit")
    ax2.set_xlabel("cell centroid x (um)")
    ax2.set_ylabel("m/s")
    ax2.axvspan(23, 42, color="0.9", zorder=0)
    ax2.legend(fontsize=7)
    ax2.set_title("node-to-node zig-zag and peak fluid speed")
    fig.savefig(out / "odd_even_v1.png", dpi=120)
    print(out / "odd_even_v1.png")


if __name__ == "__main__":
    main()
