"""Distributed mode: one OS process per module plus the recorder, stepped by the lockstep master.

``run_distributed`` starts one OS process per module (the scenario's command, or the
generic ``atlas_sim.ros.node``) plus the recorder, in a ROS domain of its own, holds the
handshake, then steps every instant of the plan (atlas_sim.ros.master.LockstepMaster: Step
out, one checked Done back from every due module). A node that breaks the protocol,
dies, stalls past the watchdog or reports an error ends the run with outcome
``aborted`` naming it, the step and the topic; the bag is closed in every case and every
process started is stopped. At the end the recorder's counts are checked against the
plan as well, which catches extra messages that a node did not report.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import deque

from atlas_sim.ros.lockstep import LOOKAHEAD, RECORDER, count_breach
from atlas_sim.ros import usage
from atlas_sim.ros.master import LockstepMaster, RunAborted, can_fork, expected_subscribers
from atlas_sim.bag.live import Pacer
from atlas_sim.run.progress import Progress
from atlas_sim.bag.recorder import RecordState, recorded_topics, recover
from atlas_sim.run.rundir import write_records
from atlas_sim.run.schedule import Plan
from atlas_sim.run.summary import build_summary, save_run_files

__all__ = ["run_distributed", "RunAborted"]


def lost_blame(plan, lost: dict[str, str]) -> str | None:
    """A text naming the producer of messages that its Dones reported but that never reached the
    recorder (``lost``: topic -> "received/reported"), and the step of the first one."""
    for tp in sorted(lost):
        if tp not in plan.links:
            continue
        got, reported = (int(x) for x in lost[tp].split("/"))
        stops = list(plan.stops())
        t_first = next((t for t in stops if plan.published_count(tp, t) > got), None)
        where = "" if t_first is None else f" from step {stops.index(t_first)} (t = {t_first / 1e9:.6f} s) on"
        return (
            f"node {plan.links[tp].producer} reported {reported} messages on {tp} in its Dones, but only {got} "
            f"were ever received: its due outputs{where} never arrived"
        )
    return None


def empty_record(scen, out_dir: str) -> RecordState:
    """Close an empty bag for a run that ended before the recorder could open one (a node died at
    start-up): the run directory then always holds a readable bag."""
    import shutil

    from atlas_sim.bag.recorder import Recorder, bag_metadata, recorded_topics

    bag = os.path.join(out_dir, "bag")
    shutil.rmtree(bag, ignore_errors=True)
    rec = Recorder(bag, recorded_topics(scen), bag_metadata(scen, "distributed"))
    rec.close()
    return RecordState.of(rec)


def _profiled(py: list[str], prof_dir: str | None, name: str) -> list[str]:
    """The interpreter command of an atlas process, under cProfile into ``prof_dir/name.prof`` when given."""
    if not prof_dir:
        return py
    os.makedirs(prof_dir, exist_ok=True)
    return [*py, "-m", "cProfile", "-o", os.path.join(os.path.abspath(prof_dir), f"{name}.prof")]


def preload(plan) -> None:
    """Import what a generic node of ``plan`` needs and load its kernels, once, in this process:
    the nodes forked from it start with all of it (``LockstepMaster.start``)."""
    from atlas_core import kernelcache
    from atlas_sim.ros import node, recorder_node  # noqa: F401 - imported for the children
    from atlas_sim.run.runtime import load_class

    for entry in plan.modules.values():
        if entry.cls:  # a commanded module of a role without a reference class has none
            load_class(entry.cls)
    kernelcache.load_cached()


class Launcher:
    """One distributed run: write the scenario, start the processes, step, summarize."""

    def __init__(
        self, scen, out_dir: str, progress: bool = False, live_port: int | None = None, realtime: float | None = None
    ):
        self.scen = scen
        self.plan = Plan(scen)
        self.out_dir = os.path.abspath(out_dir)
        self.progress = progress
        self.live_port = live_port  # the recorder serves the live view (atlas_sim.bag.live)
        self.pacer = Pacer(realtime) if realtime is not None else None

    def start_all(self, m: LockstepMaster) -> None:
        """Start the recorder and one process per module. The generic ones (no scenario
        ``command``, no ``env``) are forked from this process once it has imported the module
        packages and loaded their kernels (``preload``), before its own DDS participant exists,
        when it has never run DDS before (``master.can_fork``: the first distributed run of a
        process, as ``./atlas run``); a command of the scenario is exec'd, and so is every
        process of a later run in the same process or under ATLAS_PROFILE_DIR."""
        py = [sys.executable]
        prof_dir = os.environ.get("ATLAS_PROFILE_DIR")  # cProfile every atlas process into this folder
        fork = not prof_dir and can_fork()
        if fork:
            try:
                preload(self.plan)
            except Exception:  # noqa: BLE001 - exec'd, each node then names what it cannot load
                fork = False
        live = ["--live-port", str(self.live_port)] if self.live_port is not None else []
        argv = ["--scenario", self.scen_file, "--out", self.out_dir, "--seed", str(self.scen.seed), *live]
        cmd = [*_profiled(py, prof_dir, "recorder"), "-m", "atlas_sim.ros.recorder_node", *argv]
        if fork:
            from atlas_sim.ros import recorder_node

            m.start(RECORDER, cmd, {}, main=recorder_node.main, argv=argv)
        else:
            m.start(RECORDER, cmd, {})
        for mod in self.scen.modules:
            env = {"ATLAS_EXPECT_SUBSCRIBERS": json.dumps(expected_subscribers(self.plan, mod.name), sort_keys=True)}
            if mod.command:
                m.start(mod.name, list(mod.command), {**env, **mod.env})
                continue
            argv = ["--scenario", self.scen_file, "--module", mod.name, "--seed", str(self.scen.seed)]
            cmd = [*_profiled(py, prof_dir, mod.name), "-m", "atlas_sim.ros.node", *argv]
            if fork and not mod.env:
                from atlas_sim.ros import node

                m.start(mod.name, cmd, env, main=node.main, argv=argv)
            else:
                m.start(mod.name, cmd, {**env, **mod.env})

    def handshake(self, m: LockstepMaster) -> None:
        plan = self.plan
        names = [mod.name for mod in self.scen.modules] + [RECORDER]
        interfaces = {n: (plan.outputs[n], plan.inputs[n]) for n in plan.modules}
        links = [(l.topic, 1, len(l.consumers) + 1) for l in self.scen.links]
        n_mod = len(self.scen.modules)

        m.handshake(names, interfaces, lambda: m.match_problems(n_mod + 1, n_mod, links))

    def step_all(self, m: LockstepMaster, prog: Progress):
        """Every instant of the plan as a pipelined barrier, LOOKAHEAD stops deep: Step k+1 goes
        out as soon as every instant up to k+1-LOOKAHEAD is complete and the first module of the
        order (DKE, the only one that may end a run) has done k; it carries the recorder's event
        counts through k+1-LOOKAHEAD. The nodes queue it and step when their inputs arrive, so
        the chain of the next instant starts without a round trip through the master; no
        instant past a terminal event is ever started. Returns (outcome, reason, t_end, index)."""
        plan = self.plan
        first = m.first
        window = deque()  # per instant sent and not complete: its keys still owed, but the first module's
        t_end, index = 0, 0
        sent = {}  # index -> t of the instants still in the window
        for index, t in enumerate(plan.stops()):
            t_end = t
            sent[index] = t
            sent.pop(index - LOOKAHEAD - 1, None)
            steps = plan.instant(t)
            if self.pacer is not None:
                self.pacer.wait(t)
            # every Done of the stops up to index - LOOKAHEAD is in: the recorder's event counts
            events = m.events_through(index - LOOKAHEAD) if index >= LOOKAHEAD else None
            m.send_step(t, index, steps, events=events)
            keys = [(s.module, index) for s in steps]
            window.append([k for k in keys if k[0] != first])
            owed = [k for k in keys if k[0] == first]
            while len(window) >= LOOKAHEAD:
                owed = window.popleft() + owed
            terminate = m.collect(owed, f"at step {index}")
            prog.update(t)
            if terminate:
                break
        else:
            terminate = None
        last = m.collect([k for keys in window for k in keys], f"at step {index}")
        terminate = terminate or last
        if terminate:
            # a terminal event of a module later in the order than the first (the flight
            # software's abort) is seen once the next instant has started: the run ends at its
            # instant all the same, and what the next one produced is not recorded
            end = m.terminal_index if m.terminal_index is not None else index
            return terminate[0], terminate[1], sent.get(end, t_end), end
        return "timeout", f"t_max_s = {self.scen.t_max_ns / 1e9:g} s reached", t_end, index

    def run(self) -> dict:
        wall0 = time.perf_counter()
        os.makedirs(os.path.join(self.out_dir, "logs"), exist_ok=True)
        self.scen_file = write_records(self.scen, self.out_dir)
        outcome, reason, t_end, index = "aborted", "", 0, 0
        prog = Progress(self.scen.t_max_ns, enabled=self.progress)
        lockstep_wall = 0.0
        complete = False
        try:
            m = LockstepMaster(self.plan, self.out_dir, self.scen_file, defer_dds=True)
            with m:
                try:
                    self.start_all(m)
                    m.open()
                    self.handshake(m)
                    t_loop0 = time.perf_counter()
                    outcome, reason, t_end, index = self.step_all(m, prog)
                    lockstep_wall = time.perf_counter() - t_loop0
                    complete = True
                except RunAborted as exc:
                    outcome, reason = "aborted", str(exc)
                finally:
                    prog.finish()
                    # the run's last instant: where it ended, or (aborted) the last one started
                    early = complete and index < m.n_steps - 1
                    expected = m.recorder_expectation(index if early else None)
                    t_stop = t_end if complete else m.last_t_ns
                    m.shutdown(t_stop, index + 1, reason, expected, outcome == "aborted")
        except RunAborted as exc:  # no domain, or the master could not start
            outcome, reason = "aborted", str(exc)
            m = None
        wall = time.perf_counter() - wall0
        rec_path = os.path.join(self.out_dir, "record.json")
        mode = "distributed"
        if not os.path.exists(rec_path) and m is not None and not m.n_steps:
            RecordState.save(empty_record(self.scen, self.out_dir), rec_path)
        state = None
        if os.path.exists(rec_path):
            state = RecordState.load(rec_path)
        elif os.path.exists(os.path.join(self.out_dir, "bag")):
            try:  # the recorder died: what its bag holds, repaired
                state = recover(os.path.join(self.out_dir, "bag"), recorded_topics(self.scen))
            except Exception as exc:  # noqa: BLE001 - say why, write the summary anyway
                reason = (reason + "; " if reason else "") + f"bag not recoverable: {exc}"
        if state is None or m is None:
            outcome = "aborted"
            reason = (reason + "; " if reason else "") + "the recorder left no record (see logs/recorder.log)"
            summary = {
                "outcome": outcome,
                "reason": reason,
                "t_end_s": t_end / 1e9,
                "wall_s": wall,
                "mode": mode,
                "seed": self.scen.seed,
                "scenario": self.scen.name,
                "messages": {},
                "digest": "",
                "touchdown": None,
                "nav_error": None,
            }
        else:
            compute = {n: v / 1e9 for n, v in m.compute_ns.items()}
            extra = {
                "bag": os.path.join(self.out_dir, "bag"),
                "domain_id": m.domain,
                "compute_s": {n: round(v, 4) for n, v in compute.items()},
                "lockstep_overhead_s": round(max(lockstep_wall - sum(compute.values()), 0.0), 4),
                "lockstep_wall_s": round(lockstep_wall, 4),
                "stops": m.n_steps,
                "lost": state.lost,
                "processes": usage.collect(self.out_dir, ["master", RECORDER, *self.plan.modules]),
            }
            if m.abort_wall_time is not None:
                extra["abort_wall_time"] = m.abort_wall_time
                extra["watch_wall_time"] = m.watch_wall_time
            if state.recovered is not None:
                extra["recovered"] = state.recovered
                if outcome != "aborted":
                    outcome, reason = "aborted", "the recorder left no record (see logs/recorder.log); bag repaired"
            if state.error:
                outcome, reason = "aborted", state.error
            blame = lost_blame(self.plan, state.lost) if state.lost else None
            if outcome == "aborted" and blame and m.stalled:
                reason = f"{blame}; {reason}"
            elif outcome != "aborted":
                if state.lost:
                    outcome, reason = "aborted", f"recorder is missing messages: {state.lost}; {blame or ''}"
                elif complete:
                    breach = count_breach(self.plan, state.counts, t_end, extra["bag"])
                    if breach:
                        outcome, reason = "aborted", breach
            summary = build_summary(state, self.scen, mode, outcome, reason, t_end, wall, extra=extra)
        save_run_files(self.out_dir, summary, m.per_step if m else {})
        return summary


def run_distributed(
    scen, out_dir: str, progress: bool = False, live_port: int | None = None, realtime: float | None = None
) -> dict:
    """Run ``scen`` with one ROS 2 node per module; ``live_port`` streams it to Foxglove,
    ``realtime`` paces sim time (atlas_sim.bag.live)."""
    return Launcher(scen, out_dir, progress, live_port, realtime).run()
