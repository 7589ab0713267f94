"""Where numba caches the compiled kernels: a folder keyed on the source of every kernel module.

numba's own cache (``cache=True``) is invalidated only when the file that defines a kernel changes: "changes
in symbols defined in another file are not recognised" and globals are frozen at compile time (numba's
developer notes, "Notes on Caching", cache limitations). A kernel that calls a jitted function of another
module, or reads a constant imported from one, would keep its old code when only that other module changes.
So the cache folder is
``<cache root>/numba/<digest>``, the digest taken over every module of the five packages that contains a
numba kernel and the modules of the physics packages those import (e.g. flowsolvers/lattice.py's constants):
an edit to any of them compiles everything afresh, once. Kernels never read constants from ``core``.

Measured, and not cured by this: a run whose kernels were compiled in the process and a run that loads them
from the cache differ in the last digits from the cell's release on (study case, one thread: max porosity
0.8522025536254723 compiled, ...706 / ...726 loaded; each is repeatable). In a loaded run the helper kernels
that only other kernels call are never compiled (their code comes inside the callers'), in a compiled run
they are; why the arithmetic then differs is not known. Compare bit for bit only runs with the same cache
state (both compiled fresh, or both loaded).

``NUMBA_CACHE_DIR``, when set, is used as it is. The cache root is ``$SQUEEZELAB_CACHE_DIR``, else
``$XDG_CACHE_HOME/squeezelab`` or ``~/.cache/squeezelab`` (the generated LB kernel sits in its ``kernels``).
"""
from __future__ import annotations

import hashlib
import os
import re
import sys
from pathlib import Path

PACKAGES = ("core", "flowsolvers", "membranes", "plugins", "damage_models")
_IMPORT = re.compile(r"^from ((?:flowsolvers|membranes|plugins|damage_models)(?:\.\w+)+) import", re.M)
_KERNEL = re.compile(r"@(numba\.)?(njit|jit)\b")
"""A module defines a kernel: a numba decorator (also inside generated source, flowsolvers/kernels.py)."""
KEEP = 8
"""Digest folders kept (the most recently used); older ones are removed."""


def cache_root() -> Path:
    root = os.environ.get("SQUEEZELAB_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "squeezelab"


def kernel_digest(base: Path | None = None) -> str:
    """SHA-256 (16 hex digits) of the kernel modules and the physics modules they import, by relative path."""
    base = base or Path(__file__).resolve().parents[1]
    texts = {}
    for pkg in PACKAGES:
        for f in sorted((base / pkg).rglob("*.py")):
            texts[f.relative_to(base).as_posix()] = f.read_text(encoding="utf-8", errors="replace")
    keep = {p for p, t in texts.items() if _KERNEL.search(t)}
    for p in list(keep):
        keep |= {f"{mod.replace('.', '/')}.py" for mod in _IMPORT.findall(texts[p]) if f"{mod.replace('.', '/')}.py" in texts}
    h = hashlib.sha256()
    for p in sorted(keep):
        h.update(p.encode())
        h.update(texts[p].encode())
    return h.hexdigest()[:16]


def use_keyed_cache(claims: bool = True) -> None:
    """Point numba's cache at ``<cache root>/numba/<kernel_digest>`` unless NUMBA_CACHE_DIR is set (also for a
    numba imported before us: its config is read when each cached kernel is created); ``claims``: install the
    compile claims (core/compile_claims.py: processes sharing the cache do not compile a kernel twice at the
    same time), which imports numba (the kernel packages ask for them; ``core`` alone does not)."""
    if claims:
        from core import compile_claims
        compile_claims.install()
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    try:
        base = cache_root() / "numba"
    except RuntimeError:                  # no home folder: numba's own cache beside the sources
        return
    folder = base / kernel_digest()
    os.environ["NUMBA_CACHE_DIR"] = str(folder)        # for this process and the sweep's worker processes
    if "numba" in sys.modules:
        sys.modules["numba"].core.config.CACHE_DIR = str(folder)
    _prune(base, folder)


def _prune(base: Path, current: Path) -> None:
    """Mark ``current`` as used and remove all but the KEEP most recently used digest folders."""
    import shutil
    try:
        current.mkdir(parents=True, exist_ok=True)
        os.utime(current)
        folders = sorted((p for p in base.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for old in folders[KEEP:]:
        shutil.rmtree(old, ignore_errors=True)
