"""./atlas mc CAMPAIGN|SCENARIO --runs N [--workers W] [--scheduler ADDRESS] [--out DIR] [--rerun K]

Monte Carlo campaign of a scenario: dispersions declared in a campaign file
(atlas_sim.montecarlo.campaign), per-run seeds derived from the campaign seed, runs
composed on Dask (a LocalCluster of W single-threaded processes, or the scheduler at
ADDRESS), every run's summary kept, bags kept for failed runs and for ``keep_bags``.

Outputs in DIR: campaign.parquet and campaign.csv (one row a run), summary.json
(success rate with 95 % intervals, percentiles), landing_dispersion.png,
touchdown_velocity.png, propellant.png, summaries.jsonl (every run's summary),
campaign.json (the campaign as run: seeds and dispersed values), runs/run_KKKKK/.
``--rerun K`` runs K again in this process and checks its digest against DIR's table.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from atlas_core.config import ConfigError


def _root() -> str:
    return os.environ.get("ATLAS_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def make_specs(camp, runs: list[int], out_dir: str, keep: set[int]) -> list[dict]:
    """The task spec of every run index in ``runs`` (scenario mapping, seed, values, directory)."""
    from atlas_sim.montecarlo.campaign import run_mapping
    specs = []
    for k in runs:
        raw, seed, values = run_mapping(camp, k)
        specs.append({"run": k, "seed": seed, "values": values, "scenario_raw": raw,
                      "scenario_path": camp.scenario_path, "run_dir": os.path.join(out_dir, "runs", f"run_{k:05d}"),
                      "keep_bag": k in keep})
    return specs


def run_campaign(camp, n_runs: int, out_dir: str, workers: int = 2, scheduler: str | None = None,
                 progress: bool = True, keep: set[int] | None = None, task=None) -> dict:
    """Run ``n_runs`` runs of ``camp``; write every output to ``out_dir``; return the summary."""
    from atlas_sim.montecarlo import plots, runner, table
    os.makedirs(os.path.join(out_dir, "runs"), exist_ok=True)
    keep = set(camp.keep_bags) | set(keep or ())
    wall0 = time.perf_counter()
    specs = make_specs(camp, list(range(n_runs)), out_dir, keep)
    with open(os.path.join(out_dir, "campaign.json"), "w") as fh:
        json.dump({"name": camp.name, "campaign_file": camp.path, "scenario": camp.scenario_path,
                   "campaign_seed": camp.seed, "runs": n_runs, "keep_bags": sorted(keep),
                   "dispersions": camp.dispersions, "set": camp.fixed,
                   "run_seeds": {s["run"]: s["seed"] for s in specs},
                   "values": {s["run"]: s["values"] for s in specs}}, fh, indent=1, default=str)
    kw = {} if task is None else {"task": task}
    if workers <= 0 and not scheduler:
        rows = runner.execute_inline(specs, progress=progress, **kw)
    else:
        rows = runner.execute(specs, workers=workers, scheduler=scheduler, progress=progress, **kw)
    wall = time.perf_counter() - wall0
    with open(os.path.join(out_dir, "summaries.jsonl"), "w") as fh:
        for r in rows:
            fh.write(json.dumps({"run": r["run"], "seed": r["seed"], "status": r["status"],
                                 "failure_reason": r["failure_reason"], "summary": r["summary"]}, default=float) + "\n")
            rd = os.path.join(out_dir, "runs", f"run_{r['run']:05d}")
            if r["summary"] and not os.path.exists(os.path.join(rd, "summary.json")):
                os.makedirs(rd, exist_ok=True)       # the run went on a machine without this filesystem
                with open(os.path.join(rd, "summary.json"), "w") as f2:
                    json.dump(r["summary"], f2, indent=1, default=float)
    df = table.write_table(rows, os.path.join(out_dir, "campaign"))
    summ = table.campaign_summary(df, wall, workers if not scheduler else -1)
    summ.update({"campaign": camp.name, "scenario": camp.scenario_path, "campaign_seed": camp.seed,
                 "scheduler": scheduler or "local"})
    summ["plots"] = {}
    for name, fn in plots.PLOTS.items():
        try:
            summ["plots"][name] = os.path.basename(fn(df, os.path.join(out_dir, f"{name}.png")))
        except Exception as exc:  # noqa: BLE001
            summ.setdefault("plot_errors", {})[name] = f"{type(exc).__name__}: {exc}"
    with open(os.path.join(out_dir, "summary.json"), "w") as fh:
        json.dump(summ, fh, indent=1, default=float)
    return summ


def rerun(camp, k: int, out_dir: str) -> dict:
    """Run k of the campaign again, in this process; compare its digest with out_dir's table."""
    from atlas_sim.montecarlo import runner
    spec = make_specs(camp, [k], out_dir, {k})[0]
    spec["run_dir"] = os.path.join(out_dir, f"rerun_{k:05d}")
    row = runner.run_task(spec)
    digest = (row["summary"] or {}).get("digest", "")
    res = {"run": k, "seed": spec["seed"], "digest": digest, "outcome": (row["summary"] or {}).get("outcome"),
           "failure_reason": row["failure_reason"], "run_dir": spec["run_dir"], "campaign_digest": None}
    csv = os.path.join(out_dir, "campaign.csv")
    if os.path.exists(csv):
        import pandas as pd
        df = pd.read_csv(csv, keep_default_na=False)
        hit = df[df["run"] == k]
        if len(hit):
            res["campaign_digest"] = str(hit.iloc[0]["digest"])
            res["campaign_seed_in_table"] = int(hit.iloc[0]["seed"])
    res["matches"] = None if res["campaign_digest"] is None else res["campaign_digest"] == digest
    return res


def _fmt_summary(s: dict) -> str:
    lo, hi = s["success_ci95_wilson"]
    lines = [f"atlas mc {s['campaign']}: {s['successes']}/{s['runs']} successful "
             f"({100 * s['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} % Wilson)",
             f"  outcomes: {', '.join(f'{k} {v}' for k, v in s['outcomes'].items())}",
             f"  wall {s['wall_s']:.1f} s, {s['wall_per_run_s']:.2f} s per run"]
    p = s["percentiles"]
    for c, label in (("td_miss_m", "miss [m]"), ("td_v_vertical_mps", "v_vertical [m/s]"),
                     ("propellant_used_kg", "propellant used [kg]")):
        if p.get(c):
            lines.append(f"  {label}: p50 {p[c]['p50']:.3g}, p95 {p[c]['p95']:.3g}, p99 {p[c]['p99']:.3g}")
    for f in s["failures"][:10]:
        lines.append(f"  run {f['run']} failed: {f['reason'][:160]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas mc", description=__doc__.splitlines()[0])
    ap.add_argument("campaign", help="campaign file (campaigns/*.yaml) or a plain scenario file")
    ap.add_argument("--runs", type=int, help="number of runs (default: the campaign's runs, 10 for a scenario)")
    ap.add_argument("--workers", type=int, default=2, help="local Dask worker processes (0: in this process)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:8786)")
    ap.add_argument("--out", help="campaign directory (default runs/mc-<name>-<time>)")
    ap.add_argument("--seed", type=int, help="override the campaign seed")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change the campaign's scenario at a dotted path (VALUE is YAML), before the "
                         "dispersions; repeatable; recorded in every run's bag")
    ap.add_argument("--keep-bags", default="", help="comma-separated run indices whose bags are kept")
    ap.add_argument("--rerun", type=int, metavar="K", help="run K again (in this process), check its digest")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    from atlas_sim.montecarlo.campaign import check_paths, load_campaign
    from atlas_sim.scenario import apply_sets, check_seed, parse_assignment
    try:
        camp = load_campaign(args.campaign)
        import dataclasses
        if args.seed is not None:
            camp = dataclasses.replace(camp, seed=check_seed(args.seed, "--seed"))
        if args.set:     # the command line wins over the campaign's own set: entries
            sets = dict(parse_assignment(a) for a in args.set)
            camp = dataclasses.replace(camp, scenario_raw=apply_sets(camp.scenario_raw, sets),
                                       fixed={k: v for k, v in camp.fixed.items() if k not in sets})
            check_paths(camp)
        keep = {int(x) for x in args.keep_bags.split(",") if x.strip()}
    except (ConfigError, ValueError) as exc:
        print(f"atlas mc: campaign refused: {exc}", file=sys.stderr)
        return 2
    out = args.out or os.path.join(_root(), "runs", f"mc-{camp.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    os.makedirs(out, exist_ok=True)
    if args.rerun is not None:
        res = rerun(camp, args.rerun, out)
        print(json.dumps(res, indent=1))
        if res["matches"] is False:
            print(f"atlas mc: run {args.rerun} digest differs from the campaign table", file=sys.stderr)
            return 1
        return 0 if res["digest"] else 1
    n = args.runs or camp.runs
    print(f"atlas mc: {camp.name}, {n} runs, {'scheduler ' + args.scheduler if args.scheduler else f'{args.workers} workers'}"
          f" -> {out}", file=sys.stderr)
    summ = run_campaign(camp, n, out, workers=args.workers, scheduler=args.scheduler,
                        progress=not args.quiet, keep=keep)
    print(_fmt_summary(summ))
    print(f"  table {os.path.join(out, 'campaign.parquet')}, summary {os.path.join(out, 'summary.json')}")
    return 0


def bench(nominal_scenario_path: str, tmpdir: str, runs: int = 4, workers: int = 2) -> dict:
    """A small campaign of the nominal scenario (seeds vary) on a LocalCluster of 2 workers:
    wall seconds per run, and the 100-run extrapolation (runs ~ independent)."""
    from atlas_sim.montecarlo.campaign import load_campaign
    camp = load_campaign(nominal_scenario_path)
    t0 = time.perf_counter()
    s = run_campaign(camp, runs, os.path.join(tmpdir, "campaign"), workers=workers, progress=False)
    wall = time.perf_counter() - t0
    per_run = s["run_wall_s"]["mean"] if s.get("run_wall_s") else float("nan")
    return {"scenario": os.path.basename(nominal_scenario_path), "runs": runs, "workers": workers,
            "wall_s": round(wall, 2), "wall_per_run_s": round(wall / runs, 3),
            "run_compute_wall_mean_s": round(per_run, 3),
            "extrapolated_100_runs_wall_per_run_s": round(per_run / workers, 3),
            "target_wall_per_run_s": 0.25, "successes": s["successes"]}


if __name__ == "__main__":
    raise SystemExit(main())
