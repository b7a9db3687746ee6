"""ModuleHost: the one piece of runtime shared by the composed runner and the ROS node.

It owns a module object's input FIFOs (one per input topic, in arrival order), hands it
exactly the messages that are due at a step (the cumulative counts of the schedule),
checks that it published exactly the due outputs, and keeps the published counts that
the Done message reports.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Any
from collections.abc import Callable, Mapping, Sequence

from atlas_core.faults import FaultClock
from atlas_core.interfaces import EVENTS_TOPIC
from atlas_core.module import ModuleError, RunContext, StepResult
from atlas_io.messages import fault_events


def _in_ranges(i: int, ranges) -> bool:
    return any(k0 <= i and (k1 is None or i < k1) for k0, k1 in ranges)


def load_class(spec: str):
    """Import 'package.module:Class'."""
    if not spec:  # a module of a role without a reference class, given as a command only
        raise ModuleError("no module class: a module given only as a command runs as a node (hybrid or distributed)")
    modname, _, clsname = spec.partition(":")
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise ModuleError(f"cannot import module class {spec}: {exc}") from exc
    try:
        return getattr(mod, clsname)
    except AttributeError as exc:
        raise ModuleError(f"{modname} has no class {clsname}") from exc


def make_context(scen, plan, name: str) -> RunContext:
    m = plan.modules[name]
    return RunContext(
        name=name,
        seed=scen.seed,
        period_ns=m.period_ns,
        offset_ns=m.offset_ns,
        output_period_ns={tp: plan.links[tp].period_ns for tp in plan.outputs[name]},
        site=dict(scen.site),
        vehicle=scen.vehicle,
        mission=dict(scen.mission),
        scenario_name=scen.name,
        t_max_ns=scen.t_max_ns,
        faults=tuple(f for f in scen.faults if f.owner == m.role),
    )


def build_module(scen, plan, name: str, cls_spec: str | None = None):
    entry = plan.modules[name]
    cls = load_class(cls_spec or entry.cls)
    try:
        return cls(entry.params, make_context(scen, plan, name))
    except Exception as exc:  # noqa: BLE001 - name the module and the cause
        raise ModuleError(f"module {name}: could not be built: {type(exc).__name__}: {exc}") from exc


@dataclass(frozen=True)
class StepRecord:
    """What a monitor sees of one module step (Drake's ``Simulator.set_monitor`` style)."""

    name: str  # module name in the scenario
    module: Any  # the module object (its params and ctx included)
    t_ns: int  # sim time of the instant
    inbox: Mapping[str, Sequence[Any]]  # the messages handed to the step, per input topic
    due: frozenset  # the due outputs
    result: StepResult  # what the step returned
    compute_ns: int  # wall time of module.step


Monitor = Callable[[StepRecord], None]
"""A callable the runtime calls after every module step; it must not change what it sees."""


class ModuleHost:
    def __init__(
        self,
        name: str,
        module: Any,
        inputs: tuple[str, ...],
        outputs: tuple[str, ...],
        may_terminate: bool = True,
        monitor: Monitor | None = None,
        lost: dict | None = None,
        link_faults=(),
    ):
        """``lost``: {input topic: [(k0, k1)]} the index ranges of the messages the link loses
        (atlas_sim.run.schedule.Plan.lost_for: never handed to the module); ``link_faults``:
        the faults of the links this module produces (their start and end are its events)."""
        self.name = name
        self.monitor = monitor
        self.may_terminate = may_terminate  # terminal events: the DKE's and the flight software's (ROLES_MAY_END)
        self.module = module
        self.fifo = {tp: [] for tp in inputs}  # received, not yet handed over, in arrival order
        self.received = {tp: 0 for tp in inputs}
        self.delivered = {tp: 0 for tp in inputs}
        self.outputs = tuple(outputs)
        self.published = {tp: 0 for tp in (*outputs, EVENTS_TOPIC)}
        self.compute_ns = 0
        self.lost = {tp: r for tp, r in (lost or {}).items() if tp in self.fifo}
        self.link_faults = FaultClock(link_faults)

    def receive(self, topic: str, msg: Any) -> None:
        q = self.fifo.get(topic)
        if q is not None:
            q.append(msg)
            self.received[topic] += 1

    def ready(self, input_counts) -> bool:
        rec = self.received
        return all(rec[tp] >= c for tp, c in input_counts)

    def missing(self, input_counts) -> list[str]:
        return [f"{tp} ({self.received[tp]}/{c})" for tp, c in input_counts if self.received[tp] < c]

    def step(self, t_ns: int, due: frozenset[str], input_counts) -> StepResult:
        inbox = {}
        fifo, delivered = self.fifo, self.delivered
        for tp, c in input_counts:
            k = c - delivered[tp]
            if k > 0:
                q = fifo[tp]
                inbox[tp] = q[:k]
                del q[:k]
                if tp in self.lost:  # the messages the link lost: never handed over
                    first = delivered[tp]
                    inbox[tp] = [m for i, m in enumerate(inbox[tp], first) if not _in_ranges(i, self.lost[tp])]
                delivered[tp] = c
            else:
                inbox[tp] = []
        t0 = time.perf_counter_ns()
        res = self.module.step(t_ns, inbox, due)
        self.compute_ns = time.perf_counter_ns() - t0
        if not isinstance(res, StepResult):
            raise ModuleError(f"module {self.name}: step() returned {type(res).__name__}, not a StepResult")
        got = set(res.messages)
        if got != due:
            missing, extra = sorted(due - got), sorted(got - due)
            raise ModuleError(
                f"module {self.name} at t = {t_ns / 1e9:.6f} s: published "
                f"{'missing ' + ', '.join(missing) if missing else ''}"
                f"{' extra ' + ', '.join(extra) if extra else ''} (exactly the due outputs are required)"
            )
        if res.terminate and not self.may_terminate:
            raise ModuleError(
                f"module {self.name} at t = {t_ns / 1e9:.6f} s: only the DKE or the flight software may end a run"
            )
        if self.monitor is not None:
            self.monitor(StepRecord(self.name, self.module, t_ns, inbox, due, res, self.compute_ns))
        if not self.link_faults.idle:
            started, ended = self.link_faults.step(t_ns)
            if started or ended:
                res.events = list(res.events) + fault_events(t_ns, self.name, started, ended)
        for tp in res.messages:
            self.published[tp] += 1
        self.published[EVENTS_TOPIC] += len(res.events)
        return res
