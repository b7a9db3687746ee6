"""Open-loop replay of one node against a bag: ``./atlas replay BAG --node NAME [--command CMD]``.

Purpose
    Re-run one module of a recorded run (our own module class, or a candidate process)
    against the input messages recorded in the bag, under the same lockstep schedule and
    latencies, and report the first divergence of its outputs from the recorded ones.

How
    The scenario comes from the bag metadata (``atlas.scenario_yaml``, seed included),
    optionally changed by ``--set KEY=VALUE``; its Plan gives the stops. At every stop
    where the node is due, it is handed exactly the recorded input messages that the plan
    says are due (cumulative input counts; the recorded messages of each topic in stamp
    order), and its outputs of that instant are compared with the recorded messages of
    the same topic and instant: first as canonical CDR bytes, then, if those differ,
    field by field (both decoded by the rosbags typestore) to name the first differing
    field (``throttle[1]``) with both values. Floats are compared exactly unless
    ``--rtol`` / ``--atol`` are given. The node's events (``/atlas/events`` with
    ``source`` = the node name) are compared in order as well (``--ignore-events``).

    - Without ``--command``: the module class of the scenario runs in this process
      (atlas_sim.runtime.ModuleHost).
    - With ``--command CMD``: CMD runs as a process in a ROS domain of its own, with the
      environment the launcher gives (atlas_msgs/LOCKSTEP.md); this process is the
      lockstep master and the publisher of the recorded inputs (published before each
      Step), and receives the outputs by subscription.

Exit status
    0 nothing diverged; 1 an output diverged (topic, sim time, field, both values are
    printed); 2 usage or bag error (including a module class that cannot be built from
    the bag's scenario and the --set changes); 3 the replayed node failed while running
    (raised, died, missed the watchdog, failed the handshake).

Limitations
    Open loop: the node's outputs never reach the other modules. A run that was cut
    short is replayed up to the last instant whose inputs and outputs are in the bag.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from atlas_core.config import ConfigError
from atlas_core.interfaces import CLOCK_TOPIC, DONE_TOPIC, EVENTS_TOPIC, LOCKSTEP_PROTOCOL
from atlas_core.module import ModuleError
from atlas_sim import icd

EVENT_TYPE = "atlas_msgs/msg/Event"
EXIT_SAME, EXIT_DIVERGED, EXIT_USAGE, EXIT_NODE_FAILED = 0, 1, 2, 3


class ReplayError(Exception):
    """A usage or bag error (exit 2)."""


class NodeFailed(Exception):
    """The replayed node could not run a step (exit 3)."""


# ----------------------------------------------------------------------------- the bag
@dataclasses.dataclass
class Recording:
    """What a bag holds for a replay: the scenario text and every message, per topic in stamp order."""

    path: str
    metadata: dict[str, str]
    types: dict[str, str]                          # topic -> message type
    messages: dict[str, list[tuple[int, bytes]]]   # topic -> [(stamp ns, canonical CDR bytes)]
    t_end_ns: int                                  # last /clock instant (the last stop of the run)

    @property
    def scenario_yaml(self) -> str:
        return self.metadata["atlas.scenario_yaml"]


def load_recording(bag: str) -> Recording:
    """Read a run's bag (the directory, or the run directory holding ``bag/``)."""
    p = Path(bag)
    if p.is_dir() and not (p / "metadata.yaml").exists() and (p / "bag" / "metadata.yaml").exists():
        p = p / "bag"
    meta_path = p / "metadata.yaml"
    if not meta_path.exists():
        raise ReplayError(f"{bag}: not a rosbag2 directory (no metadata.yaml)")
    try:
        info = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise ReplayError(f"{meta_path}: unreadable bag metadata: {exc}") from exc
    custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    if "atlas.scenario_yaml" not in custom:
        raise ReplayError(f"{bag}: the bag metadata has no atlas.scenario_yaml (not an atlas run?)")
    from rosbags.rosbag2 import Reader
    messages: dict[str, list[tuple[int, bytes]]] = {}
    types: dict[str, str] = {}
    try:
        with Reader(p) as reader:
            for conn in reader.connections:
                types[conn.topic] = conn.msgtype
                messages.setdefault(conn.topic, [])
            for conn, t_ns, raw in reader.messages():
                messages[conn.topic].append((int(t_ns), bytes(raw)))
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bag error
        raise ReplayError(f"{bag}: cannot read the bag: {type(exc).__name__}: {exc}") from exc
    for lst in messages.values():
        lst.sort(key=lambda x: x[0])  # stable: the recording order within one stamp
    clock = messages.get(CLOCK_TOPIC) or []
    t_end = clock[-1][0] if clock else max((m[-1][0] for m in messages.values() if m), default=-1)
    return Recording(str(p), custom, types, messages, t_end)


# ----------------------------------------------------------------------------- scenario
def apply_set(raw: dict, assignment: str) -> None:
    """Apply ``a.b.c=VALUE`` (VALUE parsed as YAML) to a scenario mapping, in place
    (atlas_sim.scenario's ``--set``, shared with ``./atlas run`` and ``./atlas mc``)."""
    from atlas_sim.scenario import parse_assignment, set_path
    try:
        set_path(raw, *parse_assignment(assignment))
    except ConfigError as exc:
        raise ReplayError(str(exc)) from exc


def scenario_of(rec: Recording, sets=(), seed: int | None = None):
    """The scenario of the recorded run, with the --set changes."""
    from atlas_sim.scenario import parse
    try:
        raw = yaml.safe_load(rec.scenario_yaml)
    except yaml.YAMLError as exc:
        raise ReplayError(f"{rec.path}: atlas.scenario_yaml is not valid YAML: {exc}") from exc
    if not isinstance(raw, dict):
        raise ReplayError(f"{rec.path}: atlas.scenario_yaml is not a mapping")
    for s in sets:
        apply_set(raw, s)
    try:
        scen = parse(raw, f"{rec.path}:atlas.scenario_yaml")
    except ConfigError as exc:
        raise ReplayError(f"scenario of the bag refused: {exc}") from exc
    return scen.with_seed(seed) if seed is not None else scen


# ----------------------------------------------------------------------------- messages
@lru_cache(maxsize=None)
def _to_rclpy(typename: str):
    """A function: rosbags message object -> rclpy message object of the same type."""
    from rosbags.interfaces import Nodetype

    from atlas_sim.recorder import _rclpy_class, typestore
    store = typestore()
    cls = _rclpy_class(typename)
    convs = []
    for name, (node, arg) in store.fielddefs[typename][1]:
        if node == Nodetype.NAME:
            convs.append((name, _to_rclpy(arg)))
        elif node == Nodetype.BASE:
            convs.append((name, None))
        else:
            (enode, earg), _n = arg
            if enode == Nodetype.BASE and earg[0] != "string":
                convs.append((name, lambda v: v.tolist() if hasattr(v, "tolist") else list(v)))
            elif enode == Nodetype.BASE:
                convs.append((name, list))
            else:
                sub = _to_rclpy(earg)
                convs.append((name, lambda v, sub=sub: [sub(x) for x in v]))

    def convert(obj):
        return cls(**{n: (getattr(obj, n) if f is None else f(getattr(obj, n))) for n, f in convs})
    return convert


def decode(data: bytes, typename: str):
    """Canonical CDR bytes -> rosbags message object."""
    from atlas_sim.recorder import typestore
    return typestore().deserialize_cdr(data, typename)


def to_rclpy(data: bytes, typename: str):
    """Canonical CDR bytes (as recorded) -> rclpy message object."""
    return _to_rclpy(typename)(decode(data, typename))


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.generic):
        return repr(v.item())
    return repr(v)


def _same_float(a: float, b: float, rtol: float, atol: float) -> bool:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def first_difference(a, b, rtol: float = 0.0, atol: float = 0.0, path: str = ""):
    """The first field where two decoded messages differ: (path, value in a, value in b), or None."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        for f in dataclasses.fields(a):
            if f.name.startswith("__"):
                continue
            d = first_difference(getattr(a, f.name), getattr(b, f.name), rtol, atol,
                                 f"{path}.{f.name}" if path else f.name)
            if d:
                return d
        return None
    if isinstance(a, (np.ndarray, list, tuple)) or isinstance(b, (np.ndarray, list, tuple)):
        la, lb = len(a), len(b)
        for i in range(min(la, lb)):
            d = first_difference(a[i], b[i], rtol, atol, f"{path}[{i}]")
            if d:
                return d
        if la != lb:
            return f"{path} (length)", la, lb
        return None
    if isinstance(a, (float, np.floating)) or isinstance(b, (float, np.floating)):
        if not _same_float(float(a), float(b), rtol, atol):
            return path, a, b
        return None
    if isinstance(a, np.generic):
        a = a.item()
    if isinstance(b, np.generic):
        b = b.item()
    return None if a == b else (path, a, b)


@dataclasses.dataclass
class Divergence:
    topic: str
    t_ns: int
    field: str
    recorded: str
    replayed: str

    def text(self, node: str) -> str:
        return (f"{node} diverged at t = {self.t_ns / 1e9:.6f} s on {self.topic}, field {self.field}: "
                f"recorded {self.recorded}, replayed {self.replayed}")

    def as_dict(self) -> dict:
        return {"topic": self.topic, "t_ns": self.t_ns, "t_s": self.t_ns / 1e9, "field": self.field,
                "recorded": self.recorded, "replayed": self.replayed}


def compare(topic: str, typename: str, t_ns: int, recorded: bytes, replayed: bytes, rtol: float, atol: float):
    """A Divergence if the two serialized messages differ (beyond rtol/atol on floats), else None."""
    if recorded == replayed:
        return None
    a, b = decode(recorded, typename), decode(replayed, typename)
    d = first_difference(a, b, rtol, atol)
    if d is None:
        return None
    return Divergence(topic, t_ns, d[0] or "(message)", _fmt(d[1]), _fmt(d[2]))


# ----------------------------------------------------------------------------- runners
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
        from atlas_sim.runtime import ModuleHost, build_module
        try:
            module = build_module(scen, plan, name)
        except ModuleError as exc:   # the bag's scenario (or a --set) does not make a module: usage
            raise ReplayError(str(exc)) from exc
        self.capture = _Capture(module)
        self.host = ModuleHost(name, self.capture, plan.inputs[name], plan.outputs[name])
        self.types = {tp: plan.links[tp].type for tp in plan.outputs[name]}
        self.in_types = {tp: plan.links[tp].type for tp in plan.inputs[name]}
        self.name = name

    def start(self):
        pass

    def step(self, t_ns: int, index: int, ms, new_inputs: dict[str, list[bytes]]):
        from atlas_sim.recorder import serialize_canonical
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
            raise NodeFailed(f"{self.name} failed at step {index} (t = {t_ns / 1e9:.6f} s): "
                             f"{type(exc).__name__}: {exc}") from exc
        outs = {tp: [serialize_canonical(msg, self.types[tp])] for tp, msg in res.messages.items()
                if tp in self.types}
        extra = sorted(tp for tp in res.messages if tp not in self.types)
        if extra:
            raise NodeFailed(f"{self.name} at t = {t_ns / 1e9:.6f} s published {', '.join(extra)}, "
                             f"not outputs of its role")
        events = [serialize_canonical(ev, EVENT_TYPE) for ev in res.events]
        return outs, events

    def stop(self, reason: str = ""):
        pass


class CommandRunner:
    """A node process (CMD) in a ROS domain of its own; this process is its master and input publisher."""

    def __init__(self, scen, plan, name: str, command: list[str], run_dir: str,
                 handshake_timeout_s: float, watchdog_s: float):
        self.scen, self.plan, self.name, self.command = scen, plan, name, list(command)
        self.run_dir = os.path.abspath(run_dir)
        self.handshake_timeout_s, self.watchdog_s = handshake_timeout_s, watchdog_s
        self.launcher = None
        self.ctx = None
        self.lock = None
        self.received: dict[str, list[bytes]] = {}
        self.taken: dict[str, int] = {}
        self.old_signals = {}
        self.last_index = 0
        self.last_t = 0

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
        tail = self.log_tail()
        return NodeFailed(text + (f"\n  last lines of {self.log_path()}:\n{tail}" if tail else ""))

    def start(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node

        from atlas_sim.distributed import Launcher, Master, acquire_domain, make_executor_ctx, TRANSPORT
        from atlas_sim.node import msg_class
        from atlas_sim.qos import DATA_QOS
        from atlas_sim.scenario import canonical_yaml

        os.makedirs(os.path.join(self.run_dir, "logs"), exist_ok=True)
        launcher = self.launcher = Launcher(self.scen, self.run_dir)
        launcher.scen_file = os.path.join(self.run_dir, "scenario.yaml")
        with open(launcher.scen_file, "w") as fh:
            fh.write(canonical_yaml(self.scen))
        icd.write_vehicle_data(self.scen, self.run_dir)

        def on_signal(signum, _frame):
            launcher.interrupted = signal.Signals(signum).name

        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self.old_signals[s] = signal.signal(s, on_signal)
            except ValueError:
                pass
        domain, self.lock = acquire_domain()
        os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.master = Master(self.ctx)
        self.feeder = Node("atlas_replay", context=self.ctx)
        links, name = self.plan.links, self.name
        self.pubs = {tp: self.feeder.create_publisher(msg_class(links[tp].type), tp, DATA_QOS)
                     for tp in self.plan.inputs[name]}
        # as many subscriptions per output as a run has (consumers + recorder): a node waits for them
        self.expect = {tp: len(links[tp].consumers) + 1 for tp in self.plan.outputs[name]}
        self.expect[DONE_TOPIC] = 1
        self.subs = {}
        self.dummies = []
        for tp in (*self.plan.outputs[name], EVENTS_TOPIC):
            ty = EVENT_TYPE if tp == EVENTS_TOPIC else links[tp].type
            self.received[tp] = []
            self.taken[tp] = 0
            self.subs[tp] = self.feeder.create_subscription(msg_class(ty), tp, self._collector(tp), DATA_QOS, raw=True)
            for _ in range(self.expect.get(tp, 1) - 1):
                self.dummies.append(self.feeder.create_subscription(msg_class(ty), tp, lambda _d: None,
                                                                    DATA_QOS, raw=True))
        ex = launcher.ex = make_executor_ctx(self.ctx)
        ex.add_node(self.master)
        ex.add_node(self.feeder)
        env = launcher._env(domain, name)
        env["ATLAS_EXPECT_SUBSCRIBERS"] = json.dumps(self.expect)
        env.update(self.scen.module(name).env)
        try:
            launcher._start(name, self.command, env)
        except OSError as exc:
            raise NodeFailed(f"cannot start {' '.join(self.command)}: {exc}") from exc
        self._handshake()

    def _collector(self, topic):
        from atlas_sim.recorder import canonical_cdr
        ty = EVENT_TYPE if topic == EVENTS_TOPIC else self.plan.links[topic].type

        def cb(data):
            self.received[topic].append(canonical_cdr(ty, bytes(data)))
        return cb

    def _spin_until(self, cond, timeout_s: float, what: str) -> bool:
        from atlas_sim.distributed import RunAborted
        try:
            return self.launcher._spin_until(self.master, cond, timeout_s, what)
        except RunAborted as exc:
            raise self._fail(str(exc)) from exc

    def _handshake(self):
        from atlas_sim.recorder import type_hash
        name, master = self.name, self.master
        if not self._spin_until(lambda: name in master.registered, self.handshake_timeout_s, "during the handshake"):
            raise self._fail(f"handshake: no registration from {name} within {self.handshake_timeout_s:g} s")
        reg = master.registered[name]
        if reg.protocol != LOCKSTEP_PROTOCOL:
            raise self._fail(f"handshake: {name} speaks {reg.protocol!r}, the master {LOCKSTEP_PROTOCOL!r}")
        for topics, types, hashes, kind, want in (
                (reg.pub_topics, reg.pub_types, reg.pub_type_hashes, "publishes", self.plan.outputs[name]),
                (reg.sub_topics, reg.sub_types, reg.sub_type_hashes, "subscribes to", self.plan.inputs[name])):
            got = dict(zip(topics, zip(types, hashes)))
            for tp in want:
                if tp not in got:
                    raise self._fail(f"handshake: {name} does not declare that it {kind} {tp}")
                ty, h = got[tp]
                exp = self.plan.links[tp].type
                if ty != exp or h != type_hash(exp):
                    raise self._fail(f"handshake: {name} {kind} {tp} as {ty} ({h}), the run uses {exp} ({type_hash(exp)})")

        def matched():
            return (master.pub_step.get_subscription_count() >= 1 and master.count_publishers(DONE_TOPIC) >= 1
                    and all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                    and all(self.subs[tp].get_publisher_count() >= 1 for tp in self.plan.outputs[name]))

        if not self._spin_until(matched, self.handshake_timeout_s, "during the handshake"):
            raise self._fail(f"handshake: endpoints of {name} not matched within {self.handshake_timeout_s:g} s")

    def step(self, t_ns: int, index: int, ms, new_inputs: dict[str, list[bytes]]):
        from atlas_sim import lockstep
        for tp in sorted(new_inputs):
            ty = self.plan.links[tp].type
            for data in new_inputs[tp]:
                self.pubs[tp].publish(to_rclpy(data, ty))
        master, key = self.master, (self.name, index)
        self.last_index, self.last_t = index, t_ns
        master.pub_clock.publish(lockstep.clock_msg(t_ns))
        master.pub_step.publish(lockstep.step_msg(t_ns, index, [ms]))

        def over():
            d = master.dones.get(key)
            if d is None:
                return False
            if d.error:
                return True
            for tp, c in zip(d.output_topics, d.published_counts):
                if tp in self.received and len(self.received[tp]) < int(c):
                    return False
            return True

        at = f"at step {index} (t = {t_ns / 1e9:.6f} s)"
        if not self._spin_until(over, self.watchdog_s, at):
            if key in master.dones:
                d = master.dones[key]
                short = {tp: f"{len(self.received.get(tp, []))}/{int(c)}" for tp, c in
                         zip(d.output_topics, d.published_counts) if tp in self.received}
                raise self._fail(f"{self.name} reported step {index} done but its messages did not all arrive "
                                 f"within {self.watchdog_s:g} s: {short}")
            raise self._fail(f"{self.name} did not finish step {index} (t = {t_ns / 1e9:.6f} s) within the "
                             f"{self.watchdog_s:g} s watchdog")
        d = master.dones.pop(key)
        if d.error:
            raise self._fail(f"{self.name} failed at step {index} (t = {t_ns / 1e9:.6f} s): {d.error}")
        outs = {}
        for tp in self.plan.outputs[self.name]:
            new = self.received[tp][self.taken[tp]:]
            self.taken[tp] = len(self.received[tp])
            if new:
                outs[tp] = new
        events = self.received[EVENTS_TOPIC][self.taken[EVENTS_TOPIC]:]
        self.taken[EVENTS_TOPIC] = len(self.received[EVENTS_TOPIC])
        return outs, events

    def stop(self, reason: str = "replay over"):
        import rclpy

        from atlas_sim import lockstep
        try:
            if self.ctx is not None and self.launcher is not None and getattr(self.launcher, "ex", None) is not None:
                try:
                    self.master.pub_step.publish(lockstep.shutdown_msg(self.last_t, self.last_index + 1, reason, {}))
                    t0 = time.monotonic()
                    while time.monotonic() - t0 < 0.2:
                        self.launcher.ex.spin_once(timeout_sec=0.02)
                except Exception:  # noqa: BLE001 - stopping anyway
                    pass
        finally:
            try:
                if self.launcher is not None:
                    self.launcher.stop_all(grace_s=3.0)
            finally:
                if self.ctx is not None:
                    try:
                        self.feeder.destroy_node()
                        self.master.destroy_node()
                        if getattr(self.launcher, "ex", None) is not None:
                            self.launcher.ex.shutdown()
                    finally:
                        rclpy.try_shutdown(context=self.ctx)
                        self.ctx = None
                if self.lock is not None:
                    self.lock.close()
                    self.lock = None
                for s, h in self.old_signals.items():
                    signal.signal(s, h)
                self.old_signals = {}


# ----------------------------------------------------------------------------- replay
def replay(bag: str, node: str, command: str | list[str] | None = None, sets=(), seed: int | None = None,
           rtol: float = 0.0, atol: float = 0.0, ignore_events: bool = False, run_dir: str | None = None,
           handshake_timeout_s: float | None = None, watchdog_s: float | None = None,
           keep_going: bool = False) -> dict:
    """Replay ``node`` of the run in ``bag``; return the report (see ``main`` for its keys).

    Raises ReplayError (bag or usage) and NodeFailed (the node could not run).
    """
    from atlas_sim.scenario import _command
    from atlas_sim.schedule import Plan
    wall0 = time.perf_counter()
    rec = load_recording(bag)
    scen = scenario_of(rec, sets, seed)
    try:
        plan = Plan(scen)
    except ConfigError as exc:
        raise ReplayError(f"scenario of the bag refused: {exc}") from exc
    if node not in plan.modules:
        raise ReplayError(f"--node {node}: no such module in scenario {scen.name} "
                          f"(modules: {', '.join(plan.modules)})")
    in_topics, out_topics = plan.inputs[node], plan.outputs[node]
    for tp in (*in_topics, *out_topics):
        if tp not in rec.messages:
            raise ReplayError(f"{rec.path}: topic {tp} of {node} is not in the bag")
    types = {tp: plan.links[tp].type for tp in (*in_topics, *out_topics)}
    for tp, ty in types.items():
        if rec.types.get(tp) != ty:
            raise ReplayError(f"{rec.path}: {tp} is recorded as {rec.types.get(tp)}, the scenario says {ty}")
    rec_events = []
    if not ignore_events:
        for t, data in rec.messages.get(EVENTS_TOPIC, []):
            if decode(data, EVENT_TYPE).source == node:
                rec_events.append((t, data))

    tmp_dir = None
    if command is not None:
        try:
            cmd = list(_command(command, "--command"))
        except ConfigError as exc:
            raise ReplayError(str(exc)) from exc
        if run_dir is None:
            run_dir = tmp_dir = tempfile.mkdtemp(prefix=f"atlas-replay-{node}-")
        runner = CommandRunner(scen, plan, node, cmd, run_dir,
                               handshake_timeout_s or scen.handshake_timeout_s, watchdog_s or scen.watchdog_s)
    else:
        runner = InProcessRunner(scen, plan, node)

    report = {"bag": rec.path, "node": node, "command": command if command is None or isinstance(command, str)
              else " ".join(command), "scenario": scen.name, "seed": scen.seed, "recorded_mode":
              rec.metadata.get("atlas.mode", ""), "sets": list(sets), "rtol": rtol, "atol": atol,
              "diverged": False, "divergence": None, "divergences": 0, "steps": 0, "messages_compared": {},
              "events_compared": 0, "t_first_s": None, "t_last_s": None, "end": "", "run_dir": run_dir}
    delivered = {tp: 0 for tp in in_topics}
    taken = {tp: 0 for tp in out_topics}
    ev_taken = 0
    period = plan.modules[node].period_ns
    end = f"end of the recorded run (t = {rec.t_end_ns / 1e9:.6f} s)"
    first: Divergence | None = None
    n_div = 0

    def found(d: Divergence) -> bool:
        nonlocal first, n_div
        n_div += 1
        if first is None:
            first = d
        return not keep_going

    failed = None
    try:
        runner.start()
        stop = False
        for index, t in enumerate(plan.stops()):
            if t > rec.t_end_ns:
                break
            ms = next((s for s in plan.instant(t) if s.module == node), None)
            if ms is None:
                continue
            short = [f"{tp} ({len(rec.messages[tp])}/{c})" for tp, c in ms.input_counts if len(rec.messages[tp]) < c]
            short += [f"{tp} ({len(rec.messages[tp])}/{taken[tp] + 1})" for tp in sorted(ms.due_outputs)
                      if len(rec.messages[tp]) <= taken[tp]]
            if short:
                end = f"the bag ends before t = {t / 1e9:.6f} s: recorded messages short on {', '.join(short)}"
                break
            new_inputs = {}
            for tp, c in ms.input_counts:
                if c > delivered[tp]:
                    new_inputs[tp] = [d for _t, d in rec.messages[tp][delivered[tp]:c]]
                    delivered[tp] = c
            outs, events = runner.step(t, index, ms, new_inputs)
            report["steps"] += 1
            if report["t_first_s"] is None:
                report["t_first_s"] = t / 1e9
            report["t_last_s"] = t / 1e9
            for tp in sorted(set(out_topics) | set(outs)):
                got = outs.get(tp, [])
                want = 1 if tp in ms.due_outputs else 0
                if len(got) != want:
                    if found(Divergence(tp, t, "(message count)", f"{want} message(s)", f"{len(got)} message(s)")):
                        stop = True
                        break
                    taken[tp] += want
                    continue
                if not want:
                    continue
                rec_t, rec_data = rec.messages[tp][taken[tp]]
                taken[tp] += 1
                report["messages_compared"][tp] = report["messages_compared"].get(tp, 0) + 1
                d = compare(tp, types[tp], t, rec_data, got[0], rtol, atol)
                if d and found(d):
                    stop = True
                    break
            if stop:
                break
            if not ignore_events:
                for data in events:
                    if ev_taken >= len(rec_events):
                        ev = decode(data, EVENT_TYPE)
                        if found(Divergence(EVENTS_TOPIC, t, "(event)", "no further event",
                                            f"{ev.kind} {ev.detail_json}")):
                            stop = True
                        break
                    d = compare(EVENTS_TOPIC, EVENT_TYPE, t, rec_events[ev_taken][1], data, rtol, atol)
                    ev_taken += 1
                    report["events_compared"] += 1
                    if d and found(d):
                        stop = True
                        break
                if stop:
                    break
                # a recorded event that should have come by now (its stamp lies a period back)
                if ev_taken < len(rec_events) and rec_events[ev_taken][0] + period <= t:
                    ev = decode(rec_events[ev_taken][1], EVENT_TYPE)
                    ev_taken += 1
                    if found(Divergence(EVENTS_TOPIC, t, "(event)", f"{ev.kind} {ev.detail_json}",
                                        "no event")):
                        break
        report["end"] = end
    except NodeFailed as exc:
        failed = exc
    finally:
        try:
            runner.stop()
        finally:
            if tmp_dir is not None and failed is None:
                shutil.rmtree(tmp_dir, ignore_errors=True)
                report["run_dir"] = None
    if failed is not None:
        raise failed
    report["diverged"] = first is not None
    report["divergence"] = first.as_dict() if first else None
    report["divergences"] = n_div
    report["wall_s"] = round(time.perf_counter() - wall0, 3)
    report["text"] = first.text(node) if first else (
        f"no divergence: {node} matched the recording over {report['steps']} steps"
        + (f" (t = {report['t_first_s']:.3f} .. {report['t_last_s']:.3f} s)" if report["steps"] else "")
        + f", {sum(report['messages_compared'].values())} messages, {report['events_compared']} events; {end}")
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="./atlas replay",
        description="Re-run one node open-loop against the inputs recorded in a bag and report the first "
                    "divergence of its outputs. Exit 0: none; 1: diverged; 2: usage or bag error; "
                    "3: the node failed to run.")
    ap.add_argument("bag", help="the run's bag directory (or the run directory holding bag/)")
    ap.add_argument("--node", required=True, help="module to replay, e.g. gnc")
    ap.add_argument("--command", help="run this command as the node (a candidate), instead of the module class "
                                      "in-process")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change the bag's scenario before the replay (VALUE is YAML), e.g. "
                         "modules.gnc.params.command.throttle_max=0.9; repeatable")
    ap.add_argument("--seed", type=int, help="override the seed of the recorded scenario")
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance on float fields (default exact)")
    ap.add_argument("--atol", type=float, default=0.0, help="absolute tolerance on float fields (default exact)")
    ap.add_argument("--ignore-events", action="store_true", help="do not compare the node's /atlas/events")
    ap.add_argument("--keep-going", action="store_true", help="count every diverging message instead of "
                                                               "stopping at the first")
    ap.add_argument("--out", help="run directory of a --command replay (scenario, logs); default a temporary "
                                  "one, removed unless the node failed")
    ap.add_argument("--handshake-timeout", type=float, help="seconds (default: the scenario's)")
    ap.add_argument("--watchdog", type=float, help="seconds per step (default: the scenario's watchdog_s)")
    ap.add_argument("--json", help="also write the report as JSON to this file")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return EXIT_USAGE if exc.code else EXIT_SAME
    if args.rtol < 0 or args.atol < 0:
        print("atlas replay: --rtol and --atol must not be negative", file=sys.stderr)
        return EXIT_USAGE
    try:
        report = replay(args.bag, args.node, args.command, args.set, args.seed, args.rtol, args.atol,
                        args.ignore_events, args.out, args.handshake_timeout, args.watchdog, args.keep_going)
    except ReplayError as exc:
        print(f"atlas replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except NodeFailed as exc:
        print(f"atlas replay: the replayed node failed: {exc}", file=sys.stderr)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"node": args.node, "failed": str(exc)}, fh, indent=1)
        return EXIT_NODE_FAILED
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)
    who = f"{args.node} ({args.command})" if args.command else f"{args.node} (in-process)"
    print(f"atlas replay of {report['bag']} ({report['scenario']}, seed {report['seed']}, recorded "
          f"{report['recorded_mode'] or '?'}): {who}")
    print(f"  {report['text']}")
    if report["diverged"]:
        d = report["divergence"]
        print(f"  topic {d['topic']}  sim time {d['t_s']:.6f} s  field {d['field']}")
        print(f"  recorded {d['recorded']}")
        print(f"  replayed {d['replayed']}")
        if args.keep_going:
            print(f"  {report['divergences']} diverging messages over {report['steps']} steps")
    print(f"  wall {report['wall_s']:.2f} s")
    return EXIT_DIVERGED if report["diverged"] else EXIT_SAME


if __name__ == "__main__":
    raise SystemExit(main())
