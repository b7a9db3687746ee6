"""Hybrid mode: the built-in modules composed in this process, each replaced module as a ROS 2 node.

Purpose
    The fastest way to fly candidate code: a module with a ``command`` (``--gnc-command``
    or ``modules.<name>.command`` of the scenario) runs as its own process and takes part
    through the lockstep protocol, exactly as in a distributed run; the other modules
    run in this process as in composed mode (atlas_sim.run.runtime.ModuleHost), without DDS
    between them, and the bag is written here.

How
    One atlas_sim.ros.master.LockstepMaster: the same handshake, Steps and checked Dones as a
    distributed run, and the instant loop of composed mode (atlas_sim.modes.instant_loop)
    with the nodes as its Outside. At each instant the modules run in the in-instant
    order: a built-in module steps in this process once its inputs are in (outputs of a
    node arrive by subscription); its outputs go to the bag, to the built-in consumers
    and, if a node consumes them, onto DDS. For the nodes due at the instant one Step goes
    out when the first of them comes up in the order; at each node's place in the order,
    its Done and every message it reported are awaited before the next module steps. A
    node sees the environment, topics and counts of a distributed run, except
    ATLAS_EXPECT_SUBSCRIBERS: one reader per output (this process is consumer and
    recorder at once).

Assumptions
    Every message a node publishes is recorded from the bytes it sent (brought to the
    canonical CDR form), as the recorder process of a distributed run does; so the bag's
    messages and the digest equal those of a distributed run of the same modules.

Limitations
    One process for all built-in modules: their compute is serial, as in composed mode.
"""

from __future__ import annotations

import json
import os
import time

from atlas_core.interfaces import EVENTS_TOPIC
from atlas_core.module import ModuleError
from atlas_io import cdr
from atlas_io.cdr import ros_class
from atlas_sim.modes.instant_loop import InstantLoop, module_hosts, open_recorder
from atlas_sim.ros.lockstep import at, count_breach
from atlas_sim.ros.master import LockstepMaster, RunAborted, expected_subscribers
from atlas_sim.ros.qos import DATA_QOS
from atlas_sim.run.rundir import write_records
from atlas_sim.run.schedule import Plan
from atlas_sim.run.summary import build_summary, save_run_files

MODE = "hybrid"


def external_modules(scen) -> list[str]:
    """Names of the modules that run as their own process (a command is given)."""
    return [m.name for m in scen.modules if m.command]


class HybridRun:
    """One hybrid run; the :class:`atlas_sim.modes.instant_loop.Outside` of its instant loop (the nodes)."""

    def __init__(
        self,
        scen,
        out_dir: str,
        progress: bool = False,
        live_port: int | None = None,
        realtime: float | None = None,
        monitor=None,
    ):
        self.scen = scen
        self.live_port = live_port
        self.realtime = realtime
        self.plan = Plan(scen)
        self.out_dir = os.path.abspath(out_dir)
        self.progress = progress
        self.nodes = external_modules(scen)
        if not self.nodes:
            raise ValueError("hybrid mode needs at least one module with a command")
        self.modules = frozenset(self.nodes)
        self.consumed = frozenset()  # built-in outputs that a node consumes (known once the endpoints are made)
        self.hosts = module_hosts(scen, self.plan, [n for n in self.plan.modules if n not in self.modules], monitor)
        self.received = {}  # topic -> messages of a node received (recorded) so far
        self.stepped = None  # index of the last instant whose Step went out to the nodes

    # -- DDS side ---------------------------------------------------------------------
    def _endpoints(self, m: LockstepMaster) -> None:
        plan = self.plan
        self.dds_out = {}  # built-in outputs that a node consumes
        for l in self.scen.links:
            if l.producer in self.hosts and any(c in self.nodes for c in l.consumers):
                self.dds_out[l.topic] = m.node.create_publisher(ros_class(l.type), l.topic, DATA_QOS)
        self.consumed = frozenset(self.dds_out)
        self.dds_in = {}
        for n in self.nodes:
            for tp in (*plan.outputs[n], EVENTS_TOPIC):
                if tp in self.dds_in:
                    continue
                ty = "atlas_msgs/msg/Event" if tp == EVENTS_TOPIC else plan.links[tp].type
                self.received[tp] = 0
                self.dds_in[tp] = m.subscribe(ty, tp, self._receiver(tp, ty), raw=True, qos=DATA_QOS)

    def _receiver(self, topic: str, type_name: str):
        consumers = [
            self.hosts[c]
            for c in (self.plan.links[topic].consumers if topic in self.plan.links else ())
            if c in self.hosts
        ]

        def cb(data):
            msg = self.rec.write(topic, data)  # a lean message, as in the other modes
            self.received[topic] += 1
            for h in consumers:
                h.receive(topic, msg)

        return cb

    def _handshake(self, m: LockstepMaster) -> None:
        plan = self.plan

        def problems():
            bad = m.match_problems(len(self.nodes), len(self.nodes), [])
            for tp, pub in self.dds_out.items():
                want = sum(1 for c in plan.links[tp].consumers if c in self.nodes)
                if pub.get_subscription_count() < want:
                    bad.append(f"{tp} ({pub.get_subscription_count()}/{want} readers)")
            bad += [
                f"{tp} (no writer)"
                for tp, sub in self.dds_in.items()
                if tp != EVENTS_TOPIC and sub.get_publisher_count() < 1
            ]
            return bad

        m.handshake(self.nodes, {n: (plan.outputs[n], plan.inputs[n]) for n in self.nodes}, problems)

    # -- the nodes in the instant loop (Outside) ----------------------------------------
    def step(self, ms, t: int, index: int, steps):
        """Node ``ms.module`` at its place in the order: the instant's Step goes out to the due
        nodes when the first of them comes up; then its Done and every message it reported are
        awaited, so the bag gets the node's outputs before the next module steps."""
        m = self.master
        if self.stepped != index:
            m.send_step(t, index, [s for s in steps if s.module in self.modules])
            self.stepped = index
        terminate = m.collect([(ms.module, index)], f"at {at(index, t)}")
        self._wait_messages(m, index, t)
        return terminate

    def await_inputs(self, ms, host, t: int, index: int) -> None:
        """The inputs of a built-in module that come from a node, within the watchdog."""
        if not self.master.wait_until(lambda: host.ready(ms.input_counts), self.scen.watchdog_s, f"at {at(index, t)}"):
            raise RunAborted(self._missing_text(ms, host, index, t))

    def publish(self, topic: str, msg) -> None:
        self.dds_out[topic].publish(cdr.encode(msg))  # canonical CDR, as the atlas nodes publish

    def _wait_messages(self, m: LockstepMaster, index: int, t: int) -> None:
        """Every message the nodes reported in their Dones is in (and so in the bag)."""

        def short():
            want = {}
            for counts in m.published.values():
                for tp, c in counts.items():
                    want[tp] = want.get(tp, 0) + c
            return {tp: (self.received.get(tp, 0), c) for tp, c in want.items() if self.received.get(tp, 0) < c}

        if short() and not m.wait_until(lambda: not short(), self.scen.watchdog_s, f"at {at(index, t)}"):
            tp, (got, want) = sorted(short().items())[0]
            prod = self.plan.links[tp].producer if tp in self.plan.links else "a node"
            raise RunAborted(
                f"node {prod} reported {want} messages on {tp} up to {at(index, t)}, but only {got} "
                f"arrived within the {self.scen.watchdog_s:g} s watchdog"
            )

    def _missing_text(self, ms, host, index: int, t: int) -> str:
        miss = host.missing(ms.input_counts)
        prods = sorted({self.plan.links[tp.split(" ")[0]].producer for tp in miss})
        return (
            f"node {', '.join(prods)}: the inputs {', '.join(miss)} of {ms.module} at {at(index, t)} did not "
            f"arrive within the {self.scen.watchdog_s:g} s watchdog"
        )

    # -- the run ----------------------------------------------------------------------
    def run(self) -> dict:
        wall0 = time.perf_counter()
        scen, plan = self.scen, self.plan
        os.makedirs(os.path.join(self.out_dir, "logs"), exist_ok=True)
        scen_file = write_records(scen, self.out_dir)
        bag_dir = os.path.join(self.out_dir, "bag")
        self.rec = open_recorder(scen, self.out_dir, MODE, self.live_port)
        loop = InstantLoop(scen, plan, self.rec, self.hosts, outside=self)
        outcome, reason = "aborted", ""
        m = self.master = LockstepMaster(plan, self.out_dir, scen_file)
        loop_wall = 0.0
        try:
            with m:
                self._endpoints(m)
                try:
                    for n in self.nodes:
                        env = {
                            "ATLAS_EXPECT_SUBSCRIBERS": json.dumps(
                                expected_subscribers(plan, n, consumers_of=lambda _tp: 0), sort_keys=True
                            )
                        }
                        env.update(scen.module(n).env)
                        m.start(n, list(scen.module(n).command), env)
                    self._handshake(m)
                    t0 = time.perf_counter()
                    outcome, reason = loop.fly(self.progress, self.realtime, aborts=(RunAborted,))
                    if outcome != "aborted":
                        loop_wall = time.perf_counter() - t0
                except (RunAborted, ModuleError) as exc:
                    outcome, reason = "aborted", str(exc)
                finally:
                    # every message the nodes reported is in already (_wait_messages): no settling
                    m.shutdown(
                        loop.t_end_ns, loop.index + 1, reason, {}, outcome == "aborted", wait_for=(), settle=False
                    )
        except RunAborted as exc:
            outcome, reason = "aborted", str(exc)
        finally:
            outcome, reason = loop.close(outcome, reason)
        t_end = loop.t_end_ns
        if outcome != "aborted":
            breach = count_breach(plan, self.rec.counts, t_end, bag_dir)
            if breach:
                outcome, reason = "aborted", breach
        wall = time.perf_counter() - wall0
        compute = {**{n: v / 1e9 for n, v in loop.compute_ns.items()}, **{n: v / 1e9 for n, v in m.compute_ns.items()}}
        extra = {
            "bag": bag_dir,
            "nodes": self.nodes,
            "compute_s": {n: round(v, 4) for n, v in compute.items()},
            "lockstep_wall_s": round(loop_wall, 4),
            "stops": loop.index + 1,
        }
        if getattr(m, "domain", None) is not None:
            extra["domain_id"] = m.domain
        if m.abort_wall_time is not None:
            extra["abort_wall_time"] = m.abort_wall_time
            extra["watch_wall_time"] = m.watch_wall_time
        summary = build_summary(self.rec, scen, MODE, outcome, reason, t_end, wall, extra=extra)
        save_run_files(self.out_dir, summary, {**loop.per_step, **m.per_step})
        return summary


def run_hybrid(
    scen,
    out_dir: str,
    progress: bool = False,
    live_port: int | None = None,
    realtime: float | None = None,
    monitor=None,
) -> dict:
    """Run ``scen`` with its commanded modules as nodes and the rest composed here; return the summary.
    ``live_port`` streams it to Foxglove, ``realtime`` paces sim time (atlas_sim.bag.live);
    ``monitor`` (atlas_sim.run.runtime.Monitor) sees every step of a built-in module."""
    return HybridRun(scen, out_dir, progress, live_port, realtime, monitor).run()
