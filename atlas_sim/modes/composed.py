"""Composed mode: every module in one process, on the lockstep schedule, without DDS.

The same module objects (ModuleHost) and the same Plan as the distributed run; messages
pass between modules as objects, and each is encoded once (``atlas_io.cdr``, the bytes a
node would publish) for the bag, which the recorder writes one second of sim time at a
time in canonical order. The bag and its digest equal the distributed run's.
"""
from __future__ import annotations

import os
import signal
import time

from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC, ROLE_ORDER
from atlas_core.module import ModuleError
from atlas_sim.bag.bagwriter import BagWriter, CountingStore
from atlas_sim.bag.live import LiveView, Pacer
from atlas_sim.run.progress import Progress
from atlas_io.messages import clock
from atlas_sim.bag.recorder import Recorder, RecorderError, bag_metadata, recorded_topics
from atlas_sim.run.rundir import write_records
from atlas_sim.run.runtime import ModuleHost, build_module
from atlas_sim.run.schedule import Plan
from atlas_sim.run.summary import build_summary, save_run_files
from atlas_sim.bag.viz import viz_for


class _Interrupted(Exception):
    pass


def run_composed(scen, out_dir: str, progress: bool = False, timing: dict | None = None,
                 monitor=None, live_port: int | None = None, realtime: float | None = None, bag: bool = True) -> dict:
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
    bag_dir = os.path.join(out_dir, "bag")
    hosts = {}
    for name in plan.modules:
        hosts[name] = ModuleHost(name, build_module(scen, plan, name), plan.inputs[name], plan.outputs[name],
                                 may_terminate=plan.modules[name].role == ROLE_ORDER[0], monitor=monitor)
    consumers = {l.topic: [hosts[c] for c in l.consumers] for l in scen.links}
    sinks = (LiveView(live_port),) if live_port is not None else ()
    pacer = Pacer(realtime) if realtime is not None else None
    rec = Recorder(bag_dir, recorded_topics(scen), bag_metadata(scen, "composed") if bag else {}, derive=viz_for(scen),
                   sinks=sinks, store=BagWriter if bag else CountingStore)
    prog = Progress(scen.t_max_ns, enabled=progress)
    outcome, reason, t_end, index = "timeout", f"t_max_s = {scen.t_max_ns / 1e9:g} s reached", 0, 0
    compute = {n: 0 for n in hosts}
    per_step = {n: {"t_ns": [], "compute_ns": []} for n in hosts}
    old = {}

    def _sig(signum, _frame):
        raise _Interrupted(signal.Signals(signum).name)

    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            old[s] = signal.signal(s, _sig)
        except ValueError:  # not the main thread
            pass
    try:
        for index, t in enumerate(plan.stops()):
            t_end = t
            if pacer is not None:
                pacer.wait(t)
            steps = plan.instant(t)
            rec.begin_instant(t)
            rec.write_msg(CLOCK_TOPIC, clock(t))
            terminate = None
            for ms in steps:
                host = hosts[ms.module]
                try:
                    res = host.step(t, ms.due_outputs, ms.input_counts)
                except ModuleError:
                    raise
                except Exception as exc:  # noqa: BLE001 - name the module, the step and the cause
                    raise ModuleError(f"module {ms.module} failed at step {index} (t = {t / 1e9:.6f} s): "
                                      f"{type(exc).__name__}: {exc}") from exc
                compute[ms.module] += host.compute_ns
                for topic in sorted(res.messages):
                    msg = res.messages[topic]
                    rec.write_msg(topic, msg)
                    for c in consumers[topic]:
                        c.receive(topic, msg)
                for ev in res.events:
                    rec.write_msg(EVENTS_TOPIC, ev)
                per_step[ms.module]["t_ns"].append(t)
                per_step[ms.module]["compute_ns"].append(host.compute_ns)
                if res.terminate and terminate is None:
                    terminate = (res.outcome or "terminated", f"terminal event from {ms.module}")
            prog.update(t)
            if terminate:
                outcome, reason = terminate
                break
    except ModuleError as exc:
        outcome, reason = "aborted", str(exc)
    except _Interrupted as exc:
        outcome, reason = "aborted", f"interrupted by {exc}"
    except RecorderError:
        outcome, reason = "aborted", rec.error
    finally:
        prog.finish()
        try:
            rec.close()
        except RecorderError:
            outcome, reason = "aborted", rec.error
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.perf_counter() - wall0
    if timing is not None:
        timing.update({"wall_s": wall, "compute_s": {n: v / 1e9 for n, v in compute.items()}, "stops": index + 1,
                       "per_step": per_step})
    summary = build_summary(rec, scen, "composed", outcome, reason, t_end, wall,
                            extra={"bag": bag_dir, "compute_s": {n: round(v / 1e9, 4) for n, v in compute.items()}})
    if bag:
        save_run_files(out_dir, summary, per_step)
    return summary
