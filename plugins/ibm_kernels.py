"""Interpolation and spreading between grid nodes and membrane vertices (numba).

Positions are in lattice coordinates: node (i, j, k) sits at (i, j, k) in (x, y, z); grid arrays are
stored [component, z, y, x] and wrap periodically. Spreading uses the same weights as interpolation,
so the two are adjoint: the force spread sums exactly to the force applied.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _wrap(i, n):
    i = i % n
    return i + n if i < 0 else i


@numba.njit(cache=True, fastmath=True)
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


@numba.njit(cache=True, fastmath=True)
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


@numba.njit(cache=True, fastmath=True)
def peskin_phi4(r):
    """Peskin's 4-point regularised delta function (Peskin 2002, Acta Numerica, Eq. 6.27)."""
    r = abs(r)
    if r < 1.0:
        return (3.0 - 2.0 * r + math.sqrt(1.0 + 4.0 * r - 4.0 * r * r)) / 8.0
    if r < 2.0:
        return (5.0 - 2.0 * r - math.sqrt(-7.0 + 12.0 * r - 4.0 * r * r)) / 8.0
    return 0.0


@numba.njit(cache=True, fastmath=True)
def interpolate_delta4(field, pos, out):
    n0, n1, n2 = field.shape[1], field.shape[2], field.shape[3]
    for v in range(pos.shape[0]):
        px, py, pz = pos[v, 0], pos[v, 1], pos[v, 2]
        bx, by, bz = int(math.floor(px)) - 1, int(math.floor(py)) - 1, int(math.floor(pz)) - 1
        ax, ay, az = 0.0, 0.0, 0.0
        for a in range(4):
            wz = peskin_phi4(pz - (bz + a))
            kz = _wrap(bz + a, n0)
            for b in range(4):
                wy = peskin_phi4(py - (by + b)) * wz
                ky = _wrap(by + b, n1)
                for c in range(4):
                    w = peskin_phi4(px - (bx + c)) * wy
                    kx = _wrap(bx + c, n2)
                    ax += w * field[0, kz, ky, kx]
                    ay += w * field[1, kz, ky, kx]
                    az += w * field[2, kz, ky, kx]
        out[v, 0] = ax
        out[v, 1] = ay
        out[v, 2] = az


@numba.njit(cache=True, fastmath=True)
def spread_delta4(field, pos, force, scale):
    n0, n1, n2 = field.shape[1], field.shape[2], field.shape[3]
    for v in range(pos.shape[0]):
        px, py, pz = pos[v, 0], pos[v, 1], pos[v, 2]
        bx, by, bz = int(math.floor(px)) - 1, int(math.floor(py)) - 1, int(math.floor(pz)) - 1
        for a in range(4):
            wz = peskin_phi4(pz - (bz + a))
            kz = _wrap(bz + a, n0)
            for b in range(4):
                wy = peskin_phi4(py - (by + b)) * wz
                ky = _wrap(by + b, n1)
                for c in range(4):
                    w = scale * peskin_phi4(px - (bx + c)) * wy
                    kx = _wrap(bx + c, n2)
                    field[0, kz, ky, kx] += w * force[v, 0]
                    field[1, kz, ky, kx] += w * force[v, 1]
                    field[2, kz, ky, kx] += w * force[v, 2]


@numba.njit(cache=True, fastmath=True)
def friction_exchange(u_vertex, v, zeta, force_vertex, force_fluid):
    """Eq. 18: F = zeta (u - v) added to the vertex; -F stored in force_fluid (to be spread)."""
    for i in range(v.shape[0]):
        for d in range(3):
            fr = zeta * (u_vertex[i, d] - v[i, d])
            force_vertex[i, d] += fr
            force_fluid[i, d] = -fr


@numba.njit(cache=True, fastmath=True)
def friction_trilinear(u, pos, v, zeta, force_vertex, field, scale):
    """One pass of Eq. 18 per vertex: interpolate u (trilinear), F = zeta (u - v) onto the vertex, -F
    spread with the same weights. Same result as interpolate_trilinear + friction_exchange +
    spread_trilinear, without storing the intermediate arrays."""
    n0, n1, n2 = u.shape[1], u.shape[2], u.shape[3]
    wts = np.empty(8)
    kk = np.empty((8, 3), np.int64)
    for i in range(pos.shape[0]):
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        ix, iy, iz = math.floor(px), math.floor(py), math.floor(pz)
        fx, fy, fz = px - ix, py - iy, pz - iz
        m = 0
        ax, ay, az = 0.0, 0.0, 0.0
        for dz in range(2):
            wz = fz if dz else 1.0 - fz
            kz = _wrap(int(iz) + dz, n0)
            for dy in range(2):
                wy = (fy if dy else 1.0 - fy) * wz
                ky = _wrap(int(iy) + dy, n1)
                for dx in range(2):
                    w = (fx if dx else 1.0 - fx) * wy
                    kx = _wrap(int(ix) + dx, n2)
                    ax += w * u[0, kz, ky, kx]
                    ay += w * u[1, kz, ky, kx]
                    az += w * u[2, kz, ky, kx]
                    wts[m] = w
                    kk[m, 0], kk[m, 1], kk[m, 2] = kz, ky, kx
                    m += 1
        frx = zeta * (ax - v[i, 0])
        fry = zeta * (ay - v[i, 1])
        frz = zeta * (az - v[i, 2])
        force_vertex[i, 0] += frx
        force_vertex[i, 1] += fry
        force_vertex[i, 2] += frz
        for q in range(8):
            c = -scale * wts[q]
            field[0, kk[q, 0], kk[q, 1], kk[q, 2]] += c * frx
            field[1, kk[q, 0], kk[q, 1], kk[q, 2]] += c * fry
            field[2, kk[q, 0], kk[q, 1], kk[q, 2]] += c * frz
