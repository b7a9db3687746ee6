"""The replayed node: our module class in this process, or a command through the lockstep master.

- ``InProcessRunner``: the scenario's module class (atlas_sim.run.runtime.ModuleHost).
- ``CommandRunner``: CMD as a process in a ROS domain of its own, with the environment
  the launcher gives (atlas_msgs/LOCKSTEP.md); atlas_sim.ros.master.LockstepMaster is its
  master (the same handshake, Steps and checked Dones as a distributed run), and this
  process publishes the recorded inputs before each Step and takes the outputs.
"""

from __future__ import annotations

import json
import os

from atlas_core.interfaces import EVENTS_TOPIC
from atlas_core.module import ModuleError
from atlas_sim.replay.compare import EVENT_TYPE, to_rclpy
from atlas_sim.replay.errors import NodeFailed, ReplayError


class _Capture:
    """Wraps a module object and keeps what its last step returned (for a wrong output set)."""

    def __init__(self, module):
        self.module = module
        self.last = None

    def step(self, t_ns, inbox, due):
        self.last = None
        self.last = self.module.step(t_ns, inbox, due)
        return self.last


class InProcessRunner:
    """The scenario's module class of the node, in this process (ModuleHost)."""

    def __init__(self, scen, plan, name: str):
        from atlas_sim.run.runtime import ModuleHost, build_module

        try:
            module = build_module(scen, plan, name)
        except ModuleError as exc:  # the bag's scenario (or a --set) does not make a module: usage
            raise ReplayError(str(exc)) from exc
        self.capture = _Capture(module)
        self.host = ModuleHost(name, self.capture, plan.inputs[name], plan.outputs[name])
        self.types = {tp: plan.links[tp].type for tp in plan.outputs[name]}
        self.in_types = {tp: plan.links[tp].type for tp in plan.inputs[name]}
        self.name = name

    def start(self):
        pass

    def step(self, t_ns: int, index: int, ms, new_inputs: dict[str, list[bytes]]):
        from atlas_io.cdr import encoder

        for tp, datas in new_inputs.items():
            ty = self.in_types[tp]
            for data in datas:
                self.host.receive(tp, to_rclpy(data, ty))
        try:
            res = self.host.step(t_ns, ms.due_outputs, ms.input_counts)
        except ModuleError as exc:
            res = self.capture.last
            if res is None or not hasattr(res, "messages"):
                raise NodeFailed(str(exc)) from exc
        except Exception as exc:  # noqa: BLE001 - name the node, the step and the cause
            raise NodeFailed(
                f"{self.name} failed at step {index} (t = {t_ns / 1e9:.6f} s): {type(exc).__name__}: {exc}"
            ) from exc
        outs = {tp: [encoder(self.types[tp])(msg)] for tp, msg in res.messages.items() if tp in self.types}
        extra = sorted(tp for tp in res.messages if tp not in self.types)
        if extra:
            raise NodeFailed(
                f"{self.name} at t = {t_ns / 1e9:.6f} s published {', '.join(extra)}, not outputs of its role"
            )
        events = [encoder(EVENT_TYPE)(ev) for ev in res.events]
        return outs, events

    def stop(self, reason: str = ""):
        pass


class CommandRunner:
    """A node process (CMD) stepped by a LockstepMaster; this process publishes its recorded inputs."""

    def __init__(self, scen, plan, name: str, command: list[str], run_dir: str):
        self.scen, self.plan, self.name, self.command = scen, plan, name, list(command)
        self.run_dir = os.path.abspath(run_dir)
        self.m = None
        self.received: dict[str, list[bytes]] = {}
        self.taken: dict[str, int] = {}
        self.last_index = 0
        self.last_t = 0
        self.failed = False

    def log_path(self) -> str:
        return os.path.join(self.run_dir, "logs", f"{self.name}.log")

    def log_tail(self, n: int = 15) -> str:
        try:
            with open(self.log_path()) as fh:
                lines = fh.readlines()[-n:]
        except OSError:
            return ""
        return "".join("    | " + ln for ln in lines)

    def _fail(self, text: str) -> NodeFailed:
        self.failed = True
        tail = self.log_tail()
        return NodeFailed(text + (f"\n  last lines of {self.log_path()}:\n{tail}" if tail else ""))

    def start(self):
        from atlas_sim.ros.master import LockstepMaster, RunAborted, expected_subscribers
        from atlas_io.cdr import ros_class
        from atlas_sim.ros.qos import DATA_QOS
        from atlas_sim.run.rundir import write_records

        os.makedirs(os.path.join(self.run_dir, "logs"), exist_ok=True)
        scen_file = write_records(self.scen, self.run_dir)
        links, name, plan = self.plan.links, self.name, self.plan
        try:
            m = LockstepMaster(plan, self.run_dir, scen_file)
            m.__enter__()
        except RunAborted as exc:
            raise NodeFailed(str(exc)) from exc
        self.m = m
        self.pubs = {tp: m.node.create_publisher(ros_class(links[tp].type), tp, DATA_QOS) for tp in plan.inputs[name]}
        self.subs = {}
        for tp in (*plan.outputs[name], EVENTS_TOPIC):
            ty = EVENT_TYPE if tp == EVENTS_TOPIC else links[tp].type
            self.received[tp] = []
            self.taken[tp] = 0
            self.subs[tp] = m.subscribe(ty, tp, self._collector(tp, ty), raw=True, qos=DATA_QOS)
        # one reader per output here (this process is consumer and recorder at once)
        expect = expected_subscribers(plan, name, consumers_of=lambda _tp: 0)
        env = {"ATLAS_EXPECT_SUBSCRIBERS": json.dumps(expect, sort_keys=True), **self.scen.module(name).env}

        def problems():
            bad = m.match_problems(1, 1, [])
            bad += [f"{tp} (no reader)" for tp, p in self.pubs.items() if p.get_subscription_count() < 1]
            bad += [f"{tp} (no writer)" for tp in plan.outputs[name] if self.subs[tp].get_publisher_count() < 1]
            return bad

        try:
            m.start(name, self.command, env)
            m.handshake([name], {name: (plan.outputs[name], plan.inputs[name])}, problems)
        except RunAborted as exc:
            raise self._fail(str(exc)) from exc

    def _collector(self, topic, ty):
        from atlas_io.cdr import canonical

        def cb(data):
            self.received[topic].append(canonical(ty, bytes(data)))

        return cb

    def step(self, t_ns: int, index: int, ms, new_inputs: dict[str, list[bytes]]):
        from atlas_sim.ros.lockstep import at
        from atlas_sim.ros.master import RunAborted

        for tp in sorted(new_inputs):
            ty = self.plan.links[tp].type
            for data in new_inputs[tp]:
                self.pubs[tp].publish(to_rclpy(data, ty))
        m, key = self.m, (self.name, index)
        self.last_index, self.last_t = index, t_ns
        m.send_step(t_ns, index, [ms])

        def over():
            d = m.dones.get(key)
            return d is not None and all(
                len(self.received[tp]) >= c for tp, c in d.counts.items() if tp in self.received
            )

        try:
            if not m.wait_until(over, self.scen.watchdog_s, f"at {at(index, t_ns)}"):
                d = m.dones.get(key)
                if d is not None:
                    short = {tp: f"{len(self.received[tp])}/{c}" for tp, c in d.counts.items() if tp in self.received}
                    raise self._fail(
                        f"{self.name} reported {at(index, t_ns)} done but its messages did not all "
                        f"arrive within {self.scen.watchdog_s:g} s: {short}"
                    )
                raise self._fail(
                    f"{self.name} did not finish {at(index, t_ns)} within the {self.scen.watchdog_s:g} s watchdog"
                )
        except RunAborted as exc:
            raise self._fail(str(exc)) from exc
        m.dones.pop(key)
        outs = {}
        for tp in self.plan.outputs[self.name]:
            new = self.received[tp][self.taken[tp] :]
            self.taken[tp] = len(self.received[tp])
            if new:
                outs[tp] = new
        events = self.received[EVENTS_TOPIC][self.taken[EVENTS_TOPIC] :]
        self.taken[EVENTS_TOPIC] = len(self.received[EVENTS_TOPIC])
        return outs, events

    def stop(self, reason: str = "replay over"):
        if self.m is None:
            return
        m, self.m = self.m, None
        try:
            m.shutdown(self.last_t, self.last_index + 1, reason, {}, aborted=self.failed, wait_for=())
        finally:
            m.__exit__(None, None, None)
