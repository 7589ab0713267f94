"""The progress of a stage on the console: a bar on a terminal, plain log lines every few seconds otherwise,
and a notice when the first step of a stage takes long (the kernels are being compiled)."""
from __future__ import annotations

import sys
import threading
import time

COMPILE_NOTICE_S = 3.0
"""A stage's first step that takes longer than this (wall seconds) is said to be compiling the kernels."""

class Progress:
    """A progress bar on a terminal, plain log lines every few seconds otherwise."""

    def __init__(self, label: str, total: int | None, log_interval: float = 5.0, stream=None, plain: bool = False):
        self.stream = stream or sys.stderr
        self.label = label
        self.total = total
        self.log_interval = log_interval
        self.t0 = time.perf_counter()
        self.last_log = self.t0
        self.bar = None
        self.taken0 = 0
        self.eta = True
        if self.stream.isatty() and not plain:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, desc=label, unit="step", file=self.stream, dynamic_ncols=True,
                                mininterval=0.5)
            except ImportError:  # pragma: no cover - tqdm is a dependency
                self.bar = None

        self._first_done = threading.Event()
        self._compile_said = False
        self._said_lock = threading.Lock()
        threading.Thread(target=self._watch_first_step, daemon=True).start()

    def _say(self, msg: str):
        try:
            if self.bar is not None:
                self.bar.write(msg, file=self.stream)
            else:
                print(msg, file=self.stream, flush=True)
        except ValueError:                # the stage ended and closed its stream meanwhile
            pass

    def _watch_first_step(self):
        """A first step that takes long is numba compiling the kernels (37 s for the study's case on a first
        run): say so, and again every 10 s, so that a first run is not silent."""
        wait = COMPILE_NOTICE_S
        while not self._first_done.wait(wait):
            with self._said_lock:
                if self._first_done.is_set():
                    return
                self._compile_said = True
                self._say(f"[{self.label}] step 1 still running after {time.perf_counter() - self.t0:.0f} s: numba "
                          "is compiling the kernels (on a first run only; they are cached for the next ones)")
            wait = 10.0

    def __call__(self, sim, taken: int, target: int | None):
        if taken == 1 and not self._first_done.is_set():
            with self._said_lock:
                self._first_done.set()
                said = self._compile_said
            if said:
                self._say(f"[{self.label}] kernels compiled: step 1 took {time.perf_counter() - self.t0:.0f} s")
        if self.bar is not None:
            self.bar.update(1)
            if taken % 200 == 0:
                self.bar.set_postfix_str(f"t={sim.time:.3e} s", refresh=False)
            return
        now = time.perf_counter()
        if taken == 1:  # the first step may include JIT compilation: measure rates from here on
            self.t0, self.last_log, self.taken0 = now, now, 1
            return
        if now - self.last_log >= self.log_interval:
            self.last_log = now
            rate = (taken - self.taken0) / (now - self.t0)
            eta = f", ETA {((target - taken) / rate):.0f} s" if (target and self.eta) else ""
            print(f"[{self.label}] step {sim.step}, t = {sim.time:.4e} s, {rate:.0f} steps/s{eta}",
                  file=self.stream, flush=True)

    def close(self, sim, taken: int):
        self._first_done.set()
        if self.bar is not None:
            self.bar.close()
        dt = time.perf_counter() - self.t0
        print(f"[{self.label}] {taken} steps in {dt:.1f} s ({taken / max(dt, 1e-9):.0f} steps/s), "
              f"t = {sim.time:.4e} s", file=self.stream, flush=True)
