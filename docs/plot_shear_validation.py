"""Plots for docs/validation.md: Taylor deformation D(t) and D(Ca) of the capsule in shear.

Usage: python docs/plot_shear_validation.py out/shear_Ca*.h5 [-o docs/img]
"""
import argparse
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

# Published neo-Hookean capsules, viscosity ratio 1, Ca = mu gamma_dot a / E_s:
# Ramanujan & Pozrikidis 1998 (JFM 361) and Doddi & Bagchi 2008 (IJMF 34), as ranges.
REFERENCE = {0.05: (0.26, 0.28), 0.1: (0.385, 0.393)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("files", nargs="+")
    p.add_argument("-o", "--out", default="docs/img")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for f in sorted(a.files):
        with h5py.File(f) as h:
            ca = h.attrs["capillary_number"] / 3.0
            g = h.attrs["shear_rate"]
            t = h["series/time"][...]
            D = h["series/taylor_deformation"][...]
            rows.append((ca, float(h.attrs["taylor_deformation"]), float(h.attrs["inclination_angle"]),
                         float(h.attrs["cell_volume_drift"]), int(h.attrs["cell_vertices"])))
            ax.plot(t * abs(g), D, label=f"Ca = {ca:.3g}")
    ax.set_xlabel(r"$\dot\gamma t$")
    ax.set_ylabel("Taylor deformation D")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "shear_D_t.png", dpi=120)
    fig, ax = plt.subplots(figsize=(6, 4))
    rows.sort()
    cas = np.array([r[0] for r in rows])
    ax.plot(cas, [r[1] for r in rows], "o-", label="squeezelab")
    x = np.linspace(0, max(cas) * 1.1, 50)
    ax.plot(x, 25 / 4 * x, "k:", label="small deformation, D = 25/4 Ca")
    for c, (lo, hi) in REFERENCE.items():
        ax.errorbar([c], [(lo + hi) / 2], yerr=[(hi - lo) / 2], fmt="s", color="C3", capsize=4,
                    label="Ramanujan & Pozrikidis; Doddi & Bagchi" if c == 0.05 else None)
    ax.set_xlabel(r"Ca = $\mu \dot\gamma a / E_s$  ($E_s = 3 G_s$)")
    ax.set_ylabel("steady D")
    ax.set_ylim(0, 0.5)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "shear_D_Ca.png", dpi=120)
    print("| Ca (mu gamma a / E_s) | D | inclination (deg) | volume drift | reference D |")
    print("|---|---|---|---|---|")
    for ca, D, ang, dv, nv in rows:
        ref = next((f"{lo}-{hi}" for c, (lo, hi) in REFERENCE.items() if abs(c - ca) < 1e-3), "")
        print(f"| {ca:.4g} | {D:.3f} | {np.degrees(ang):.1f} | {dv:+.2%} | {ref} |")


if __name__ == "__main__":
    main()
