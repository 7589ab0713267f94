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


def test_the_readme_plugin_example_is_the_tested_plugin():
    """README "Writing a plugin" shows tests/thirdparty_plugin verbatim (the once-shown pyproject snippet
    could not be installed: pip needs a version)."""
    import re
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    text = (root / "README.md").read_text()
    for rel in ("tests/thirdparty_plugin/pyproject.toml", "tests/thirdparty_plugin/squeezelab_extra_collision/plugin.py"):
        m = re.search(r"```\w+\n# " + re.escape(rel) + r"\n(.*?)\n```", text, re.S)
        assert m, rel
        assert m.group(1) == (root / rel).read_text().rstrip("\n"), rel
