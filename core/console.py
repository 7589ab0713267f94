"""What squeezelab tells the person at the terminal (stderr), by verbosity: ``squeezelab -q`` (or ``run -q``)
keeps errors and warnings only, the default adds progress and what each stage did, ``-v`` also lists what a run
builds (components, the ordered operations of a time step) and how long the kernels took to compile.
Results a command prints on stdout (tables, JSON) do not depend on it."""
from __future__ import annotations

import sys

QUIET, NORMAL, VERBOSE = -1, 0, 1
_level = NORMAL


def set_verbosity(level: int) -> None:
    global _level
    _level = max(QUIET, min(VERBOSE, int(level)))


def verbosity() -> int:
    return _level


_warned: set[str] = set()


def warn(msg: str, once: bool = True) -> None:
    """A warning (also with -q), prefixed 'warning: '; with ``once``, a message this process has already
    printed is not printed again (a scene built several times, for the guard, the kernels and the run, says
    it once)."""
    if once and msg in _warned:
        return
    _warned.add(msg)
    print("warning: " + msg, file=sys.stderr, flush=True)


def info(msg: str) -> None:
    """Progress and results of a stage (not with -q)."""
    if _level >= NORMAL:
        print(msg, file=sys.stderr, flush=True)


def detail(msg: str) -> None:
    """What is being built and how long it took (only with -v)."""
    if _level >= VERBOSE:
        print(msg, file=sys.stderr, flush=True)
