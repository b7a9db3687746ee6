"""./atlas bench: the performance figures of atlas on this machine.

- lockstep barrier throughput, four modules, distributed (DDS);
- wall time of the nominal run in each mode, split into module compute and lockstep
  overhead (distributed) or framework overhead (composed: scheduling, message building,
  serialization, recording);
- each module package's own micro-benchmarks (``<pkg>.bench.bench()``);
- Monte Carlo and analysis figures when those tools are present.

Writes bench.json in the output directory (default runs/bench).
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import sys
import tempfile
import time

from atlas_sim.scenario import load

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _fresh(path):
    shutil.rmtree(path, ignore_errors=True)
    return path


def bench_barrier(tmp: str) -> dict:
    from atlas_sim.distributed import run_distributed
    scen = load(os.path.join(HERE, "bench_scenarios", "barrier.yaml"))
    s = run_distributed(scen, _fresh(os.path.join(tmp, "barrier")))
    rate = s["stops"] / s["lockstep_wall_s"] if s.get("lockstep_wall_s") else 0.0
    return {"modules": 4, "barriers": s["stops"], "loop_wall_s": s["lockstep_wall_s"],
            "barriers_per_s": round(rate, 1), "target_barriers_per_s": 1000, "outcome": s["outcome"]}


def bench_run(path: str, tmp: str, repeats: int = 1) -> dict:
    from atlas_sim.composed import run_composed
    from atlas_sim.distributed import run_distributed
    scen = load(path)
    out = {"scenario": scen.name}
    best = None
    for i in range(repeats):
        timing = {}
        s = run_composed(scen, _fresh(os.path.join(tmp, f"composed{i}")), timing=timing)
        if best is None or s["wall_s"] < best[0]["wall_s"]:
            best = (s, timing)
    s, timing = best
    compute = sum(timing["compute_s"].values())
    out["composed"] = {"wall_s": s["wall_s"], "t_end_s": s["t_end_s"], "outcome": s["outcome"],
                       "stops": timing["stops"],
                       "module_compute_s": {k: round(v, 4) for k, v in timing["compute_s"].items()},
                       "framework_overhead_s": round(s["wall_s"] - compute, 4), "target_wall_s": 0.5,
                       "digest": s["digest"]}
    d = run_distributed(scen, _fresh(os.path.join(tmp, "distributed")))
    out["distributed"] = {"wall_s": d["wall_s"], "t_end_s": d["t_end_s"], "outcome": d["outcome"],
                          "stops": d.get("stops"), "lockstep_loop_wall_s": d.get("lockstep_wall_s"),
                          "module_compute_s": d.get("compute_s"), "lockstep_overhead_s": d.get("lockstep_overhead_s"),
                          "target_wall_s": 10.0, "target_lockstep_overhead_s": 8.0,
                          "same_digest_as_composed": d["digest"] == s["digest"]}
    return out


def bench_packages() -> dict:
    res = {}
    # the flight software's benchmark drives the framework, so it lives in atlas_sim
    for pkg, bench_mod in (("atlas_dke", "atlas_dke.bench"), ("atlas_sen", "atlas_sen.bench"),
                           ("atlas_act", "atlas_act.bench"), ("atlas_gnc", "atlas_sim.bench_gnc")):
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
    for name in ("mc", "analyze"):
        try:
            mod = importlib.import_module(f"atlas_sim.{name}")
        except ImportError:
            continue
        fn = getattr(mod, "bench", None)
        if fn is not None:
            try:
                res[name] = fn(nominal, os.path.join(tmp, name))
            except Exception as exc:  # noqa: BLE001
                res[name] = {"error": f"{type(exc).__name__}: {exc}"}
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas bench")
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "bench"))
    ap.add_argument("--only", choices=("barrier", "run", "packages", "tools"), action="append")
    ap.add_argument("--scenario", help="scenario for the run benchmark (default scenarios/nominal.yaml)")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    only = set(args.only or ("barrier", "run", "packages", "tools"))
    nominal = args.scenario or os.path.join(ROOT, "scenarios", "nominal.yaml")
    if not os.path.exists(nominal):
        nominal = os.path.join(ROOT, "tests", "scenarios", "falling.yaml")
    results = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
               "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    with tempfile.TemporaryDirectory(prefix="atlas-bench-") as tmp:
        if "packages" in only:
            results["packages"] = bench_packages()
            print(json.dumps({"packages": results["packages"]}, indent=1))
        if "barrier" in only:
            results["barrier"] = bench_barrier(tmp)
            print(json.dumps({"barrier": results["barrier"]}, indent=1))
        if "run" in only:
            results["run"] = bench_run(nominal, tmp, repeats=3)
            print(json.dumps({"run": results["run"]}, indent=1))
        if "tools" in only:
            results["tools"] = bench_tools(tmp, nominal)
            print(json.dumps({"tools": results["tools"]}, indent=1))
    with open(os.path.join(args.out, "bench.json"), "w") as fh:
        json.dump(results, fh, indent=1)
    print(f"atlas bench: figures in {os.path.join(args.out, 'bench.json')}")
    return 0
