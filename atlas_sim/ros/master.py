"""The lockstep master: one implementation for distributed runs, hybrid runs and replay.

Purpose
    Own a run's ROS domain, start and supervise the node processes, hold the handshake
    (registration, interface check, endpoint matching), send each Step, take every Done
    and check it against the plan, blame the node that breaks the protocol, dies or
    stalls, and stop everything at the end. The callers (``distributed``, ``hybrid``,
    ``replay``) own the order of the instants and what happens between them.

How
    No executor: one rcl wait set over the master's subscriptions (Done and Register,
    plus any subscription a caller adds), waited on with a 50 ms limit, so that the
    processes, the signals and the watchdog are looked at every 50 ms in every phase.
    Steps and /clock are published as CDR bytes (``lockstep.encode_step``, the Clock encoder
    of ``atlas_io.cdr``), and Dones and Registers are taken as bytes and decoded with the
    same generated codecs (``lockstep.decode_done``).

    A node process is exec'd (``Processes.start``) or, for a generic atlas node, forked from
    the launcher (``Processes.fork``) once the launcher has imported the node's packages and
    loaded its kernels and before any DDS participant of its own exists (``can_fork``): the
    child then starts without the interpreter's start, the imports and the kernels' loading.
    Either way its pid goes to ``logs/<name>.pid``. Every process counts its DDS calls and
    reads its CPU and context switches (``atlas_sim.ros.usage``).

Timeouts (the figures atlas_msgs/LOCKSTEP.md states)
    - registration and endpoint matching: the scenario's ``handshake_timeout_s`` (60 s);
    - every awaited Done: the scenario's ``watchdog_s`` (5 s);
    - a process that exits is noticed within POLL_S (50 ms) in every phase;
    - at the end: SETTLE_S before the shutdown Step of a distributed run (DDS repairs a
      missed sample while every writer is alive); the recorder gets RECORDER_WAIT_S to close the bag, then every node
      GRACE_S (ABORT_GRACE_S after an abort) to exit by itself, then SIGTERM, and
      KILL_AFTER_S later SIGKILL. A run that ends before its first Step sends SIGTERM at
      once (nothing is owed to the bag yet).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from collections import deque

import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from atlas_core.interfaces import (
    CLOCK_TOPIC,
    DONE_TOPIC,
    EVENTS_TOPIC,
    LOCKSTEP_PROTOCOL,
    REGISTER_TOPIC,
    ROLES_MAY_END,
    STEP_TOPIC,
)
from atlas_sim.run import icd
from atlas_sim.ros import lockstep
from atlas_sim.ros.lockstep import RECORDER, ProtocolError, at
from atlas_sim.ros.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.ros.usage import Usage
from atlas_io import cdr
from atlas_io.cdr import ros_class
from atlas_io import messages

DOMAIN_RANGE = range(11, 100)
LOCK_DIR = "/tmp/atlas-domains"
# Every process of a run is on this machine: shared-memory transport only (set
# FASTDDS_BUILTIN_TRANSPORTS yourself to override, e.g. UDPv4 for a node on another host).
TRANSPORT = "SHM"
FASTDDS_PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fastdds.xml")
POLL_S = 0.05
GRACE_S = 2.0
ABORT_GRACE_S = 0.5
KILL_AFTER_S = 2.0
RECORDER_WAIT_S = 10.0
SETTLE_S = 0.25


_dds_started = False  # this process has run a DDS participant (its state outlives the participant)


def can_fork() -> bool:
    """Whether a node may be forked from this process: only while it has never run DDS itself
    (Fast DDS keeps process-wide state after its participants are gone, which a forked child
    must not inherit); otherwise the node is exec'd."""
    return not _dds_started and not rclpy.ok()


class RunAborted(Exception):
    """The run cannot go on; the text names the node, the step and the cause."""


def acquire_domain(domains: range = DOMAIN_RANGE):
    """Pick a free ROS domain id among ``domains`` and hold its lock file for the run (runs side
    by side never share one)."""
    os.makedirs(LOCK_DIR, exist_ok=True)
    start = os.getpid() % len(domains)
    for k in range(len(domains)):
        dom = domains[(start + k) % len(domains)]
        fh = open(os.path.join(LOCK_DIR, f"{dom}.lock"), "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return dom, fh
        except OSError:
            fh.close()
    raise RunAborted(
        f"no free ROS domain id for an isolated run (all of {domains.start}..{domains.stop - 1} are in use)"
    )


def die_with_parent():
    """In the child before exec: get SIGTERM if the master dies (even by SIGKILL), so that no
    node outlives its run; the recorder then still closes the bag."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


_encode_clock = cdr.encoder("rosgraph_msgs/msg/Clock")
_decode_register = cdr.decoder("atlas_msgs/msg/Register")


def set_title(title: str) -> None:
    """Name this process (``ps -o comm``, top) ``title`` (at most 15 bytes are kept)."""
    import ctypes

    PR_SET_NAME = 15
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_NAME, title.encode()[:15], 0, 0, 0)


class Forked:
    """A child forked from this process (a generic atlas node), supervised like a ``Popen``."""

    def __init__(self, pid: int):
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self) -> int:
        if self.returncode is None:
            _pid, status = os.waitpid(self.pid, 0)
            self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode


def _forked_child(log_fd: int, env: dict, cwd: str, title: str, main, argv) -> None:
    """In a forked child: become the process ``python -m ...`` would be (own session, SIGTERM at
    the master's death, output to its log, the run's environment), run ``main(argv)``, exit."""
    rc = 1
    try:
        os.setsid()
        die_with_parent()
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_DFL)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log_fd, 1)
        os.dup2(log_fd, 2)
        # the parent's sys.stdout may be anything (a test runner's capture): the log's, line by line
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
        sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
        os.environ.clear()
        os.environ.update(env)
        os.chdir(cwd)
        set_title(title)
        rc = main(argv) or 0
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - the log says why, the master sees the exit status
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)


def exit_text(rc: int) -> str:
    return f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit status {rc}"


def expected_subscribers(plan, name: str, consumers_of=None) -> dict[str, int]:
    """ATLAS_EXPECT_SUBSCRIBERS of a module: per output topic its consumers plus the recorder,
    1 on /atlas/events (the recorder) and 1 on the Done topic (the master; the recorder of a
    distributed run has the event counts from the Steps). ``consumers_of`` given (hybrid and
    replay): the consumers of a topic in the master's process."""
    expect = {
        tp: (len(plan.links[tp].consumers) if consumers_of is None else consumers_of(tp)) + 1
        for tp in plan.outputs[name]
    }
    expect[EVENTS_TOPIC] = 1
    expect[DONE_TOPIC] = 1
    return expect


class Processes:
    """The OS processes of a run: environment, logs, supervision, stop."""

    def __init__(self, out_dir: str, scen_file: str, seed: int):
        self.out_dir, self.scen_file, self.seed = out_dir, scen_file, seed
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = {}
        os.makedirs(os.path.join(out_dir, "logs"), exist_ok=True)

    def env(self, domain: int, name: str) -> dict:
        env = dict(os.environ)
        env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", FASTDDS_PROFILE)
        env.update(
            {
                "ROS_DOMAIN_ID": str(domain),
                "ATLAS_SCENARIO": self.scen_file,
                "ATLAS_SEED": str(self.seed),
                "ATLAS_MODULE": name,
                "ATLAS_RUN_DIR": self.out_dir,
                "PYTHONUNBUFFERED": "1",
                icd.ENV_VAR: os.path.join(self.out_dir, icd.FILE_NAME),
            }
        )
        env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
        return env

    @staticmethod
    def log_name(name: str) -> str:
        return f"logs/{name.strip('_')}.log"

    def _open_log(self, name: str, header: str):
        """The process's log file, its first line ``# <header>`` (how it was started)."""
        log = open(os.path.join(self.out_dir, self.log_name(name)), "w")  # noqa: SIM115 - closed by stop_all
        self.logs[name] = log
        log.write(f"# {header}\n")
        log.flush()
        return log

    def _write_pid(self, name: str) -> None:
        with open(os.path.join(self.out_dir, "logs", f"{name.strip('_')}.pid"), "w") as fh:
            fh.write(f"{self.procs[name].pid}\n")

    def fork(self, name: str, cmd: list[str], env: dict, main, argv: list[str]) -> None:
        """Start ``cmd`` (``python -m PACKAGE ARGS``) as a child forked from this process, which
        has imported and loaded what the child needs: ``main(argv)`` runs in the child as it
        would after exec (same session, environment, log and exit status), without paying the
        interpreter's start, the imports and the kernels' loading again. Call before this
        process starts its own DDS participant (a forked child must not inherit one)."""
        log = self._open_log(name, f"{' '.join(cmd)} (forked)")
        sys.stdout.flush()
        sys.stderr.flush()
        cwd = os.environ.get("ATLAS_ROOT", os.getcwd())
        try:
            pid = os.fork()
        except OSError as exc:
            raise RunAborted(f"node {name}: cannot start {' '.join(cmd)}: {exc}") from exc
        if pid == 0:
            _forked_child(log.fileno(), env, cwd, f"atlas-{name.strip('_')}", main, argv)
        self.procs[name] = Forked(pid)
        self._write_pid(name)

    def start(self, name: str, cmd: list[str], env: dict) -> None:
        log = self._open_log(name, " ".join(cmd))
        try:
            self.procs[name] = subprocess.Popen(
                cmd,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                preexec_fn=die_with_parent,
                cwd=os.environ.get("ATLAS_ROOT", os.getcwd()),
            )
        except OSError as exc:
            raise RunAborted(f"node {name}: cannot start {' '.join(cmd)}: {exc}") from exc
        self._write_pid(name)

    def dead(self):
        for name, p in self.procs.items():
            rc = p.poll()
            if rc is not None:
                return name, rc
        return None

    def wait_exit(self, names, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for n in names:
            p = self.procs.get(n)
            while p is not None and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.01)

    def _signal_alive(self, sig) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass

    def stop_all(self, grace_s: float = GRACE_S) -> None:
        """Every process gets ``grace_s`` to exit by itself, then SIGTERM, then SIGKILL."""
        self.wait_exit(list(self.procs), grace_s)
        self._signal_alive(signal.SIGTERM)
        self.wait_exit(list(self.procs), KILL_AFTER_S)
        self._signal_alive(signal.SIGKILL)
        for p in self.procs.values():
            p.wait()
        for log in self.logs.values():
            log.close()


class LockstepMaster:
    """The master of one run: domain, processes, handshake, Steps and checked Dones.

    Use as a context manager; ``with LockstepMaster(plan, out_dir) as m: ...`` leaves the
    domain, the signal handlers and every process as they were before.
    """

    def __init__(self, plan, out_dir: str, scen_file: str, defer_dds: bool = False):
        """``defer_dds``: entering holds the domain only; the caller calls ``open()`` once it has
        forked its node processes (a forked child must not inherit a DDS participant)."""
        self.defer_dds = defer_dds
        self.node = None
        self.plan = plan
        self.scen = plan.scen
        self.out_dir = out_dir
        self.procs = Processes(out_dir, scen_file, self.scen.seed)
        self.interrupted = None
        self.failure: str | None = None  # set by a callback; raised by the wait loop
        self.abort_wall_time = None  # time.time() when the run was found broken
        self.watch_wall_time = None  # time.time() when the master's participant was up (it watches from then)
        self.stalled = False  # the run ended on the watchdog
        self.registered = {}
        self.dones = {}  # (module, index) -> DoneInfo, not yet consumed
        self.terminal_index = None  # the instant of the first terminal event collected
        self.last_t_ns = 0  # the instant of the last Step sent
        self.outstanding = {}  # (module, index) -> t_ns: Steps sent, Done not yet in
        self.last_done = {}  # module -> index of its last Done
        self.published = {}  # module -> {topic: cumulative count} (last Done)
        self.compute_ns = {}
        self.per_step = {}
        self.events_seen: dict[str, deque] = {}  # module -> (index, cumulative events) of its Dones
        self.events_upto: dict[str, int] = {}
        self.n_steps = 0
        self.grace_s = GRACE_S
        self.first = min(plan.modules, key=lambda n: plan.order[n])
        self.may_end = {self.first} | {n for n, m in plan.modules.items() if m.role in ROLES_MAY_END}
        self.counts_at: dict[str, deque] = {}  # module -> its last Dones' (index, cumulative counts)
        self._subs = []  # (subscription, callback, raw)
        self._old_signals = {}
        self.usage = Usage("master")
        self._clock_readers = 0

    # -- life cycle -------------------------------------------------------------------
    def __enter__(self):
        def on_signal(signum, _frame):
            self.interrupted = signal.Signals(signum).name

        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old_signals[s] = signal.signal(s, on_signal)
            except ValueError:  # not the main thread
                pass
        self.domain, self._lock = acquire_domain()
        os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
        os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", FASTDDS_PROFILE)
        if not self.defer_dds:
            self.open()
        return self

    def open(self) -> None:
        """The master's own DDS participant: its node, the Step and /clock publishers, the Done
        and Register subscriptions."""
        global _dds_started
        _dds_started = True
        self.ctx = Context()
        rclpy.init(
            context=self.ctx, domain_id=self.domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
        )
        self.node = Node("atlas_master", context=self.ctx)
        self.pub_step = self.node.create_publisher(ros_class("atlas_msgs/msg/Step"), STEP_TOPIC, LOCKSTEP_QOS)
        # KEEP_ALL like the data topics: the recorder records every instant's /clock, and a
        # writer that keeps only the last 10 drops samples a lagging recorder has not taken yet
        self.pub_clock = self.node.create_publisher(ros_class("rosgraph_msgs/msg/Clock"), CLOCK_TOPIC, DATA_QOS)
        self.sub_done = self.subscribe("atlas_msgs/msg/Done", DONE_TOPIC, self._on_done, raw=True)
        self.sub_reg = self.subscribe("atlas_msgs/msg/Register", REGISTER_TOPIC, self._on_register, raw=True)
        self.watch_wall_time = time.time()

    def __exit__(self, *exc):
        try:
            self.procs.stop_all(self.grace_s)
        finally:
            try:
                if self.node is not None:
                    self.node.destroy_node()
            finally:
                if self.node is not None:
                    rclpy.try_shutdown(context=self.ctx)
                self._lock.close()
                for s, h in self._old_signals.items():
                    signal.signal(s, h)
        return False

    def subscribe(self, type_name: str, topic: str, callback, raw: bool, qos=LOCKSTEP_QOS):
        """A subscription of the master's node, taken in the wait loop (raw: callback gets bytes)."""
        sub = self.node.create_subscription(ros_class(type_name), topic, lambda _m: None, qos, raw=raw)
        self._subs.append((sub, callback, raw))
        self._ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self.ctx.handle)
        return sub

    def start(self, name: str, cmd: list[str], env_extra: dict, main=None, argv=None) -> None:
        """Start a node process: ``cmd`` exec'd, or with ``main`` forked (``Processes.fork``)."""
        env = self.procs.env(self.domain, name)
        env.update(env_extra)
        if main is not None:
            self.procs.fork(name, cmd, env, main, argv)
        else:
            self.procs.start(name, cmd, env)

    # -- the wait loop ----------------------------------------------------------------
    def spin_once(self, timeout_s: float) -> None:
        """Wait up to timeout_s for messages and take every one that is there."""
        ws = self._ws
        ws.clear_entities()
        for sub, _cb, _raw in self._subs:
            ws.add_subscription(sub.handle)
        ws.wait(int(timeout_s * 1e9))
        ready = ws.get_ready_entities("subscription")
        usage = self.usage
        usage.wakes += 1
        if not ready:
            return
        for sub, cb, raw in self._subs:
            if sub.handle.pointer in ready:
                h, ty = sub.handle, sub.msg_type
                while True:
                    got = h.take_message(ty, raw)
                    if got is None:
                        break
                    usage.takes += 1
                    cb(got[0])

    def wait_until(self, cond, timeout_s: float, what: str) -> bool:
        """Take messages until cond() holds (True) or timeout_s passes (False). Raises RunAborted on a
        protocol breach seen in a callback, a process exit or a signal, within POLL_S."""
        try:
            return self._wait_until(cond, timeout_s, what)
        except RunAborted:
            self.abort_wall_time = time.time()
            raise

    def _wait_until(self, cond, timeout_s: float, what: str) -> bool:
        t0 = time.monotonic()
        next_poll = t0
        while True:
            if self.failure:
                raise RunAborted(self.failure)
            if cond():
                return True
            now = time.monotonic()
            if self.interrupted:
                raise RunAborted(f"interrupted by {self.interrupted} {what}")
            if now >= next_poll:
                next_poll = now + POLL_S
                d = self.procs.dead()
                if d:
                    raise RunAborted(self._death_text(*d, what))
            if now - t0 > timeout_s:
                return False
            self.spin_once(min(POLL_S, max(next_poll - now, 0.001)))

    def _death_text(self, name: str, rc: int, what: str) -> str:
        mine = sorted((k[1], t) for k, t in self.outstanding.items() if k[0] == name)
        if mine:
            index, t = mine[0]
            due = sorted(self._due_outputs(name, t))
            when = f"during {at(index, t)}" + (f", before reporting its due outputs {', '.join(due)}" if due else "")
        elif name in self.last_done:
            when = f"after its Done of step {self.last_done[name]}"
        elif name in self.registered:
            when = "after registering, before its first step"
        else:
            when = "before registering"
        return (
            f"node {name.strip('_') if name == RECORDER else name} died ({exit_text(rc)}) {when}; "
            f"see {Processes.log_name(name)}"
        )

    def _due_outputs(self, name: str, t_ns: int):
        return [tp for tp in self.plan.outputs.get(name, ()) if self.plan.link_due(tp, t_ns)]

    # -- callbacks --------------------------------------------------------------------
    def _on_register(self, data) -> None:
        try:
            msg = _decode_register(data)
        except ValueError as exc:
            self.failure = f"a Register could not be decoded: {exc}"
            return
        self.registered[msg.module] = msg

    def _on_done(self, data) -> None:
        if self.failure:
            return
        try:
            d = lockstep.decode_done(data)
        except ValueError as exc:
            self.failure = f"a Done could not be decoded: {exc}"
            return
        key = (d.module, d.index)
        t = self.outstanding.pop(key, None)
        if t is None:
            self.failure = (
                f"node {d.module} sent a Done for step {d.index} (t_ns = {d.t_ns}), "
                f"a step it was not due at or had already reported"
            )
            return
        if d.error:
            self.failure = f"node {d.module} failed at {at(d.index, t)}: {d.error}"
            return
        try:
            lockstep.check_done(self.plan, d, t)
            if d.terminate and d.module not in self.may_end:
                raise ProtocolError(
                    f"node {d.module} at {at(d.index, t)}: only {', '.join(sorted(self.may_end))} may end a run "
                    f"(terminate = true in its Done)"
                )
        except ProtocolError as exc:
            self.failure = str(exc)
            return
        self.dones[key] = d
        self.events_seen.setdefault(d.module, deque()).append((d.index, d.counts.get(EVENTS_TOPIC, 0)))
        self.last_done[d.module] = d.index
        self.published[d.module] = d.counts
        self.counts_at.setdefault(d.module, deque(maxlen=8)).append((d.index, d.counts))
        self.compute_ns[d.module] = self.compute_ns.get(d.module, 0) + d.compute_ns
        per = self.per_step.setdefault(d.module, {"t_ns": [], "compute_ns": []})
        per["t_ns"].append(t)
        per["compute_ns"].append(d.compute_ns)

    # -- handshake --------------------------------------------------------------------
    def handshake(self, names, interfaces: dict, problems) -> None:
        """Wait for the Register of every name, check the declared interfaces
        (``interfaces``: name -> (output topics, input topics)), then wait until problems()
        (the endpoints not matched yet) is empty."""
        limit = self.scen.handshake_timeout_s
        names = list(names)
        what = "during the handshake"
        if not self.wait_until(lambda: all(n in self.registered for n in names), limit, what):
            missing = [n.strip("_") for n in names if n not in self.registered]
            raise RunAborted(
                f"handshake: no registration from {', '.join(missing)} within "
                f"handshake_timeout_s = {limit:g} s (see {', '.join(Processes.log_name(n) for n in missing)})"
            )
        from atlas_io.typestore import type_hash

        for name in names:
            reg = self.registered[name]
            if reg.protocol != LOCKSTEP_PROTOCOL:
                raise RunAborted(f"handshake: {name} speaks {reg.protocol!r}, the master {LOCKSTEP_PROTOCOL!r}")
            if name not in interfaces:
                continue
            outs, ins = interfaces[name]
            for topics, types, hashes, kind, want in (
                (reg.pub_topics, reg.pub_types, reg.pub_type_hashes, "publishes", outs),
                (reg.sub_topics, reg.sub_types, reg.sub_type_hashes, "subscribes to", ins),
            ):
                got = dict(zip(topics, zip(types, hashes)))
                for tp in want:
                    if tp not in got:
                        raise RunAborted(f"handshake: {name} does not declare in its Register that it {kind} {tp}")
                    ty, h = got[tp]
                    exp = self.plan.links[tp].type
                    if ty != exp or h != type_hash(exp):
                        raise RunAborted(
                            f"handshake: {name} {kind} {tp} as {ty} ({h}), the run uses {exp} ({type_hash(exp)})"
                        )
        if not self.wait_until(lambda: not problems(), limit, "during the handshake (endpoint matching)"):
            raise RunAborted(
                f"handshake: endpoints not matched within handshake_timeout_s = {limit:g} s: {', '.join(problems())}"
            )

    def match_problems(self, n_step_subs: int, n_done_pubs: int, links) -> list[str]:
        """What is not matched yet (empty: all matched): Step readers, Done writers, and per link
        (topic, publishers wanted, subscribers wanted)."""
        bad = []
        if self.pub_step.get_subscription_count() < n_step_subs:
            bad.append(f"{STEP_TOPIC} ({self.pub_step.get_subscription_count()}/{n_step_subs} readers)")
        if self.node.count_publishers(DONE_TOPIC) < n_done_pubs:
            bad.append(f"{DONE_TOPIC} ({self.node.count_publishers(DONE_TOPIC)}/{n_done_pubs} writers)")
        for topic, n_pub, n_sub in links:
            if self.node.count_publishers(topic) < n_pub or self.node.count_subscribers(topic) < n_sub:
                bad.append(
                    f"{topic} ({self.node.count_publishers(topic)}/{n_pub} writers, "
                    f"{self.node.count_subscribers(topic)}/{n_sub} readers)"
                )
        return bad

    # -- steps ------------------------------------------------------------------------
    def events_through(self, index: int) -> dict[str, int]:
        """Every module's cumulative count of events through stop ``index``, as its Dones reported
        them (call with a growing ``index``, once every Done up to it is in)."""
        for name in self.plan.modules:
            q = self.events_seen.get(name)
            while q and q[0][0] <= index:
                self.events_upto[name] = q.popleft()[1]
        return {name: self.events_upto.get(name, 0) for name in self.plan.modules}

    def send_step(self, t_ns: int, index: int, steps, clock: bool = True, events=None) -> None:
        """Publish the Step of an instant (with ``events``: the recorder's item, see
        ``lockstep.step_msg``) and /clock; every due module now owes a Done."""
        usage = self.usage
        if usage.loop0 is None:
            usage.begin()
        usage.stops += 1
        self.pub_step.publish(lockstep.encode_step(t_ns, index, steps, events))
        usage.publishes += 1
        if clock:  # after the Step: the nodes' wake-up comes first
            if not self.n_steps % 64:  # /clock is for outside tools: written while one listens
                self._clock_readers = self.pub_clock.get_subscription_count()
            if self._clock_readers:
                self.pub_clock.publish(_encode_clock(messages.clock(t_ns)))
                usage.publishes += 1
        for s in steps:
            self.outstanding[(s.module, index)] = t_ns
        self.n_steps += 1
        self.last_t_ns = t_ns

    def collect(self, keys, what: str):
        """Wait (watchdog) for the Dones of ``keys``; consume them; return (outcome, reason) of a
        terminal event among them, or None."""
        keys = list(keys)
        if keys and not self.wait_until(lambda: all(k in self.dones for k in keys), self.scen.watchdog_s, what):
            self.abort_wall_time = time.time()
            self.stalled = True
            raise RunAborted(self._stall_text(keys))
        terminate = None
        for k in sorted(keys, key=lambda k: (k[1], self.plan.order.get(k[0], 9))):
            d = self.dones.pop(k)
            if d.terminate and terminate is None:
                terminate = (d.outcome or "terminated", f"terminal event from {k[0]}")
                self.terminal_index = k[1]
        return terminate

    def _stall_text(self, keys) -> str:
        """Name the node that holds the run up: the earliest late step, first in the in-instant order."""
        late = sorted((k for k in self.outstanding), key=lambda k: (k[1], self.plan.order.get(k[0], 9)))
        if not late:
            late = [k for k in keys if k not in self.dones]
        name, index = late[0]
        t = self.outstanding.get(late[0], 0)
        due = self._due_outputs(name, t)
        text = f"node {name} did not finish {at(index, t)} within the {self.scen.watchdog_s:g} s watchdog (watchdog_s)"
        if due:
            text += f"; its due outputs {', '.join(sorted(due))} are not reported"
        feeders = sorted({self.plan.links[tp].producer for tp in self.plan.inputs.get(name, ())})
        if feeders:
            text += (
                f"; its inputs {', '.join(self.plan.inputs[name])} come from {', '.join(feeders)}, "
                f"whose Dones up to this step are in"
            )
        others = [k[0] for k in late[1:] if k[0] != name]
        if others:
            text += f" (also waiting: {', '.join(dict.fromkeys(others))})"
        return text

    # -- shutdown ---------------------------------------------------------------------
    def recorder_expectation(self, index: int | None = None) -> dict[str, int]:
        """What the recorder must hold before it closes: every count the Dones reported, and /clock;
        with ``index`` (the instant a run ended at, while later ones had started: a terminal event
        of the flight software), the counts through that instant only."""
        expected = {CLOCK_TOPIC: self.n_steps if index is None else index + 1}
        for name, counts in self.published.items():
            if index is not None:
                upto = [c for i, c in self.counts_at.get(name, ()) if i <= index]
                counts = upto[-1] if upto else {}
            for tp, c in counts.items():
                expected[tp] = expected.get(tp, 0) + c
        return expected

    def shutdown(
        self,
        t_ns: int,
        index: int,
        reason: str,
        expected: dict[str, int],
        aborted: bool,
        wait_for=(RECORDER,),
        settle: bool = True,
    ) -> None:
        """Publish the shutdown Step; wait until the processes in ``wait_for`` have exited (the
        recorder: bag closed), at most RECORDER_WAIT_S. The nodes' grace starts after it.
        Before the first Step nobody waits: every process gets SIGTERM at once. ``settle``:
        SETTLE_S first, for DDS to repair a sample the recorder node missed (hybrid has every
        reported message in hand already: no settling)."""
        self.usage.end()
        self.usage.save(self.out_dir)
        if self.node is None:  # the processes could not all be started: nothing was sent
            self.grace_s = 0.0
            return
        if self.n_steps and not aborted and settle:
            # a few heartbeat periods (fastdds.xml: 50 ms) for the repair of any sample the
            # recorder missed, while every writer is still alive: a node may exit as soon as
            # it sees the shutdown Step
            deadline = time.monotonic() + SETTLE_S
            while time.monotonic() < deadline:
                self.spin_once(0.02)
        self.pub_step.publish(lockstep.encode_shutdown(t_ns, index, reason, expected))
        if not self.n_steps:
            self.grace_s = 0.0
            return
        self.grace_s = ABORT_GRACE_S if aborted else GRACE_S
        deadline = time.monotonic() + RECORDER_WAIT_S
        for name in wait_for:
            p = self.procs.procs.get(name)
            while p is not None and p.poll() is None and time.monotonic() < deadline:
                self.spin_once(0.02)
