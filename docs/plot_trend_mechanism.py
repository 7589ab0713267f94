"""Where the pores are at the maximum porosity, case beside case: the mechanism behind a trend verdict.

    python docs/plot_trend_mechanism.py SWEEP_DIR [-o docs/img/trend_mechanism.png]

For each pair of the study's conclusions that carry a number (compound / simple, V3 / V2, W1 / W2 at
0.6 um) it takes the mesh snapshot nearest the time of the maximum porosity. It prints, per case:
* the porosity of that snapshot;
* the share of its pore area in cell triangles within 1 um (the Morse range of Table II) of a nucleus vertex:
  the pores where the nucleus presses on the membrane (a share of where they are, not an amount the
  nucleus adds);
* the median and the 99th percentile of the areal strain;
* the share of the pore area at the front of the cell (ahead of the centroid).
The figure shows the cell's triangles projected onto the x-y plane, coloured by their pore area over their
area, with the nucleus vertices in grey.
"""
import argparse
from pathlib import Path

import h5py
import numpy as np

from plugins.study.reproduce import case_files

PAIRS = (("V2-L2-W2", "simple", "compound / simple (study 1.75)"),
         ("V3", "V2-L2-W2", "V3 / V2 (study 1.6)"),
         ("W1", "W2-fine", "W1 / W2 at W1's grid (study 2.0)"))
NEAR = 1e-6                                   # m, Table II's Morse r_cut


def at_maximum(path) -> dict:
    with h5py.File(path) as h:
        t = h["meshes/time"][()]
        k = int(np.argmin(np.abs(t - h.attrs["max_porosity_time"])))
        x = h["meshes/cell/positions"][k]
        tri = h["meshes/cell/triangles"][()]
        pore = h["meshes/cell/pore_area"][k]
        eps = h["meshes/cell/areal_strain"][k]
        nuc = h["meshes/nucleus/positions"][k] if "nucleus" in h["meshes"] else np.zeros((0, 3))
        a0 = float(h.attrs["cell_reference_area"])
        out = {"time": float(t[k]), "t_max": float(h.attrs["max_porosity_time"]),
               "max_porosity": float(h.attrs["max_porosity"])}
    c = x[tri].mean(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1)
    near = np.zeros(len(tri), bool)
    if len(nuc):
        from scipy.spatial import cKDTree
        near = cKDTree(nuc).query(c, distance_upper_bound=NEAR)[0] < NEAR
    total = pore.sum()
    front = c[:, 0] > x[:, 0].mean()
    out.update(porosity=total / a0, share_near_nucleus=pore[near].sum() / total if total else 0.0,
               share_front=pore[front].sum() / total if total else 0.0, strain_median=float(np.median(eps)),
               strain_p99=float(np.percentile(eps, 99)), centroids=c, share=pore / area, nucleus=nuc)
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("sweep", type=Path)
    p.add_argument("-o", "--out", default="")
    a = p.parse_args()
    files = case_files(a.sweep)
    rows = {n: at_maximum(files[n]) for pair in PAIRS for n in pair[:2] if n in files}
    print("| case | max porosity | snapshot (µs from the maximum) | its porosity | pore area within 1 µm of the "
          "nucleus | pore area ahead of the centroid | areal strain median, 99th pct |")
    print("|---|---|---|---|---|---|---|")
    for n, r in rows.items():
        print(f"| {n} | {r['max_porosity']:.3f} | {(r['time'] - r['t_max']) * 1e6:+.1f} | {r['porosity']:.3f} | "
              f"{r['share_near_nucleus']:.0%} | {r['share_front']:.0%} | {r['strain_median']:.2f}, "
              f"{r['strain_p99']:.2f} |")
    if not a.out:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(PAIRS), 2, figsize=(9, 2.6 * len(PAIRS)), sharex="row", sharey="row",
                             layout="constrained")
    for row, (num, den, title) in zip(axes, PAIRS):
        for ax, n in zip(row, (num, den)):
            if n not in rows:
                ax.set_axis_off()
                continue
            r = rows[n]
            order = np.argsort(r["centroids"][:, 2])           # the upper half drawn last
            sc = ax.scatter(r["centroids"][order, 0] * 1e6, r["centroids"][order, 1] * 1e6, c=r["share"][order],
                            s=3, cmap="magma", vmin=0, vmax=1)
            if len(r["nucleus"]):
                ax.scatter(r["nucleus"][:, 0] * 1e6, r["nucleus"][:, 1] * 1e6, s=1, color="0.6", alpha=0.3)
            ax.set_title(f"{n}: porosity {r['porosity']:.2f}, {r['share_near_nucleus']:.0%} by the nucleus",
                         fontsize=8)
            ax.set_aspect("equal")
        row[0].set_ylabel(f"{title}\ny (µm)", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("x (µm)")
    fig.colorbar(sc, ax=axes, label="A_pore / A of the triangle", shrink=0.6)
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
