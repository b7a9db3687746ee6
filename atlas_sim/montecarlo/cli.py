"""./atlas mc CAMPAIGN|SCENARIO [--runs N | --verify] [--workers W] [--scheduler ADDRESS] [--out DIR]

Monte Carlo campaign of a scenario: dispersions declared in a campaign file
(atlas_sim.montecarlo.campaign), per-run seeds derived from the campaign seed, runs
composed on Dask (a LocalCluster of W single-threaded processes, or the scheduler at
ADDRESS; no shared storage needed: every result comes back through Dask), every run's
summary kept, bags kept for failed runs and for ``keep_bags``.

``--verify`` runs the sequential verification of the campaign's ``requirements``
(atlas_sim.montecarlo.sequential): it states the zero-failure run count of each, runs
until every requirement is shown met or violated (or the budget ``--max-runs`` is
spent), and reports verdicts, bounds, failing runs' seeds and a failure analysis.

Outputs in DIR: campaign.parquet and campaign.csv (one row a run), summary.json
(success rate with 95 % intervals, percentiles), landing_dispersion.png,
touchdown_velocity.png, propellant.png, summaries.jsonl (every finished run's row and
summary, appended as it arrives: the durable table a campaign resumes from),
campaign.json (the campaign as run), runs/run_KKKKK/; with --verify also
verification.json, report.html and the sensitivity plots.
A DIR that holds an interrupted run of the same campaign is resumed: finished runs are
not run again. ``--rerun K`` runs K again in this process and checks its digest.
Exit status: 0 done (with --verify: every requirement met), 1 a requirement violated,
2 bad input or a scheduler out of reach, 3 a requirement undecided at the budget, 130 interrupted (Ctrl-C, SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from atlas_core.config import ConfigError

EXIT_VIOLATED, EXIT_USAGE, EXIT_UNDECIDED, EXIT_INTERRUPTED = 1, 2, 3, 130


# ------------------------------------------------------------------ the command
def _fmt_summary(s: dict) -> str:
    from atlas_sim.montecarlo import table

    lo, hi = s["success_ci95_wilson"]
    lines = [
        f"atlas mc {s['campaign']}: {s['successes']}/{s['runs']} successful "
        f"({100 * s['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} % Wilson)"
        if s["runs"]
        else f"atlas mc {s['campaign']}: no run finished",
        f"  outcomes: {', '.join(f'{k} {v}' for k, v in s['outcomes'].items())}",
        f"  wall {s['wall_s']:.1f} s, {s['wall_per_run_s']:.2f} s per run"
        + (f"; resumed with {s['resumed_with']} runs done" if s.get("resumed_with") else ""),
    ]
    if s.get("not_run"):
        lines.append(
            f"  {s['not_run']} runs not run ({s.get('stopped')}); run the same command with "
            f"--out of this folder to resume"
        )
    tails = {k: t for k, t in (s.get("touchdown_tail") or {}).items() if t}
    if tails:
        lines.append(f"  touchdown, worst tail over {max(t['n'] for t in tails.values())} runs: p95 / p99 / max")
        for k, t in tails.items():
            lines.append(f"    {table.TAIL_KEYS[k]:22s} {table.format_tail(t)}")
    prop = s["percentiles"].get("propellant_used_kg")
    if prop:
        lines.append(f"  propellant used [kg]: p50 {prop['p50']:.3g}, p95 {prop['p95']:.3g}, max {prop['max']:.3g}")
    for f in s["failures"][:10]:
        lines.append(f"  run {f['run']} (seed {f.get('seed', '?')}) failed: {f['reason'][:160]}")
    for w in s.get("warnings", [])[:10]:
        lines.append(f"  WARNING: {w['text']}")
    if len(s.get("warnings", [])) > 10:
        lines.append(f"  ... {len(s['warnings']) - 10} more warnings in summary.json")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas mc", description=__doc__.splitlines()[0])
    ap.add_argument("campaign", help="campaign file (campaigns/*.yaml) or a plain scenario file")
    ap.add_argument("--runs", type=int, help="number of runs (default: the campaign's runs, 10 for a scenario)")
    ap.add_argument(
        "--verify",
        action="store_true",
        help="sequential verification of the campaign's requirements (stops when all are decided)",
    )
    ap.add_argument("--max-runs", type=int, metavar="N", help="run budget (with --verify: of the sequential test)")
    ap.add_argument("--max-wall", type=float, metavar="SECONDS", help="stop after this wall time (resumable)")
    ap.add_argument("--workers", type=int, default=2, help="local Dask worker processes (0: in this process)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:8786)")
    ap.add_argument(
        "--out", help="campaign directory (default runs/mc-<name>-<time>-<pid>-<n>); an existing one resumes"
    )
    ap.add_argument("--seed", type=int, help="override the campaign seed")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change the campaign's scenario at a dotted path (VALUE is YAML), before the "
        "dispersions; repeatable; recorded in every run's bag",
    )
    ap.add_argument("--keep-bags", default="", help="comma-separated run indices whose bags are kept")
    ap.add_argument("--rerun", type=int, metavar="K", help="run K again (in this process), check its digest")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    from atlas_sim import api
    from atlas_sim.montecarlo.engine import check_limits
    from atlas_sim.run.rundir import default_run_dir
    from atlas_sim.run.scenario import parse_assignment

    try:
        camp = api.load_campaign(args.campaign, args.seed)
        if args.set:
            camp = api.load_campaign(camp, set=dict(parse_assignment(a) for a in args.set))
        keep = {int(x) for x in args.keep_bags.split(",") if x.strip()}
        check_limits(camp, args.runs, args.max_runs, args.max_wall, args.verify, args.campaign)
    except (ConfigError, ValueError) as exc:
        print(f"atlas mc: campaign refused: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except api.AtlasError as exc:
        print(f"atlas mc: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = args.out or default_run_dir("mc-" + camp.name)
    try:
        if args.rerun is not None:
            res = api.mc_rerun(camp, args.rerun, out)
        else:
            table = api.mc(
                camp,
                runs=args.runs,
                workers=args.workers,
                out=out,
                scheduler=args.scheduler,
                verify=args.verify,
                max_runs=args.max_runs,
                max_wall=args.max_wall,
                keep_bags=keep,
                progress=not args.quiet,
                log=sys.stderr,
            )
    except api.AtlasError as exc:
        print(f"atlas mc: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.rerun is not None:
        print(json.dumps(res, indent=1))
        if res["matches"] is False:
            print(f"atlas mc: run {args.rerun} digest differs from the campaign table", file=sys.stderr)
            return 1
        return 0 if res["digest"] else 1
    summ = table.attrs["summary"]
    print(_fmt_summary(summ))
    print(f"  table {os.path.join(out, 'campaign.parquet')}, summary {os.path.join(out, 'summary.json')}")
    if args.verify:
        from atlas_sim.montecarlo.verification import render_verdicts

        print(render_verdicts(summ["verification"], camp, out))
    if (summ.get("stopped") or "").startswith("interrupted"):
        print(
            f"atlas mc: {summ['stopped']}: {summ['runs']} runs finished and written, {summ['not_run']} not run; "
            f"resume with the same command and --out {out}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if args.verify:
        verdicts = [r["verdict"] for r in summ["verification"]["requirements"]]
        if "violated" in verdicts:
            return EXIT_VIOLATED
        if any(v != "met" for v in verdicts):
            return EXIT_UNDECIDED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
