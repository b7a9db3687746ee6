"""Composed mode: every module in one process, on the lockstep schedule, without DDS.

The same module objects (ModuleHost) and the same Plan as the distributed run, stepped by
the instant loop (atlas_sim.modes.instant_loop); messages pass between modules as objects,
and each is encoded once (``atlas_io.cdr``, the bytes a node would publish) for the bag,
which the recorder writes one second of sim time at a time in canonical order. The bag and
its digest equal the distributed run's. SIGINT and SIGTERM end the run ``aborted`` with the
bag closed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time

from atlas_sim.modes.instant_loop import InstantLoop, module_hosts, open_recorder
from atlas_sim.run.rundir import write_records
from atlas_sim.run.schedule import Plan
from atlas_sim.run.summary import build_summary, save_run_files

MODE = "composed"


class Interrupted(Exception):
    """A signal asked the run to end (``interrupted by SIGINT``)."""


@contextlib.contextmanager
def signals_interrupt():
    """SIGINT and SIGTERM raise :class:`Interrupted` inside (in the main thread; elsewhere nothing changes)."""

    def on_signal(signum, _frame):
        raise Interrupted(f"interrupted by {signal.Signals(signum).name}")

    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            old[s] = signal.signal(s, on_signal)
        except ValueError:  # not the main thread
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_composed(
    scen,
    out_dir: str,
    progress: bool = False,
    timing: dict | None = None,
    monitor=None,
    live_port: int | None = None,
    realtime: float | None = None,
    bag: bool = True,
) -> dict:
    """Run ``scen`` in one process; write out_dir/bag and out_dir/summary.json; return the summary.

    ``monitor`` (atlas_sim.run.runtime.Monitor) is called after every module step with a
    StepRecord: the hook for observing a run (tests, benches) without patching classes.
    ``live_port`` streams the run to Foxglove (atlas_sim.bag.live); ``realtime`` paces sim time.
    ``bag=False`` writes nothing in out_dir (no bag, run records, summary.json or timing.json):
    the summary, its digest and message counts are those of the bag, and ``timing["per_step"]``
    holds what timing.json would (a Monte Carlo run whose bag is not kept).
    """
    wall0 = time.perf_counter()
    plan = Plan(scen)
    if bag:
        write_records(scen, out_dir)
    hosts = module_hosts(scen, plan, plan.modules, monitor)
    loop = InstantLoop(scen, plan, open_recorder(scen, out_dir, MODE, live_port, bag=bag), hosts)
    with signals_interrupt():
        outcome, reason = "aborted", ""
        try:
            outcome, reason = loop.fly(progress, realtime, aborts=(Interrupted,))
        finally:
            outcome, reason = loop.close(outcome, reason)
    wall = time.perf_counter() - wall0
    compute = loop.compute_ns
    if timing is not None:
        timing.update(
            {
                "wall_s": wall,
                "compute_s": {n: v / 1e9 for n, v in compute.items()},
                "stops": loop.index + 1,
                "per_step": loop.per_step,
            }
        )
    summary = build_summary(
        loop.rec,
        scen,
        MODE,
        outcome,
        reason,
        loop.t_end_ns,
        wall,
        extra={"bag": os.path.join(out_dir, "bag"), "compute_s": {n: round(v / 1e9, 4) for n, v in compute.items()}},
    )
    if bag:
        save_run_files(out_dir, summary, loop.per_step)
    return summary
