"""numba's cache folder is keyed on the kernel modules' source (core.kernel_cache): an edit to a module a kernel
depends on (a callee's file, an imported constant) gives a fresh folder, so no stale compiled code is reused."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from core.kernel_cache import PACKAGES, kernel_digest

REPO = Path(__file__).resolve().parents[2]


def _copy(tmp_path) -> Path:
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _append(path: Path, text: str):
    path.write_text(path.read_text() + text)


def test_the_digest_follows_the_kernels_and_what_they_import(tmp_path):
    base = _copy(tmp_path)
    d0 = kernel_digest(base)
    assert d0 == kernel_digest(REPO)                              # the same source, wherever it lies
    _append(base / "core" / "cli.py", "\n# not read by a kernel\n")
    _append(base / "plugins" / "study" / "chart.py", "\n# nor this\n")
    _append(base / "core" / "runner.py", "\n# nor the runner, which only mentions numba\n")
    assert kernel_digest(base) == d0
    _append(base / "flowsolvers" / "lattice.py", "\n# constants kernels.py imports\n")
    d1 = kernel_digest(base)
    assert d1 != d0
    _append(base / "membranes" / "forces.py", "\n# a kernel module\n")
    assert kernel_digest(base) not in (d0, d1)
    _append(base / "plugins" / "couplings" / "kernels.py", "\n# a kernel module of another package, in a subpackage\n")
    assert kernel_digest(base) != d1


def test_importing_squeezelab_points_numba_at_the_keyed_folder(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["SQUEEZELAB_CACHE_DIR"] = str(tmp_path)
    code = "import numba, core, os; print(os.environ['NUMBA_CACHE_DIR']); print(numba.core.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    expected = str(tmp_path / "numba" / kernel_digest(REPO))
    assert out.split() == [expected, expected]
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")               # the user's setting wins
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == [str(tmp_path / "mine")] * 2
