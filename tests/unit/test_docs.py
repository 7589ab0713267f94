"""The README's scene examples are real scenes: each TOML block loads and validates."""
import re
import tomllib
from pathlib import Path

import pytest

from core.scene import load_scene

README_DIR = Path(__file__).resolve().parents[2]
README = (README_DIR / "README.md").read_text()
BLOCKS = re.findall(r"```toml\n(.*?)```", README, flags=re.S)


def test_readme_has_scene_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("block", BLOCKS)
def test_readme_toml_blocks_load(registry, block):
    data = tomllib.loads(block)
    if "project" in data:          # the plugin packaging example
        assert "squeezelab" in data["project"]["entry-points"]
        return
    if set(data) == {"fidelity"}:  # the [fidelity] example: a table added to the study's scene
        data = tomllib.loads((README_DIR / "scenes" / "study_squeeze.toml").read_text()) | data
    scene = load_scene(data, registry)
    assert scene.components["flow_solver"] == "lbm-d3q19"
