"""Console feedback for long silent waits: a "compiling ..." line with its duration, and a
rollout's progress bar."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

from tqdm import tqdm


class Ticker:
    """A "LABEL ..." line for a silent wait (XLA compiling), with the seconds elapsed.

    On a terminal the line counts up every second and ends with the total; elsewhere (logs, pipes)
    it is written once at the start and once with the total, so a log holds no carriage returns.
    """

    def __init__(self, label: str, stream: TextIO | None = None):
        self.label = label
        self.stream = stream or sys.stdout
        self.elapsed = 0.0
        self._start = 0.0
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "Ticker":
        self._start = time.time()
        tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._write(f"{self.label} ..." + ("" if tty else "\n"))
        if tty:
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()
        return self

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()

    def _tick(self) -> None:
        while not self._done.wait(1.0):
            self._write(f"\r{self.label} ... {time.time() - self._start:.0f} s")

    def stop(self) -> float:
        """End the line; returns the seconds elapsed."""
        if self._done.is_set():
            return self.elapsed
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        self.elapsed = time.time() - self._start
        self._write(("\r" if self._thread is not None else "")
                    + f"{self.label}: done in {self.elapsed:.1f} s\n")
        return self.elapsed

    def __enter__(self) -> "Ticker":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class RolloutProgress:
    """A rollout's progress: a :class:`Ticker` while its first chunk compiles, then a tqdm bar over
    env steps (on stderr; hidden where stderr is not a terminal)."""

    def __init__(self, label: str, total_steps: int, compiling: bool = True):
        self.label, self.total = label, total_steps
        self.ticker = Ticker(f"{label}: compiling the rollout").start() if compiling else None
        self.bar = None

    def update(self, steps: int) -> None:
        if self.ticker is not None:
            self.ticker.stop()
            self.ticker = None
        if self.bar is None:
            self.bar = tqdm(total=self.total, desc=self.label, unit="step", dynamic_ncols=True,
                                  disable=None, leave=False)
        self.bar.update(steps)

    def close(self) -> None:
        if self.ticker is not None:
            self.ticker.stop()
        if self.bar is not None:
            self.bar.close()
