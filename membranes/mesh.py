"""Triangulated closed membranes: a sphere of any vertex count, topology, reference geometry, file I/O.

Triangles are oriented counter-clockwise seen from outside (outward normals). Topology arrays:

* ``edges`` [E, 2]: each undirected edge once;
* ``wings`` [E, 4]: (a, b, c, d) for the edge a-b shared by the triangles (a, b, c) and (b, a, d),
  the "pairs of triangles sharing an edge" that bending acts on.
"""
from __future__ import annotations

from pathlib import Path

import attrs
import numpy as np


@attrs.frozen(eq=False)
class Mesh:
    """A closed, oriented triangle mesh."""

    vertices: np.ndarray
    """[N, 3] positions."""
    triangles: np.ndarray
    """[T, 3] vertex indices, counter-clockwise seen from outside."""
    edges: np.ndarray = attrs.field(init=False)
    wings: np.ndarray = attrs.field(init=False)

    def __attrs_post_init__(self):
        edges, wings = _topology(self.triangles)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "wings", wings)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    def placed(self, center, radius: float) -> "Mesh":
        """The mesh scaled about its centroid to mean radius ``radius`` and moved to ``center``."""
        v = self.vertices - self.vertices.mean(axis=0)
        r = np.linalg.norm(v, axis=1).mean()
        return Mesh(vertices=np.asarray(center, float) + v * (radius / r), triangles=self.triangles.copy())

    def reference(self) -> "ReferenceGeometry":
        return ReferenceGeometry.of(self.vertices, self)


@attrs.frozen(eq=False)
class ReferenceGeometry:
    """The relaxed shape: what the membrane forces measure deviations from."""

    edge_length: np.ndarray
    triangle_area: np.ndarray
    dihedral_angle: np.ndarray
    area: float
    volume: float
    dihedral_turn: np.ndarray = attrs.field(init=False)
    """[E, 2]: cos and sin of each dihedral_angle (the bending kernel's forces.dihedral_change)."""

    def __attrs_post_init__(self):
        turn = np.stack([np.cos(self.dihedral_angle), np.sin(self.dihedral_angle)], axis=1)
        object.__setattr__(self, "dihedral_turn", turn)

    @classmethod
    def of(cls, positions, mesh: Mesh) -> "ReferenceGeometry":
        a = triangle_areas(positions, mesh.triangles)
        return cls(edge_length=edge_lengths(positions, mesh.edges), triangle_area=a,
                   dihedral_angle=dihedral_angles(positions, mesh.wings), area=float(a.sum()),
                   volume=enclosed_volume(positions, mesh.triangles))


def _topology(triangles):
    """Edges (a < b) and their wings (a, b, c, d): c and d the third vertices of the two triangles sharing
    edge a-b, c on the triangle where a -> b runs counter-clockwise. Vectorised (a million triangles in about
    a second); ValueError for a surface that is not closed or not consistently oriented."""
    T = np.asarray(triangles, np.int64).reshape(-1, 3)
    n = int(T.max()) + 1 if T.size else 0
    a = T.reshape(-1)                                    # directed edges a -> b of each triangle, third vertex c
    b = T[:, [1, 2, 0]].reshape(-1)
    c = T[:, [2, 0, 1]].reshape(-1)
    key = a * n + b
    order = np.argsort(key, kind="stable")
    sk = key[order]
    dup = np.flatnonzero(sk[1:] == sk[:-1])
    if dup.size:
        i = order[dup[0]]
        raise ValueError(f"edge {a[i]}-{b[i]} appears twice with the same orientation: mesh not consistently oriented")
    fwd = np.flatnonzero(a < b)
    back = b[fwd] * n + a[fwd]
    pos = np.minimum(np.searchsorted(sk, back), len(sk) - 1)
    missing = sk[pos] != back
    if missing.any():
        i = fwd[np.flatnonzero(missing)[0]]
        raise ValueError(f"edge {a[i]}-{b[i]} has only one triangle: the mesh is not closed")
    lone = np.flatnonzero(a > b)          # each b -> a (a > b) has its partner once counts agree (no duplicates)
    if len(lone) != len(fwd):
        partner = b[lone] * n + a[lone]
        i = lone[np.flatnonzero(sk[np.minimum(np.searchsorted(sk, partner), len(sk) - 1)] != partner)[0]]
        raise ValueError(f"edge {b[i]}-{a[i]} has only one triangle: the mesh is not closed")
    edges = np.stack([a[fwd], b[fwd]], axis=1)
    wings = np.stack([a[fwd], b[fwd], c[fwd], c[order[pos]]], axis=1)
    return edges, wings


def edge_lengths(x, edges):
    return np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1)


def triangle_areas(x, triangles):
    a, b, c = x[triangles[:, 0]], x[triangles[:, 1]], x[triangles[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def enclosed_volume(x, triangles) -> float:
    a, b, c = x[triangles[:, 0]], x[triangles[:, 1]], x[triangles[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def dihedral_angles(x, wings):
    """Signed angle between the normals of the two triangles of each wing (0 when flat, > 0 convex)."""
    a, b, c, d = (x[wings[:, k]] for k in range(4))
    n1 = np.cross(b - a, c - a)
    n2 = np.cross(a - b, d - b)
    e = b - a
    e /= np.linalg.norm(e, axis=1)[:, None]
    return np.arctan2(np.einsum("ij,ij->i", np.cross(n1, n2), e), np.einsum("ij,ij->i", n1, n2))


def sphere(n_vertices: int, radius: float = 1.0, center=(0.0, 0.0, 0.0), relax: int = 20) -> Mesh:
    """A near-uniform triangulated sphere with exactly ``n_vertices`` vertices.

    Points on a Fibonacci spiral, triangulated by their convex hull (a Delaunay triangulation on the
    sphere), then ``relax`` rounds of moving each vertex towards the centroid of its neighbours (projected
    back on the sphere) and re-triangulating. Any vertex count works, unlike icosahedral subdivision.
    """
    from scipy.spatial import ConvexHull
    if n_vertices < 12:
        raise ValueError(f"a sphere mesh needs at least 12 vertices, got {n_vertices}")
    i = np.arange(n_vertices) + 0.5
    phi = np.arccos(1 - 2 * i / n_vertices)
    theta = np.pi * (1 + 5**0.5) * i
    p = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    tri = None
    for it in range(relax + 1):
        tri = ConvexHull(p).simplices.astype(np.int64)
        if it == relax:
            break
        nb_sum = np.zeros_like(p)
        count = np.zeros(n_vertices)
        for k in range(3):
            for m in range(3):
                if k != m:
                    np.add.at(nb_sum, tri[:, k], p[tri[:, m]])
                    np.add.at(count, tri[:, k], 1)
        target = nb_sum / count[:, None]
        p = p + 0.5 * (target - p)
        p /= np.linalg.norm(p, axis=1)[:, None]
    # orient outward
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return Mesh(vertices=np.asarray(center, float) + radius * p, triangles=tri)


# ---------------------------------------------------------------------------------------------- I/O
def write_off(mesh: Mesh, path: str | Path):
    """Object File Format (vertices, then triangles), readable by ParaView, MeshLab, Blender."""
    lines = ["OFF", f"{mesh.n_vertices} {len(mesh.triangles)} {len(mesh.edges)}"]
    lines += [f"{x:.17g} {y:.17g} {z:.17g}" for x, y, z in mesh.vertices]
    lines += [f"3 {i} {j} {k}" for i, j, k in mesh.triangles]
    Path(path).write_text("\n".join(lines) + "\n")


def read_off(path: str | Path) -> Mesh:
    """Read a triangulated, closed .off mesh (the orientation is made outward if needed)."""
    words = [ln.split("#")[0].split() for ln in Path(path).read_text().splitlines()]
    words = [w for w in words if w]
    if not words or words[0][0] != "OFF":
        raise ValueError(f"{path}: not an OFF file (first line must be 'OFF')")
    nv, nf = int(words[1][0]), int(words[1][1])
    v = np.array([[float(t) for t in w[:3]] for w in words[2:2 + nv]])
    faces = [w for w in words[2 + nv:2 + nv + nf]]
    if any(int(f[0]) != 3 for f in faces):
        raise ValueError(f"{path}: only triangle faces are supported")
    tri = np.array([[int(t) for t in f[1:4]] for f in faces], np.int64)
    if enclosed_volume(v, tri) < 0:
        tri = tri[:, [0, 2, 1]]
    return Mesh(vertices=v, triangles=tri)


MESHIO_SUFFIXES = (".stl", ".ply", ".obj", ".vtk", ".vtu", ".msh", ".gmsh", ".mesh", ".xdmf")
"""Mesh formats read through meshio (the optional extra ``mesh``); ``.off`` is read without it."""


def read_mesh(path: str | Path) -> Mesh:
    """A closed triangulated surface from a file: .off directly; STL, PLY, OBJ, VTK and the other formats of
    ``MESHIO_SUFFIXES`` through meshio (``pip install "squeezelab[mesh]"``), e.g. a measured cell shape.
    Coincident vertices (an STL stores each facet's own) are merged, unused ones dropped, and the orientation
    is made outward. ValueError (naming the file) for anything that is not one closed, oriented surface."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".off":
        return read_off(path)
    if suffix not in MESHIO_SUFFIXES:
        raise ValueError(f"unknown mesh format {suffix or '(no suffix)'!r}: give .off or one of "
                         + ", ".join(MESHIO_SUFFIXES))
    try:
        import meshio
    except ImportError:
        raise ValueError(f"reading {suffix} files needs meshio: pip install \"squeezelab[mesh]\" (or convert the "
                         "mesh to .off)") from None
    if not path.is_file():
        raise OSError(f"{path}: file not found")
    try:
        with np.errstate(over="ignore"):       # meshio's binary-STL size test overflows on ASCII files
            m = meshio.read(path)
    except Exception as e:                 # meshio raises its own ReadError, KeyError, ValueError, ...
        raise ValueError(f"{path}: meshio cannot read it ({type(e).__name__}: {e})") from None
    tri = [c.data for c in m.cells if c.type == "triangle"]
    others = sorted({c.type for c in m.cells} - {"triangle", "vertex", "line"})
    if not tri or others:
        raise ValueError(f"{path}: needs a surface of triangles only; it holds "
                         + (", ".join(others) if others else "no triangles"))
    tri = np.concatenate(tri).astype(np.int64)
    pts = np.asarray(m.points, float)[:, :3]
    v, tri = _merge_coincident(pts, tri)
    n_parts = _surface_count(len(v), tri)
    if n_parts != 1:
        raise ValueError(f"{path}: holds {n_parts} separate surfaces; give one closed surface per membrane")
    if enclosed_volume(v, tri) < 0:
        tri = tri[:, [0, 2, 1]]
    try:
        mesh = Mesh(vertices=v, triangles=tri)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    genus = (2 - (len(v) - len(mesh.edges) + len(tri))) // 2
    if genus:
        raise ValueError(f"{path}: is a closed surface with {genus} hole(s) through it (Euler characteristic "
                         f"{2 - 2 * genus}); a membrane is a sphere-like surface")
    return mesh


MERGE_TOLERANCE = 1e-6
"""Vertices closer than this times the mesh's size are one (STL stores float32 facets, resolution ~6e-8)."""


def _connected(n: int, pairs: np.ndarray) -> tuple[int, np.ndarray]:
    """(count, label per node) of the connected components of the graph on ``n`` nodes with edges ``pairs``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)


def _merge_coincident(pts: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One vertex for each cluster of points within MERGE_TOLERANCE of the size (in the order the clusters
    first occur, so a file written from a mesh reads back in its order); degenerate triangles and unused
    points dropped."""
    from scipy.spatial import cKDTree
    scale = float(np.ptp(pts, axis=0).max()) or 1.0
    pairs = cKDTree(pts).query_pairs(MERGE_TOLERANCE * scale, output_type="ndarray")
    n = len(pts)
    _, label = _connected(n, pairs)
    tri = label[tri]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    first = np.full(label.max() + 1, n)
    np.minimum.at(first, label, np.arange(n))          # each cluster's first point
    used = np.unique(tri)
    order = used[np.argsort(first[used], kind="stable")]
    new = np.empty(label.max() + 1, np.int64)
    new[order] = np.arange(len(order))
    return pts[first[order]], new[tri]


def _surface_count(n_vertices: int, tri: np.ndarray) -> int:
    """How many connected surfaces the triangles form."""
    return int(_connected(n_vertices, np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]]]))[0])


def write_vtk(mesh: Mesh, path: str | Path, point_data: dict | None = None, cell_data: dict | None = None,
              positions=None):
    """Legacy VTK polydata (ParaView), with optional per-vertex and per-triangle scalars."""
    x = mesh.vertices if positions is None else positions
    out = ["# vtk DataFile Version 3.0", "squeezelab membrane", "ASCII", "DATASET POLYDATA",
           f"POINTS {len(x)} double"]
    out += [f"{a:.10g} {b:.10g} {c:.10g}" for a, b, c in x]
    out.append(f"POLYGONS {len(mesh.triangles)} {4 * len(mesh.triangles)}")
    out += [f"3 {i} {j} {k}" for i, j, k in mesh.triangles]
    for kind, data, n in (("POINT_DATA", point_data, len(x)), ("CELL_DATA", cell_data, len(mesh.triangles))):
        if data:
            out.append(f"{kind} {n}")
            for name, vals in data.items():
                out.append(f"SCALARS {name} double 1")
                out.append("LOOKUP_TABLE default")
                out += [f"{v:.10g}" for v in np.asarray(vals).ravel()]
    Path(path).write_text("\n".join(out) + "\n")
