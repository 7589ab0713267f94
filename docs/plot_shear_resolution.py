"""D of the capsule in shear against its resolution a/dx, by particle Reynolds number and box (docs/validation.md,
"The membrane law at large deformation"); with runs at several Ca, D against Ca beside the published values.

Usage: python docs/plot_shear_resolution.py RUN.h5 [RUN.h5 ...] [-o docs/img/shear_resolution.png]
       (runs made with docs/shear_low_re.py or squeezelab run scenes/shear_capsule.toml)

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

# Steady D of a neo-Hookean capsule, viscosity ratio 1, Stokes flow, Ca = mu gamma_dot a / E_s: the range of
# the steady values of Doddi & Bagchi 2008 (IJMF 34, 966) as digitised in D. Huet's Basilisk sandbox
# (tests/lagrangian_caps/data/nh_shear_3d/bagchi_ca*.csv; 0.083 at 0.0125, 0.160-0.163 at 0.025, 0.274-0.279
# at 0.05, 0.391-0.393 at 0.1, 0.494-0.497 at 0.2), widened at 0.05 and 0.1 to the range this project quoted
# before from Ramanujan & Pozrikidis 1998 (JFM 361) and at 0.2 to their 0.500 (the same sandbox's
# pozrikidis1998_ca_0.2.csv, steady from gamma_dot t = 6).
REFERENCE = {0.0125: (0.083, 0.083), 0.025: (0.160, 0.163), 0.05: (0.26, 0.28), 0.1: (0.385, 0.393),
             0.2: (0.494, 0.500)}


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
    if len({round(r["Ca_E"], 4) for r in rows}) > 1:
        return by_capillary_number(rows, args.output)
    fig, ax = plt.subplots(figsize=(6, 4))
    groups: dict = {}
    for r in rows:
        label = "water, Re = 0.091 a/dx" if r["Re"] > 0.2 else f"Re {r['Re']:.2g}"
        groups.setdefault((r["box (a)"], label), []).append(r)
    for (box, re), rs in groups.items():
        ax.plot([r["a/dx"] for r in rs], [r["D"] for r in rs], "o-", label=f"box {box} a, {re}")
    ca = rows[0]["Ca_E"]
    ref = reference(ca)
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


def by_capillary_number(rows, output):
    """D against Ca, one line per resolution, box and Re, with the published ranges; below, D minus the
    middle of the published range, with the +-0.02 band of issue 14 item 3."""
    fig, (top, low) = plt.subplots(2, 1, figsize=(6, 6.5), sharex=True, height_ratios=(2, 1))
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["a/dx"], r["vertices"], r["box (a)"], round(r["Re"], 3)), []).append(r)
    for (adx, nv, box, re), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["Ca_E"])
        ca = [r["Ca_E"] for r in rs]
        label = f"a = {adx:g} dx, {nv} v, box {box} a, Re {re:g}"
        top.plot(ca, [r["D"] for r in rs], "o-", ms=4, label=label)
        refs = [reference(r["Ca_E"]) for r in rs]
        low.plot([c for c, ref in zip(ca, refs) if ref], [r["D"] - sum(ref) / 2 for r, ref in zip(rs, refs) if ref],
                 "o-", ms=4)
    cs = sorted(REFERENCE)
    top.errorbar(cs, [sum(REFERENCE[c]) / 2 for c in cs], yerr=[[(REFERENCE[c][1] - REFERENCE[c][0]) / 2 + 0.002
                                                                 for c in cs]] * 2,
                 fmt="ks", ms=5, capsize=3, label="published (Doddi & Bagchi 2008; Ramanujan & Pozrikidis 1998)")
    low.axhspan(-0.02, 0.02, color="0.88", label="±0.02")
    low.axhline(0.0, color="k", lw=0.8)
    for ax in (top, low):
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(cs, [f"{c:g}" for c in cs])
    top.set_ylabel("steady D")
    low.set_ylabel("D − published")
    low.set_xlabel("Ca = μγ̇a/E_s")
    top.set_title("capsule in shear, neo-Hookean continuum, Peskin IBM")
    top.legend(fontsize=7)
    low.legend(fontsize=7)
    fig.tight_layout()
    Path(output).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    print(f"wrote {output}")


def reference(ca: float):
    """The published (low, high) steady D at this Ca, or None."""
    return next((v for c, v in REFERENCE.items() if abs(c - ca) < 1e-3), None)


if __name__ == "__main__":
    main()
