"""Reference kernels that only the tests use: the plain, one-term versions that the fused production
kernels are checked against (trilinear interpolation and spreading and the bare Eq. 18 exchange of
plugins/couplings/kernels.py; the local-area, global-area and volume forces, Eq. 9-11, of
membranes/forces.py's fused pass)."""
import math

import numba

from membranes.forces import AREA_CONVENTION, _cross, surface_area, volume
from plugins.couplings.kernels import _wrap


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def interpolate_trilinear(field, pos, out):
    """out[v, d] = trilinear interpolation of field[d] at pos[v] (the study's linear interpolation)."""
    n0, n1, n2 = field.shape[1], field.shape[2], field.shape[3]
    for v in range(pos.shape[0]):
        px, py, pz = pos[v, 0], pos[v, 1], pos[v, 2]
        ix, iy, iz = math.floor(px), math.floor(py), math.floor(pz)
        fx, fy, fz = px - ix, py - iy, pz - iz
        ax, ay, az = 0.0, 0.0, 0.0
        for dz in range(2):
            wz = fz if dz else 1.0 - fz
            kz = _wrap(int(iz) + dz, n0)
            for dy in range(2):
                wy = fy if dy else 1.0 - fy
                ky = _wrap(int(iy) + dy, n1)
                for dx in range(2):
                    w = (fx if dx else 1.0 - fx) * wy * wz
                    kx = _wrap(int(ix) + dx, n2)
                    ax += w * field[0, kz, ky, kx]
                    ay += w * field[1, kz, ky, kx]
                    az += w * field[2, kz, ky, kx]
        out[v, 0] = ax
        out[v, 1] = ay
        out[v, 2] = az


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def spread_trilinear(field, pos, force, scale):
    """field[d] += scale * force[v, d] distributed with the trilinear weights of pos[v]."""
    n0, n1, n2 = field.shape[1], field.shape[2], field.shape[3]
    for v in range(pos.shape[0]):
        px, py, pz = pos[v, 0], pos[v, 1], pos[v, 2]
        ix, iy, iz = math.floor(px), math.floor(py), math.floor(pz)
        fx, fy, fz = px - ix, py - iy, pz - iz
        for dz in range(2):
            wz = fz if dz else 1.0 - fz
            kz = _wrap(int(iz) + dz, n0)
            for dy in range(2):
                wy = fy if dy else 1.0 - fy
                ky = _wrap(int(iy) + dy, n1)
                for dx in range(2):
                    w = scale * (fx if dx else 1.0 - fx) * wy * wz
                    kx = _wrap(int(ix) + dx, n2)
                    field[0, kz, ky, kx] += w * force[v, 0]
                    field[1, kz, ky, kx] += w * force[v, 1]
                    field[2, kz, ky, kx] += w * force[v, 2]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def friction_exchange(u_vertex, v, exchange, force_vertex, force_fluid):
    """Eq. 18 with the exchange's coefficients (zeta_i, g_i): F = zeta_i (u - v) - g_i F_i (F_i the force on
    vertex i before) added to the vertex; -F stored in force_fluid (to be spread)."""
    for i in range(v.shape[0]):
        for d in range(3):
            fr = exchange[i, 0] * (u_vertex[i, d] - v[i, d]) - exchange[i, 1] * force_vertex[i, d]
            force_vertex[i, d] += fr
            force_fluid[i, d] = -fr


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_local_area(x, tri, area0, kal, force):
    """Eq. 8, centroid form (momentum conserving)."""
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        cx, cy, cz = _cross(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2],
                            x[k, 0] - x[i, 0], x[k, 1] - x[i, 1], x[k, 2] - x[i, 2])
        area = 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
        gx = (x[i, 0] + x[j, 0] + x[k, 0]) / 3.0
        gy = (x[i, 1] + x[j, 1] + x[k, 1]) / 3.0
        gz = (x[i, 2] + x[j, 2] + x[k, 2]) / 3.0
        m2 = 0.0
        for v in (i, j, k):
            m2 += (x[v, 0] - gx) ** 2 + (x[v, 1] - gy) ** 2 + (x[v, 2] - gz) ** 2
        fac = -kal * (area - area0[t]) / m2
        for v in (i, j, k):
            force[v, 0] += fac * (x[v, 0] - gx)
            force[v, 1] += fac * (x[v, 1] - gy)
            force[v, 2] += fac * (x[v, 2] - gz)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_global_area(x, tri, s0, kag, force):
    """Eq. 9 global part: F = -AREA_CONVENTION k_ag (S - S0)/S0 grad S. Returns S."""
    s = surface_area(x, tri)
    fac = -AREA_CONVENTION * kag * (s - s0) / s0
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        nx, ny, nz = _cross(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2],
                            x[k, 0] - x[i, 0], x[k, 1] - x[i, 1], x[k, 2] - x[i, 2])
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx /= nn
        ny /= nn
        nz /= nn
        # grad_i A = 0.5 n x (x_k - x_j), and cyclic
        for (p, q, r) in ((i, j, k), (j, k, i), (k, i, j)):
            gx, gy, gz = _cross(nx, ny, nz, x[r, 0] - x[q, 0], x[r, 1] - x[q, 1], x[r, 2] - x[q, 2])
            force[p, 0] += fac * 0.5 * gx
            force[p, 1] += fac * 0.5 * gy
            force[p, 2] += fac * 0.5 * gz
    return s


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def add_volume(x, tri, v0, kv, force):
    """Eq. 11: F = -k_v (V - V0)/V0 grad V. Returns V."""
    v = volume(x, tri)
    fac = -kv * (v - v0) / v0 / 6.0
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        for (p, q, r) in ((i, j, k), (j, k, i), (k, i, j)):
            gx, gy, gz = _cross(x[q, 0], x[q, 1], x[q, 2], x[r, 0], x[r, 1], x[r, 2])
            force[p, 0] += fac * gx
            force[p, 1] += fac * gy
            force[p, 2] += fac * gz
    return v
