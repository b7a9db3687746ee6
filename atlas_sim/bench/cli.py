"""./atlas bench: the performance figures of atlas on this machine, as a table and bench.json.

Sections (``--only KEY``, repeatable; in this order by default):
- ``rates``: the composed nominal at 8, 16 and 32 Hz GNC rate (the ATLAS rate sweep: DKE,
  SEN and GNC periods 1/8, 1/16, 1/32 s; ACT keeps its 4 Hz cycle), wall time, microseconds
  per step of each module and the framework overhead (scheduling, messages, recording);
- ``kernels``: cold compilation of every kernel into an empty cache, and edit to run (the
  kernels an edit to navigation.update, or to every kernel of atlas_gnc/navigation.py, makes
  stale, recompiled as ./atlas does, then a composed terminal run);
- ``startup``: kernel compilation on first use (from the warm-up log), the cold and warm
  start of ``./atlas run --mode composed`` and of a node process;
- ``mc``: Monte Carlo seconds per run of campaigns/nominal_mc.yaml on 2 workers (cluster
  start included), and the fixed cost of a run in a warm worker (everything but the models'
  flight: a run cut to its first stops, less its modules' compute time);
- ``barrier``: lockstep barrier throughput, four modules, distributed (DDS);
- ``distributed``: the distributed nominal with its bag, wall time and the CPU per stop of
  every process, with its DDS takes, publishes and wake-ups (``atlas_sim.ros.usage``);
- ``hybrid``: the terminal descent composed and in hybrid mode with the Python and the C
  candidate GNC (only the candidate's node over DDS);
- ``run``: the nominal run in both modes, compute and overhead split;
- ``msgpath``: microseconds per message (build, serialize, record) for each topic type,
  and the message path's total over the nominal run (``atlas_sim.bench.msgpath``);
- ``packages``: each module package's micro-benchmarks (``<pkg>.bench.bench()``);
- ``tools``: analysis figures (``atlas_sim.analysis.cli.bench``).
``--quick`` (or ATLAS_BENCH_QUICK=1) runs fewer repetitions and Monte Carlo runs.

Extending: write ``def bench_x(ctx) -> Section`` (a title, rows of label / value / target,
and the data for bench.json) and add it to ``SECTIONS``.

Writes bench.json in the output directory (default runs/bench).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

from atlas_sim.run.scenario import load

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
RATES_HZ = (8, 16, 32)


@dataclass
class Section:
    """One block of the table: rows (label, value, target) and its bench.json data."""

    title: str
    rows: list = field(default_factory=list)
    data: dict = field(default_factory=dict)

    def row(self, label: str, value, unit: str = "", target: str = "") -> None:
        if isinstance(value, float):
            value = f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"
        self.rows.append((label, f"{value} {unit}".strip(), target))


@dataclass
class Context:
    tmp: str
    nominal: str
    quick: bool
    mc_runs: int


def format_table(sections) -> str:
    """The sections as a plain-text table."""
    w0 = max([len(r[0]) for s in sections for r in s.rows] + [20])
    w1 = max([len(r[1]) for s in sections for r in s.rows] + [10])
    lines = []
    for s in sections:
        lines.append("")
        lines.append(s.title)
        lines.append("-" * len(s.title))
        for label, value, target in s.rows:
            lines.append(f"  {label:<{w0}}  {value:>{w1}}  {target}".rstrip())
    return "\n".join(lines)


def _fresh(path):
    shutil.rmtree(path, ignore_errors=True)
    return path


def _rate_scenario(path: str, hz: int):
    from atlas_sim.run.scenario import parse, read_yaml_mapping

    raw = dict(read_yaml_mapping(path))
    mods = {k: dict(v or {}) for k, v in raw["modules"].items()}
    for role in ("dke", "sen", "gnc"):
        if role in mods:
            mods[role]["period_s"] = 1.0 / hz
    raw["modules"] = mods
    return parse(raw, path)


def composed_figures(scen, out_dir: str, repeats: int = 1, replay: bool = False) -> dict:
    """Best of ``repeats`` composed runs: wall and CPU time, outcome, us per step of each module, overhead.

    ``module_us_per_step`` is the wall time of each module's steps inside the run. With
    ``replay``, every module is also rebuilt and re-stepped alone on the inputs it received
    in the run (recorded with the runtime monitor), timed in CPU time:
    ``module_cpu_us_per_step``, a figure robust to other load on the machine.
    """
    from atlas_sim.modes.composed import run_composed

    best = None
    for i in range(repeats):
        steps: dict[str, int] = {}
        calls: dict[str, list] = {}

        def record(rec, steps=steps, calls=calls):
            steps[rec.name] = steps.get(rec.name, 0) + 1
            if replay:
                calls.setdefault(rec.name, []).append((rec.t_ns, {k: list(v) for k, v in rec.inbox.items()}, rec.due))

        timing = {}
        cpu0 = time.process_time()
        s = run_composed(scen, _fresh(os.path.join(out_dir, f"r{i}")), timing=timing, monitor=record)
        cpu = time.process_time() - cpu0
        if best is None or s["wall_s"] < best[0]["wall_s"]:
            best = (s, timing, steps, cpu, calls)
    s, timing, steps, cpu, calls = best
    compute = sum(timing["compute_s"].values())
    out = {
        "wall_s": round(s["wall_s"], 3),
        "cpu_s": round(cpu, 3),
        "t_end_s": s["t_end_s"],
        "outcome": s["outcome"],
        "stops": timing["stops"],
        "module_compute_s": {k: round(v, 4) for k, v in timing["compute_s"].items()},
        "module_steps": steps,
        "module_us_per_step": {k: round(v / max(steps.get(k, 0), 1) * 1e6, 2) for k, v in timing["compute_s"].items()},
        "framework_overhead_s": round(s["wall_s"] - compute, 4),
        "framework_us_per_stop": round((s["wall_s"] - compute) / max(timing["stops"], 1) * 1e6, 2),
        "digest": s["digest"],
    }
    if replay:
        out["module_cpu_us_per_step"] = replay_cpu_us(scen, calls)
        out["framework_cpu_s"] = round(
            cpu - sum(out["module_cpu_us_per_step"][k] * steps[k] * 1e-6 for k in out["module_cpu_us_per_step"]), 3
        )
    return out


def replay_cpu_us(scen, calls: dict) -> dict:
    """CPU microseconds per step of each module re-stepped alone on its recorded inputs."""
    from atlas_sim.run.runtime import build_module
    from atlas_sim.run.schedule import Plan

    plan = Plan(scen)
    res = {}
    for name, seq in calls.items():
        mod = build_module(scen, plan, name)
        c0 = time.process_time()
        for t_ns, inbox, due in seq:
            mod.step(t_ns, inbox, due)
        res[name] = round((time.process_time() - c0) / max(len(seq), 1) * 1e6, 2)
    return res


def bench_rates(ctx: Context) -> Section:
    sec = Section("Composed nominal, GNC rate sweep (DKE, SEN, GNC at the rate; ACT 4 Hz)")
    targets = {8: "<= 1.0 s (aim 0.5 s)", 16: "<= 1.8 s (aim 1.0 s)", 32: ""}
    for hz in RATES_HZ:
        f = composed_figures(
            _rate_scenario(ctx.nominal, hz),
            os.path.join(ctx.tmp, f"rate{hz}"),
            repeats=1 if ctx.quick else 2,
            replay=True,
        )
        sec.data[f"{hz}hz"] = f
        sec.row(f"{hz} Hz: wall ({f['outcome']}, {f['t_end_s']:.0f} s sim)", f["wall_s"], "s", targets[hz])
        sec.row(f"{hz} Hz: CPU time of the run", f["cpu_s"], "s")
        for mod, us in f["module_cpu_us_per_step"].items():
            sec.row(
                f"{hz} Hz: {mod} per step (CPU, replayed)",
                us,
                "us",
                f"{f['module_us_per_step'][mod]:.1f} us wall in the run"
                + ("; target <= 15 us" if mod == "dke" and hz == 8 else ""),
            )
        sec.row(
            f"{hz} Hz: framework (CPU: run less modules)",
            f["framework_cpu_s"],
            "s",
            f"wall {f['framework_overhead_s']:.2f} s, {f['framework_us_per_stop']:.1f} us per stop",
        )
    return sec


def _timed(cmd) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child, result) of running cmd."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), r


NODE_START = """
import sys, time
t0 = time.perf_counter()
import rclpy, atlas_sim.ros.node
from atlas_sim.run.scenario import load
from atlas_sim.run.schedule import Plan
from atlas_sim.run.runtime import ModuleHost, build_module
scen = load(sys.argv[1]); plan = Plan(scen); name = sys.argv[2]
host = ModuleHost(name, build_module(scen, plan, name), plan.inputs[name], plan.outputs[name])
host.step(0, frozenset(plan.outputs[name]), {})
print(time.perf_counter() - t0)
"""


def bench_startup(ctx: Context) -> Section:
    sec = Section("Start-up (cold: first launch after the kernels were cached; warm: the next launch)")
    log = os.path.join(os.environ.get("NUMBA_CACHE_DIR", os.path.join(ROOT, ".numba-cache")), "warmup.log")
    try:
        m = re.search(r"compiled and cached (\d+) kernels in ([\d.]+) s \(([\d.]+) s CPU", open(log).read())
    except OSError:
        m = None
    if m:
        sec.data["kernel_compile"] = {
            "kernels": int(m.group(1)),
            "wall_s": float(m.group(2)),
            "cpu_s": float(m.group(3)),
        }
        sec.row(
            f"first use of ./atlas: compile {m.group(1)} kernels (wall / CPU)",
            f"{float(m.group(2)):.1f} / {float(m.group(3)):.1f}",
            "s",
            "once",
        )
    term = os.path.join(ROOT, "scenarios", "terminal.yaml")
    cmd = [sys.executable, "-m", "atlas_sim.cli", "run", term, "--mode", "composed", "--quiet", "--out"]
    cold, cold_cpu, _ = _timed(cmd + [os.path.join(ctx.tmp, "startup_cold")])
    warm, warm_cpu, _ = _timed(cmd + [os.path.join(ctx.tmp, "startup_warm")])
    c0 = time.process_time()
    inproc = composed_figures(load(term), os.path.join(ctx.tmp, "startup_inproc"), repeats=2)
    sec.data["composed_run"] = {
        "scenario": "terminal.yaml",
        "cold_s": round(cold, 3),
        "warm_s": round(warm, 3),
        "cold_cpu_s": round(cold_cpu, 3),
        "warm_cpu_s": round(warm_cpu, 3),
        "in_process_run_s": inproc["wall_s"],
        "startup_s": round(warm - inproc["wall_s"], 3),
    }
    sec.row("./atlas run terminal.yaml --mode composed: cold (wall / CPU)", f"{cold:.2f} / {cold_cpu:.2f}", "s")
    sec.row("./atlas run terminal.yaml --mode composed: warm (wall / CPU)", f"{warm:.2f} / {warm_cpu:.2f}", "s")
    sec.row("  of which start-up: warm minus the run in a warm process", warm - inproc["wall_s"], "s", "<= 1.0 s")
    # the CPU of one in-process run: the second of the two repeats is the warm one
    run_cpu = (time.process_time() - c0) / 2
    sec.row("  of which start-up in CPU time", warm_cpu - run_cpu, "s")
    nodes = {}
    for role in ("dke", "sen", "gnc", "act"):
        cmd = [sys.executable, "-c", NODE_START, ctx.nominal, role]
        cold, cold_cpu, r = _timed(cmd)
        warm, warm_cpu, _ = _timed(cmd)
        if r.returncode != 0:
            sec.row(f"node process {role}", "failed: " + (r.stderr.strip().splitlines() or ["?"])[-1])
            continue
        nodes[role] = {
            "cold_s": round(cold, 3),
            "warm_s": round(warm, 3),
            "cold_cpu_s": round(cold_cpu, 3),
            "warm_cpu_s": round(warm_cpu, 3),
        }
        sec.row(
            f"node process {role} (imports, build, first step): cold / warm, wall (CPU)",
            f"{cold:.2f} ({cold_cpu:.2f}) / {warm:.2f} ({warm_cpu:.2f})",
            "s",
        )
    sec.data["node_process"] = nodes
    return sec


MC_FIXED_CUT_S = 0.25  # a run cut to its first stops: what is left is everything but the flight


def mc_fixed_cost_s(camp, runs: int) -> list[float]:
    """The fixed cost of a run [s], ``runs`` times: the wall time of a campaign run cut to
    MC_FIXED_CUT_S of sim time, flown in this process as a warm worker flies a run whose bag
    is not kept (parse, plan, module build, recorder, summary and digest, scratch directory),
    less its modules' compute time (the flight of the models). One cut run flies first, to
    warm what a worker has warm."""
    import dataclasses

    from atlas_core import kernelcache
    from atlas_sim.montecarlo import runner
    from atlas_sim.montecarlo.engine import make_spec

    kernelcache.load_cached()
    cut = dataclasses.replace(camp, scenario_raw={**camp.scenario_raw, "t_max_s": MC_FIXED_CUT_S})
    walls = []
    for k in range(runs + 1):
        spec = make_spec(cut, k, set())
        run_dir = os.path.join(runner.scratch_root(), f"bench_{k:05d}")
        t0 = time.perf_counter()
        summary, _per_step, why, _tb = runner.fly(spec, run_dir, bag=False)
        shutil.rmtree(run_dir, ignore_errors=True)
        if summary is None:
            raise RuntimeError(f"a cut run of {camp.name} failed: {why}")
        walls.append(time.perf_counter() - t0 - sum(summary["compute_s"].values()))
    shutil.rmtree(runner.scratch_root(), ignore_errors=True)
    return walls[1:]


def bench_mc(ctx: Context) -> Section:
    import statistics

    from atlas_sim.montecarlo.campaign import load_campaign
    from atlas_sim.montecarlo.engine import run_campaign

    path = os.path.join(ROOT, "campaigns", "nominal_mc.yaml")
    camp = load_campaign(path)
    t0 = time.perf_counter()
    s = run_campaign(camp, ctx.mc_runs, _fresh(os.path.join(ctx.tmp, "mc")), workers=2, progress=False)
    wall = time.perf_counter() - t0
    per = wall / ctx.mc_runs
    fixed = mc_fixed_cost_s(camp, 3 if ctx.quick else 10)
    sec = Section(f"Monte Carlo, campaigns/nominal_mc.yaml, {ctx.mc_runs} runs on 2 workers")
    sec.data = {
        "campaign": "nominal_mc.yaml",
        "runs": ctx.mc_runs,
        "workers": 2,
        "wall_s": round(wall, 2),
        "wall_per_run_s": round(per, 3),
        "successes": s.get("successes"),
        "run_wall_mean_s": (s.get("run_wall_s") or {}).get("mean"),
        "phases_s": s.get("phases_s"),
        "fixed_cost_s": {
            "median": round(statistics.median(fixed), 4),
            "max": round(max(fixed), 4),
            "runs": len(fixed),
            "cut_s": MC_FIXED_CUT_S,
        },
    }
    sec.row("seconds per run (cluster start included)", per, "s", "<= 0.6 s (aim 0.25 s)")
    sec.row("one run in a worker, mean wall", (s.get("run_wall_s") or {}).get("mean", float("nan")), "s")
    sec.row(
        f"fixed cost of a run (a run cut to {MC_FIXED_CUT_S:g} s), median",
        1e3 * statistics.median(fixed),
        "ms",
        "<= 50 ms",
    )
    sec.row("successes", f"{s.get('successes')} / {ctx.mc_runs}", "", ">= 99 of 100")
    return sec


def bench_barrier(ctx: Context) -> Section:
    """Stops per second of the lockstep loop: four modules that compute nothing, all due at every
    stop; the median of three runs (one with --quick), with the lowest and highest."""
    from atlas_sim.modes.distributed import run_distributed

    scen = load(os.path.join(HERE, "scenarios", "barrier.yaml"))
    rates, s = [], {}
    for _ in range(1 if ctx.quick else 3):
        s = run_distributed(scen, _fresh(os.path.join(ctx.tmp, "barrier")))
        rates.append(s["stops"] / s["lockstep_wall_s"] if s.get("lockstep_wall_s") else 0.0)
    rates.sort()
    rate = rates[len(rates) // 2]
    sec = Section("Lockstep barrier, 4 modules, distributed")
    sec.data = {
        "modules": 4,
        "barriers": s["stops"],
        "runs": len(rates),
        "barriers_per_s": round(rate, 1),
        "barriers_per_s_min": round(rates[0], 1),
        "barriers_per_s_max": round(rates[-1], 1),
        "target_barriers_per_s": 1500,
        "outcome": s["outcome"],
    }
    sec.row(f"barriers per second (median of {len(rates)})", rate, "/s", ">= 1500 /s (aim 2500)")
    sec.row("lowest .. highest", f"{rates[0]:.0f} .. {rates[-1]:.0f}", "/s")
    sec.row("one barrier", 1e6 / rate if rate else 0.0, "us")
    return sec


def bench_run(ctx: Context) -> Section:
    from atlas_sim.modes.distributed import run_distributed

    scen = load(ctx.nominal)
    c = composed_figures(scen, os.path.join(ctx.tmp, "composed"), repeats=1 if ctx.quick else 3)
    d = run_distributed(scen, _fresh(os.path.join(ctx.tmp, "distributed")))
    sec = Section(f"Nominal run ({scen.name}), both modes")
    sec.data = {
        "scenario": scen.name,
        "composed": c,
        "distributed": {
            "wall_s": d["wall_s"],
            "t_end_s": d["t_end_s"],
            "outcome": d["outcome"],
            "stops": d.get("stops"),
            "lockstep_loop_wall_s": d.get("lockstep_wall_s"),
            "module_compute_s": d.get("compute_s"),
            "lockstep_overhead_s": d.get("lockstep_overhead_s"),
            "same_digest_as_composed": d["digest"] == c["digest"],
        },
    }
    sec.row(f"composed wall ({c['outcome']})", c["wall_s"], "s", "<= 1.0 s")
    sec.row(f"distributed wall ({d['outcome']})", d["wall_s"], "s", "<= 10 s (aim 6 s)")
    sec.row("same digest in both modes", str(d["digest"] == c["digest"]))
    return sec


def _cpu_s(who) -> tuple[float, int, int]:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime, r.ru_nvcsw, r.ru_nivcsw


def bench_distributed(ctx: Context) -> Section:
    """The distributed nominal with its bag: wall time, CPU of every process per lockstep stop and
    where it goes (each process's own count of DDS takes, publishes and wake-ups, and its
    context switches: atlas_sim.ros.usage); the run of lowest wall of two (one with --quick)."""
    from atlas_sim.modes.distributed import run_distributed
    from atlas_sim.ros import usage

    scen = load(ctx.nominal)
    best = None
    for _ in range(1 if ctx.quick else 2):
        before = [_cpu_s(resource.RUSAGE_SELF), _cpu_s(resource.RUSAGE_CHILDREN)]
        s = run_distributed(scen, _fresh(os.path.join(ctx.tmp, "distributed")))
        after = [_cpu_s(resource.RUSAGE_SELF), _cpu_s(resource.RUSAGE_CHILDREN)]
        tot = [sum(a[i] - b[i] for a, b in zip(after, before)) for i in range(3)]
        if best is None or s["wall_s"] < best[0]["wall_s"]:
            best = (s, tot)
    s, (cpu, vcsw, ivcsw) = best
    stops = s.get("stops") or 1
    procs = {n: usage.per_stop(f, stops) for n, f in (s.get("processes") or {}).items()}
    loop_cpu = sum(p["cpu_ms"] for p in procs.values())
    sec = Section(f"Distributed nominal ({scen.name}) with bag, {stops} stops")
    sec.data = {
        "wall_s": s["wall_s"],
        "lockstep_loop_wall_s": s.get("lockstep_wall_s"),
        "outcome": s["outcome"],
        "digest": s.get("digest"),
        "stops": stops,
        "cpu_s_all_processes": round(cpu, 2),
        "cpu_ms_per_stop": round(1e3 * cpu / stops, 3),
        "loop_cpu_ms_per_stop": round(loop_cpu, 3),
        "context_switches_per_stop": round((vcsw + ivcsw) / stops, 1),
        "processes": procs,
        "target_wall_s": 10.0,
        "target_cpu_ms_per_stop": 2.5,
    }
    sec.row(f"wall ({s['outcome']})", s["wall_s"], "s", "<= 10 s (aim 6 s)")
    sec.row("  of which the lockstep loop", s.get("lockstep_wall_s") or 0.0, "s")
    sec.row("CPU, all processes, start-up included", 1e3 * cpu / stops, "ms/stop", "<= 2.5 ms/stop")
    sec.row("CPU, all processes, loop only", loop_cpu, "ms/stop")
    sec.row("context switches, all processes", (vcsw + ivcsw) / stops, "/stop")
    sec.title += (
        "; per process, over the loop and per stop: CPU ms | takes | publishes | wake-ups |"
        " voluntary | involuntary context switches; and the start-up CPU"
    )
    for n, p in procs.items():
        sec.row(
            f"  {n}",
            f"{p['cpu_ms']:.3f} | {p['takes']:.2f} | {p['publishes']:.2f} | {p['wakes']:.2f} | "
            f"{p['vcsw']:.1f} | {p['ivcsw']:.1f}; {p['startup_cpu_s']:.2f} s",
        )
    return sec


def bench_hybrid(ctx: Context) -> Section:
    """The terminal descent composed, and in hybrid mode with the Python and the C candidate GNC
    (only the candidate's node over DDS): run wall time of each, the lowest of two runs."""
    from atlas_sim import api

    term = os.path.join(ROOT, "scenarios", "terminal.yaml")
    build = os.path.join(ctx.tmp, "c_build")
    r = subprocess.run(
        [sys.executable, "-m", "atlas_sim.cli", "build-example", "c_candidate_gnc", "--build-dir", build],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    exe = r.stdout.strip().splitlines()[-1] if r.returncode == 0 and r.stdout.strip() else None
    cases = [("composed", None), ("hybrid, Python candidate", "python examples/candidate_gnc/candidate_gnc.py")]
    if exe:
        cases.append(("hybrid, C candidate", exe))
    sec = Section("Terminal descent: composed and hybrid (candidate GNC over DDS)")
    walls = {}
    for label, cmd in cases:
        best = None
        for k in range(1 if ctx.quick else 2):
            s = api.run(term, mode="composed", gnc_command=cmd, out=_fresh(os.path.join(ctx.tmp, f"hyb{k}"))).summary
            if best is None or s["wall_s"] < best["wall_s"]:
                best = s
        walls[label] = best["wall_s"]
        sec.data[label] = {"wall_s": best["wall_s"], "outcome": best["outcome"], "digest": best.get("digest")}
    base = walls["composed"]
    for label, w in walls.items():
        ratio = w / base if base else 0.0
        target = "<= 2x composed" if "C candidate" in label else ""
        sec.row(f"{label}", f"{w:.2f} s ({ratio:.2f}x composed)", "", target)
    if not exe:
        sec.row("C candidate", "not built: " + (r.stderr.strip().splitlines() or ["build failed"])[-1])
    sec.data["target_ratio_c"] = 2.0
    return sec


def bench_packages() -> dict:
    res = {}
    # the flight software's benchmark drives the framework, so it lives in atlas_sim
    for pkg, bench_mod in (
        ("atlas_dke", "atlas_dke.bench"),
        ("atlas_sen", "atlas_sen.bench"),
        ("atlas_act", "atlas_act.bench"),
        ("atlas_gnc", "atlas_sim.bench.gnc"),
    ):
        try:
            mod = importlib.import_module(bench_mod)
        except ImportError as exc:
            res[pkg] = {"error": f"no benchmark: {exc}"}
            continue
        try:
            res[pkg] = mod.bench()
        except Exception as exc:  # noqa: BLE001 - report, keep benchmarking the rest
            res[pkg] = {"error": f"{type(exc).__name__}: {exc}"}
    return res


def bench_tools(tmp: str, nominal: str) -> dict:
    res = {}
    for name, modname in (("analyze", "atlas_sim.analysis.cli"),):
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        fn = getattr(mod, "bench", None)
        if fn is not None:
            try:
                res[name] = fn(nominal, os.path.join(tmp, name))
            except Exception as exc:  # noqa: BLE001
                res[name] = {"error": f"{type(exc).__name__}: {exc}"}
    return res


def _flat_rows(sec: Section, prefix: str, d) -> None:
    for k, v in d.items():
        if isinstance(v, dict):
            _flat_rows(sec, f"{prefix}{k}.", v)
        elif isinstance(v, (int, float, str, bool)) and not k.endswith("_cpu"):
            sec.row(f"{prefix}{k}", v)


def bench_packages_section(ctx: Context) -> Section:
    sec = Section("Module packages' micro-benchmarks")
    sec.data = bench_packages()
    _flat_rows(sec, "", sec.data)
    return sec


def bench_tools_section(ctx: Context) -> Section:
    sec = Section("Tools")
    sec.data = bench_tools(ctx.tmp, ctx.nominal)
    _flat_rows(sec, "", sec.data)
    return sec


def bench_msgpath(ctx: Context) -> Section:
    from atlas_sim.bench.msgpath import TARGET_US, bench

    d = bench(nominal=ctx.nominal)
    sec = Section("Message path, composed (build + serialize + record, thread CPU)", data=d)
    nom = d["nominal"]
    sec.row("nominal mix, per message", nom["us_per_message"], "us", f"<= {TARGET_US:g} us (aim 1 us)")
    sec.row("nominal, all messages", nom["message_path_s"], "s", "<= 0.3 s")
    for tp, r in d["per_topic"].items():
        sec.row(
            f"  {r['type']} ({tp})",
            r["total_us"],
            "us",
            f"build {r['build_us']:.2f} + ser {r['serialize_us']:.2f} + rec {r['record_us']:.2f}",
        )
    return sec


EDIT_KERNEL = "atlas_gnc.navigation.update"  # the filter's measurement update: an edit to one kernel
EDIT_MODULE = "atlas_gnc.navigation"  # an edit to every kernel of the file
MARK_STALE = """
import sys
from atlas_core import kernelcache as kc
kc.import_all()
what = sys.argv[1]
edited = {kc.name_of(d) for d in kc.KERNELS if kc.name_of(d) == what or d.py_func.__module__ == what}
names = kc.callers_of(edited)
print(len(names), kc.mark_stale(names))
"""


def _edit_to_run(ctx: Context, warm: str, what: str, key: str) -> dict:
    """On a copy of the warm cache: the kernels an edit of ``what`` (a kernel or a module) makes
    stale, recompiled by the warm-up as ./atlas does, then a composed terminal run."""
    edit_dir = _fresh(os.path.join(ctx.tmp, f"cache_{key}"))
    shutil.copytree(warm, edit_dir)
    os.environ["NUMBA_CACHE_DIR"] = edit_dir
    r = subprocess.run([sys.executable, "-c", MARK_STALE, what], capture_output=True, text=True, cwd=ROOT)
    stale = (r.stdout.split() or ["?"])[0]
    recompile, recompile_cpu, _ = _timed([sys.executable, "-m", "atlas_sim.warmup"])
    term = os.path.join(ROOT, "scenarios", "terminal.yaml")
    run, _, rr = _timed(
        [
            sys.executable,
            "-m",
            "atlas_sim.cli",
            "run",
            term,
            "--mode",
            "composed",
            "--quiet",
            "--out",
            os.path.join(ctx.tmp, f"run_{key}"),
        ]
    )
    return {
        "edited": what,
        "stale_kernels": stale,
        "recompile_s": round(recompile, 2),
        "recompile_cpu_s": round(recompile_cpu, 2),
        "run_s": round(run, 2),
        "total_s": round(recompile + run, 2),
        "ok": rr.returncode == 0,
    }


def bench_kernels(ctx: Context) -> Section:
    """Cold compilation into an empty cache, and edit to run on copies of the warm cache."""
    sec = Section("Kernel compilation: cold, and edit to run")
    warm = os.environ.get("NUMBA_CACHE_DIR", os.path.join(ROOT, ".numba-cache"))
    env0 = dict(os.environ)
    try:
        os.environ["NUMBA_CACHE_DIR"] = _fresh(os.path.join(ctx.tmp, "cache_cold"))
        cold, cold_cpu, r = _timed([sys.executable, "-m", "atlas_sim.warmup"])
        m = re.search(r"compiled and cached (\d+) kernels", r.stderr or "")
        sec.data["cold"] = {
            "wall_s": round(cold, 2),
            "cpu_s": round(cold_cpu, 2),
            "ok": r.returncode == 0,
            "kernels": int(m.group(1)) if m else None,
        }
        sec.row(
            f"cold: every kernel into an empty cache ({m.group(1) if m else '?'} compilations; wall / CPU)",
            f"{cold:.1f} / {cold_cpu:.1f}",
            "s",
            "<= 30 s wall",
        )
        for key, what, target in (("edit_kernel", EDIT_KERNEL, "<= 10 s"), ("edit_file", EDIT_MODULE, "")):
            f = sec.data[key] = _edit_to_run(ctx, warm, what, key)
            sec.row(
                f"edit {what}: recompile {f['stale_kernels']} stale kernels (wall / CPU)",
                f"{f['recompile_s']:.1f} / {f['recompile_cpu_s']:.1f}",
                "s",
            )
            sec.row("  then ./atlas run terminal.yaml --mode composed", f["run_s"], "s")
            sec.row("  edit to run in all", f["total_s"], "s", target)
    finally:
        os.environ.clear()
        os.environ.update(env0)
    return sec


SECTIONS = {
    "kernels": bench_kernels,
    "rates": bench_rates,
    "startup": bench_startup,
    "mc": bench_mc,
    "barrier": bench_barrier,
    "distributed": bench_distributed,
    "hybrid": bench_hybrid,
    "run": bench_run,
    "msgpath": bench_msgpath,
    "packages": bench_packages_section,
    "tools": bench_tools_section,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas bench")
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "bench"))
    ap.add_argument("--only", choices=tuple(SECTIONS), action="append")
    ap.add_argument("--scenario", help="scenario of the run benchmarks (default scenarios/nominal.yaml)")
    ap.add_argument(
        "--quick",
        action="store_true",
        default=os.environ.get("ATLAS_BENCH_QUICK") == "1",
        help="fewer repetitions and Monte Carlo runs (development)",
    )
    ap.add_argument("--mc-runs", type=int, help="Monte Carlo runs (default 100, --quick 6)")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    nominal = args.scenario or os.path.join(ROOT, "scenarios", "nominal.yaml")
    results = {
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "load_avg_1min": round(os.getloadavg()[0], 2),
        },
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "quick": args.quick,
    }
    with tempfile.TemporaryDirectory(prefix="atlas-bench-") as tmp:
        ctx = Context(tmp, nominal, args.quick, args.mc_runs or (6 if args.quick else 100))
        for key in args.only or tuple(SECTIONS):
            try:
                sec = SECTIONS[key](ctx)
            except Exception as exc:  # noqa: BLE001 - report, benchmark the rest
                sec = Section(key, data={"error": f"{type(exc).__name__}: {exc}"})
                sec.row("error", f"{type(exc).__name__}: {exc}")
            results[key] = sec.data
            print(format_table([sec]), flush=True)
    with open(os.path.join(args.out, "bench.json"), "w") as fh:
        json.dump(results, fh, indent=1, default=str)
    print(
        f"\natlas bench: load average {results['machine']['load_avg_1min']} on {os.cpu_count()} CPUs; "
        f"figures in {os.path.join(args.out, 'bench.json')}"
    )
    return 0
