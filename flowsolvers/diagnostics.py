"""Field diagnostics: the fluid's sums for the series, and what a stencil cannot see: the node-to-node
(period-2) velocity mode.

A 4-point delta interpolates a period-2 mode (+A, -A, +A, ... from node to node) to zero (Peskin's
even-odd condition: the weights on even and on odd nodes each sum to 1/2), so membrane vertices stay calm
while the fluid between them carries it. The measure here looks at the field itself.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def _alternating_zigzag(uf, fluid_solid, c, n, d, room, sign):
    """The zig-zag of the neighbour n + d of an extremum of kind ``sign`` (+1 a maximum, -1 a minimum) at the
    flat node n, where that neighbour is an extremum of the opposite kind, else 0: it lies beyond the extremum's
    value already, so it is one if its other neighbour n + 2d is fluid and on the extremum's side of it
    (u_(n+2d) > u_(n+d) below a maximum); its zig-zag is then the smaller of its two steps. 0 where the line ends
    (``room`` False: n + 2d is off the lattice) or meets a solid node. uf [3, nodes], fluid_solid [nodes]."""
    if not room:
        return 0.0
    n1 = n + d                                          # fluid: the caller checked it
    n2 = n1 + d
    if fluid_solid[n2]:
        return 0.0
    step_out = sign * (uf[c, n2] - uf[c, n1])
    if step_out <= 0.0:
        return 0.0
    return min(step_out, sign * (uf[c, n] - uf[c, n1]))


def odd_even_amplitude(u, solid):
    """The largest node-to-node zig-zag of the velocity u [3, z, y, x] over fluid nodes.

    At a node i whose two neighbours along an axis are fluid, each component c gives
    d1 = u_i - u_(i-1), d2 = u_i - u_(i+1); where they have the same sign (i is a local extremum) and one of
    the two neighbours is an extremum of the opposite kind (the field alternates over three nodes, the
    start of a period-2 mode) the zig-zag is min(|d1|, |d2|), capped by that neighbour's own zig-zag (the
    larger of the two neighbours' where both alternate): the alternation is as strong as its weakest node,
    so a peak beside a barely-dipping neighbour counts as little as the dip. A period-2 mode of amplitude A
    gives 2 A at every node it covers. A single extremum does not count: the peak of a Poiseuille profile, or the fluid
    film between a viscous cell and a wall, which runs faster than both on two or three nodes; a 4-point delta
    sees those (only a strictly alternating field averages to zero under it). Returns (zig-zag, rms speed over
    the fluid nodes, component, axis, z, y, x) of the largest one (axis 0 = x, 1 = y, 2 = z; lattice units).

    Over flat arrays, and min(|d1|, |d2|) where both have one sign taken without a branch as
    max(min(d1, d2), -max(d1, d2), 0) (0 where the signs differ): in a calm flow the signs are as good as random,
    and the branch on them cost more than the rest of the pass (the study case's lattice: 0.99 -> 0.62 ms).
    The kernel reads flat arrays with the shape given apart: 0.6 s to compile, against 1.1 s with the reshapes
    inside it."""
    nz, ny, nx = solid.shape
    n = nz * ny * nx
    return _odd_even_amplitude(u.reshape(3, n), solid.reshape(n), nz, ny, nx)


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def _odd_even_amplitude(uf, sf, nz, ny, nx):
    """odd_even_amplitude over uf [3, nodes], sf [nodes] of a lattice [nz, ny, nx]."""
    best = 0.0
    bc, ba, bz, by, bx = 0, 0, 0, 0, 0
    s2 = 0.0
    nf = 0
    for k in range(nz):
        for j in range(ny):
            row = (k * ny + j) * nx
            for i in range(nx):
                n = row + i
                if sf[n]:
                    continue
                nf += 1
                s2 += uf[0, n] ** 2 + uf[1, n] ** 2 + uf[2, n] ** 2
                for a in range(3):
                    if a == 0:
                        s, q, length = 1, i, nx
                    elif a == 1:
                        s, q, length = nx, j, ny
                    else:
                        s, q, length = nx * ny, k, nz
                    if q == 0 or q == length - 1 or sf[n - s] or sf[n + s]:
                        continue
                    for c in range(3):
                        d1 = uf[c, n] - uf[c, n - s]
                        d2 = uf[c, n] - uf[c, n + s]
                        zz = max(min(d1, d2), -max(d1, d2), 0.0)
                        if zz > best:
                            sign = 1.0 if d1 > 0.0 else -1.0
                            zz = min(zz, max(_alternating_zigzag(uf, sf, c, n, -s, q >= 2, sign),
                                             _alternating_zigzag(uf, sf, c, n, s, q + 2 <= length - 1, sign)))
                            if zz > best:
                                best = zz
                                bc, ba, bz, by, bx = c, a, k, j, i
    rms = np.sqrt(s2 / nf) if nf > 0 else 0.0
    if not math.isfinite(s2):
        best = math.nan                 # a field with NaN or Inf has no zig-zag to measure: say so, not a number
    return best, rms, bc, ba, bz, by, bx


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def field_sums(rho, u, solid):
    """(sum of u_x over every node, largest |u|^2, sum of rho over the fluid nodes) of the moments in one pass,
    over flat arrays rho [nodes], u [3, nodes], solid [nodes] (lattice units): the mean velocity, the largest
    speed and the mass the series read each sample (three numpy reductions and a masked copy before: 0.11 ->
    0.05 ms on the study case). Flat arrays and a tuple: 0.2 s to compile, against 0.7 s with the reshapes in
    the kernel."""
    sx = 0.0
    m2 = 0.0
    mass = 0.0
    for i in range(solid.shape[0]):
        ux, uy, uz = u[0, i], u[1, i], u[2, i]
        sx += ux
        q = ux * ux + uy * uy + uz * uz
        if q > m2:
            m2 = q
        elif q != q:                         # NaN stays, as numpy's max gives it: the reader sees it
            m2 = q
        if not solid[i]:
            mass += rho[i]
    return sx, m2, mass
