"""Flow geometries built from physical dimensions: solid mask, wall velocities, signed wall distance.

Axes: x is the flow direction (periodic), y the width, z the depth. Grid nodes sit at cell centres:
node i along x is at x = (i + 1/2) dx. Walls are one layer of solid nodes outside the fluid, so with
halfway bounce-back a wall lies exactly on the nominal boundary (y = 0, y = W, ...). Interior solids
(the constriction) are voxelised: a node is solid when its centre lies inside the solid.

The signed distance is positive in the fluid and negative in solids, in m, computed from the exact
(not the voxelised) shape; the wall repulsion of the membranes uses it.
"""
from __future__ import annotations

import math

import attrs
import numpy as np

from core import console
from core.errors import FieldError, SceneError
from core.scene import finite, non_negative, optional_positive, positive, quantity
from flowsolvers.wall_distance import WallShape

CELL_DIAMETER = 12e-6
"""D of the study (m)."""


@attrs.frozen(kw_only=True, eq=False)
class LatticeGeometry:
    """A voxelised geometry, physical axes [nx, ny, nz]."""

    shape: tuple[int, int, int]
    spacing: float
    """dx in m."""
    origin: tuple[float, float, float]
    """Position (m) of the centre of node (0, 0, 0)."""
    solid: np.ndarray
    """bool [nx, ny, nz]."""
    wall_velocity: np.ndarray
    """[3, nx, ny, nz] in m/s (non-zero only on solid nodes of moving walls)."""
    signed_distance: object
    """callable(points [N, 3] in m) -> distance to the nearest wall in m, > 0 in the fluid."""
    characteristic_length: float
    """Length (m) used for the Reynolds number (the hydraulic diameter of the narrowest section)."""
    description: dict = attrs.field(factory=dict)
    walls: WallShape | None = None
    """The walls for the numba distance kernels (None: no walls)."""

    def node_positions(self, axis: int) -> np.ndarray:
        return self.origin[axis] + self.spacing * np.arange(self.shape[axis])

    @property
    def narrowest_gap(self) -> int:
        """The fewest fluid nodes across the flow (along y or z) in any cross-section that has fluid: 5 for
        the study's W2 slit at 1 um. A periodic box with no walls gives its smaller transverse size."""
        fluid = ~self.solid
        counts = [fluid.sum(axis=axis) for axis in (1, 2)]
        return int(min(c[c > 0].min() for c in counts))


BYTES_PER_NODE = 480
"""What one lattice node costs in float64 (two population arrays 2 x 19 x 8 B, the coupling and moment
fields, the solid mask and the wall velocity): the estimate checked before anything is allocated."""
_POPULATIONS_F64_TWO_ARRAYS = 2 * 19 * 8


def bytes_per_node(context) -> int:
    """What one node costs for the scene's fluid: BYTES_PER_NODE with the population arrays at its precision,
    one of them with fluid.streaming = 'aa' (the other fields are counted as in float64). A scene without an
    LB fluid table is counted at the solver's defaults."""
    from flowsolvers.lbm import LBMConfig
    fluid = getattr(getattr(context, "scene", None), "configs", {}).get("flow_solver")
    default = LBMConfig()
    arrays = 1 if getattr(fluid, "streaming", default.streaming) == "aa" else 2
    itemsize = 4 if getattr(fluid, "precision", default.precision) == "f32" else 8
    return BYTES_PER_NODE - _POPULATIONS_F64_TWO_ARRAYS + arrays * 19 * itemsize


def available_memory() -> float:
    """Bytes a run may use: $SQUEEZELAB_MEMORY_LIMIT (bytes, or with a K/M/G suffix) when set, else the
    memory the system reports available (MemAvailable), else no limit."""
    import os
    text = os.environ.get("SQUEEZELAB_MEMORY_LIMIT", "").strip()
    if text:
        scale = {"K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30}.get(text[-1].upper(), 1)
        try:
            return float(text[:-1] if scale > 1 else text) * scale
        except ValueError:
            raise SceneError("SQUEEZELAB_MEMORY_LIMIT", text, "must be a number of bytes, e.g. 8G or 8e9") from None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return math.inf


def refuse_beyond_memory(path: str, value, need: float, what: str, hint: str = "") -> None:
    """A SceneError naming ``path`` = ``value`` when ``need`` bytes exceed ``available_memory()``: '``what``, about
    N GiB, more than the M GiB available', then ``hint`` (what a lattice, or a benchmark's shape, is refused by
    before anything is allocated)."""
    limit = available_memory()
    if need > limit:
        raise SceneError(path, value, f"{what}, about {need / 2 ** 30:.3g} GiB, more than the "
                                      f"{limit / 2 ** 30:.3g} GiB available (SQUEEZELAB_MEMORY_LIMIT overrides)"
                                      + (f": {hint}" if hint else ""))


def lattice_nodes(dx: float, *axes, per_node: int = BYTES_PER_NODE) -> tuple[int, ...]:
    """Node counts of the axes (length, TOML path, minimum) at grid spacing dx, refused (SceneError naming
    the axis with the most nodes) when the lattice's estimated memory (``per_node`` bytes a node, see
    ``bytes_per_node``) exceeds ``available_memory()``."""
    counts = []
    for length, path, minimum in axes:
        n = length / dx
        if not math.isfinite(n) or n > 1e12:
            raise SceneError(path, length, f"is {n:.3g} grid spacings of {dx:g} m: check the units (SI, metres)")
        counts.append(n)
    i = max(range(len(axes)), key=lambda k: counts[k])
    dims = " x ".join(f"{n:.4g}" for n in counts)
    refuse_beyond_memory(axes[i][1], axes[i][0], math.prod(max(n, 1.0) for n in counts) * per_node,
                         f"with units.grid_spacing = {dx:g} m makes a lattice of {dims} nodes",
                         "check the units (SI, metres) or raise units.grid_spacing")
    return tuple(_nodes(length, dx, path, minimum) for length, path, minimum in axes)


def _nodes(length: float, dx: float, path: str, minimum: int = 1) -> int:
    """Grid nodes along a length (rounded: the effective length n dx is reported in the output)."""
    n = int(round(length / dx))
    if n < minimum:
        raise SceneError(path, length, f"resolves to {n} grid nodes at grid spacing {dx:g} m; needs at least "
                                       f"{minimum} (lower units.grid_spacing)")
    return n


# --------------------------------------------------------------------------------------------------
# The study's channel (Fig. 1, Table I, Eq. 1)


@attrs.frozen(kw_only=True)
class ChannelConfig:
    """The study's microchannel: a constriction of length L_sq and width W_sq centred in x."""

    length: float = quantity(5.4 * CELL_DIAMETER, "length", "total length L (periodic in x); study: 5.4 D",
                             check=positive)
    width: float = quantity(CELL_DIAMETER + 3e-6, "length",
                            "total width W; not given by the study: default W = Z", check=positive)
    depth: float = quantity(CELL_DIAMETER + 3e-6, "length", "depth Z = D + 3 um", check=positive)
    constriction_length: float = quantity(0.3 * 5.4 * CELL_DIAMETER, "length",
                                          "L_sq = 0.15/0.30/0.45 L (L1/L2/L3)", check=positive)
    constriction_width: float = quantity(0.4 * CELL_DIAMETER, "length", "W_sq = 0.3/0.4/0.5 D (W1/W2/W3)",
                                         check=positive)
    taper_length: float = quantity(0.0, "length",
                                   "length in x over which each edge narrows from W to W_sq (0: sudden "
                                   "edges, Fig. 4(d); > 0: gradual, Fig. 4(c))", check=non_negative)
    min_constriction_nodes: int = quantity(3, None, "fewest grid nodes across the constriction width",
                                           check=positive)
    constriction_depth: float | None = quantity(None, "length", "Z_sq: the constriction narrowed in z as well, "
                                                "centred (None: the whole depth, the study's slit; e.g. a square "
                                                "constriction with constriction_width)", check=optional_positive)

    def __attrs_post_init__(self):
        if self.constriction_width >= self.width:
            raise FieldError("constriction_width", self.constriction_width,
                             f"must be smaller than the channel width {self.width:g} m")
        if self.constriction_depth is not None and self.constriction_depth >= self.depth:
            raise FieldError("constriction_depth", self.constriction_depth,
                             f"must be smaller than the channel depth {self.depth:g} m")
        if self.constriction_length + 2 * self.taper_length >= self.length:
            raise FieldError("constriction_length", self.constriction_length,
                             f"plus twice taper_length ({self.taper_length:g} m) must be shorter than the "
                             f"channel length {self.length:g} m")

    @property
    def constriction_start(self) -> float:
        """x_s (m)."""
        return 0.5 * (self.length - self.constriction_length)

    @property
    def constriction_end(self) -> float:
        """x_e (m)."""
        return 0.5 * (self.length + self.constriction_length)


def _segment_distance(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / ll, 0.0, 1.0) if ll > 0 else np.zeros_like(px)
    qx, qy = ax + t * dx - px, ay + t * dy - py
    return np.sqrt(qx * qx + qy * qy)


def _polygon_signed_distance(px, py, poly):
    """Signed distance (negative inside) of points to a closed polygon [(x, y), ...]."""
    d = np.full(px.shape, np.inf)
    inside = np.zeros(px.shape, bool)
    n = len(poly)
    for k in range(n):
        ax, ay = poly[k]
        bx, by = poly[(k + 1) % n]
        d = np.minimum(d, _segment_distance(px, py, ax, ay, bx, by))
        cross = ((ay > py) != (by > py)) & (px < (bx - ax) * (py - ay) / (by - ay + 1e-300) + ax)
        inside ^= cross
    return np.where(inside, -d, d)


def channel_polygons(c: ChannelConfig, in_z: bool = False, low: float = 0.0):
    """The two constriction blocks as polygons in the x-y plane (they span the whole depth); ``in_z``: the two
    that narrow it in z, in the x-z plane (they span the whole width). ``low``: the y (or z) of the channel's
    lower wall; the channel spans low .. low + W."""
    W, T = (c.depth, c.taper_length) if in_z else (c.width, c.taper_length)
    xs, xe = c.constriction_start, c.constriction_end
    y_up = 0.5 * (W + (c.constriction_depth if in_z else c.constriction_width))
    big = 10 * W
    upper = [(xs - T, W + big), (xs - T, W), (xs, y_up), (xe, y_up), (xe + T, W), (xe + T, W + big)]
    lower = [(x, W - y) for x, y in upper]
    return [(x, y + low) for x, y in upper], [(x, y + low) for x, y in lower[::-1]]


def centred_node_count(n: int, width: float, slit: float, dx: float, path: str) -> int:
    """The channel's node count across (``n``, rounded from ``width``) made to share the parity of the slit's
    nearest node count k = round(slit / dx), so that a slit centred in the channel has its walls halfway
    between nodes and is voxelised to exactly k nodes: with the parities different the centred walls fall
    on or near a row of nodes, and the slit comes out one node wider or narrower (W1 = 3.6 um at 0.6 um: 7
    nodes, 4.2 um, in a 25-node channel). The channel width, which the study does not give, moves by one
    node instead, to the side nearer ``width`` (wider on a tie); said on stderr."""
    k = max(1, int(round(slit / dx)))
    if (n - k) % 2 == 0 or k >= n - 1:        # a slit about as wide as the channel is left to the voxels
        return n
    lo, hi = n - 1, n + 1
    m = lo if abs(lo - width / dx) < abs(hi - width / dx) and lo > k else hi
    console.warn(f"{path} = {width:.4g} m is {m * dx:.4g} m on the grid ({m} nodes of {dx:g} m instead of "
                 f"{n}): a {k}-node constriction is centred exactly only in a channel of the same node parity")
    return m


def make_channel(config: ChannelConfig, context) -> LatticeGeometry:
    dx = context.units.grid_spacing
    path = lambda f: context.path("geometry", f)  # noqa: E731
    n_sq = config.constriction_width / dx
    if n_sq < config.min_constriction_nodes:
        raise SceneError(path("constriction_width"), config.constriction_width,
                         f"is resolved by only {n_sq:.2g} grid nodes at grid spacing {dx:g} m; needs at least "
                         f"{config.min_constriction_nodes} (lower units.grid_spacing to at most "
                         f"{config.constriction_width / config.min_constriction_nodes:.3g} m)")
    if config.constriction_length / dx < 1:
        raise SceneError(path("constriction_length"), config.constriction_length,
                         f"is shorter than one grid spacing ({dx:g} m)")
    nx, ny, nz = lattice_nodes(dx, (config.length, path("length"), 4), (config.width, path("width"), 3),
                               (config.depth, path("depth"), 3), per_node=bytes_per_node(context))
    ny = centred_node_count(ny, config.width, config.constriction_width, dx, path("width"))
    if config.constriction_depth is not None:
        nz = centred_node_count(nz, config.depth, config.constriction_depth, dx, path("depth"))
    # The grid fixes the periodic length and the channel cross-section; the constriction is centred in it, and
    # the cross-section is centred where the scene's is (y = W/2, z = Z/2 of the widths asked for), so a cell
    # placed on the scene's centre line stays on the slit's when the node counts round the widths
    y0, z0 = 0.5 * (config.width - ny * dx), 0.5 * (config.depth - nz * dx)
    config = attrs.evolve(config, length=nx * dx, width=ny * dx, depth=nz * dx)
    shape = (nx, ny + 2, nz + 2)
    origin = (0.5 * dx, y0 - 0.5 * dx, z0 - 0.5 * dx)
    x = origin[0] + dx * np.arange(shape[0])
    y = origin[1] + dx * np.arange(shape[1])
    X, Y = np.meshgrid(x, y, indexing="ij")
    upper, lower = channel_polygons(config, low=y0)
    # a node on a block's boundary (within round-off: W1 = 3.6 um at 0.4 um puts a row of nodes on the
    # constriction's walls) is fluid, at the corners as along the walls
    on_wall = 1e-9 * dx
    d_blocks = np.minimum(_polygon_signed_distance(X, Y, upper), _polygon_signed_distance(X, Y, lower))
    solid2d = d_blocks < -on_wall
    solid = np.repeat(solid2d[:, :, None], shape[2], axis=2)
    if config.constriction_depth is not None:
        z = origin[2] + dx * np.arange(shape[2])
        XZ, ZZ = np.meshgrid(x, z, indexing="ij")
        up_z, low_z = channel_polygons(config, in_z=True, low=z0)
        solid_xz = np.minimum(_polygon_signed_distance(XZ, ZZ, up_z),
                              _polygon_signed_distance(XZ, ZZ, low_z)) < -on_wall
        solid |= np.repeat(solid_xz[:, None, :], shape[1], axis=1)
    solid[:, 0, :] = solid[:, -1, :] = True
    solid[:, :, 0] = solid[:, :, -1] = True
    if config.taper_length == 0.0:
        # The fluid sees the voxelised constriction (with halfway bounce-back its walls lie half a spacing
        # beyond the last fluid node): give the signed distance, and so the wall repulsion, the same walls.
        open_nodes = np.sum(~solid2d[:, 1:-1], axis=1)
        blocked = np.nonzero(open_nodes < ny)[0]
        if blocked.size == 0:
            raise SceneError(path("constriction_width"), config.constriction_width,
                             f"blocks no grid node of the {ny * dx:g} m wide channel at grid spacing {dx:g} m: "
                             f"use at most {config.width - 2 * dx:g} m (or a 'duct' geometry for no constriction)")
        asked = config.constriction_width
        config = attrs.evolve(config, constriction_width=float(open_nodes.min()) * dx,
                              constriction_length=float(len(blocked)) * dx)
        if abs(config.constriction_width - asked) > 0.02 * asked:
            console.warn(f"{path('constriction_width')} = {asked:.4g} m is {config.constriction_width:.4g} m "
                         f"on the grid ({int(open_nodes.min())} nodes of {dx:g} m; {asked / dx:.3g} spacings were "
                         "asked): the fluid and the wall contact see that width")
        if config.constriction_depth is not None:
            open_z = np.sum(~solid_xz[:, 1:-1], axis=1)
            if open_z.min() < config.min_constriction_nodes or open_z.min() >= nz:
                raise SceneError(path("constriction_depth"), config.constriction_depth,
                                 f"leaves {int(open_z.min())} grid nodes open across the {nz * dx:g} m deep channel "
                                 f"at grid spacing {dx:g} m; allowed: at least {config.min_constriction_nodes} "
                                 f"(geometry.min_constriction_nodes) and fewer than {nz}")
            config = attrs.evolve(config, constriction_depth=float(open_z.min()) * dx)
            up_z, low_z = channel_polygons(config, in_z=True, low=z0)
        upper, lower = channel_polygons(config, low=y0)
        assert np.array_equal(solid2d, np.minimum(_polygon_signed_distance(X, Y, upper),
                                                  _polygon_signed_distance(X, Y, lower)) < -on_wall)

    W, Z = config.width, config.depth
    walls = WallShape(planes=[(1, y0, 1.0), (1, y0 + W, -1.0), (2, z0, 1.0), (2, z0 + Z, -1.0)],
                      polygons=[upper, lower],
                      period=config.length,
                      polygons_xz=[up_z, low_z] if config.constriction_depth is not None else ())

    wsq = config.constriction_width
    depth = config.constriction_depth if config.constriction_depth is not None else config.depth
    ny_sq = int(np.min(np.sum(~solid[:, 1:-1, shape[2] // 2], axis=1)))     # across the mid-depth plane
    # (with sudden edges the signed distance above uses these effective walls)
    return LatticeGeometry(
        shape=shape, spacing=dx, origin=origin, solid=solid,
        wall_velocity=np.zeros((3,) + shape), signed_distance=walls.signed_distance, walls=walls,
        characteristic_length=2 * wsq * depth / (wsq + depth),
        description={"geometry": "channel", "constriction_start": config.constriction_start,
                     "constriction_end": config.constriction_end,
                     "effective_constriction_width": ny_sq * dx,
                     "effective_constriction_depth": depth,
                     "effective_length": nx * dx, "effective_width": ny * dx, "effective_depth": nz * dx,
                     "channel_low_y": y0, "channel_low_z": z0})


# --------------------------------------------------------------------------------------------------
# Slab between two plates (plane Poiseuille / Couette) and a rectangular duct


@attrs.frozen(kw_only=True)
class SlabConfig:
    """Fluid between two plates at y = 0 and y = height; periodic in x and z."""

    length: float = quantity(4e-6, "length", "extent in x (periodic)", check=positive)
    height: float = quantity(16e-6, "length", "plate gap in y", check=positive)
    depth: float = quantity(4e-6, "length", "extent in z (periodic)", check=positive)
    lower_wall_velocity: tuple[float, float, float] = quantity((0.0, 0.0, 0.0), "velocity",
                                                               "velocity of the plate at y = 0", check=finite)
    upper_wall_velocity: tuple[float, float, float] = quantity((0.0, 0.0, 0.0), "velocity",
                                                               "velocity of the plate at y = height",
                                                               check=finite)


def on_the_grid(asked: float, nodes: int, dx: float, path: str) -> float:
    """The wall-to-wall extent the fluid sees, ``nodes`` spacings (halfway bounce-back puts the walls half a
    spacing beyond the first and last fluid nodes), said on stderr where it is not the extent asked for. The
    wall contact takes its planes there too: before, the slab and the duct put them at the extent asked,
    so at a height of 16.3 um on a 1 um grid a membrane could pass 0.3 um into the fluid's wall before the
    contact pushed."""
    on_grid = nodes * dx
    if abs(on_grid - asked) > 1e-9 * asked:
        console.warn(f"{path} = {asked:.4g} m is {on_grid:.4g} m on the grid ({nodes} nodes of {dx:g} m): the fluid "
                     "and the wall contact see that extent")
    return on_grid


def make_slab(config: SlabConfig, context) -> LatticeGeometry:
    dx = context.units.grid_spacing
    path = lambda f: context.path("geometry", f)  # noqa: E731
    nx, ny, nz = lattice_nodes(dx, (config.length, path("length"), 1), (config.height, path("height"), 2),
                               (config.depth, path("depth"), 1), per_node=bytes_per_node(context))
    shape = (nx, ny + 2, nz)
    solid = np.zeros(shape, bool)
    solid[:, 0, :] = solid[:, -1, :] = True
    wall = np.zeros((3,) + shape)
    for d in range(3):
        wall[d, :, 0, :] = config.lower_wall_velocity[d]
        wall[d, :, -1, :] = config.upper_wall_velocity[d]
    H = on_the_grid(config.height, ny, dx, path("height"))
    walls = WallShape(planes=[(1, 0.0, 1.0), (1, H, -1.0)])
    return LatticeGeometry(shape=shape, spacing=dx, origin=(0.5 * dx, -0.5 * dx, 0.5 * dx), solid=solid,
                           wall_velocity=wall, signed_distance=walls.signed_distance, walls=walls,
                           characteristic_length=H,
                           description={"geometry": "slab", "shear_rate": (config.upper_wall_velocity[0]
                                                                           - config.lower_wall_velocity[0])
                                        / (ny * dx)})


@attrs.frozen(kw_only=True)
class DuctConfig:
    """A straight rectangular duct: walls at y = 0, width and z = 0, depth; periodic in x."""

    length: float = quantity(4e-6, "length", "extent in x (periodic)", check=positive)
    width: float = quantity(16e-6, "length", "extent in y", check=positive)
    depth: float = quantity(12e-6, "length", "extent in z", check=positive)


def make_duct(config: DuctConfig, context) -> LatticeGeometry:
    dx = context.units.grid_spacing
    path = lambda f: context.path("geometry", f)  # noqa: E731
    nx, ny, nz = lattice_nodes(dx, (config.length, path("length"), 1), (config.width, path("width"), 2),
                               (config.depth, path("depth"), 2), per_node=bytes_per_node(context))
    shape = (nx, ny + 2, nz + 2)
    solid = np.zeros(shape, bool)
    solid[:, 0, :] = solid[:, -1, :] = True
    solid[:, :, 0] = solid[:, :, -1] = True
    W, Z = on_the_grid(config.width, ny, dx, path("width")), on_the_grid(config.depth, nz, dx, path("depth"))
    walls = WallShape(planes=[(1, 0.0, 1.0), (1, W, -1.0), (2, 0.0, 1.0), (2, Z, -1.0)])
    return LatticeGeometry(shape=shape, spacing=dx, origin=(0.5 * dx, -0.5 * dx, -0.5 * dx), solid=solid,
                           wall_velocity=np.zeros((3,) + shape), signed_distance=walls.signed_distance, walls=walls,
                           characteristic_length=2 * W * Z / (W + Z), description={"geometry": "duct"})


@attrs.frozen(kw_only=True)
class BoxConfig:
    """A fully periodic box (no walls)."""

    length: float = quantity(32e-6, "length", "extent in x", check=positive)
    width: float = quantity(32e-6, "length", "extent in y", check=positive)
    depth: float = quantity(1e-6, "length", "extent in z", check=positive)


def make_box(config: BoxConfig, context) -> LatticeGeometry:
    dx = context.units.grid_spacing
    shape = lattice_nodes(dx, *((getattr(config, f), context.path("geometry", f), 1)
                                for f in ("length", "width", "depth")), per_node=bytes_per_node(context))
    return LatticeGeometry(shape=shape, spacing=dx, origin=(0.5 * dx,) * 3, solid=np.zeros(shape, bool),
                           wall_velocity=np.zeros((3,) + shape),
                           signed_distance=lambda p: np.full(np.atleast_2d(p).shape[0], math.inf),
                           characteristic_length=config.width, description={"geometry": "periodic-box"})
