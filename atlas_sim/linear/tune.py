"""./atlas tune: one control parameter swept, each value judged by its margins and a short Monte Carlo.

Purpose
    The tune -> validate loop of a GNC engineer: for each candidate value of a scenario
    parameter (a gain, by dotted path), the stability margins of the chosen loop along the
    descent (the worst over the linearization points) and a short Monte Carlo campaign
    with that value (success rate, miss, touchdown velocities, propellant), in one table
    and one plot, so a tuning is picked from evidence.
    A value meets the requirements when the loop's worst margins meet the ``margins:``
    requirements of the campaign (or scenario); the Monte Carlo figures are those of
    ``./atlas mc`` (atlas_sim.montecarlo.table.campaign_summary: the worst tail of
    |v_vertical|, |v_horizontal|, tilt and miss), on one Dask cluster started once for
    the sweep. Exit status: 0 a value meets the requirements, 1 none does, 2 bad input.
Assumptions
    The campaign is ``--campaign`` or campaigns/<scenario name>_mc.yaml when it exists, else
    the scenario itself (seeds varied); every value flies the same run seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

from atlas_sim.linear.margins import json_safe

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _value(text: str):
    import yaml

    return yaml.safe_load(text)


def worst(result: dict, loop: str) -> dict:
    """The worst margins of ``loop`` over the points of a linearize result."""
    gm = pm = dm = math.inf
    wc = math.nan
    ok = True
    for pt in result["points"]:
        lp = pt["loops"].get(loop)
        if lp is None or lp.get("open"):
            continue
        m = lp["margins"]
        g = math.inf if m["gain_margin_db"] is None else m["gain_margin_db"]
        p = math.inf if m["phase_margin_deg"] is None else m["phase_margin_deg"]
        d = math.inf if m["delay_margin_s"] is None else m["delay_margin_s"]
        if p < pm:
            wc = m["crossover_radps"] if m["crossover_radps"] is not None else math.nan
        gm, pm, dm = min(gm, g), min(pm, p), min(dm, d)
        ok &= all(lp["pass"].values())
    return {
        "gain_margin_db": gm,
        "phase_margin_deg": pm,
        "delay_margin_s": dm,
        "crossover_radps": wc,
        "margins_pass": bool(ok),
    }


def mc_figures(summary: dict) -> dict:
    """The Monte Carlo figures of a tune row, from the campaign summary (mc's own
    ``table.campaign_summary``): success with its interval, the worst touchdown tail."""
    pct = summary.get("percentiles") or {}
    prop = pct.get("propellant_used_kg") or {}
    return {
        "runs": summary["runs"],
        "successes": summary["successes"],
        "success_rate": summary["success_rate"],
        "success_ci95_wilson": summary["success_ci95_wilson"],
        "touchdown_tail": summary["touchdown_tail"],
        "propellant_used_kg_p50": prop.get("p50", math.nan),
        "wall_per_run_s": summary["wall_per_run_s"],
    }


def value_margins(scenario: str, sets: list[str], at, out_dir: str, req, loop: str) -> dict:
    """The worst margins of ``loop`` for one value (``sets``): a task of its own, so that it
    runs on a worker beside the Monte Carlo runs."""
    from atlas_sim.linear.linearize import analyse
    from atlas_sim.run.scenario import load

    return worst(analyse(load(scenario, sets=sets), at, out_dir, plots=False, requirements=req, loops=(loop,)), loop)


def sweep(
    scenario: str,
    loop: str,
    param: str,
    values: list,
    runs: int,
    workers: int,
    out_dir: str,
    campaign: str | None = None,
    at: list[str] | None = None,
    progress: bool = True,
) -> dict:
    """The sweep: {"requirements", "campaign", "runs", "rows"}, one row per value with the
    loop's worst margins, ``meets`` (the margin requirements) and the Monte Carlo figures.

    One Dask cluster, started once, runs everything: each value's linearization (only the
    swept loop) as a task, beside every value's campaign, so no worker waits for it.
    """
    from atlas_sim.linear import loops as lp
    from atlas_sim.linear.linearize import check_at, load_with_requirements
    from atlas_sim.montecarlo import runner
    from atlas_sim.montecarlo.campaign import load_campaign
    from atlas_sim.montecarlo.engine import run_campaign, with_sets
    from atlas_sim.run.scenario import load

    if loop not in lp.LOOPS:
        raise ValueError(f"--loop {loop}: not a loop (loops: {', '.join(lp.LOOPS)})")
    check_at(at)
    base = load(scenario)
    if campaign is None:
        guess = os.path.join(ROOT, "campaigns", f"{base.name}_mc.yaml")
        campaign = guess if os.path.exists(guess) else scenario
    _scen, req = load_with_requirements(campaign)  # the campaign's margin requirements, if any
    camp = load_campaign(campaign)
    sets = [[f"{param}={json.dumps(v)}"] for v in values]
    for st in sets:  # every value checked before anything runs
        load(scenario, sets=st)
    camps = [with_sets(camp, {param: v}) for v in values] if runs > 0 else []
    vdirs = [os.path.join(out_dir, f"value_{k}") for k in range(len(values))]
    for d in vdirs:
        os.makedirs(d, exist_ok=True)
    client = cluster = None
    try:
        if runs > 0 and workers > 0:
            client, cluster = runner.start_client(workers, None)
            margins = [
                client.submit(value_margins, scenario, st, at, d, req, loop, pure=False) for st, d in zip(sets, vdirs)
            ]
        else:
            margins = [value_margins(scenario, st, at, d, req, loop) for st, d in zip(sets, vdirs)]
        summaries = []
        for k, v in enumerate(values if runs > 0 else ()):
            failed = [f for f in margins if getattr(f, "status", "") == "error"]
            if failed:
                failed[0].result()  # raises the linearization's error here
            if progress:
                print(f"atlas tune: {param} = {v}: {runs} runs", file=sys.stderr)
            summaries.append(
                run_campaign(
                    camps[k], runs, os.path.join(vdirs[k], "mc"), workers=workers, progress=progress, client=client
                )
            )
        rows = []
        for k, v in enumerate(values):
            row = {"value": v, **(margins[k].result() if client is not None else margins[k])}
            row["meets"] = row["margins_pass"]
            if summaries:
                row.update(mc_figures(summaries[k]))
            rows.append(row)
    finally:
        if client is not None:
            runner.close_quietly(client, cluster)
    return {"campaign": campaign, "runs": runs, "requirements": dataclasses.asdict(req), "rows": rows}


TAIL_HEADS = {"v_vertical_mps": "|vv| m/s", "v_horizontal_mps": "|vh| m/s", "tilt_deg": "tilt deg", "miss_m": "miss m"}


def render(result: dict, loop: str, param: str) -> str:
    """The one table of a sweep: margins, verdict, success and the worst touchdown tail."""
    from atlas_sim.montecarlo.table import TAIL_KEYS, format_tail

    req = result["requirements"]
    runs = result["runs"]
    head = ["value", "GM dB", "PM deg", "DM s", "wc rad/s", "margins"]
    if runs:
        head += ["success", *[f"{TAIL_HEADS[k]} p95/p99/max" for k in TAIL_KEYS], "prop p50 kg"]
    table = [head]
    for r in result["rows"]:
        cells = [str(r["value"])]
        for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "crossover_radps"):
            v = r[key]
            cells.append("inf" if math.isinf(v) else ("-" if math.isnan(v) else f"{v:.4g}"))
        cells.append("pass" if r["meets"] else "FAIL")
        if runs:
            cells.append(f"{r['successes']}/{r['runs']}")
            cells += [format_tail(r["touchdown_tail"].get(k)) for k in TAIL_KEYS]
            cells.append(f"{r['propellant_used_kg_p50']:.4g}")
        table.append(cells)
    widths = [max(len(row[i]) for row in table) for i in range(len(head))]
    lines = [
        f"tune {loop}: {param}; requirements GM >= {req['gain_margin_min_db']:g} dB, "
        f"PM >= {req['phase_margin_min_deg']:g} deg, DM >= {req['delay_margin_min_s']:g} s"
        + (f"; {runs} Monte Carlo runs per value ({os.path.basename(result['campaign'])})" if runs else "")
    ]
    lines += ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in table]
    met = [r["value"] for r in result["rows"] if r["meets"]]
    lines.append(
        f"values meeting the requirements: {', '.join(map(str, met))}" if met else "no value meets the requirements"
    )
    return "\n".join(lines)


def figure(result: dict, loop: str, param: str):
    """tune.png: margins with their requirement lines, the success rate on a fixed 0-1 axis
    with its 95 % interval, the worst touchdown velocities against the criteria."""
    from matplotlib.figure import Figure

    from atlas_sim.run.summary import CRITERIA

    rows, req, runs = result["rows"], result["requirements"], result["runs"]
    try:
        x = [float(r["value"]) for r in rows]
        ticks = None
    except (TypeError, ValueError):  # values that are not numbers: one position each
        x, ticks = list(range(len(rows))), [str(r["value"]) for r in rows]

    def ys(key, sub=None):
        out = []
        for r in rows:
            v = r.get(key)
            if sub is not None:
                v = (v or {}).get(sub[0])
                v = v[sub[1]] if v else None
            out.append(math.nan if v is None or (isinstance(v, float) and math.isinf(v)) else float(v))
        return out

    fig = Figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 2, sharex=True)
    (a_gm, a_pm), (a_ok, a_v) = axes
    a_gm.plot(x, ys("gain_margin_db"), "o-", color="C0", label="worst gain margin")
    a_gm.axhline(req["gain_margin_min_db"], color="C3", ls=":", label=f"requirement {req['gain_margin_min_db']:g} dB")
    a_gm.set_ylabel("gain margin [dB]")
    a_pm.plot(x, ys("phase_margin_deg"), "o-", color="C0", label="worst phase margin")
    a_pm.axhline(
        req["phase_margin_min_deg"], color="C3", ls=":", label=f"requirement {req['phase_margin_min_deg']:g} deg"
    )
    a_pm.set_ylabel("phase margin [deg]")
    for ax, key in ((a_gm, "gain_margin_min_db"), (a_pm, "phase_margin_min_deg")):  # the requirement in view
        lo, hi = ax.get_ylim()
        lo, hi = min(lo, req[key]), max(hi, req[key])
        ax.set_ylim(lo - 0.08 * (hi - lo), hi + 0.08 * (hi - lo))
    if runs:
        rate = ys("success_rate")
        ci = [r.get("success_ci95_wilson") or (math.nan, math.nan) for r in rows]
        err = [
            [max(p - lo, 0.0) for p, (lo, _hi) in zip(rate, ci)],  # the interval's bound may round
            [max(hi - p, 0.0) for p, (_lo, hi) in zip(rate, ci)],
        ]  # to just inside the estimate
        a_ok.errorbar(
            x,
            rate,
            yerr=err,
            fmt="o-",
            color="C0",
            capsize=4,
            clip_on=False,
            label="success rate, 95 % Wilson interval",
        )
        for key, color in (("v_vertical_mps", "C0"), ("v_horizontal_mps", "C1")):
            a_v.plot(x, ys("touchdown_tail", (key, "max")), "o-", color=color, label=f"|{key[:-4]}| max")
            a_v.plot(x, ys("touchdown_tail", (key, "p95")), "s--", color=color, label=f"|{key[:-4]}| p95")
            a_v.axhline(CRITERIA[key], color=color, ls=":", label=f"criterion |{key[:-4]}| {CRITERIA[key]:g} m/s")
    a_ok.set_ylim(0.0, 1.0)
    a_ok.set_ylabel("success rate [-]")
    a_v.set_ylabel("touchdown velocity [m/s]")
    name = param.rsplit(".", 1)[-1]
    for ax in axes[1]:
        ax.set_xlabel(name)
        if ticks:
            ax.set_xticks(x, ticks)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0] and ax is not a_v:
            ax.legend(fontsize=8, loc="best")
    if runs:  # between the vertical and the horizontal traces, clear of both
        top = max(
            [
                CRITERIA["v_vertical_mps"],
                *[v for v in ys("touchdown_tail", ("v_vertical_mps", "max")) if math.isfinite(v)],
            ]
        )
        a_v.set_ylim(0.0, 1.15 * top)
        a_v.legend(fontsize=7, loc="center", ncol=2)
    fig.suptitle(
        f"{loop}: {param}\n{runs} Monte Carlo runs per value" if runs else f"{loop}: {param}\nmargins only", fontsize=10
    )
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.9, hspace=0.12, wspace=0.25)
    return fig


def plot(result: dict, loop: str, param: str, path: str) -> str:
    figure(result, loop, param).savefig(path, dpi=80)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="./atlas tune", description="Sweep one parameter: margins and a short Monte Carlo."
    )
    ap.add_argument("scenario")
    ap.add_argument("--loop", required=True, help="vertical, roll, lateral_{east,north}_{inner,outer}")
    ap.add_argument(
        "--param", required=True, help="dotted scenario path, e.g. modules.gnc.params.control.terminal.lateral.kd"
    )
    ap.add_argument("--values", required=True, help="comma-separated candidate values")
    ap.add_argument("--runs", type=int, default=10, help="Monte Carlo runs per value (0: margins only)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--campaign", help="campaign file for the Monte Carlo (default campaigns/<scenario>_mc.yaml)")
    ap.add_argument("--at", nargs="+", metavar="PHASE|TIME_S")
    ap.add_argument("--out", help="output directory (default runs/tune-<scenario>-<time>)")
    args = ap.parse_args(argv)
    from atlas_core.config import ConfigError

    values = [_value(v) for v in args.values.split(",") if v.strip()]
    if not values:
        print("atlas: tune: --values lists no value", file=sys.stderr)
        return 2
    if args.runs < 0:
        print("atlas: tune: --runs must be >= 0", file=sys.stderr)
        return 2
    from atlas_sim.linear.linearize import check_at

    try:
        check_at(args.at)
    except ValueError as exc:
        print(f"atlas: tune: {exc}", file=sys.stderr)
        return 2
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    out = args.out or os.path.join(ROOT, "runs", f"tune-{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        os.makedirs(out, exist_ok=True)
        result = sweep(
            args.scenario, args.loop, args.param, values, args.runs, args.workers, out, args.campaign, args.at
        )
    except (ConfigError, ValueError) as exc:
        print(f"atlas: tune: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"atlas: tune: {exc}", file=sys.stderr)
        return 2
    with open(os.path.join(out, "tune.json"), "w") as fh:
        json.dump(
            json_safe({"loop": args.loop, "param": args.param, **result}), fh, indent=1, default=str, allow_nan=False
        )
    plot(result, args.loop, args.param, os.path.join(out, "tune.png"))
    print(render(result, args.loop, args.param))
    print(f"tune.json and tune.png in {out}")
    return 0 if any(r["meets"] for r in result["rows"]) else 1


if __name__ == "__main__":
    sys.exit(main())
