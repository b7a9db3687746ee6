"""Benchmark of the GNC module: microseconds per 8 Hz step, from recorded closed-loop inputs.

``bench()`` records, with the runtime's monitor hook (atlas_sim.run.runtime.StepRecord), the
inputs GNC receives (inbox and due outputs per step, and the module's params and
context) in two composed closed loops: the first 40 s of the nominal braking (craters,
star tracker, LCNS) and the terminal scenario (approach, low gate, terminal descent,
touchdown). It then replays them through fresh GncModule objects and times, in thread
CPU time (the reference machine is shared), the whole step and its parts: message ->
sample conversion, the flight-software core, and the output messages. The figure is
the best of ``repeats`` replays.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def record(scenario_path: str, t_max_s: float | None = None, name: str = "gnc"):
    """Composed closed loop; returns {"params", "ctx", "steps": [(t_ns, inbox, due)]} of GNC."""
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    scen = load(scenario_path)
    if t_max_s is not None:
        scen = dataclasses.replace(scen, t_max_ns=int(t_max_s * 1e9))
    rec = {"params": None, "ctx": None, "steps": []}

    def monitor(r):
        if r.name != name:
            return
        if rec["params"] is None:
            rec["params"], rec["ctx"] = r.module.params, r.module.ctx
        rec["steps"].append((r.t_ns, {k: list(v) for k, v in r.inbox.items()}, r.due))

    tmp = tempfile.mkdtemp(prefix="atlas_gnc_bench_")
    try:
        run_composed(scen, os.path.join(tmp, "run"), monitor=monitor)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rec


def without_fdir(params: dict) -> dict:
    """The GNC params with the main-engine and RCS FDIR off (the sensor tests stay: they are
    the filter's innovation gate)."""
    p = dict(params)
    for key in ("fdir", "rcs_fdir"):
        p[key] = dict(p.get(key) or {}, enabled=False)
    return p


def replay(rec, repeats: int = 3) -> dict:
    """Best-of-``repeats`` thread CPU time per step [us], total and by part, and the total
    with the engine and RCS FDIR off (``no_fdir_us``)."""
    from atlas_gnc.module import GncModule
    from atlas_core.interfaces import T_ME, T_RCS

    clock = time.thread_time_ns
    best = None
    no_fdir = None
    for _ in range(repeats):
        mod = GncModule(without_fdir(rec["params"]), rec["ctx"])
        t1 = clock()
        for t_ns, inbox, due in rec["steps"]:
            mod.step(t_ns, inbox, due)
        t = clock() - t1
        no_fdir = t if no_fdir is None else min(no_fdir, t)
        mod = GncModule(rec["params"], rec["ctx"])
        t_in = t_core = 0
        for t_ns, inbox, due in rec["steps"]:
            a = clock()
            inp = mod._inputs(inbox)
            b = clock()
            mod.fsw.step(t_ns, inp, T_ME in due or T_RCS in due)
            t_in += b - a
            t_core += clock() - b
        mod = GncModule(rec["params"], rec["ctx"])
        t1 = clock()
        for t_ns, inbox, due in rec["steps"]:
            mod.step(t_ns, inbox, due)
        total = clock() - t1
        parts = {"total": total, "inputs": t_in, "core": t_core, "outputs": max(total - t_in - t_core, 0)}
        if best is None or total < best["total"]:
            best = parts
    best["no_fdir"] = no_fdir
    n = len(rec["steps"])
    return {k + "_us": round(v / n / 1e3, 1) for k, v in best.items()} | {"steps": n}


def bench(repeats: int = 3) -> dict:
    out = {}
    for name, path, t_max in (
        ("braking", os.path.join(ROOT, "scenarios", "nominal.yaml"), 40.0),
        ("approach_terminal", os.path.join(ROOT, "scenarios", "terminal.yaml"), None),
    ):
        out[name] = replay(record(path, t_max), repeats)
    # a 978 s nominal descent is ~6,000 braking steps and ~1,800 later ones (8 Hz)
    per_run_s = (6000 * out["braking"]["total_us"] + 1800 * out["approach_terminal"]["total_us"]) / 1e6
    out["gnc_per_nominal_run_s"] = round(per_run_s, 3)
    out["note"] = f"us per 8 Hz GNC step (thread CPU), best of {repeats} replays of recorded closed-loop inputs"
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(bench(), indent=2))
