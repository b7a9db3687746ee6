"""Execution of a campaign's runs on Dask, and the one task every run is.

Purpose
    ``run_task(spec)`` runs one dispersed scenario composed (atlas_sim.modes.composed) in a
    scratch directory of the worker (``/dev/shm`` when writable), and returns one row:
    the summary, a compact timing (per-module step count and compute time), and, for a
    retained run only, the bytes of its bag and timing.json. The scratch directory is
    removed before it returns. Nothing is written where the client keeps the campaign:
    every result comes back through Dask, so a campaign runs on any cluster, without
    shared storage; the client writes the campaign folder (``store_run``). It never
    raises: a failure becomes the row's ``failure_reason``.

    ``Driver`` submits runs in run-index order with a bounded number in flight (a few
    per worker), polls for results, hands each row to a callback as it arrives, and
    stops as soon as the caller asks (a verdict reached, a wall-clock budget, Ctrl-C or
    SIGTERM), cancelling what is still in flight. A worker that dies mid-run has its
    run rescheduled (``retries``); a run that exhausts them ends as a ``lost`` row.

    ``start_client`` starts a LocalCluster of single-threaded worker processes that
    import atlas once (the preload ``atlas_sim.montecarlo.worker``) and are reused for
    every run: modules are imported and kernels loaded once per worker, and no process
    is spawned per run.

Assumptions
    Workers of an existing scheduler have atlas importable (the same checkout or
    installation) and the ``ATLAS_ROOT`` environment of ./atlas. Runs are independent.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator

SUCCESS_OUTCOMES = ("landed",)
RETAINED_FILES = ("timing.json",)


def is_success(summary: dict | None) -> bool:
    """A run succeeds when it landed and its touchdown is within the criteria."""
    if not summary or summary.get("outcome") not in SUCCESS_OUTCOMES:
        return False
    td = summary.get("touchdown")
    return bool(td is None or td.get("within_criteria", True))


# ------------------------------------------------------------------ the worker side
def scratch_root() -> str:
    """Where a worker process runs its runs: its own directory below /dev/shm (or the
    system temporary directory), created once per process."""
    base = "/dev/shm" if os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()
    path = os.path.join(base, f"atlas-mc-{os.getpid()}")
    os.makedirs(path, exist_ok=True)
    return path


def _compact_timing(per_step: dict) -> dict:
    """{module: {"steps", "compute_s", "mean_us", "max_us"}} from a run's per-step timing
    ({module: {"t_ns": [...], "compute_ns": [...]}}, what timing.json holds)."""
    out = {}
    for name, d in per_step.items():
        c = d.get("compute_ns") or []
        out[name] = {
            "steps": len(c),
            "compute_s": sum(c) / 1e9,
            "mean_us": (sum(c) / len(c) / 1e3) if c else 0.0,
            "max_us": (max(c) / 1e3) if c else 0.0,
        }
    return out


def _read_tree(root: str) -> dict[str, bytes]:
    files = {}
    for dirpath, _dirs, names in os.walk(root):
        for n in names:
            p = os.path.join(dirpath, n)
            with open(p, "rb") as fh:
                files[os.path.relpath(p, root)] = fh.read()
    return files


def fly(spec: dict, run_dir: str, bag: bool) -> tuple[dict | None, dict, str, str]:
    """Fly one run composed: (summary or None, per-step timing, failure reason, traceback).
    ``bag=False`` writes no file: the summary (digest, message counts) is the same."""
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import parse

    timing: dict = {}
    shutil.rmtree(run_dir, ignore_errors=True)  # a retried run starts clean
    try:
        scen = parse(spec["scenario_raw"], spec["scenario_path"])
        return run_composed(scen, run_dir, timing=timing, bag=bag), timing.get("per_step", {}), "", ""
    except Exception as exc:  # noqa: BLE001 - every failure ends in the table
        return None, timing.get("per_step", {}), f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=8)


def run_task(spec: dict) -> dict:
    """One campaign run. ``spec``: run, seed, values, scenario_raw, scenario_path, keep_bag,
    and optionally keep_if_fails (requirement metrics: a run failing one keeps its bag).

    Returns the row dict: run, seed, values, deviations, status (``ok`` | ``error``), summary (or
    None), success, failure_reason, worker (host:pid), wall_s, timing (compact), and
    ``files`` ({relative path: bytes}: bag/... and timing.json) when the bag is retained
    (named in keep_bags, the run failed, or it fails a requirement's metric).

    A run whose bag is not named flies without one (the recorder digests every message
    all the same); if it then turns out to keep its bag, it flies again with it: same seed,
    same bag, and the digest of the second flight must equal the first's.
    """
    t0 = time.perf_counter()
    row = {
        "run": spec["run"],
        "seed": spec["seed"],
        "values": spec.get("values", {}),
        "deviations": spec.get("deviations", {}),
        "status": "error",
        "summary": None,
        "success": False,
        "failure_reason": "",
        "bag": None,
        "worker": f"{os.uname().nodename}:{os.getpid()}",
        "wall_s": 0.0,
        "timing": {},
        "files": None,
    }
    run_dir = os.path.join(scratch_root(), f"run_{spec['run']:05d}")
    named = bool(spec.get("keep_bag"))
    try:
        summary, per_step, why, tb = fly(spec, run_dir, bag=named)
        _judge(row, summary, why, tb)
        fails_a_metric = any(not m.passes(row) for m in spec.get("keep_if_fails", ()))
        if not named and (not row["success"] or fails_a_metric):
            digest = (summary or {}).get("digest")
            summary, per_step, why, tb = fly(spec, run_dir, bag=True)
            _judge(row, summary, why, tb)
            if digest != (summary or {}).get("digest"):
                row["status"], row["success"] = "error", False
                row["failure_reason"] = (
                    f"not reproducible: digest {digest} without the bag, {(summary or {}).get('digest')} with it"
                )
        row["timing"] = _compact_timing(per_step)
        if (named or not row["success"] or fails_a_metric) and os.path.isdir(os.path.join(run_dir, "bag")):
            files = {os.path.join("bag", k): v for k, v in _read_tree(os.path.join(run_dir, "bag")).items()}
            for name in RETAINED_FILES:
                p = os.path.join(run_dir, name)
                if os.path.exists(p):
                    with open(p, "rb") as fh:
                        files[name] = fh.read()
            row["files"] = files
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - t0
    return row


def _judge(row: dict, summary: dict | None, why: str, tb: str) -> None:
    """Fill the row's status, summary, success and failure reason from a flight."""
    row.pop("traceback", None)
    row["summary"], row["status"], row["success"], row["failure_reason"] = summary, "error", False, why
    if summary is None:
        row["traceback"] = tb
        return
    row["status"] = "ok"
    row["success"] = is_success(summary)
    if not row["success"]:
        row["failure_reason"] = f"{summary.get('outcome')}: {summary.get('reason', '')}"
        td = summary.get("touchdown") or {}
        if summary.get("outcome") in SUCCESS_OUTCOMES and td.get("criteria_failed"):
            row["failure_reason"] = "touchdown outside criteria: " + ", ".join(td["criteria_failed"])


# ------------------------------------------------------------------ the client side
def run_dir_of(out_dir: str, k: int) -> str:
    return os.path.join(out_dir, "runs", f"run_{k:05d}")


def store_run(row: dict, out_dir: str, run_dir: str | None = None) -> dict:
    """Write a returned row's summary (and retained bag and timing) under out_dir/runs/run_K
    (or ``run_dir``); drop the bytes from the row; set its ``bag`` path. Returns the row."""
    rd = os.path.abspath(run_dir or run_dir_of(out_dir, row["run"]))
    if os.path.isdir(rd):
        shutil.rmtree(rd)  # a run of an interrupted invocation, never journaled
    os.makedirs(rd)
    files = row.pop("files", None) or {}
    for rel, data in files.items():
        p = os.path.normpath(os.path.join(rd, rel))
        if not p.startswith(rd + os.sep):
            continue  # never outside the run directory
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, "wb") as fh:
            fh.write(data)
    row["bag"] = os.path.join(rd, "bag") if any(r.startswith("bag" + os.sep) for r in files) else None
    if row.get("summary"):
        s = dict(row["summary"])
        if row["bag"]:
            s["bag"] = row["bag"]
        else:
            s.pop("bag", None)
        with open(os.path.join(rd, "summary.json"), "w") as fh:
            json.dump(s, fh, indent=1, default=float)
    return row


class ProgressBar:
    """``[#####.....] 37/100 runs  2 failed  0.31 s/run  ETA 0:00:19`` on stderr."""

    def __init__(self, total: int, enabled: bool = True, stream=None, width: int = 30, done: int = 0):
        self.total, self.enabled, self.width = total, enabled, width
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self.base = done  # runs already done before this invocation (resumed)

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        done = self.base + self.done
        frac = done / self.total if self.total else 1.0
        n = int(round(min(frac, 1.0) * self.width))
        per = el / self.done if self.done else float("nan")
        eta = per * (self.total - done) if self.done else float("nan")
        eta_s = "--:--:--" if eta != eta else time.strftime("%H:%M:%S", time.gmtime(max(eta, 0.0)))
        return (
            f"\r  [{'#' * n}{'.' * (self.width - n)}] {done}/{self.total} runs  {self.failed} failed  "
            f"{per:.2f} s/run  elapsed {time.strftime('%H:%M:%S', time.gmtime(el))}  ETA {eta_s} "
        )

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if self.enabled:
            self.stream.write(self.line())
            self.stream.flush()

    def finish(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def quiet_dask_logs(level=None) -> None:
    """Keep Dask's own log lines (and their tracebacks) off the console."""
    import logging

    for name in (
        "distributed",
        "distributed.nanny",
        "distributed.worker",
        "distributed.scheduler",
        "distributed.core",
        "distributed.client",
        "distributed.comm",
        "distributed.batched",
        "tornado",
        "asyncio",
    ):
        logging.getLogger(name).setLevel(level or logging.CRITICAL)


CONNECT_TIMEOUT_S = 10.0  # reaching a scheduler, unless dask's configuration says otherwise


class SchedulerError(Exception):
    """The Dask scheduler cannot be reached; the message names it, the cause and the timeout."""


def connect_timeout_s() -> float:
    """Seconds to reach a scheduler: dask's ``distributed.comm.timeouts.connect`` when the
    user's dask configuration sets it (a YAML file or DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT),
    else CONNECT_TIMEOUT_S (distributed's own default, 30 s, is long to wait for a typo)."""
    import dask
    from dask.utils import parse_timedelta

    user = dask.config.collect().get("distributed", {}).get("comm", {}).get("timeouts", {})
    if "connect" not in user:
        return CONNECT_TIMEOUT_S
    return float(parse_timedelta(user["connect"], default="seconds"))


def _root_cause(exc: BaseException) -> str:
    """The cause of a failed connection, in words ('connection refused'): the first OS error
    with a reason along the chain; a cancelled or timed-out attempt means no answer in time."""
    seen = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.strerror:
            return seen.strerror[:1].lower() + seen.strerror[1:]
        seen = seen.__cause__ or seen.__context__
    while (exc.__cause__ or exc.__context__) is not None:
        exc = exc.__cause__ or exc.__context__
    if isinstance(exc, (TimeoutError, asyncio.CancelledError)):
        return "no answer within the connect timeout"
    text = str(exc) or type(exc).__name__
    return text[:1].lower() + text[1:]


def _probe(scheduler: str, timeout: float) -> None:
    """Open and close a TCP connection to a tcp:// or tls:// scheduler address, so that a
    refusing host is named at once rather than after distributed's retries (OSError)."""
    import socket

    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    scheme, loc = parse_address(scheduler)
    if scheme not in ("tcp", "tls"):
        return
    host, port = parse_host_port(loc)
    socket.create_connection((host, port), timeout=timeout).close()


def connect(scheduler: str):
    """A client of the Dask scheduler at ``scheduler``; SchedulerError (one line: the
    address, the cause, the timeout and how to change it) if it cannot be reached."""
    from distributed import Client

    timeout = connect_timeout_s()
    try:
        _probe(scheduler, timeout)
        return Client(scheduler, timeout=timeout)
    except ValueError as exc:  # a malformed address or an unknown scheme
        raise SchedulerError(f"Dask scheduler {scheduler}: {exc}") from None
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(
            f"Dask scheduler {scheduler} unreachable: {_root_cause(exc)} (connect timeout "
            f"{timeout:g} s: dask's distributed.comm.timeouts.connect, e.g. "
            f"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=30s)"
        ) from None


def start_client(workers: int, scheduler: str | None):
    """(client, cluster or None): a LocalCluster of ``workers`` single-threaded processes,
    preloaded with atlas, or a client of the scheduler at ``scheduler`` (``connect``)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    dask.config.set(
        {"distributed.scheduler.allowed-failures": 2, "distributed.admin.large-graph-warning-threshold": "1GB"}
    )
    quiet_dask_logs(logging.ERROR)
    if scheduler:
        return connect(scheduler), None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,
        memory_limit=0,
        preload=["atlas_sim.montecarlo.worker"],
        # the scheduler's HTTP routes on a free port: no "port 8787 in use" warning
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    )
    return Client(cluster), cluster


def lost_row(spec: dict, exc: BaseException) -> dict:
    return {
        "run": spec["run"],
        "seed": spec["seed"],
        "values": spec.get("values", {}),
        "deviations": spec.get("deviations", {}),
        "status": "lost",
        "summary": None,
        "success": False,
        "bag": None,
        "worker": "",
        "wall_s": 0.0,
        "timing": {},
        "failure_reason": f"worker lost, retries exhausted ({type(exc).__name__}: {exc})",
    }


class Driver:
    """Submit specs in order (at most ``window`` in flight), deliver rows, stop on request.

    ``run(specs, on_row, should_stop)``: ``specs`` is an iterator of task specs in run
    order; ``on_row(row)`` is called in the calling thread for every finished run;
    ``should_stop()`` returns a reason (str) to stop, or None. Returns the stop reason
    (None when every spec ran) and the runs submitted but not finished.
    """

    def __init__(
        self, client, window: int, task: Callable[[dict], dict] = run_task, retries: int = 2, poll_s: float = 0.1
    ):
        self.client, self.window, self.task, self.retries, self.poll_s = client, max(1, window), task, retries, poll_s

    def run(
        self, specs: Iterator[dict], on_row: Callable[[dict], None], should_stop: Callable[[], str | None]
    ) -> tuple[str | None, list[int]]:
        from distributed import wait

        inflight: dict = {}
        specs = iter(specs)
        exhausted = False
        reason = None
        tag = f"{os.getpid()}-{time.time_ns()}"
        while True:
            reason = should_stop()
            if reason:
                break
            while not exhausted and len(inflight) < self.window:
                s = next(specs, None)
                if s is None:
                    exhausted = True
                    break
                f = self.client.submit(
                    self.task, s, key=f"atlas-run-{s['run']}-{s['seed']}-{tag}", retries=self.retries, pure=False
                )
                inflight[f] = s
            if not inflight:
                break
            try:
                done, _ = wait(list(inflight), timeout=self.poll_s, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for fut in sorted(done, key=lambda f: inflight[f]["run"]):
                spec = inflight.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like
                    row = lost_row(spec, exc)
                on_row(row)
        unfinished = sorted(s["run"] for s in inflight.values())
        if inflight:
            try:
                self.client.cancel(list(inflight), force=True)
            except Exception:  # noqa: BLE001 - the cluster may already be going down
                pass
        return reason, unfinished


def run_inline(
    specs: Iterator[dict],
    on_row: Callable[[dict], None],
    should_stop: Callable[[], str | None],
    task: Callable[[dict], dict] = run_task,
) -> tuple[str | None, list[int]]:
    """The same, in this process (``--workers 0``)."""
    for s in specs:
        reason = should_stop()
        if reason:
            return reason, []
        row = task(s)
        reason_run = (row.get("summary") or {}).get("reason", "")
        if str(reason_run).startswith("interrupted by"):
            return f"interrupted ({reason_run[len('interrupted by ') :]})", [s["run"]]
        on_row(row)
    return should_stop(), []


def close_quietly(client, cluster) -> None:
    """Close the client and the local cluster without Dask's shutdown noise."""
    quiet_dask_logs()
    for obj in (client, cluster):
        if obj is None:
            continue
        try:
            obj.close()
        except Exception:  # noqa: BLE001
            pass
