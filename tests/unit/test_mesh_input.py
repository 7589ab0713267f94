"""Mesh input through meshio (membranes.mesh.read_mesh): a measured cell shape in STL, PLY, OBJ or VTK becomes
the same closed, outward-oriented surface as the .off reader gives; anything else is a clear error."""
import sys

import numpy as np
import pytest

from membranes.mesh import Mesh, enclosed_volume, read_mesh, sphere, triangle_areas, write_off

meshio = pytest.importorskip("meshio")      # in the `test` extra, so CI runs these

MESH = sphere(162, 6e-6)


@pytest.mark.parametrize("suffix, kw", [(".stl", {"binary": True}), (".stl", {"binary": False}), (".ply", {}),
                                        (".obj", {}), (".vtk", {}), (".vtu", {})])
def test_each_format_gives_the_same_surface(tmp_path, suffix, kw):
    path = tmp_path / f"cell{suffix}"
    meshio.write_points_cells(path, MESH.vertices, [("triangle", MESH.triangles)], **kw)
    got = read_mesh(path)
    assert got.n_vertices == MESH.n_vertices and len(got.triangles) == len(MESH.triangles)
    # the same surface: volume and area of the sphere mesh (Eq.-free geometry), to the file's precision
    assert enclosed_volume(got.vertices, got.triangles) == pytest.approx(
        enclosed_volume(MESH.vertices, MESH.triangles), rel=1e-6)
    assert triangle_areas(got.vertices, got.triangles).sum() == pytest.approx(
        triangle_areas(MESH.vertices, MESH.triangles).sum(), rel=1e-6)
    assert len(got.edges) == 3 * len(got.triangles) // 2                   # closed: every edge in two triangles


def test_stl_facets_are_merged_and_inward_orientation_is_flipped(tmp_path):
    # an STL-like soup: each triangle with its own three vertices, all of them turned inward
    tri = MESH.triangles[:, [0, 2, 1]]
    soup = MESH.vertices[tri.reshape(-1)]
    path = tmp_path / "soup.stl"
    meshio.write_points_cells(path, soup, [("triangle", np.arange(len(soup)).reshape(-1, 3))])
    got = read_mesh(path)
    assert got.n_vertices == MESH.n_vertices
    assert enclosed_volume(got.vertices, got.triangles) > 0


def test_an_open_or_volume_mesh_is_refused(tmp_path):
    open_surface = tmp_path / "open.ply"
    meshio.write_points_cells(open_surface, MESH.vertices, [("triangle", MESH.triangles[1:])])
    with pytest.raises(ValueError, match="open.ply.*only one triangle: the mesh is not closed"):
        read_mesh(open_surface)
    tets = tmp_path / "solid.vtu"
    meshio.write_points_cells(tets, np.eye(4, 3), [("tetra", np.array([[0, 1, 2, 3]]))])
    with pytest.raises(ValueError, match="triangles only; it holds tetra"):
        read_mesh(tets)
    with pytest.raises(ValueError, match="unknown mesh format '.xyz'"):
        read_mesh(tmp_path / "cell.xyz")


def test_without_meshio_the_message_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshio", None)
    with pytest.raises(ValueError, match=r'needs meshio: pip install "squeezelab\[mesh\]"'):
        read_mesh(tmp_path / "cell.stl")
    write_off(MESH, tmp_path / "cell.off")                                  # .off needs no meshio
    assert read_mesh(tmp_path / "cell.off").n_vertices == MESH.n_vertices


def test_a_scene_takes_an_stl_cell(tmp_path, registry):
    from core.errors import SceneError
    from core.scene import load_scene
    from core.simulation import Simulation
    path = tmp_path / "cell.stl"
    meshio.write_points_cells(path, MESH.vertices * 1e6, [("triangle", MESH.triangles)])   # in µm: rescaled
    scene = {"units": {"time_step": 1e-8, "grid_spacing": 1e-6},
             "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box",
                            "membrane_model": "oif-neohookean", "fluid_coupling": "peskin-ibm"},
             "geometry": {"length": 16e-6, "width": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"mesh_file": str(path), "radius": 4e-6, "center": [8e-6, 8e-6, 8e-6]}}}
    sim = Simulation(load_scene(scene, registry), registry)
    m = sim.components["membrane_model"].membranes[0]
    r = np.linalg.norm(m.mesh_si.vertices - [8e-6, 8e-6, 8e-6], axis=1)
    assert m.x.shape == (162, 3) and r.mean() == pytest.approx(4e-6, rel=1e-9)
    scene["membrane_model"]["cell"]["mesh_file"] = str(tmp_path / "missing.stl")
    with pytest.raises(SceneError, match="membrane_model.cell.mesh_file.*cannot be read.*not found"):
        Simulation(load_scene(scene, registry), registry)


def test_vertex_order_is_kept_and_near_coincident_points_merge(tmp_path):
    path = tmp_path / "cell.obj"
    meshio.write_points_cells(path, MESH.vertices, [("triangle", MESH.triangles)])
    got = read_mesh(path)
    np.testing.assert_allclose(got.vertices, MESH.vertices, rtol=0, atol=1e-12 * 6e-6)
    assert np.array_equal(got.triangles, MESH.triangles)              # the same mesh, in the same order
    soup = MESH.vertices[MESH.triangles.reshape(-1)]
    soup = soup + 1e-8 * 12e-6 * np.random.default_rng(1).standard_normal(soup.shape)   # float32-like noise
    meshio.write_points_cells(tmp_path / "noisy.ply", soup, [("triangle", np.arange(len(soup)).reshape(-1, 3))])
    assert read_mesh(tmp_path / "noisy.ply").n_vertices == MESH.n_vertices


def test_two_surfaces_or_a_torus_are_refused(tmp_path):
    two = np.vstack([MESH.vertices, MESH.vertices + [20e-6, 0, 0]])
    tris = np.vstack([MESH.triangles, MESH.triangles + MESH.n_vertices])
    meshio.write_points_cells(tmp_path / "two.stl", two, [("triangle", tris)])
    with pytest.raises(ValueError, match="holds 2 separate surfaces"):
        read_mesh(tmp_path / "two.stl")
    n, k = 16, 8                                       # a torus: R = 3, r = 1
    u, w = np.meshgrid(2 * np.pi * np.arange(n) / n, 2 * np.pi * np.arange(k) / k, indexing="ij")
    pts = np.stack([(3 + np.cos(w)) * np.cos(u), (3 + np.cos(w)) * np.sin(u), np.sin(w)], -1).reshape(-1, 3)
    idx = lambda i, j: (i % n) * k + (j % k)          # noqa: E731
    tri = [[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)] for i in range(n) for j in range(k)]
    tri += [[idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)] for i in range(n) for j in range(k)]
    meshio.write_points_cells(tmp_path / "torus.ply", pts, [("triangle", np.array(tri))])
    with pytest.raises(ValueError, match="1 hole"):
        read_mesh(tmp_path / "torus.ply")


def test_each_wing_is_the_edge_of_the_same_index(tmp_path):
    """The membrane forces take stretching and bending in one pass per edge (forces._edges_and_wings), reading
    edge w's rest length with wing w: every mesh, generated or read from a file (here with its vertices
    renumbered), has wings[:, :2] == edges, each edge once with a < b."""
    rng = np.random.default_rng(7)
    perm = rng.permutation(MESH.n_vertices)
    inverse = np.argsort(perm)
    triangles = inverse[MESH.triangles][rng.permutation(len(MESH.triangles))]
    shuffled = Mesh(vertices=MESH.vertices[perm], triangles=triangles)
    write_off(shuffled, tmp_path / "cell.off")
    for mesh in (MESH, sphere(500, 3.0), shuffled, read_mesh(tmp_path / "cell.off")):
        assert np.array_equal(mesh.wings[:, :2], mesh.edges)
        assert np.all(mesh.edges[:, 0] < mesh.edges[:, 1])
        assert len({tuple(e) for e in mesh.edges}) == len(mesh.edges) == 3 * len(mesh.triangles) // 2


def test_a_relative_mesh_file_is_read_from_the_scene_folder_and_stored_absolute(tmp_path, registry, monkeypatch):
    """A scene file's relative mesh_file is read from the scene file's folder, and /scene stores it absolute:
    the stored scene (what `run --resume` loads) reads the same mesh from another folder. Before, the path was
    read from the working folder at every load, so a resume elsewhere said 'cannot be read'. A --set path is
    read from the working folder."""
    import tomli_w

    from core.runner import Runner
    from core.scene import load_scene
    sub = tmp_path / "study"
    sub.mkdir()
    write_off(MESH, sub / "cell.off")
    scene = {"units": {"time_step": 1e-8, "grid_spacing": 1e-6},
             "components": {"flow_solver": "lbm-d3q19", "geometry": "periodic-box",
                            "membrane_model": "oif-neohookean", "fluid_coupling": "peskin-ibm"},
             "geometry": {"length": 16e-6, "width": 16e-6, "depth": 16e-6},
             "membrane_model": {"cell": {"mesh_file": "cell.off", "radius": 4e-6, "center": [8e-6, 8e-6, 8e-6]}},
             "run": {"steps": 20, "warmup": {"enabled": False}}}
    (sub / "s.toml").write_text(tomli_w.dumps(scene))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    loaded = load_scene(sub / "s.toml", registry)
    assert loaded.raw["membrane_model"]["cell"]["mesh_file"] == str((sub / "cell.off").resolve())
    out = tmp_path / "out.h5"
    assert Runner(loaded, registry, out, quiet=True).execute() == 0
    monkeypatch.chdir(tmp_path)                          # the stored scene, from yet another folder
    import h5py
    with h5py.File(out) as h5:
        text = h5["scene"][()].decode()
    import tomllib
    again = load_scene(tomllib.loads(text), registry)
    assert again.raw["membrane_model"]["cell"]["mesh_file"] == str((sub / "cell.off").resolve())
    monkeypatch.chdir(sub)                               # --set: the working folder
    given = load_scene(tmp_path / "study" / "s.toml", registry, ['membrane_model.cell.mesh_file="cell.off"'])
    assert given.raw["membrane_model"]["cell"]["mesh_file"] == str((sub / "cell.off").resolve())
