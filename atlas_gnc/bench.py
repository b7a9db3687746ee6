"""Benchmark of the GNC module: microseconds per 8 Hz step, by function.

``bench()`` records the inputs GNC receives in two short closed loops (the first 40 s
of the nominal braking, with craters and star tracker, and the terminal scenario:
approach, low gate, terminal descent, touchdown), then replays them through fresh
GncModule objects and times each stage: navigation (IMU mechanisation, covariance
propagation, site frame), measurement updates, modes + guidance + control, command
(throttle, RCS allocation), and the adapter (message conversion, telemetry). The figure
is the best of ``repeats`` replays, in thread CPU time (the reference machine is
shared). The share of GNC
in a whole composed nominal run is in ``./atlas bench``'s run figures (compute_s).
"""
from __future__ import annotations

import copy
import dataclasses
import os
import shutil
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _record(scenario_path: str, t_max_s: float | None):
    """Closed loop; returns the GNC context and the list of (t_ns, inbox, due) it saw."""
    import atlas_gnc.module as gm
    from atlas_sim.composed import run_composed
    from atlas_sim.scenario import load
    scen = load(scenario_path)
    if t_max_s is not None:
        scen = dataclasses.replace(scen, t_max_ns=int(t_max_s * 1e9))
    rec = {"steps": [], "init": None}
    orig_init, orig_step = gm.GncModule.__init__, gm.GncModule.step

    def init(self, params, ctx):
        rec["init"] = (copy.deepcopy(dict(params)), ctx)
        orig_init(self, params, ctx)

    def step(self, t_ns, inbox, due):
        rec["steps"].append((t_ns, {k: list(v) for k, v in inbox.items()}, due))
        return orig_step(self, t_ns, inbox, due)

    import atlas_sim.recorder as rc
    orig_canon = rc.Recorder.canonical

    def canonical(self, topic, data):
        # the bag's canonical form is not needed here; tolerate types it cannot re-serialize
        try:
            return orig_canon(self, topic, data)
        except Exception:  # noqa: BLE001
            return bytes(data)

    gm.GncModule.__init__, gm.GncModule.step = init, step
    rc.Recorder.canonical = canonical
    tmp = tempfile.mkdtemp(prefix="atlas_gnc_bench_")
    try:
        run_composed(scen, os.path.join(tmp, "run"))
    finally:
        gm.GncModule.__init__, gm.GncModule.step = orig_init, orig_step
        rc.Recorder.canonical = orig_canon
        shutil.rmtree(tmp, ignore_errors=True)
    return rec


def _replay(rec, repeats: int):
    from atlas_gnc.module import GncModule
    best = None
    for _ in range(repeats):
        params, ctx = rec["init"]
        mod = GncModule(params, ctx)
        mod.fsw.timers = {}
        t0 = time.thread_time_ns()
        for t_ns, inbox, due in rec["steps"]:
            mod.step(t_ns, inbox, due)
        total = time.thread_time_ns() - t0
        tm = dict(mod.fsw.timers)
        tm["adapter_messages"] = total - sum(tm.values())
        tm["total"] = total
        if best is None or total < best["total"]:
            best = tm
    n = len(rec["steps"])
    return {k + "_us": round(v / n / 1e3, 1) for k, v in best.items()} | {"steps": n}


def bench(repeats: int = 3) -> dict:
    out = {}
    for name, path, t_max in (("braking", os.path.join(ROOT, "scenarios", "nominal.yaml"), 40.0),
                              ("approach_terminal", os.path.join(ROOT, "scenarios", "terminal.yaml"), None)):
        rec = _record(path, t_max)
        out[name] = _replay(rec, repeats)
    n_b, n_t = out["braking"]["steps"], out["approach_terminal"]["steps"]
    # a 900 s descent is ~6000 braking steps and ~1200 approach/terminal steps (8 Hz)
    per_run_s = (6000 * out["braking"]["total_us"] + 1200 * out["approach_terminal"]["total_us"]) / 1e6
    out["gnc_per_900s_run_s"] = round(per_run_s, 3)
    out["note"] = "us per 8 Hz GNC step, best of %d replays of recorded closed-loop inputs" % repeats
    return out


if __name__ == "__main__":
    import json
    print(json.dumps(bench(), indent=2))
