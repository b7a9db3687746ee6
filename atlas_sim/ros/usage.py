"""What one process of a distributed run costs: CPU, wake-ups and DDS operations, per lockstep stop.

Purpose
    Every atlas process of a distributed run (the master, each generic module node, the
    recorder) counts its DDS takes and publishes and its wait-set wake-ups, and reads its
    own resource usage (``getrusage(RUSAGE_SELF)``: every thread of the process, the DDS
    threads included) when the loop starts (its first Step) and when it ends (the shutdown
    Step). A node writes them to ``RUN_DIR/logs/<name>.usage.json`` as it exits; the master
    collects them into ``summary.json`` (``processes``) and ``./atlas bench --only distributed``
    prints them per stop.

Assumptions
    ``ru_nvcsw`` (voluntary context switches) counts the times a thread of the process
    blocked: its wake-ups, the DDS threads' included. ``ru_nivcsw`` counts preemptions,
    which on 2 cores measure the contention between the processes.
"""

from __future__ import annotations

import json
import os
import resource
import time

FIELDS = ("cpu_s", "user_s", "sys_s", "vcsw", "ivcsw")


def _now() -> dict:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return {
        "cpu_s": r.ru_utime + r.ru_stime,
        "user_s": r.ru_utime,
        "sys_s": r.ru_stime,
        "vcsw": r.ru_nvcsw,
        "ivcsw": r.ru_nivcsw,
        "wall": time.monotonic(),
    }


class Usage:
    """Counters of one process; ``begin()`` at the first Step, ``end()`` at the shutdown Step."""

    def __init__(self, name: str):
        self.name = name
        self.takes = 0
        self.publishes = 0
        self.wakes = 0
        self.stops = 0
        self.t0 = _now()
        self.loop0: dict | None = None
        self.loop1: dict | None = None
        self._counts0 = (0, 0, 0)

    def begin(self) -> None:
        if self.loop0 is None:
            self.loop0 = _now()
            self._counts0 = (self.takes, self.publishes, self.wakes)

    def end(self) -> None:
        if self.loop0 is not None and self.loop1 is None:
            self.loop1 = _now()

    def figures(self) -> dict:
        """Start-up (process start to first Step) and loop (first Step to shutdown) figures."""
        end = self.loop1 or _now()
        loop0 = self.loop0 or end
        t0, p0, w0 = self._counts0
        return {
            "startup": {k: round(loop0[k] - (0 if k in FIELDS else self.t0[k]), 4) for k in (*FIELDS, "wall")},
            "loop": {
                **{k: round(end[k] - loop0[k], 4) for k in (*FIELDS, "wall")},
                "takes": self.takes - t0,
                "publishes": self.publishes - p0,
                "wakes": self.wakes - w0,
            },
            "stops": self.stops,
        }

    def save(self, run_dir: str | None) -> None:
        """Write RUN_DIR/logs/<name>.usage.json (best effort: a node's exit never fails on it)."""
        if not run_dir:
            return
        try:
            with open(os.path.join(run_dir, "logs", f"{self.name.strip('_')}.usage.json"), "w") as fh:
                json.dump(self.figures(), fh, indent=1)
        except OSError:
            pass


def collect(run_dir: str, names) -> dict:
    """{name: figures} of the processes that wrote their usage (outside nodes do not)."""
    out = {}
    for n in names:
        path = os.path.join(run_dir, "logs", f"{n.strip('_')}.usage.json")
        try:
            with open(path) as fh:
                out[n.strip("_")] = json.load(fh)
        except (OSError, ValueError):
            continue
    return out


def per_stop(figures: dict, stops: int) -> dict:
    """The loop figures of one process per lockstep stop: CPU [ms], takes, publishes, wake-ups,
    voluntary and involuntary context switches."""
    lp = figures["loop"]
    n = max(stops, 1)
    return {
        "cpu_ms": 1e3 * lp["cpu_s"] / n,
        "takes": lp.get("takes", 0) / n,
        "publishes": lp.get("publishes", 0) / n,
        "wakes": lp.get("wakes", 0) / n,
        "vcsw": lp["vcsw"] / n,
        "ivcsw": lp["ivcsw"] / n,
        "startup_cpu_s": figures["startup"]["cpu_s"],
    }
