"""Distributed mode: the launcher, the lockstep master and the process supervision.

``run_distributed`` starts one OS process per module (the scenario's command, or the
generic ``atlas_sim.node``) plus the recorder, in a ROS domain of its own, holds the
handshake, then steps every instant of the plan as one barrier: /clock and Step out,
one Done back from every due module. A node that dies, stalls past the watchdog or
reports an error ends the run with outcome ``aborted`` naming it and the step; the bag
is closed in every case and every process started is stopped.
"""
from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future

from atlas_sim import icd, lockstep
from atlas_core.interfaces import CLOCK_TOPIC, DONE_TOPIC, EVENTS_TOPIC, LOCKSTEP_PROTOCOL, REGISTER_TOPIC, STEP_TOPIC
from atlas_sim.node import msg_class
from atlas_sim.progress import Progress
from atlas_sim.qos import LOCKSTEP_QOS
from atlas_sim.recorder import RecordState, recorded_topics, recover, type_hash
from atlas_sim.scenario import canonical_yaml
from atlas_sim.schedule import Plan
from atlas_sim.summary import build_summary, save_run_files

RECORDER = "__recorder__"
DOMAIN_RANGE = range(11, 100)
LOCK_DIR = "/tmp/atlas-domains"
# Every process of a run is on this machine: shared-memory transport only (set
# FASTDDS_BUILTIN_TRANSPORTS yourself to override, e.g. UDPv4 for a node on another host).
TRANSPORT = "SHM"


class RunAborted(Exception):
    pass


def _die_with_parent():
    """In the child before exec: get SIGTERM if the launcher dies (even by SIGKILL), so that no
    node outlives its run; the recorder then still closes the bag."""
    import ctypes
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def acquire_domain():
    """Pick a free ROS domain id and hold its lock file for the run (runs side by side never share one)."""
    os.makedirs(LOCK_DIR, exist_ok=True)
    start = os.getpid() % len(DOMAIN_RANGE)
    for k in range(len(DOMAIN_RANGE)):
        dom = DOMAIN_RANGE[(start + k) % len(DOMAIN_RANGE)]
        fh = open(os.path.join(LOCK_DIR, f"{dom}.lock"), "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return dom, fh
        except OSError:
            fh.close()
    raise RunAborted("no free ROS domain id for an isolated run (all of 11..99 are in use)")


class Master(Node):
    def __init__(self, context):
        super().__init__("atlas_master", context=context)
        self.pub_step = self.create_publisher(msg_class("atlas_msgs/msg/Step"), STEP_TOPIC, LOCKSTEP_QOS)
        # /clock is recorded: the same depth as every recorded topic, so a busy recorder loses none
        self.pub_clock = self.create_publisher(msg_class("rosgraph_msgs/msg/Clock"), CLOCK_TOPIC, LOCKSTEP_QOS)
        self.sub_done = self.create_subscription(msg_class("atlas_msgs/msg/Done"), DONE_TOPIC, self.on_done,
                                                 LOCKSTEP_QOS)
        self.sub_reg = self.create_subscription(msg_class("atlas_msgs/msg/Register"), REGISTER_TOPIC,
                                                self.on_register, LOCKSTEP_QOS)
        self.waiter = None       # (condition, future) the lockstep loop is waiting on
        self.registered = {}
        self.dones = {}
        self.n_dones = 0
        self.published = {}     # module -> {topic: cumulative count}
        self.compute_ns = {}
        self.per_step = {}

    def _check(self):
        w = self.waiter
        if w is not None and not w[1].done() and w[0]():
            w[1].set_result(True)

    def on_register(self, msg):
        self.registered[msg.module] = msg
        self._check()

    def on_done(self, msg):
        self.dones[(msg.module, msg.index)] = msg
        if msg.module == RECORDER:         # the recorder's drain confirmation (drain_msg)
            self._check()
            return
        self.n_dones += 1
        self.published[msg.module] = dict(zip(msg.output_topics, [int(c) for c in msg.published_counts]))
        self.compute_ns[msg.module] = self.compute_ns.get(msg.module, 0) + int(msg.compute_ns)
        per = self.per_step.setdefault(msg.module, {"t_ns": [], "compute_ns": []})
        per["t_ns"].append(int(msg.t_ns))
        per["compute_ns"].append(int(msg.compute_ns))
        self._check()


class Launcher:
    def __init__(self, scen, out_dir: str, progress: bool = False):
        self.scen = scen
        self.plan = Plan(scen)
        self.out_dir = os.path.abspath(out_dir)
        self.progress = progress
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = {}
        self.interrupted = None

    # -- processes --------------------------------------------------------------------
    def _env(self, domain: int, name: str) -> dict:
        env = dict(os.environ)
        env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
        if env["FASTDDS_BUILTIN_TRANSPORTS"] != "SHM":
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"   # SHM is local by nature
        env.update({"ROS_DOMAIN_ID": str(domain),
                    "ATLAS_SCENARIO": self.scen_file, "ATLAS_SEED": str(self.scen.seed), "ATLAS_MODULE": name,
                    "ATLAS_RUN_DIR": self.out_dir, "PYTHONUNBUFFERED": "1",
                    icd.ENV_VAR: os.path.join(self.out_dir, icd.FILE_NAME)})
        env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
        return env

    def _start(self, name: str, cmd: list[str], env: dict) -> None:
        log = open(os.path.join(self.out_dir, "logs", f"{name.strip('_')}.log"), "w")
        self.logs[name] = log
        log.write(f"# {' '.join(cmd)}\n")
        log.flush()
        self.procs[name] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True,
                                            preexec_fn=_die_with_parent,
                                            cwd=os.environ.get("ATLAS_ROOT", os.getcwd()))

    def start_all(self, domain: int) -> None:
        py = sys.executable
        self._start(RECORDER, [py, "-m", "atlas_sim.recorder_node", "--scenario", self.scen_file,
                               "--out", self.out_dir, "--seed", str(self.scen.seed)], self._env(domain, RECORDER))
        for m in self.scen.modules:
            cmd = list(m.command) if m.command else [py, "-m", "atlas_sim.node", "--scenario", self.scen_file,
                                                     "--module", m.name, "--seed", str(self.scen.seed)]
            env = self._env(domain, m.name)
            expect = {tp: len(self.plan.links[tp].consumers) + 1 for tp in self.plan.outputs[m.name]}
            expect[DONE_TOPIC] = 2        # the master and the recorder
            env["ATLAS_EXPECT_SUBSCRIBERS"] = json.dumps(expect)
            env.update(m.env)
            self._start(m.name, cmd, env)

    def dead(self):
        for name, p in self.procs.items():
            rc = p.poll()
            if rc is not None:
                return name, rc
        return None

    def stop_all(self, grace_s: float = 3.0) -> None:
        deadline = time.monotonic() + grace_s
        for name, p in self.procs.items():
            while p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 2.0
        for p in self.procs.values():
            while p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        for log in self.logs.values():
            log.close()

    @staticmethod
    def _exit_text(rc: int) -> str:
        return f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit status {rc}"

    # -- lockstep ---------------------------------------------------------------------
    def _spin_until(self, master, cond, timeout_s: float, what: str, check_procs=True):
        """Spin until cond() holds (checked in the callbacks, and every 50 ms for graph conditions),
        watching the processes, the signals and the timeout."""
        t0 = time.monotonic()
        last_poll = 0.0
        fut = Future()
        master.waiter = (cond, fut)
        while True:
            if cond():
                master.waiter = None
                return True
            self.ex.spin_once(timeout_sec=0.05)
            if fut.done():
                master.waiter = None
                return True
            now = time.monotonic()
            if self.interrupted:
                raise RunAborted(f"interrupted by {self.interrupted} {what}")
            if check_procs and now - last_poll > 0.05:
                last_poll = now
                d = self.dead()
                if d:
                    raise RunAborted(f"node {d[0]} died ({self._exit_text(d[1])}) {what}; "
                                     f"see logs/{d[0].strip('_')}.log")
            if now - t0 > timeout_s:
                return False
        return True

    def _collect(self, master: Master, need, watch, watchdog: float):
        """Wait for the Done of every key in ``need`` (aborting at once on an error in any key
        of ``watch``), consume them and return (outcome, reason) of a terminal event or None."""
        def over():
            got = [master.dones[k] for k in watch if k in master.dones]
            return all(k in master.dones for k in need) or any(d.error for d in got)

        if need:
            k0 = need[-1]
            if not self._spin_until(master, over, watchdog, f"at step {k0[1]}"):
                late = [k for k in need if k not in master.dones]
                raise RunAborted(f"node {', '.join(k[0] for k in late)} did not finish step {late[0][1]} "
                                 f"within the {watchdog:g} s watchdog")
        for k in watch:
            d = master.dones.get(k)
            if d is not None and d.error:
                raise RunAborted(f"node {k[0]} failed at step {k[1]} (t = {d.t_ns / 1e9:.6f} s): {d.error}")
        terminate = None
        for k in need:
            d = master.dones.pop(k)
            if d.terminate and terminate is None:
                terminate = (d.outcome or "terminated", f"terminal event from {k[0]}")
        return terminate

    def handshake(self, master: Master) -> None:
        names = [m.name for m in self.scen.modules] + [RECORDER]

        def all_registered():
            return all(n in master.registered for n in names)

        if not self._spin_until(master, all_registered, self.scen.handshake_timeout_s, "during the handshake"):
            missing = [n for n in names if n not in master.registered]
            raise RunAborted(f"handshake: no registration from {', '.join(missing)} within "
                             f"{self.scen.handshake_timeout_s:g} s")
        for name in names:
            reg = master.registered[name]
            if reg.protocol != LOCKSTEP_PROTOCOL:
                raise RunAborted(f"handshake: {name} speaks {reg.protocol!r}, the master {LOCKSTEP_PROTOCOL!r}")
            if name == RECORDER:
                continue
            for topics, types, hashes, kind, want in (
                    (reg.pub_topics, reg.pub_types, reg.pub_type_hashes, "publishes", self.plan.outputs[name]),
                    (reg.sub_topics, reg.sub_types, reg.sub_type_hashes, "subscribes to", self.plan.inputs[name])):
                got = dict(zip(topics, zip(types, hashes)))
                for tp in want:
                    if tp not in got:
                        raise RunAborted(f"handshake: {name} does not declare that it {kind} {tp}")
                    ty, h = got[tp]
                    exp_type = self.plan.links[tp].type
                    if ty != exp_type or h != type_hash(exp_type):
                        raise RunAborted(f"handshake: {name} {kind} {tp} as {ty} ({h}), the run uses "
                                         f"{exp_type} ({type_hash(exp_type)})")
        n_mod = len(self.scen.modules)

        def matched():
            if master.pub_step.get_subscription_count() < n_mod + 1 or master.pub_clock.get_subscription_count() < 1:
                return False
            if master.count_publishers(DONE_TOPIC) < n_mod:
                return False
            for l in self.scen.links:
                if master.count_publishers(l.topic) < 1 or master.count_subscribers(l.topic) < len(l.consumers) + 1:
                    return False
            return True

        if not self._spin_until(master, matched, self.scen.handshake_timeout_s, "during the handshake"):
            bad = [l.topic for l in self.scen.links
                   if master.count_publishers(l.topic) < 1 or master.count_subscribers(l.topic) < len(l.consumers) + 1]
            raise RunAborted(f"handshake: subscriptions not matched within {self.scen.handshake_timeout_s:g} s: "
                             f"{', '.join(bad) or STEP_TOPIC}")

    def run(self) -> dict:
        wall0 = time.perf_counter()
        os.makedirs(os.path.join(self.out_dir, "logs"), exist_ok=True)
        self.scen_file = os.path.join(self.out_dir, "scenario.yaml")
        with open(self.scen_file, "w") as fh:
            fh.write(canonical_yaml(self.scen))
        icd.write_vehicle_data(self.scen, self.out_dir)
        domain, lock = acquire_domain()
        old = {}

        def on_signal(signum, _frame):
            self.interrupted = signal.Signals(signum).name

        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                old[s] = signal.signal(s, on_signal)
            except ValueError:
                pass
        os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        master = Master(ctx)
        ex = self.ex = make_executor_ctx(ctx)
        ex.add_node(master)
        outcome, reason, t_end, index, n_steps = "timeout", f"t_max_s = {self.scen.t_max_ns / 1e9:g} s reached", 0, 0, 0
        prog = Progress(self.scen.t_max_ns, enabled=self.progress)
        lockstep_wall = 0.0
        try:
            self.start_all(domain)
            self.handshake(master)
            t_loop0 = time.perf_counter()
            plan = self.plan
            watchdog = self.scen.watchdog_s
            # Pipelined barrier: Step k+1 goes out as soon as instant k-1 is complete and the
            # first module of the order (DKE, the only one that may end a run) has done k.
            # The nodes queue it and step when their inputs arrive, so the chain of the next
            # instant starts without a round trip through the master; no instant past a
            # terminal event is ever started.
            first = min(plan.modules, key=lambda n: plan.order[n])
            prev = []            # keys of the previous instant not yet processed
            for index, t in enumerate(plan.stops()):
                t_end = t
                steps = plan.instant(t)
                master.pub_clock.publish(lockstep.clock_msg(t))
                master.pub_step.publish(lockstep.step_msg(t, index, steps))
                n_steps += 1
                keys = [(s.module, index) for s in steps]
                need = prev + [k for k in keys if k[0] == first]
                terminate = self._collect(master, need, keys + prev, watchdog)
                prev = [k for k in keys if k[0] != first]
                prog.update(t)
                if terminate:
                    self._collect(master, prev, prev, watchdog)
                    prev = []
                    outcome, reason = terminate
                    break
            self._collect(master, prev, prev, watchdog)
            lockstep_wall = time.perf_counter() - t_loop0
        except RunAborted as exc:
            outcome, reason = "aborted", str(exc)
        finally:
            prog.finish()
            try:
                expected = {CLOCK_TOPIC: n_steps}
                for counts in master.published.values():
                    for tp, c in counts.items():
                        expected[tp] = expected.get(tp, 0) + c
                # the recorder confirms that it holds every message published before any node
                # is told to stop (a node may leave at once, its unacknowledged samples with it)
                if self.procs.get(RECORDER) is not None and self.procs[RECORDER].poll() is None:
                    master.pub_step.publish(lockstep.drain_msg(t_end, index + 1, expected))
                    try:
                        self._spin_until(master, lambda: (RECORDER, index + 1) in master.dones,
                                         self.scen.watchdog_s, "while the recorder drains", check_procs=False)
                    except RunAborted:
                        pass
                master.pub_step.publish(lockstep.shutdown_msg(t_end, index + 1, reason, expected))
                rec = self.procs.get(RECORDER)
                deadline = time.monotonic() + 15.0
                while rec is not None and rec.poll() is None and time.monotonic() < deadline:
                    ex.spin_once(timeout_sec=0.02)
            finally:
                self.stop_all()
                master.destroy_node()
                ex.shutdown()
                rclpy.shutdown(context=ctx)
                lock.close()
                for s, h in old.items():
                    signal.signal(s, h)
        wall = time.perf_counter() - wall0
        rec_path = os.path.join(self.out_dir, "record.json")
        state = None
        if os.path.exists(rec_path):
            state = RecordState.load(rec_path)
        else:
            try:   # the recorder died: what its bag holds, repaired
                state = recover(os.path.join(self.out_dir, "bag"), recorded_topics(self.scen))
            except Exception as exc:  # noqa: BLE001 - say why, write the summary anyway
                reason = (reason + "; " if reason else "") + f"bag not recoverable: {exc}"
        if state is None:
            outcome = "aborted"
            reason = (reason + "; " if reason else "") + "the recorder left no record (see logs/recorder.log)"
            summary = {"outcome": outcome, "reason": reason, "t_end_s": t_end / 1e9, "wall_s": wall,
                       "mode": "distributed", "seed": self.scen.seed, "scenario": self.scen.name,
                       "messages": {}, "digest": "", "touchdown": None, "nav_error": None}
        else:
            compute = {n: v / 1e9 for n, v in master.compute_ns.items()}
            extra = {"bag": os.path.join(self.out_dir, "bag"), "domain_id": domain,
                     "compute_s": {n: round(v, 4) for n, v in compute.items()},
                     "lockstep_overhead_s": round(max(lockstep_wall - sum(compute.values()), 0.0), 4),
                     "lockstep_wall_s": round(lockstep_wall, 4), "stops": n_steps,
                     "lost": state.lost}
            if state.recovered is not None:
                extra["recovered"] = state.recovered
                if outcome != "aborted":
                    outcome, reason = "aborted", "the recorder left no record (see logs/recorder.log); bag repaired"
            if state.error:
                outcome, reason = "aborted", state.error
            if state.lost and outcome != "aborted":
                outcome, reason = "aborted", f"recorder is missing messages: {state.lost}"
            summary = build_summary(state, self.scen, "distributed", outcome, reason, t_end, wall, extra=extra)
        save_run_files(self.out_dir, summary, master.per_step)
        return summary


def make_executor_ctx(ctx):
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=ctx)
    except ImportError:  # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=ctx)


def run_distributed(scen, out_dir: str, progress: bool = False) -> dict:
    return Launcher(scen, out_dir, progress).run()
