"""Run the capsule in shear (scenes/shear_capsule.toml) at a chosen Ca = mu gamma_dot a / E_s, resolution a/dx
and particle Reynolds number Re = rho gamma_dot a^2 / mu (docs/validation.md, "The membrane law at large
deformation"). The published neo-Hookean references are Stokes flow; with water the scene's Re grows with a/dx
(0.091 a/dx at Ca 0.1), so Re is set here by the fluid density, and the time step follows it to keep tau = 1.

Usage: python docs/shear_low_re.py --ca 0.1 --a-dx 8 --re 0.091 [--box 6 8 4] [--strain 10] -o RUN.h5
       [--law neohookean-continuum] [--coupling peskin|friction] [--tau 1.0] [--volume 0]
       [extra squeezelab --set options after --]

--coupling friction is the squeeze scene's coupling (friction IBM, 4-point delta, 10 x Eq. 19, the two-step
fluid velocity); --tau sets the lattice relaxation time (the squeeze scene's is 0.53), --volume the volume
modulus k_v (N/m^2; friction lets fluid through the membrane, so it needs one).

The shear rate follows from Ca and the scene's E_s = 3 G_s (G_s = k_s sqrt(3)/4, Eq. 12); the plates move at
-/+ gamma_dot H/2. Vertex counts: 500 at a = 4 dx, 2000 at 6 dx, 3500 at 8 dx, 5500 at 10 dx (mean edge
0.68 dx at 4 dx, about 0.51 dx from 6 dx on).
The steady D the run reports is the mean over the last quarter of gamma_dot t = --strain.
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys

DX = 1e-6                    # m, the scene's grid spacing
MU = 1e-3                    # Pa s
STRETCHING = 7e-4            # N/m, the scene's k_s
E_S = 3 * STRETCHING * math.sqrt(3) / 4
VERTICES = {4: 500, 6: 2000, 8: 3500, 10: 5500}
BENDING = {4: 1e-19, 6: 3.4e-19, 8: 6e-19, 10: 9.4e-19}   # N m: k_b / (G_s a^2) 2.1e-5 at 4 dx, 3.1e-5 on


FRICTION = ["components.fluid_coupling=friction-ibm", "fluid_coupling.stencil=delta4", "fluid_coupling.scale=10.0"]
"""The squeeze scene's coupling (scenes/study_squeeze.toml)."""


def settings(ca: float, a_dx: int, re: float, box=(6, 8, 4), strain: float = 10.0, tau: float = 1.0,
             volume: float = 0.0) -> list[str]:
    """--set options for one run: a = a_dx dx, box in units of a (x periodic, y the plate gap, z periodic)."""
    a = a_dx * DX
    shear_rate = ca * E_S / (MU * a)
    density = re * MU / (shear_rate * a**2)
    time_step = (tau - 0.5) * DX**2 * density / (3 * MU)       # nu dt / dx^2 = (tau - 1/2) / 3
    length, height, depth = (b * a for b in box)
    u = shear_rate * height / 2
    duration = strain / shear_rate
    return [f"fluid.density={density!r}", f"units.time_step={time_step!r}",
            f"geometry.length={length!r}", f"geometry.height={height!r}", f"geometry.depth={depth!r}",
            f"geometry.lower_wall_velocity=[{-u!r}, 0.0, 0.0]", f"geometry.upper_wall_velocity=[{u!r}, 0.0, 0.0]",
            f"membrane_model.cell.radius={a!r}", f"membrane_model.cell.vertices={VERTICES[a_dx]}",
            f"membrane_model.cell.bending={BENDING[a_dx]!r}",
            f"membrane_model.cell.center=[{length / 2!r}, {height / 2!r}, {depth / 2!r}]",
            f"membrane_model.cell.volume={volume!r}",
            f"run.duration={duration!r}", f"output.series_interval={duration / 60!r}"]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ca", type=float, required=True, help="mu gamma_dot a / E_s")
    p.add_argument("--a-dx", type=int, choices=sorted(VERTICES), required=True)
    p.add_argument("--re", type=float, default=0.091)
    p.add_argument("--box", type=float, nargs=3, default=(6, 8, 4), metavar=("X", "Y", "Z"))
    p.add_argument("--strain", type=float, default=10.0, help="gamma_dot t of the run (default 10)")
    p.add_argument("--law", default="neohookean-continuum", help="membrane model (default neohookean-continuum)")
    p.add_argument("--coupling", choices=["peskin", "friction"], default="peskin")
    p.add_argument("--tau", type=float, default=1.0, help="lattice relaxation time (default 1)")
    p.add_argument("--volume", type=float, default=0.0, help="volume modulus k_v, N/m^2 (default 0)")
    p.add_argument("-o", "--output", required=True)
    args, extra = p.parse_known_args(argv)
    cmd = ["squeezelab", "-q", "run", "scenes/shear_capsule.toml", "-o", args.output,
           "--set", f"components.membrane_model={args.law}"]
    for s in settings(args.ca, args.a_dx, args.re, tuple(args.box), args.strain, args.tau, args.volume) + (
            FRICTION if args.coupling == "friction" else []):
        cmd += ["--set", s]
    cmd += [e for e in extra if e != "--"]
    return subprocess.call(cmd)


if __name__ == "__main__":
    sys.exit(main())
