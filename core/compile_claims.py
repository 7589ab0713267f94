"""Compile claims: processes that share a kernel cache never compile the same kernel at the same time.

numba looks a kernel's signature up in its cache and, on a miss, compiles it and saves it. Two processes
that meet the same missing kernel (a run and its compile-ahead helper, core/compile_ahead.py, or the worker
processes of a sweep on a cold cache) would each compile it: the same seconds spent twice. With claims, the
first process to miss writes a claim file beside the cache index (``<index>.<digest of the signature>.claim``,
created exclusively, holding its process id) and compiles; another process that misses the same signature
finds the claim and waits, looking the signature up again every POLL seconds, until the holder has saved it
(then it loads it) or the claim is gone (the holder failed or saved nothing: it then claims and compiles it itself). A claim
whose process has ended, or older than STALE seconds (a process stopped or stuck),, is taken over. A process never waits for its own claim
(a kernel that calls itself with other types). In 'skip' mode (``set_mode``; the compile-ahead
helper) a claim held elsewhere raises ClaimedElsewhere instead of waiting. Waiting cannot deadlock while no kernel calls itself through
another one: a process waits only for a kernel that is not on its own chain of nested compilations.

The waiting is not compiling: ``squeezelab bench compile`` reports it on its own (``WAITED``).

``install()`` wraps numba's ``Cache.load_overload`` and ``save_overload``, and ``Dispatcher.compile`` (a
compilation that raises releases the claims it made); core/kernel_cache.py calls it. numba versions whose
cache class lacks these methods are left as they are (no claims). ``SQUEEZELAB_COMPILE_CLAIMS=0`` switches
it off.
"""
from __future__ import annotations

import hashlib
import os
import threading
import time

ENV = "SQUEEZELAB_COMPILE_CLAIMS"
POLL = 0.02
"""Seconds between two looks at the cache while another process compiles the kernel."""
STALE = 120.0
"""A claim older than this (seconds) is taken over: no kernel of ours compiles in more than half a minute."""
WAITED = [0.0]
"""Seconds this process has waited for other processes' compilations (read by bench compile's probe)."""
MODE = ["wait"]
"""'wait': meet another process's claim by waiting for its kernel (a run, a sweep's worker); 'skip': raise
ClaimedElsewhere instead (the compile-ahead helper, which then calls its other operations first)."""


class ClaimedElsewhere(RuntimeError):
    """In 'skip' mode: another process is compiling this kernel now."""


SKIPS = [0]
"""ClaimedElsewhere raised so far (numba may wrap it in its own error when a kernel's callee raises it)."""


def set_mode(mode: str) -> None:
    if mode not in ("wait", "skip"):
        raise ValueError(f"compile claims mode {mode!r}: 'wait' or 'skip'")
    MODE[0] = mode

_held: dict[str, int] = {}
"""Claim files this process holds: path -> the thread that made it. Released when the signature is saved or
the compilation that made it ends."""
_installed = [False]


def _claim_path(cache, sig, codegen) -> str | None:
    try:
        key = cache._index_key(sig, codegen)
        index = cache._cache_file._index_path
    except Exception:                    # a cache of another shape (numba version): no claim
        return None
    digest = hashlib.sha1(repr(key).encode()).hexdigest()[:16]
    return f"{index}.{digest}.claim"


def _holder(path: str) -> int | None:
    """The process id in a claim file (None: unreadable or gone)."""
    try:
        with open(path) as fh:
            return int(fh.read().strip() or 0)
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:              # another user's process
        return True
    return True


def _try_claim(path: str) -> bool:
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    except OSError:                      # an unwritable cache: compile without a claim
        return True
    with os.fdopen(fd, "w") as fh:
        fh.write(str(os.getpid()))
    _held[path] = threading.get_ident()
    return True


def _release(path: str) -> None:
    if _held.pop(path, None) is not None:
        try:
            os.unlink(path)
        except OSError:
            pass


def _stale(path: str, pid: int | None) -> bool:
    if pid is not None and not _alive(pid):
        return True
    try:
        return time.time() - os.stat(path).st_mtime > STALE
    except OSError:
        return False


def _load_or_claim(original, cache, sig, target_context):
    """numba's lookup; on a miss, claim the signature or wait for the process that holds its claim."""
    cres = original(cache, sig, target_context)
    if cres is not None or os.environ.get(ENV, "1").strip().lower() in ("0", "false", "no", "off"):
        return cres
    path = _claim_path(cache, sig, target_context.codegen())
    if path is None or path in _held:
        return cres
    start = time.perf_counter()
    try:
        while True:
            if _try_claim(path):
                return None                  # ours: the caller compiles and saves it
            pid = _holder(path)
            if pid == os.getpid():
                return None
            if _stale(path, pid):
                try:
                    os.unlink(path)
                except OSError:
                    pass
                continue
            if MODE[0] == "skip":
                SKIPS[0] += 1
                raise ClaimedElsewhere(f"{cache._name} {sig} is being compiled by process {pid}")
            time.sleep(POLL)
            cres = original(cache, sig, target_context)
            if cres is not None:
                return cres                  # the holder saved it
    finally:
        WAITED[0] += time.perf_counter() - start


def install() -> bool:
    """Wrap numba's cache lookup, save and compile with the claims (once). False where numba's classes do not
    have the methods this relies on (nothing is changed then)."""
    if _installed[0]:
        return True
    try:
        from numba.core import caching, dispatcher
        load, save, compile_ = caching.Cache.load_overload, caching.Cache.save_overload, dispatcher.Dispatcher.compile
    except (ImportError, AttributeError):
        return False

    def load_overload(self, sig, target_context):
        return _load_or_claim(load, self, sig, target_context)

    def save_overload(self, sig, data):
        try:
            return save(self, sig, data)
        finally:
            path = _claim_path(self, sig, data.codegen) if _held else None
            if path is not None:
                _release(path)

    def compile(self, sig):
        me = threading.get_ident()
        before = {p for p, t in list(_held.items()) if t == me}
        try:
            return compile_(self, sig)
        finally:                                 # its compile failed (or saved nothing): others may take it
            for path in {p for p, t in list(_held.items()) if t == me} - before:
                _release(path)

    load_overload.__doc__ = load.__doc__
    caching.Cache.load_overload = load_overload
    caching.Cache.save_overload = save_overload
    dispatcher.Dispatcher.compile = compile
    import atexit
    atexit.register(release_all)
    _installed[0] = True
    return True


def release_all() -> None:
    """Drop every claim this process holds (a helper that is stopped mid-compile)."""
    for path in list(_held):
        _release(path)
