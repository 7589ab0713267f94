"""Field diagnostics a stencil cannot see: the node-to-node (period-2) velocity mode.

A 4-point delta interpolates a period-2 mode (+A, -A, +A, ... from node to node) to zero (Peskin's
even-odd condition: the weights on even and on odd nodes each sum to 1/2), so membrane vertices stay calm
while the fluid between them carries it. The measure here looks at the field itself.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def odd_even_amplitude(u, solid):
    """The largest node-to-node zig-zag of the velocity u [3, z, y, x] over fluid nodes.

    At a node i whose two neighbours along an axis are fluid, each component c gives
    d1 = u_i - u_(i-1), d2 = u_i - u_(i+1); where they have the same sign (i is a local extremum) the zig-zag
    is min(|d1|, |d2|). A period-2 mode of amplitude A gives 2 A at every node it covers; a smooth field
    gives the curvature term, 4 U / n^2 at the centre of a Poiseuille profile across n nodes (0.16 U for
    the study's 5-node slit). Returns (zig-zag, rms speed over the fluid nodes, component, axis, z, y, x)
    of the largest one (axis 0 = x, 1 = y, 2 = z; lattice units)."""
    nz, ny, nx = solid.shape
    best = 0.0
    bc, ba, bz, by, bx = 0, 0, 0, 0, 0
    s2 = 0.0
    nf = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if solid[k, j, i]:
                    continue
                nf += 1
                s2 += u[0, k, j, i] ** 2 + u[1, k, j, i] ** 2 + u[2, k, j, i] ** 2
                for a in range(3):
                    if a == 0:
                        if i == 0 or i == nx - 1 or solid[k, j, i - 1] or solid[k, j, i + 1]:
                            continue
                        km, jm, im, kp, jp, ip = k, j, i - 1, k, j, i + 1
                    elif a == 1:
                        if j == 0 or j == ny - 1 or solid[k, j - 1, i] or solid[k, j + 1, i]:
                            continue
                        km, jm, im, kp, jp, ip = k, j - 1, i, k, j + 1, i
                    else:
                        if k == 0 or k == nz - 1 or solid[k - 1, j, i] or solid[k + 1, j, i]:
                            continue
                        km, jm, im, kp, jp, ip = k - 1, j, i, k + 1, j, i
                    for c in range(3):
                        d1 = u[c, k, j, i] - u[c, km, jm, im]
                        d2 = u[c, k, j, i] - u[c, kp, jp, ip]
                        if d1 * d2 > 0.0:
                            zz = min(abs(d1), abs(d2))
                            if zz > best:
                                best = zz
                                bc, ba, bz, by, bx = c, a, k, j, i
    rms = np.sqrt(s2 / nf) if nf > 0 else 0.0
    return best, rms, bc, ba, bz, by, bx
