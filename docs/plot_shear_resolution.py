"""D of the capsule in shear against its resolution a/dx, by particle Reynolds number and box (docs/validation.md,
"The membrane law at large deformation").

Usage: python docs/plot_shear_resolution.py RUN.h5 [RUN.h5 ...] [-o docs/img/shear_resolution.png]

Each run is a ``squeezelab run scenes/shear_capsule.toml`` output. The script reads the capsule radius a and
the box from the scene, the density and viscosity, and the shear rate gamma_dot, the steady D, the vertex
count and Ca = mu gamma_dot a / E_s from the run's attributes. Re = rho gamma_dot a^2 / mu is the particle
Reynolds number; the published references are Stokes flow (Re = 0). The runs are printed as a table and
plotted as D against a/dx, one line per Re and box.
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Ramanujan & Pozrikidis 1998 (JFM 361) and Doddi & Bagchi 2008 (IJMF 34): neo-Hookean, viscosity ratio 1, Stokes
REFERENCE = {0.05: (0.26, 0.28), 0.1: (0.385, 0.393)}


def read(path: str) -> dict:
    with h5py.File(path, "r") as h5:
        scene = tomllib.loads(h5["scene"][()].decode() if isinstance(h5["scene"][()], bytes) else h5["scene"][()])
        a = dict(h5.attrs)
    cell, geo, fluid = scene["membrane_model"]["cell"], scene["geometry"], scene.get("fluid", {})
    radius, dx = cell["radius"], scene["units"]["grid_spacing"]
    rho, mu = fluid.get("density", 1000.0), fluid.get("viscosity", 1e-3)
    box = tuple(round(geo[k] / radius) for k in ("length", "height", "depth"))
    return {"run": Path(path).stem, "a/dx": radius / dx, "vertices": int(a["cell_vertices"]),
            "box (a)": "x".join(str(b) for b in box), "Re": rho * a["shear_rate"] * radius**2 / mu,
            "Ca_E": a["capillary_number_surface_young"], "D": float(a["taylor_deformation"]),
            "volume drift": float(a["cell_volume_drift"]), "wall time (s)": float(a["wall_time"])}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("-o", "--output", default="docs/img/shear_resolution.png")
    args = p.parse_args(argv)
    rows = sorted((read(r) for r in args.runs), key=lambda r: (r["box (a)"], round(r["Re"] / r["a/dx"], 3),
                                                              r["a/dx"]))
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    fig, ax = plt.subplots(figsize=(6, 4))
    groups: dict = {}
    for r in rows:
        label = "water, Re = 0.091 a/dx" if r["Re"] > 0.2 else f"Re {r['Re']:.2g}"
        groups.setdefault((r["box (a)"], label), []).append(r)
    for (box, re), rs in groups.items():
        ax.plot([r["a/dx"] for r in rs], [r["D"] for r in rs], "o-", label=f"box {box} a, {re}")
    ca = rows[0]["Ca_E"]
    ref = next((v for c, v in REFERENCE.items() if abs(c - ca) < 1e-3), None)
    if ref:
        ax.axhspan(*ref, color="0.85", label="published, Stokes flow")
    ax.set_xlabel("capsule radius a / dx")
    ax.set_ylabel("steady D")
    ax.set_title(f"capsule in shear, neo-Hookean continuum, Ca = μγ̇a/E_s = {ca:.2g}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
