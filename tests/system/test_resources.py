"""A scene whose lattice or mesh cannot fit is refused before anything is allocated (exit 2, the field named)."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STUDY = str(ROOT / "scenes" / "study_squeeze.toml")


@pytest.mark.parametrize("setting, field", [
    ("geometry.length=64.8", "geometry.length"),                 # um typed for metres: 6.5e7 x 15 x 15 nodes
    ("units.grid_spacing=1e-8", "geometry.length"),              # 6480 x 1500 x 1500 nodes, about 43 TB
    ("membrane_model.cell.vertices=100000000", "membrane_model.cell.vertices"),
])
def test_an_oversized_scene_is_refused_before_allocation(tmp_path, setting, field):
    r = subprocess.run([sys.executable, "-m", "core.cli", "check", STUDY, "--set", setting], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120, env={**__import__("os").environ,
                                                                   "SQUEEZELAB_MEMORY_LIMIT": "8G"})
    assert r.returncode == 2, r.stdout + r.stderr
    assert field in r.stderr and "Traceback" not in r.stderr
    assert ("GiB" in r.stderr) or ("at most" in r.stderr)


def test_the_memory_limit_is_the_estimate_against_what_is_available(monkeypatch):
    """The study's channel (65 x 15 x 15 nodes inside its walls) fits in 8 GiB; in 1 MiB it does not."""
    from core.errors import SceneError
    from flowsolvers.geometry import BYTES_PER_NODE, lattice_nodes
    axes = ((64.8e-6, "geometry.length", 4), (15e-6, "geometry.width", 3), (15e-6, "geometry.depth", 3))
    monkeypatch.setenv("SQUEEZELAB_MEMORY_LIMIT", "8G")
    assert lattice_nodes(1e-6, *axes) == (65, 15, 15)
    monkeypatch.setenv("SQUEEZELAB_MEMORY_LIMIT", str(64.8 * 15 * 15 * BYTES_PER_NODE * 0.99))
    with pytest.raises(SceneError, match="geometry.length"):
        lattice_nodes(1e-6, *axes)
    monkeypatch.setenv("SQUEEZELAB_MEMORY_LIMIT", "lots")
    with pytest.raises(SceneError, match="SQUEEZELAB_MEMORY_LIMIT"):
        lattice_nodes(1e-6, *axes)


def test_the_memory_estimate_follows_the_populations_precision_and_streaming(monkeypatch):
    """One AA array instead of two saves 19 x 8 B a node in float64; float32 halves the populations: a limit
    between the two-array and the AA estimate refuses the one and lets the other through."""
    from core.errors import SceneError
    from flowsolvers.geometry import BYTES_PER_NODE, bytes_per_node, lattice_nodes
    ctx = lambda **fluid: type("C", (), {"scene": type("S", (), {"configs": {  # noqa: E731
        "flow_solver": type("F", (), fluid)()}})()})()
    assert bytes_per_node(ctx(precision="f64", streaming="two-array")) == BYTES_PER_NODE
    assert bytes_per_node(ctx(precision="f64", streaming="aa")) == BYTES_PER_NODE - 152
    assert bytes_per_node(ctx(precision="f32", streaming="two-array")) == BYTES_PER_NODE - 152
    assert bytes_per_node(ctx(precision="f32", streaming="aa")) == BYTES_PER_NODE - 228
    axes = ((64.8e-6, "geometry.length", 4), (15e-6, "geometry.width", 3), (15e-6, "geometry.depth", 3))
    monkeypatch.setenv("SQUEEZELAB_MEMORY_LIMIT", str(64.8 * 15 * 15 * (BYTES_PER_NODE - 76)))
    with pytest.raises(SceneError, match="geometry.length"):
        lattice_nodes(1e-6, *axes, per_node=bytes_per_node(ctx(precision="f64", streaming="two-array")))
    assert lattice_nodes(1e-6, *axes, per_node=bytes_per_node(ctx(precision="f64", streaming="aa"))) == (65, 15, 15)
