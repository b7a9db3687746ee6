"""./atlas tune: one control parameter swept, each value judged by its margins and a short Monte Carlo.

Purpose
    The tune -> validate loop of a GNC engineer: for each candidate value of a scenario
    parameter (a gain, by dotted path), the stability margins of the chosen loop along the
    descent (the worst over the linearization points) and a short Monte Carlo campaign
    with that value (success rate, miss, touchdown velocities, propellant), in one table
    and one plot, so a tuning is picked from evidence.
Assumptions
    The campaign is ``--campaign`` or campaigns/<scenario name>_mc.yaml when it exists, else
    the scenario itself (seeds varied); every value flies the same run seeds.
"""
from __future__ import annotations

import argparse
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
    return {"gain_margin_db": gm, "phase_margin_deg": pm, "delay_margin_s": dm, "crossover_radps": wc,
            "margins_pass": bool(ok)}


def mc_figures(table) -> dict:
    """Success rate and touchdown figures of a campaign table."""
    import numpy as np
    n = len(table)
    col = {c.lower(): c for c in table.columns}

    def pick(*names):
        for nm in names:
            if nm in col:
                return table[col[nm]].to_numpy(dtype=float)
        return None
    ok = pick("success", "within_criteria", "landed_within_criteria")
    miss = pick("miss_m", "touchdown_miss_m", "td_miss_m")
    vv = pick("v_vertical_mps", "touchdown_v_vertical_mps", "td_v_vertical_mps")
    vh = pick("v_horizontal_mps", "touchdown_v_horizontal_mps", "td_v_horizontal_mps")
    prop = pick("propellant_used_kg")
    out = {"runs": n, "success_rate": float(np.nanmean(ok)) if ok is not None and n else math.nan}
    for name, arr in (("miss_m", miss), ("v_vertical_mps", vv), ("v_horizontal_mps", vh),
                      ("propellant_used_kg", prop)):
        if arr is not None and np.isfinite(arr).any():
            a = np.abs(arr) if name.startswith("v_") else arr
            out[f"{name}_p50"] = float(np.nanpercentile(a, 50))
            out[f"{name}_p95"] = float(np.nanpercentile(a, 95))
    return out


def sweep(scenario: str, loop: str, param: str, values: list, runs: int, workers: int, out_dir: str,
          campaign: str | None = None, at: list[str] | None = None) -> list[dict]:
    """One row per value: the loop's worst margins and the Monte Carlo figures."""
    import atlas_sim.api as api
    from atlas_sim.linear import loops as lp
    from atlas_sim.linear.linearize import analyse
    from atlas_sim.scenario import load
    if loop not in lp.LOOPS:
        raise ValueError(f"--loop {loop}: not a loop (loops: {', '.join(lp.LOOPS)})")
    from atlas_sim.linear.linearize import load_with_requirements
    base = load(scenario)
    if campaign is None:
        guess = os.path.join(ROOT, "campaigns", f"{base.name}_mc.yaml")
        campaign = guess if os.path.exists(guess) else scenario
    _scen, req = load_with_requirements(campaign)          # the campaign's margin requirements, if any
    rows = []
    for k, v in enumerate(values):
        scen = load(scenario, sets=[f"{param}={json.dumps(v)}"])
        vdir = os.path.join(out_dir, f"value_{k}")
        os.makedirs(vdir, exist_ok=True)
        res = analyse(scen, at, vdir, plots=False, requirements=req)
        row = {"value": v, **worst(res, loop)}
        if runs > 0:
            table = api.mc(campaign, runs=runs, workers=workers, out=os.path.join(vdir, "mc"), set={param: v})
            row.update(mc_figures(table))
        rows.append(row)
    return rows


def render(rows: list[dict], loop: str, param: str) -> str:
    keys = ["value", "gain_margin_db", "phase_margin_deg", "delay_margin_s", "crossover_radps", "margins_pass",
            "success_rate", "miss_m_p95", "v_vertical_mps_p95", "v_horizontal_mps_p95", "propellant_used_kg_p50"]
    heads = ["value", "GM dB", "PM deg", "DM s", "wc rad/s", "margins", "success", "miss p95 m",
             "|vv| p95", "|vh| p95", "prop p50 kg"]
    lines = [f"tune {loop}: {param}", "  ".join(f"{h:>11s}" for h in heads)]
    for r in rows:
        cells = []
        for k in keys:
            v = r.get(k)
            if isinstance(v, bool):
                cells.append(f"{'pass' if v else 'FAIL':>11s}")
            elif isinstance(v, float):
                cells.append(f"{'inf' if math.isinf(v) else ('-' if math.isnan(v) else f'{v:.4g}'):>11s}")
            else:
                cells.append(f"{str(v) if v is not None else '-':>11s}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def plot(rows: list[dict], loop: str, param: str, path: str) -> str:
    from atlas_sim.figures import subplots
    x = [float(r["value"]) for r in rows]
    fig, axes = subplots(2, 2, figsize=(10, 7), sharex=True)
    series = ((axes[0, 0], "gain_margin_db", "gain margin [dB]"), (axes[0, 1], "phase_margin_deg", "phase margin [deg]"),
              (axes[1, 0], "success_rate", "success rate [-]"), (axes[1, 1], "miss_m_p95", "miss p95 [m]"))
    for ax, key, label in series:
        y = [r.get(key, math.nan) for r in rows]
        y = [math.nan if (v is None or (isinstance(v, float) and math.isinf(v))) else v for v in y]
        ax.plot(x, y, "o-")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(param.split(".")[-1] if "." in param else param)
    fig.suptitle(f"{loop}: {param}")
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.09, top=0.92, hspace=0.15, wspace=0.3)
    fig.savefig(path, dpi=80)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas tune", description="Sweep one parameter: margins and a short Monte Carlo.")
    ap.add_argument("scenario")
    ap.add_argument("--loop", required=True, help="vertical, roll, lateral_{east,north}_{inner,outer}")
    ap.add_argument("--param", required=True, help="dotted scenario path, e.g. modules.gnc.params.control.terminal.lateral.kd")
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
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    out = args.out or os.path.join(ROOT, "runs", f"tune-{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        os.makedirs(out, exist_ok=True)
        rows = sweep(args.scenario, args.loop, args.param, values, args.runs, args.workers, out, args.campaign, args.at)
    except (ConfigError, ValueError) as exc:
        print(f"atlas: tune: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"atlas: tune: {exc}", file=sys.stderr)
        return 2
    with open(os.path.join(out, "tune.json"), "w") as fh:
        json.dump(json_safe({"loop": args.loop, "param": args.param, "rows": rows}), fh, indent=1, default=str,
                  allow_nan=False)
    print(render(rows, args.loop, args.param))
    try:
        print(f"plot: {plot(rows, args.loop, args.param, os.path.join(out, 'tune.png'))}")
    except (TypeError, ValueError):
        pass
    print(f"tune.json in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
