"""Interpolation and spreading between grid nodes and membrane vertices (numba).

Positions are in lattice coordinates: node (i, j, k) sits at (i, j, k) in (x, y, z); grid arrays are
stored [component, z, y, x] and wrap periodically. Spreading uses the same weights as interpolation,
so the two are adjoint: the force spread sums exactly to the force applied.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def _wrap(i, n):
    i = i % n
    return i + n if i < 0 else i


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def peskin_phi4(r):
    """Peskin's 4-point regularised delta function (Peskin 2002, Acta Numerica, Eq. 6.27)."""
    r = abs(r)
    if r < 1.0:
        return (3.0 - 2.0 * r + math.sqrt(1.0 + 4.0 * r - 4.0 * r * r)) / 8.0
    if r < 2.0:
        return (5.0 - 2.0 * r - math.sqrt(-7.0 + 12.0 * r - 4.0 * r * r)) / 8.0
    return 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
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


@numba.njit(cache=True, error_model="numpy", fastmath=True)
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


@numba.njit(cache=True, error_model="numpy", boundscheck=False, parallel=True)
def two_step_mean(u, previous, out):
    """out = (u + previous) / 2, then previous = u (flat-able fields of one shape): the fluid velocity
    centred at t - dt/2, in which a mode that flips sign every step cancels."""
    uf, pf, of = u.reshape(-1), previous.reshape(-1), out.reshape(-1)
    for i in numba.prange(uf.shape[0]):
        a = uf[i]
        of[i] = 0.5 * (a + pf[i])
        pf[i] = a


@numba.njit(cache=True, error_model="numpy", fastmath=True)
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


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _delta4_stencil(p, n, w, k):
    """The 4 weights (Peskin's phi4) and wrapped node indices of one axis for position p."""
    b = int(math.floor(p)) - 1
    for a in range(4):
        w[a] = peskin_phi4(p - (b + a))
        k[a] = _wrap(b + a, n)


@numba.njit(cache=True, error_model="numpy", fastmath=True, boundscheck=False)
def _friction_delta4_range(uf, n0, n1, n2, pos, v, zeta, force_vertex, ff, scale, lo, hi):
    """Eq. 18 with the 4-point delta for vertices lo..hi-1; uf, ff are the flat [3, nodes] fields."""
    wx, wy, wz = np.empty(4), np.empty(4), np.empty(4)
    kx, ky, kz = np.empty(4, np.int64), np.empty(4, np.int64), np.empty(4, np.int64)
    w = np.empty(64)
    off = np.empty(64, np.int64)
    for i in range(lo, hi):
        _delta4_stencil(pos[i, 0], n2, wx, kx)
        _delta4_stencil(pos[i, 1], n1, wy, ky)
        _delta4_stencil(pos[i, 2], n0, wz, kz)
        m = 0
        for a in range(4):
            for b in range(4):
                wab = wz[a] * wy[b]
                base = (kz[a] * n1 + ky[b]) * n2
                for c in range(4):
                    w[m] = wab * wx[c]
                    off[m] = base + kx[c]
                    m += 1
        ax, ay, az = 0.0, 0.0, 0.0
        for q in range(64):
            o = off[q]
            ax += w[q] * uf[0, o]
            ay += w[q] * uf[1, o]
            az += w[q] * uf[2, o]
        frx = zeta * (ax - v[i, 0])
        fry = zeta * (ay - v[i, 1])
        frz = zeta * (az - v[i, 2])
        force_vertex[i, 0] += frx
        force_vertex[i, 1] += fry
        force_vertex[i, 2] += frz
        for q in range(64):
            o = off[q]
            c = -scale * w[q]
            ff[0, o] += c * frx
            ff[1, o] += c * fry
            ff[2, o] += c * frz


@numba.njit(cache=True, error_model="numpy", fastmath=True, boundscheck=False)
def friction_delta4(u, pos, v, zeta, force_vertex, field, scale):
    """One pass of Eq. 18 per vertex with the 4-point delta: same result as interpolate_delta4 +
    friction_exchange + spread_delta4, with the separable weights evaluated once per axis (12 instead of
    2 x 64 evaluations of phi4), the 64 weights and flat node offsets computed once for both passes, and
    no intermediate arrays."""
    n0, n1, n2 = u.shape[1], u.shape[2], u.shape[3]
    _friction_delta4_range(u.reshape(3, n0 * n1 * n2), n0, n1, n2, pos, v, zeta, force_vertex,
                           field.reshape(3, n0 * n1 * n2), scale, 0, pos.shape[0])


@numba.njit(cache=True, error_model="numpy", fastmath=True, boundscheck=False, parallel=True)
def _add_buffers(ff, buffers):
    """Sum the per-thread spreading buffers [threads, 3, nodes] into the flat field ff [3, nodes]."""
    nt = buffers.shape[0]
    for o in numba.prange(ff.shape[1]):
        for t in range(nt):
            ff[0, o] += buffers[t, 0, o]
            ff[1, o] += buffers[t, 1, o]
            ff[2, o] += buffers[t, 2, o]


@numba.njit(cache=True, error_model="numpy", fastmath=True, boundscheck=False, parallel=True)
def friction_delta4_parallel(u, pos, v, zeta, force_vertex, field, scale, buffers):
    """friction_delta4 on several threads: each spreads into its own buffer [3, nodes] of ``buffers``
    [threads, 3, nodes], and the buffers are then summed into the field (same result up to rounding)."""
    n0, n1, n2 = u.shape[1], u.shape[2], u.shape[3]
    nodes = n0 * n1 * n2
    uf = u.reshape(3, nodes)
    nt = buffers.shape[0]
    n = pos.shape[0]
    for t in numba.prange(nt):
        buf = buffers[t]
        buf[:, :] = 0.0
        _friction_delta4_range(uf, n0, n1, n2, pos, v, zeta, force_vertex, buf, scale, t * n // nt,
                               (t + 1) * n // nt)
    _add_buffers(field.reshape(3, nodes), buffers)


@numba.njit(cache=True, error_model="numpy", fastmath=True, boundscheck=False, parallel=True)
def friction_delta4_parallel_pair(u, pos_a, v_a, f_a, pos_b, v_b, f_b, zeta, field, scale, buffers):
    """friction_delta4_parallel for two membranes (cell and nucleus) in one pass: each thread takes its
    share of both, so the buffers are cleared and summed once per step instead of once per membrane."""
    n0, n1, n2 = u.shape[1], u.shape[2], u.shape[3]
    nodes = n0 * n1 * n2
    uf = u.reshape(3, nodes)
    nt = buffers.shape[0]
    na, nb = pos_a.shape[0], pos_b.shape[0]
    for t in numba.prange(nt):
        buf = buffers[t]
        buf[:, :] = 0.0
        _friction_delta4_range(uf, n0, n1, n2, pos_a, v_a, zeta, f_a, buf, scale, t * na // nt, (t + 1) * na // nt)
        _friction_delta4_range(uf, n0, n1, n2, pos_b, v_b, zeta, f_b, buf, scale, t * nb // nt, (t + 1) * nb // nt)
    _add_buffers(field.reshape(3, nodes), buffers)
