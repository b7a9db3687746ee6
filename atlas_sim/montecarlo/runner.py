"""Execution of a campaign's runs on Dask, and the one task every run is.

Purpose
    ``run_task(spec)`` runs one dispersed scenario composed (atlas_sim.composed), keeps
    or drops its bag, and returns one table row; it never raises (a failure becomes the
    row's ``failure_reason``). ``execute(specs, ...)`` submits every spec to a Dask
    client (a LocalCluster of W single-threaded worker processes by default, or an
    existing scheduler), with ``retries``; a worker that dies mid-run has its runs
    rescheduled by the scheduler (``distributed.scheduler.allowed-failures``), and a run
    that exhausts them ends as a row with the reason. A progress bar with the time left
    goes to stderr.

Assumptions
    The workers see the output directory (local cluster, or a shared filesystem) and
    have the environment of ./atlas (a LocalCluster started by the CLI inherits it).
"""
from __future__ import annotations

import os
import shutil
import sys
import time
import traceback
from typing import Any, Callable, Iterable

SUCCESS_OUTCOMES = ("landed",)


def is_success(summary: dict | None) -> bool:
    """A run succeeds when it landed and its touchdown is within the criteria."""
    if not summary or summary.get("outcome") not in SUCCESS_OUTCOMES:
        return False
    td = summary.get("touchdown")
    return bool(td is None or td.get("within_criteria", True))


def run_task(spec: dict) -> dict:
    """One campaign run. ``spec``: run, seed, scenario_raw, scenario_path, run_dir, keep_bag, values.

    Returns the row dict: run, seed, values, status (``ok`` | ``error``), summary (or None),
    success, failure_reason, bag (kept path or None), worker (host:pid), wall_s.
    """
    t0 = time.perf_counter()
    row = {"run": spec["run"], "seed": spec["seed"], "values": spec.get("values", {}), "status": "error",
           "summary": None, "success": False, "failure_reason": "", "bag": None,
           "worker": f"{os.uname().nodename}:{os.getpid()}", "wall_s": 0.0}
    run_dir = spec["run_dir"]
    try:
        from atlas_sim.composed import run_composed
        from atlas_sim.scenario import parse
        scen = parse(spec["scenario_raw"], spec["scenario_path"])
        if os.path.exists(run_dir):           # a retried run starts clean
            shutil.rmtree(run_dir, ignore_errors=True)
        summary = run_composed(scen, run_dir)
        row["summary"] = summary
        row["status"] = "ok"
        row["success"] = is_success(summary)
        if not row["success"]:
            row["failure_reason"] = f"{summary.get('outcome')}: {summary.get('reason', '')}"
            td = summary.get("touchdown") or {}
            if summary.get("outcome") in SUCCESS_OUTCOMES and td.get("criteria_failed"):
                row["failure_reason"] = "touchdown outside criteria: " + ", ".join(td["criteria_failed"])
    except BaseException as exc:  # noqa: BLE001 - every failure ends in the table
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        row["failure_reason"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=8)
    keep = spec.get("keep_bag") or not row["success"]
    bag = os.path.join(run_dir, "bag")
    if os.path.isdir(bag):
        if keep:
            row["bag"] = bag
        else:
            shutil.rmtree(bag, ignore_errors=True)
            try:
                os.remove(os.path.join(run_dir, "timing.json"))
            except OSError:
                pass
    row["wall_s"] = time.perf_counter() - t0
    return row


class ProgressBar:
    """``[#####.....] 37/100 runs  2 failed  0.31 s/run  ETA 0:00:19`` on stderr."""

    def __init__(self, total: int, enabled: bool = True, stream=None, width: int = 30):
        self.total, self.enabled, self.width = total, enabled, width
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.done = self.failed = 0

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        frac = self.done / self.total if self.total else 1.0
        n = int(round(frac * self.width))
        per = el / self.done if self.done else float("nan")
        eta = per * (self.total - self.done) if self.done else float("nan")
        eta_s = "--:--:--" if eta != eta else time.strftime("%H:%M:%S", time.gmtime(eta))
        return (f"\r  [{'#' * n}{'.' * (self.width - n)}] {self.done}/{self.total} runs  {self.failed} failed  "
                f"{per:.2f} s/run  elapsed {time.strftime('%H:%M:%S', time.gmtime(el))}  ETA {eta_s} ")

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


def start_client(workers: int, scheduler: str | None):
    """(client, cluster or None): a LocalCluster of ``workers`` single-threaded processes,
    or a client of the scheduler at ``scheduler``."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.scheduler.allowed-failures": 2})
    if scheduler:
        return Client(scheduler, timeout="30s"), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR, memory_limit=0)
    return Client(cluster), cluster


def _lost_row(spec: dict, exc: BaseException) -> dict:
    return {"run": spec["run"], "seed": spec["seed"], "values": spec.get("values", {}), "status": "lost",
            "summary": None, "success": False, "bag": None, "worker": "", "wall_s": 0.0,
            "failure_reason": f"worker lost, retries exhausted ({type(exc).__name__}: {exc})"}


def execute(specs: list[dict], workers: int = 2, scheduler: str | None = None, progress: bool = True,
            retries: int = 2, on_row: Callable[[dict], None] | None = None,
            task: Callable[[dict], dict] = run_task) -> list[dict]:
    """Run every spec on Dask; return one row per spec, in run order, whatever happened."""
    from distributed import as_completed

    client, cluster = start_client(workers, scheduler)
    bar = ProgressBar(len(specs), enabled=progress)
    rows: dict[int, dict] = {}
    try:
        futs = {}
        for s in specs:
            f = client.submit(task, s, key=f"atlas-run-{s['run']}-{s['seed']}-{os.getpid()}-{time.time_ns()}",
                              retries=retries, pure=False)
            futs[f] = s
        for fut in as_completed(list(futs)):
            spec = futs[fut]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker and the like
                row = _lost_row(spec, exc)
            rows[spec["run"]] = row
            bar.update(not row["success"])
            if on_row:
                on_row(row)
    finally:
        bar.finish()
        client.close()
        if cluster is not None:
            cluster.close()
    return [rows[s["run"]] for s in specs]


def execute_inline(specs: Iterable[dict], progress: bool = False, task=run_task) -> list[dict]:
    """The same, in this process (for --workers 0 and --rerun)."""
    specs = list(specs)
    bar = ProgressBar(len(specs), enabled=progress)
    rows = []
    for s in specs:
        rows.append(task(s))
        bar.update(not rows[-1]["success"])
    bar.finish()
    return rows
