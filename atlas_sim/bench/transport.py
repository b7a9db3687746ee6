"""The DDS message path on this machine: what a message costs under each transport and QoS setting.

    ./atlas python -m atlas_sim.bench.transport [--quick] [--settings NAME,...] [--json FILE]

Real OS processes, each with its own rclpy context, in a ROS domain of their own (100..120,
apart from the runs' 11..99), exchange raw CDR bytes (``publisher.publish(bytes)``, taken with
``take_message(..., raw=True)`` in a hand-written rcl wait-set loop, as atlas_sim.ros.node and
atlas_sim.ros.master do). For each setting:

- ping-pong: a writer and one reader; the reader echoes each 480-byte message back; round trip
  (median and 90th percentile of the individual round trips, microseconds);
- fan-out, lockstep-like: one writer and 1 or 2 readers, each its own process; the writer
  publishes one 480-byte message and waits for a small acknowledgement (32 bytes) from every
  reader before the next, like the master's barrier; N rounds. Each process measures its own
  ``getrusage(RUSAGE_SELF)`` (every thread: Python's and Fast DDS's) over the N rounds and its main
  thread's ``RUSAGE_THREAD``; the figures are summed over all processes and given per round.

A round with R readers carries 2R deliveries ("hops": R data, R acknowledgements), so CPU per
hop = CPU per round / 2R. Every measurement is repeated (``--repeats``, at least 3 by default) in
fresh processes, the settings interleaved, and min / median are given: another heavy process on
this 2-core machine shows up as a high median, seldom in the min.

The settings vary one thing at a time from what atlas uses today (``atlas``: SHM transport,
RELIABLE / VOLATILE / KEEP_ALL depth 1000, writer heartbeat 50 ms, synchronous publication,
reader wait-set timeout 200 ms, writer 50 ms). See docs/TRANSPORT.md for the figures.

The writer and readers are atlas_sim.ros.transport_peer processes (only the ros room imports
rclpy). Every child is in the process group of its set and gets SIGTERM if this process dies; the group
is killed in a ``finally``, and at the end the tool checks that none of its processes is left.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

from atlas_sim.ros.master import acquire_domain, die_with_parent
from atlas_sim.ros.transport_peer import ACK_BYTES, MSG_BYTES, WRITER_TIMEOUT_MS

DOMAIN_RANGE = range(100, 121)
CHILD_TAG = "atlas_sim.ros.transport_peer"
SET_TIMEOUT_S = 90.0
SLOW_SET_S = 15.0

HB50 = "<times><heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod></times>"
ASYNC = "<qos><publishMode><kind>ASYNCHRONOUS</kind></publishMode></qos>"
REALLOC = "<historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>"
# readers send no positive ACKNACK; the writer holds a sample 100 ms, then takes it as acknowledged
NO_PACKS_W = (
    "<qos><disablePositiveAcks><enabled>true</enabled>"
    "<duration><sec>0</sec><nanosec>100000000</nanosec></duration></disablePositiveAcks></qos>"
)
NO_PACKS_R = "<qos><disablePositiveAcks><enabled>true</enabled></disablePositiveAcks></qos>"


@dataclass(frozen=True)
class Group:
    """What is fixed per process: transport, Fast DDS profile, rmw environment."""

    transport: str | None  # FASTDDS_BUILTIN_TRANSPORTS (None: unset, a user transport in the profile)
    writer_xml: str = HB50
    reader_xml: str = ""
    shm: tuple[int, int] | None = None  # user SHM transport: segment size (bytes), port queue capacity
    env: tuple[tuple[str, str], ...] = ()

    def profile(self) -> str:
        parts = [
            '<?xml version="1.0" encoding="UTF-8" ?>',
            '<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">',
            "<profiles>",
        ]
        if self.shm is not None:
            seg, queue = self.shm
            parts += [
                "<transport_descriptors><transport_descriptor>",
                "<transport_id>bench_shm</transport_id><type>SHM</type>",
                f"<segment_size>{seg}</segment_size><port_queue_capacity>{queue}</port_queue_capacity>",
                "</transport_descriptor></transport_descriptors>",
                '<participant profile_name="bench_participant" is_default_profile="true"><rtps>',
                "<userTransports><transport_id>bench_shm</transport_id></userTransports>",
                "<useBuiltinTransports>false</useBuiltinTransports>",
                "</rtps></participant>",
            ]
        parts.append(
            f'<data_writer profile_name="bench_writer" is_default_profile="true">{self.writer_xml}</data_writer>'
        )
        parts.append(
            f'<data_reader profile_name="bench_reader" is_default_profile="true">{self.reader_xml}</data_reader>'
        )
        parts += ["</profiles>", "</dds>", ""]
        return "\n".join(parts)


GROUPS = {
    "shm": Group("SHM"),
    # discovery range SUBNET (the default): the builtin transports as FASTDDS_BUILTIN_TRANSPORTS says
    "udp": Group("UDPv4"),
    "default": Group("DEFAULT"),
    # what atlas_sim.ros.master makes of a transport other than SHM: range LOCALHOST, with which
    # rmw_fastrtps sets the transports itself (SHM and UDP on localhost), FASTDDS_BUILTIN_TRANSPORTS unheeded
    "udp_localhost": Group("UDPv4", env=(("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),)),
    "hb_default": Group("SHM", writer_xml=""),
    "async_xml": Group("SHM", writer_xml=HB50 + ASYNC),
    "async_xml_qos_from_xml": Group(
        "SHM",
        writer_xml=HB50 + ASYNC + REALLOC,
        reader_xml=REALLOC,
        env=(("RMW_FASTRTPS_USE_QOS_FROM_XML", "1"),),
    ),
    "async_env": Group("SHM", env=(("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS"),)),
    "no_positive_acks": Group("SHM", writer_xml=HB50 + NO_PACKS_W, reader_xml=NO_PACKS_R),
    "shm_small": Group(None, shm=(64 * 1024, 16)),
    "shm_large": Group(None, shm=(4 * 1024 * 1024, 4096)),
}


@dataclass(frozen=True)
class Setting:
    name: str
    group: str
    what: str
    reliability: str = "RELIABLE"
    history: str = "KEEP_ALL"
    depth: int = 1000
    timeout_ms: int = 200  # the readers' wait-set timeout; -1: infinite

    def case(self) -> dict:
        return {
            "name": self.name,
            "reliability": self.reliability,
            "history": self.history,
            "depth": self.depth,
            "timeout_ms": self.timeout_ms,
        }


SETTINGS = [
    Setting("atlas", "shm", "today: SHM, RELIABLE, KEEP_ALL 1000, heartbeat 50 ms, sync, wait 200 ms"),
    Setting("udp", "udp", "FASTDDS_BUILTIN_TRANSPORTS=UDPv4 (loopback UDP, no SHM)"),
    Setting("default", "default", "FASTDDS_BUILTIN_TRANSPORTS=DEFAULT (UDPv4 + SHM)"),
    Setting("udp_localhost", "udp_localhost", "UDPv4 + ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (as atlas sets)"),
    Setting("keep_last_1", "shm", "KEEP_LAST depth 1", history="KEEP_LAST", depth=1),
    Setting("keep_last_10", "shm", "KEEP_LAST depth 10", history="KEEP_LAST", depth=10),
    Setting("keep_last_1000", "shm", "KEEP_LAST depth 1000", history="KEEP_LAST", depth=1000),
    Setting("best_effort", "shm", "BEST_EFFORT (KEEP_ALL 1000)", reliability="BEST_EFFORT"),
    Setting("hb_default", "hb_default", "Fast DDS default heartbeat period (3 s)"),
    Setting("async_xml", "async_xml", "XML publishMode ASYNCHRONOUS only (rmw overrides it)"),
    Setting(
        "async_xml_qos_from_xml",
        "async_xml_qos_from_xml",
        "XML publishMode ASYNCHRONOUS + RMW_FASTRTPS_USE_QOS_FROM_XML=1",
    ),
    Setting("async_env", "async_env", "RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS"),
    Setting("wait_1ms", "shm", "reader wait-set timeout 1 ms", timeout_ms=1),
    Setting("wait_50ms", "shm", "reader wait-set timeout 50 ms", timeout_ms=50),
    Setting("wait_inf", "shm", "reader wait-set timeout infinite", timeout_ms=-1),
    Setting("no_positive_acks", "no_positive_acks", "XML disablePositiveAcks on writers and readers (keep 100 ms)"),
    Setting("shm_small", "shm_small", "XML SHM transport: segment 64 KiB, port queue 16"),
    Setting("shm_large", "shm_large", "XML SHM transport: segment 4 MiB, port queue 4096"),
]
BY_NAME = {s.name: s for s in SETTINGS}
QUICK = ["atlas", "udp", "keep_last_1", "best_effort", "hb_default", "async_env", "wait_inf"]


_CLEARED = (
    "FASTDDS_BUILTIN_TRANSPORTS",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "RMW_FASTRTPS_USE_QOS_FROM_XML",
    "RMW_FASTRTPS_PUBLICATION_MODE",
    "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "ROS_LOCALHOST_ONLY",
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",
)


def group_env(group: str, domain: int, tmp: str) -> dict:
    g = GROUPS[group]
    env = {k: v for k, v in os.environ.items() if k not in _CLEARED}
    path = os.path.join(tmp, f"{group}.xml")
    with open(path, "w") as fh:
        fh.write(g.profile())
    env.update({"ROS_DOMAIN_ID": str(domain), "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = path
    if g.transport is not None:
        env["FASTDDS_BUILTIN_TRANSPORTS"] = g.transport
    env.update(dict(g.env))
    return env


@dataclass
class Runner:
    domain: int
    tmp: str
    pgids: set = field(default_factory=set)
    sets: list = field(default_factory=list)

    def run_set(self, group: str, cases: list[dict], phases: tuple, n: int, ping: int, warm: int) -> list[dict]:
        """One writer and max(phases) readers, each its own process, through every case, each case
        in phases of 1, 2... readers; the children's reports (writer first)."""
        env = group_env(group, self.domain, self.tmp)
        readers = max(phases)
        base = [sys.executable, "-m", CHILD_TAG, "--cases", json.dumps(cases), "--readers", ",".join(map(str, phases))]
        cmds = [base + ["--child", "writer", "--id", "0", "--n", str(n), "--ping", str(ping), "--warm", str(warm)]]
        cmds += [base + ["--child", "reader", "--id", str(r + 1)] for r in range(readers)]
        procs: list[subprocess.Popen] = []
        logs = []
        t_start = time.monotonic()
        try:
            pgid = 0
            for i, cmd in enumerate(cmds):
                log = open(os.path.join(self.tmp, f"{group}-{readers}-{i}.log"), "w+")
                logs.append(log)
                p = subprocess.Popen(
                    cmd,
                    env=env,
                    cwd=self.tmp,
                    stdout=subprocess.PIPE,
                    stderr=log,
                    stdin=subprocess.DEVNULL,
                    process_group=pgid,
                    preexec_fn=die_with_parent,
                )
                procs.append(p)
                if pgid == 0:
                    pgid = p.pid
                    self.pgids.add(pgid)
            deadline = time.monotonic() + SET_TIMEOUT_S
            outs = []
            for p, log in zip(procs, logs):
                out, _ = p.communicate(timeout=max(deadline - time.monotonic(), 1.0))
                if p.returncode != 0:
                    log.seek(0)
                    tail = log.read()[-2000:]
                    raise RuntimeError(f"{group} ({readers} readers): a child exited with {p.returncode}:\n{tail}")
                lines = out.strip().splitlines()
                rep = json.loads(lines[-1])
                log.seek(0)
                # Fast DDS logs its errors (an XML profile it rejects, a transport it cannot open) on stdout
                rep["dds_errors"] = [_plain(x) for x in lines[:-1] + log.read().splitlines() if " Error]" in _plain(x)]
                outs.append(rep)
            self.sets.append({"group": group, "s": round(time.monotonic() - t_start, 2)})
            # say where the time went when a set takes far longer than its messages
            if time.monotonic() - t_start > SLOW_SET_S + len(cases) * len(phases) * (n + ping) * 2e-3:
                for log in logs:
                    log.seek(0)
                    print(f"slow set {group}, {log.name}:\n{log.read()[-1500:]}", file=sys.stderr)
            return outs
        finally:
            if any(p.poll() is None for p in procs):
                try:
                    os.killpg(procs[0].pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            for p in procs:
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            for log in logs:
                log.close()

    def leftovers(self) -> list[str]:
        """Processes of this tool still alive (none expected)."""
        ps = subprocess.run(["ps", "-eo", "pid=,pgid=,args="], capture_output=True, text=True).stdout
        left = []
        for line in ps.splitlines():
            parts = line.split(None, 2)
            if len(parts) == 3 and int(parts[1]) in self.pgids and CHILD_TAG in parts[2]:
                left.append(line.strip())
        return left


def _plain(line: str) -> str:
    """A log line without its terminal colour codes."""
    import re

    return re.sub(r"\x1b\[[0-9;]*m", "", line).strip()


def _sum(reports: list[dict], k: int, phase: str) -> dict:
    """The figures of case k in a phase, summed over the processes that took part in it."""
    reports = [r for r in reports if phase in r["cases"][k]]
    cases = [r["cases"][k][phase] for r in reports]
    keys = ("cpu_ns", "vcsw", "ivcsw", "py_cpu_ns", "py_vcsw", "publish_ns", "wait_ns", "take_ns")
    tot = {key: sum(c[key] for c in cases) for key in keys}
    if phase == "R1" and cases[1:] and cases[1].get("idle"):
        tot["idle"] = cases[1]["idle"]
    tot["wall_ns"] = cases[0]["wall_ns"]  # the writer's window
    tot["resends"] = cases[0].get("resends", 0)
    tot["empty_wakeups"] = sum(c["empty_wakeups"] for c in cases)
    tot["threads"] = [r["threads"] for r in reports]
    tot["shm_segments"] = sorted({s for r in reports for s in r["shm_segments"]})
    tot["dds_errors"] = sorted({e for r in reports for e in r.get("dds_errors", [])})
    tot["writer_cpu_ns"] = cases[0]["cpu_ns"]
    if "rtt_us" in cases[0]:
        rtt = cases[0]["rtt_us"]
        tot["rtt_med_us"] = statistics.median(rtt)
        tot["rtt_p90_us"] = rtt[int(0.9 * (len(rtt) - 1))]
    return tot


def measure(names: list[str], n: int, ping: int, warm: int, repeats: int, readers=(1, 2), log=print) -> dict:
    """{setting: {"R1": [per repeat], "R2": [...]}} and the run's facts."""
    groups: dict[str, list[Setting]] = {}
    for name in names:
        s = BY_NAME[name]
        groups.setdefault(s.group, []).append(s)
    raw = {name: {f"R{r}": [] for r in readers} for name in names}
    domain, lock = acquire_domain(DOMAIN_RANGE)
    shm_before = _shm_files()
    t0 = time.monotonic()
    runner = None
    try:
        with tempfile.TemporaryDirectory(prefix="atlas-transport-") as tmp:
            runner = Runner(domain, tmp)
            for rep in range(repeats):
                for group, settings in groups.items():
                    cases = [s.case() for s in settings]
                    reports = runner.run_set(group, cases, readers, n, ping, warm)
                    for k, s in enumerate(settings):
                        for r in readers:
                            raw[s.name][f"R{r}"].append(_sum(reports, k, f"R{r}"))
                log(f"repeat {rep + 1}/{repeats} done ({time.monotonic() - t0:.0f} s)")
    finally:
        lock.close()
    left = runner.leftovers() if runner else []
    for line in left:  # never expected: kill what is left, and say so
        try:
            os.killpg(int(line.split()[1]), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    return {
        "raw": raw,
        "domain": domain,
        "elapsed_s": round(time.monotonic() - t0, 1),
        "leftover_processes": left,
        "leftover_shm_files": sorted(_shm_files() - shm_before),
        "sets": runner.sets if runner else [],
    }


def _shm_files() -> set[str]:
    try:
        return {f for f in os.listdir("/dev/shm") if "fastrtps" in f}
    except OSError:
        return set()


def _mm(xs: list[float], nd: int = 0) -> dict:
    return {"min": round(min(xs), nd), "median": round(statistics.median(xs), nd)}


def summarize(raw: dict, n: int) -> dict:
    """Per setting and reader count: min / median over the repeats of each per-round figure."""
    out = {}
    for name, per in raw.items():
        row = {"what": BY_NAME[name].what}
        for key, reps in per.items():
            if not reps:
                continue
            r = int(key[1:])
            row[key] = {
                "cpu_us_per_round": _mm([x["cpu_ns"] / n / 1e3 for x in reps], 1),
                "cpu_us_per_hop": _mm([x["cpu_ns"] / n / 1e3 / (2 * r) for x in reps], 1),
                "writer_cpu_us_per_round": _mm([x["writer_cpu_ns"] / n / 1e3 for x in reps], 1),
                "py_cpu_us_per_round": _mm([x["py_cpu_ns"] / n / 1e3 for x in reps], 1),
                "vcsw_per_round": _mm([x["vcsw"] / n for x in reps], 2),
                "ivcsw_per_round": _mm([x["ivcsw"] / n for x in reps], 2),
                "py_vcsw_per_round": _mm([x["py_vcsw"] / n for x in reps], 2),
                "wall_us_per_round": _mm([x["wall_ns"] / n / 1e3 for x in reps], 1),
                "empty_wakeups_per_round": _mm([x["empty_wakeups"] / n for x in reps], 3),
                "resends": max(x["resends"] for x in reps),
                "threads": reps[-1]["threads"],
                "shm_segment_bytes": reps[-1]["shm_segments"],
                "dds_errors": sorted({e for x in reps for e in x["dds_errors"]}),
            }
            calls = {
                f"py_{x}_us_per_round": _mm([r[f"{x}_ns"] / n / 1e3 for r in reps], 1)
                for x in ("publish", "wait", "take")
            }
            row[key].update(calls)
            idle = [x["idle"] for x in reps if x.get("idle")]
            if idle:
                row[key]["idle_reader_cpu_us_per_s"] = _mm([i["cpu_ns"] / i["wall_ns"] * 1e6 for i in idle], 1)
                row[key]["idle_reader_wakeups_per_s"] = _mm([i["empty_wakeups"] / i["wall_ns"] * 1e9 for i in idle], 1)
            if "rtt_med_us" in reps[0]:
                row[key]["rtt_us"] = _mm([x["rtt_med_us"] for x in reps], 1)
                row[key]["rtt_p90_us"] = _mm([x["rtt_p90_us"] for x in reps], 1)
        out[name] = row
    return out


def format_table(summary: dict) -> str:
    def mm(d, key, fmt="{:.0f}"):
        if not d:
            return "-"
        v = d[key]
        return f"{fmt.format(v['min'])}/{fmt.format(v['median'])}"

    head = (
        "setting",
        "CPU us/round R1",
        "CPU us/round R2",
        "CPU us/hop R2",
        "vcsw/round R2",
        "ivcsw/round R2",
        "py vcsw R2",
        "wall us/round R1",
        "wall us/round R2",
        "RTT us",
        "threads",
        "SHM",
    )
    rows = [head]
    for name, row in summary.items():
        r1, r2 = row.get("R1"), row.get("R2")
        rows.append(
            (
                name,
                mm(r1, "cpu_us_per_round"),
                mm(r2, "cpu_us_per_round"),
                mm(r2, "cpu_us_per_hop"),
                mm(r2, "vcsw_per_round", "{:.1f}"),
                mm(r2, "ivcsw_per_round", "{:.2f}"),
                mm(r2, "py_vcsw_per_round", "{:.1f}"),
                mm(r1, "wall_us_per_round"),
                mm(r2, "wall_us_per_round"),
                mm(r1, "rtt_us"),
                "/".join(map(str, (r2 or r1)["threads"])),
                "yes" if (r2 or r1)["shm_segment_bytes"] else "no",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return (
        "\n".join(lines)
        + "\n(min/median over the repeats; R1, R2: 1 or 2 readers; per round: one message and its acks)"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.bench.transport", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"fewer settings ({', '.join(QUICK)}) and messages")
    ap.add_argument("--settings", help="comma-separated setting names: " + ", ".join(BY_NAME))
    ap.add_argument("--n", type=int, help="fan-out rounds per measurement (default 3000, quick 1000)")
    ap.add_argument("--ping", type=int, help="ping-pong round trips (default 300, quick 200)")
    ap.add_argument("--warm", type=int, default=50, help="fan-out rounds before the measured ones")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--readers", default="1,2", help="reader counts of the fan-out (default 1,2)")
    ap.add_argument("--json", default=None, help="output file (default runs/bench/transport.json)")
    args = ap.parse_args(argv)

    names = args.settings.split(",") if args.settings else (QUICK if args.quick else [s.name for s in SETTINGS])
    unknown = [x for x in names if x not in BY_NAME]
    if unknown:
        ap.error(f"unknown settings {unknown}; known: {', '.join(BY_NAME)}")
    n = args.n or (1000 if args.quick else 3000)
    ping = args.ping if args.ping is not None else (200 if args.quick else 300)
    readers = tuple(int(x) for x in args.readers.split(","))
    root = os.environ.get("ATLAS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = args.json or os.path.join(root, "runs", "bench", "transport.json")
    load0 = os.getloadavg()
    res = measure(names, n, ping, args.warm, args.repeats, readers, log=lambda s: print(s, file=sys.stderr))
    summary = summarize(res["raw"], n)
    doc = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "loadavg_before": load0},
        "loadavg_after": os.getloadavg(),
        "params": {
            "n": n,
            "ping": ping,
            "warm": args.warm,
            "repeats": args.repeats,
            "readers": list(readers),
            "msg_bytes": MSG_BYTES,
            "ack_bytes": ACK_BYTES,
            "writer_timeout_ms": WRITER_TIMEOUT_MS,
        },
        "settings": {s: BY_NAME[s].case() | {"group": BY_NAME[s].group} for s in names},
        "summary": summary,
        "raw": res["raw"],
        "domain": res["domain"],
        "elapsed_s": res["elapsed_s"],
        "sets": res["sets"],
        "leftover_processes": res["leftover_processes"],
        "leftover_shm_files": res["leftover_shm_files"],
    }
    for row in doc["raw"].values():  # the individual round trips stay out of the file
        for reps in row.values():
            for x in reps:
                x.pop("rtt_us", None)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1)
    print(format_table(summary))
    for name, row in summary.items():
        errs = sorted({e for key in ("R1", "R2") for e in row.get(key, {}).get("dds_errors", [])})
        for e in errs[:5]:
            print(f"warning: {name}: Fast DDS said: {e}", file=sys.stderr)
    print(
        f"{n} rounds, {args.repeats} repeats, {res['elapsed_s']} s, load average {load0[0]:.1f} before, "
        f"{doc['loadavg_after'][0]:.1f} after; leftover processes: {len(res['leftover_processes'])}; json: {path}"
    )
    return 1 if res["leftover_processes"] else 0


if __name__ == "__main__":
    sys.exit(main())
