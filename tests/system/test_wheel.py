"""squeezelab from a built wheel (not the editable source tree): the scenes, the study's data and the entry
points travel with it, so the commands work from any folder (issue 12: `pip install .` must work)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel_install(tmp_path_factory):
    """The wheel built from a copy of this checkout, installed (without dependencies) into a folder of its own.
    (A build in the checkout itself rewrites its squeezelab.egg-info, which the tests' other workers read the
    entry points from.)"""
    import shutil
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(".git", "__pycache__", "*.egg-info", "build",
                                                                 ".pytest_cache", "*.h5"))
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"),
                            str(source)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-3000:]
    wheels = list((tmp / "dist").glob("squeezelab-*.whl"))
    assert len(wheels) == 1
    target = tmp / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                           str(wheels[0])], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr[-3000:]
    return target


def _in_wheel(target, *args, code=None):
    """Run the wheel's console script (or ``python -c code``) from a folder outside the repository, with the
    wheel's folder first on the path."""
    env = dict(os.environ, PYTHONPATH=str(target))
    cmd = [sys.executable, "-c", code] if code else [sys.executable, str(target / "bin" / "squeezelab"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=target.parent, env=env, timeout=600)


def test_wheel_holds_the_packages_scenes_and_data(wheel_install):
    r = _in_wheel(wheel_install, code=(
        "import json, core, plugins\n"
        "from core.registry import default_registry\n"
        "from plugins.study import reproduce as R\n"
        "reg = default_registry()\n"
        "R.case_scene('V1', quick=True)\n"          # the sweep builds its cases from the shipped scene
        "print(json.dumps({'core': core.__file__, 'scenes': reg.scenes, 'charts': reg.fidelity_charts()}))"))
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(got["core"]).is_relative_to(wheel_install)          # not the source tree
    assert {"study_squeeze", "pc3_validation", "channel", "shear_capsule"} <= set(got["scenes"])
    for path in [*got["scenes"].values(), *got["charts"].values()]:
        assert Path(path).is_relative_to(wheel_install) and Path(path).is_file(), path


def test_wheel_runs_a_shipped_scene_by_name_from_any_folder(wheel_install):
    r = _in_wheel(wheel_install, "check", "study_squeeze", "--json")
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout)
    assert report["ok"] and len(report["limits"]) > 5
