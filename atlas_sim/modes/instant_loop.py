"""The instant loop: every instant of the plan, the modules in the in-instant order, one bag.

Purpose
    The one loop of the modes that step modules in this process (composed and hybrid). At
    each instant of the plan (atlas_sim.run.schedule.Plan): ``/clock`` to the bag, then every
    due module in the in-instant order. A module hosted here
    (atlas_sim.run.runtime.ModuleHost) steps with the messages due to it; its outputs go to
    the bag, to the hosted consumers and, through the outside, to the modules that run
    elsewhere; its events go to the bag. A module that runs elsewhere (a ROS 2 node of a
    hybrid run) is stepped by the :class:`Outside` at its place in the order, which returns
    once its outputs are in the bag and with the hosted consumers. The first terminal event
    of an instant ends the run after that instant; ``t_max_s`` ends it otherwise.
Assumptions
    Messages pass between hosted modules as objects; the recorder encodes each once
    (atlas_sim.bag.recorder), so the bag and its digest are those of a distributed run.
    A module that fails names itself, the step and the cause (:class:`ModuleError`); a
    failure ends the run ``aborted`` with the bag closed up to then.
Limitations
    The hosted modules step one after the other in this process: their compute is serial.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Protocol

from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC, ROLES_MAY_END
from atlas_core.module import ModuleError
from atlas_io.messages import clock
from atlas_sim.bag.bagwriter import BagWriter, CountingStore
from atlas_sim.bag.live import LiveView, Pacer
from atlas_sim.bag.recorder import Recorder, RecorderError, bag_metadata, recorded_topics
from atlas_sim.bag.viz import viz_for
from atlas_sim.run.progress import Progress
from atlas_sim.run.runtime import ModuleHost, Monitor, build_module


class Outside(Protocol):
    """The modules of a run that step outside this process (the nodes of a hybrid run)."""

    #: names of the modules stepped outside
    modules: frozenset[str]
    #: topics of hosted modules that an outside module consumes
    consumed: frozenset[str]

    def step(self, ms, t_ns: int, index: int, steps) -> tuple[str, str] | None:
        """Step module ``ms`` (a ModuleStep of ``steps``, the instant's due modules) at its
        place in the order; return once its outputs are in the bag and with the hosted
        consumers; (outcome, reason) of its terminal event, or None."""

    def await_inputs(self, ms, host: ModuleHost, t_ns: int, index: int) -> None:
        """Return once ``host`` holds the inputs that ``ms`` is due (some come from outside)."""

    def publish(self, topic: str, msg) -> None:
        """Hand a hosted module's output to the outside modules that consume it."""


def module_hosts(scen, plan, names: Iterable[str], monitor: Monitor | None = None) -> dict[str, ModuleHost]:
    """A ModuleHost per module of ``names``, built from the scenario (the DKE and the flight software may end a run)."""
    return {
        n: ModuleHost(
            n,
            build_module(scen, plan, n),
            plan.inputs[n],
            plan.outputs[n],
            may_terminate=plan.modules[n].role in ROLES_MAY_END,
            monitor=monitor,
            lost=plan.lost_for(n),
            link_faults=plan.link_faults.get(n, ()),
        )
        for n in names
    }


def open_recorder(scen, out_dir: str, mode: str, live_port: int | None = None, bag: bool = True) -> Recorder:
    """The recorder of ``out_dir/bag``, with the visualisation topics and, with ``live_port``, the live view;
    ``bag=False`` digests and counts every message without writing a bag (a campaign run not kept)."""
    sinks = (LiveView(live_port),) if live_port is not None else ()
    return Recorder(
        os.path.join(out_dir, "bag"),
        recorded_topics(scen),
        bag_metadata(scen, mode) if bag else {},
        derive=viz_for(scen),
        sinks=sinks,
        store=BagWriter if bag else CountingStore,
    )


class InstantLoop:
    """Step the instants of ``plan`` with ``hosts`` (and ``outside``) into the recorder ``rec``.

    After :meth:`fly`: ``t_end_ns`` and ``index`` are the last instant started,
    ``compute_ns`` and ``per_step`` the compute time of the hosted modules (in all, and per step).
    """

    def __init__(self, scen, plan, rec: Recorder, hosts: dict[str, ModuleHost], outside: Outside | None = None):
        self.scen, self.plan, self.rec, self.hosts, self.outside = scen, plan, rec, hosts, outside
        self.consumers = {l.topic: [hosts[c] for c in l.consumers if c in hosts] for l in scen.links}
        self.compute_ns = {n: 0 for n in hosts}
        self.per_step = {n: {"t_ns": [], "compute_ns": []} for n in hosts}
        self.t_end_ns, self.index = 0, 0

    def fly(
        self, progress: bool = False, realtime: float | None = None, aborts: tuple[type[Exception], ...] = ()
    ) -> tuple[str, str]:
        """Every instant until a terminal event or ``t_max_s``; (outcome, reason).

        A ModuleError, a RecorderError or one of ``aborts`` ends the run ``aborted`` with its message.
        ``realtime`` paces sim time at that multiple of wall-clock time.
        """
        pacer = Pacer(realtime) if realtime is not None else None
        prog = Progress(self.scen.t_max_ns, enabled=progress)
        try:
            for index, t in enumerate(self.plan.stops()):
                self.index, self.t_end_ns = index, t
                if pacer is not None:
                    pacer.wait(t)
                terminate = self.instant(t, index)
                prog.update(t)
                if terminate:
                    return terminate
            return "timeout", f"t_max_s = {self.scen.t_max_ns / 1e9:g} s reached"
        except (ModuleError, *aborts) as exc:
            return "aborted", str(exc)
        except RecorderError:
            return "aborted", self.rec.error
        finally:
            prog.finish()

    def instant(self, t: int, index: int) -> tuple[str, str] | None:
        """Step the instant ``t`` (the ``index``-th); (outcome, reason) of its first terminal event, or None."""
        rec, outside = self.rec, self.outside
        steps = self.plan.instant(t)
        rec.begin_instant(t)
        rec.write_msg(CLOCK_TOPIC, clock(t))
        terminate = None
        for ms in steps:
            if outside is not None and ms.module in outside.modules:
                outside_terminate = outside.step(ms, t, index, steps)  # stepped after a terminal event too
                terminate = terminate or outside_terminate
                continue
            host = self.hosts[ms.module]
            if outside is not None and not host.ready(ms.input_counts):
                outside.await_inputs(ms, host, t, index)
            try:
                res = host.step(t, ms.due_outputs, ms.input_counts)
            except ModuleError:
                raise
            except Exception as exc:  # noqa: BLE001 - name the module, the step and the cause
                raise ModuleError(
                    f"module {ms.module} failed at step {index} (t = {t / 1e9:.6f} s): {type(exc).__name__}: {exc}"
                ) from exc
            self.compute_ns[ms.module] += host.compute_ns
            for topic in sorted(res.messages):
                msg = res.messages[topic]
                rec.write_msg(topic, msg)
                for c in self.consumers[topic]:
                    c.receive(topic, msg)
                if outside is not None and topic in outside.consumed:
                    outside.publish(topic, msg)
            for ev in res.events:
                rec.write_msg(EVENTS_TOPIC, ev)
            self.per_step[ms.module]["t_ns"].append(t)
            self.per_step[ms.module]["compute_ns"].append(host.compute_ns)
            if res.terminate and terminate is None:
                terminate = (res.outcome or "terminated", f"terminal event from {ms.module}")
        return terminate

    def close(self, outcome: str, reason: str) -> tuple[str, str]:
        """Close the bag; (outcome, reason), ``aborted`` with the recorder's error if closing failed."""
        try:
            self.rec.close()
        except RecorderError:
            return "aborted", self.rec.error
        return outcome, reason
