"""Progress line while a run goes: sim time, percent of t_max, real-time factor."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, t_max_ns: int, enabled: bool = True, every_s: float = 0.5, stream=None):
        self.t_max_ns = t_max_ns
        self.enabled = enabled
        self.every_s = every_s
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.shown = False

    def update(self, t_ns: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < self.every_s:
            return
        self.last = now
        wall = now - self.t0
        rtf = (t_ns / 1e9) / wall if wall > 0 else 0.0
        self.stream.write(
            f"\r  t = {t_ns / 1e9:8.2f} s  {100.0 * t_ns / self.t_max_ns:5.1f} %  real-time factor {rtf:7.1f}x  "
        )
        self.stream.flush()
        self.shown = True

    def finish(self) -> None:
        if self.enabled and self.shown:
            self.stream.write("\n")
            self.stream.flush()
