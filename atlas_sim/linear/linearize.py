"""./atlas linearize: stability margins of every control loop over the descent.

Purpose
    Fly the scenario's reference trajectory (composed), freeze it at chosen instants
    (default: the middle of each phase and just after every gain switch; or ``--at``
    phases and times), linearize the plant from the truth models and the controller from
    the flight software's law with that phase's gains (atlas_sim.linear.loops), and for
    each loop give the gain, phase and delay margins and the crossover, the slosh modes
    against the attitude bandwidth, Bode and Nichols plots and a report. Requirements
    (scenario key ``margins:``, default 6 dB and 30 deg) give a verdict per loop; the exit
    status is 1 when one fails.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from atlas_sim.linear.requirements import Requirements, requirements_from

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def requirements_of(raw: dict | None) -> Requirements:
    """Margin requirements from a scenario's (or campaign's) ``margins:`` mapping."""
    return requirements_from(raw)


def load_with_requirements(path: str, sets=()):
    """(scenario, requirements) of a scenario file, or of a campaign file (its scenario with the
    campaign's ``set:``; the campaign's ``margins:`` over the scenario's)."""
    from atlas_sim.montecarlo.campaign import load_campaign
    from atlas_sim.run.scenario import load

    camp = load_campaign(path)
    if os.path.abspath(camp.scenario_path) == os.path.abspath(path):  # a plain scenario
        scen = load(path, sets=list(sets))
        return scen, requirements_of(scen.raw.get("margins"))
    fixed = [f"{k}={json.dumps(v)}" for k, v in camp.fixed.items()]
    scen = load(camp.scenario_path, sets=fixed + list(sets))
    margins = dict(scen.raw.get("margins") or {})
    margins.update(camp.margins or {})
    return scen, requirements_of(margins)


def gnc_params(scen):
    from atlas_core.config import build
    from atlas_gnc.params import Params

    entry = scen.module("gnc")
    return build(Params, dict(entry.params or {}), "modules.gnc.params")


def command_period_s(scen) -> float:
    from atlas_core.interfaces import T_ME

    for ln in scen.links:
        if ln.topic == T_ME:
            return ln.period_ns / 1e9
    return 0.25


def delays_s(scen) -> dict:
    """Input delays: link latencies gnc -> act -> dke, plus the RCS valve delay."""
    from atlas_core.interfaces import T_ME, T_PROFILE, T_RCS

    lat = {ln.topic: ln.latency_ns / 1e9 for ln in scen.links}
    act = dict(scen.module("act").params or {})
    open_delay = float((act.get("rcs") or {}).get("open_delay_s", 0.010))
    return {
        "me": lat.get(T_ME, 0.0) + lat.get(T_PROFILE, 0.0),
        "rcs": lat.get(T_RCS, 0.0) + lat.get(T_PROFILE, 0.0) + open_delay,
    }


def check_at(values: list[str] | None) -> None:
    """Refuse (ValueError) an --at entry that is neither a time [s] >= 0 nor a GNC phase
    name, before anything flies; a phase this descent never enters is refused after."""
    from atlas_gnc.modes import MODE_NAMES

    for v in values or ():
        try:
            t = float(v)
        except ValueError:
            if v not in MODE_NAMES:
                raise ValueError(f"--at {v}: neither a time [s] nor a phase ({', '.join(MODE_NAMES)})") from None
            continue
        if not math.isfinite(t) or t < 0.0:
            raise ValueError(f"--at {v}: a time must be a finite number of seconds >= 0")


def parse_at(values: list[str], ref) -> list[tuple[str, int]]:
    """--at entries: a phase name (its middle) or a time [s]."""
    check_at(values)
    pts = []
    names = {p[0] for p in ref.phases}
    for v in values:
        try:
            t = float(v)
        except ValueError:
            hits = [p for p in ref.phases if p[0] == v]
            if not hits:
                raise ValueError(
                    f"--at {v}: a phase this descent never enters (its phases: {', '.join(sorted(names))})"
                ) from None
            _n, t0, t1 = hits[0]
            pts.append((f"{v} middle", (t0 + t1) // 2))
            continue
        pts.append((f"t = {t:g} s", int(round(t * 1e9))))
    return pts


def analyse(
    scen,
    at: list[str] | None = None,
    out_dir: str | None = None,
    plots: bool = True,
    requirements: Requirements | None = None,
    reference=None,
    loops: tuple[str, ...] | None = None,
) -> dict:
    """margins.json's content for a scenario (and the plots/report in ``out_dir``); ``loops``:
    only these loops (default: every loop of atlas_sim.linear.loops.LOOPS)."""
    from atlas_sim.linear import loops as lp
    from atlas_sim.linear import plots as lplots
    from atlas_sim.linear import reference as rf
    from atlas_sim.linear.margins import frozen_time_min_radps, json_safe, margins
    from atlas_sim.linear.plant import slosh_modes

    wall0 = time.perf_counter()
    req = requirements or requirements_of(scen.raw.get("margins") if hasattr(scen, "raw") else None)
    check_at(at)
    ref = reference or rf.fly(scen, out_dir)
    pts = parse_at(at, ref) if at else rf.default_points(ref)
    Ts, dl, cfg = command_period_s(scen), delays_s(scen), gnc_params(scen)
    w_min = frozen_time_min_radps(rf.flight_duration_s(ref))
    result = {
        "scenario": scen.name,
        "seed": scen.seed,
        "command_period_s": Ts,
        "delays_s": dl,
        "frozen_time_min_radps": round(w_min, 6),
        "requirements": {
            "gain_margin_min_db": req.gain_margin_min_db,
            "phase_margin_min_deg": req.phase_margin_min_deg,
            "delay_margin_min_s": req.delay_margin_min_s,
        },
        "points": [],
    }
    files: dict[str, dict[str, str]] = {}
    all_pass = True
    for label, t_ns in pts:
        op = rf.point(ref, t_ns)
        ls, _P, A = lp.build(op, scen, Ts, dl, cfg)
        entry = {
            "label": label,
            "t_s": round(op.t_s, 6),
            "phase": op.phase,
            "mass_kg": round(op.mass_kg, 3),
            "thrust_N": round(op.thrust_N, 3),
            "loops": {},
        }
        att_wc = []
        for name in loops or lp.LOOPS:
            if ls.gains_zero.get(name):
                entry["loops"][name] = {
                    "open": True,
                    "margins": _open_margins(),
                    "pass": {"gain_margin": True, "phase_margin": True, "delay_margin": True},
                    "note": "no feedback on this loop in this phase",
                }
                continue
            L = ls.open_loop(name)
            m = margins(L, w_min)
            ok = m.passes(req)
            all_pass &= all(ok.values())
            entry["loops"][name] = {"margins": m.as_dict(), "pass": ok}
            if name.endswith("_inner") and math.isfinite(m.crossover_radps):
                att_wc.append(m.crossover_radps)
            if plots and out_dir:
                slug = f"{label}_{name}".replace(" ", "_").replace(">", "").replace("=", "").replace("-", "")
                title = f"{name} at {label} (t = {op.t_s:.1f} s, {op.phase})"
                files[f"{label}:{name}"] = {
                    "bode": os.path.basename(lplots.bode(L, m, title, os.path.join(out_dir, f"bode_{slug}.png"), req)),
                    "nichols": os.path.basename(
                        lplots.nichols(L, m, title, os.path.join(out_dir, f"nichols_{slug}.png"), req)
                    ),
                }
        wc = max(att_wc) if att_wc else math.nan
        entry["attitude_crossover_radps"] = None if not math.isfinite(wc) else round(wc, 6)
        entry["slosh_modes"] = [
            dict(d, ratio_to_attitude_crossover=(d["frequency_radps"] / wc if wc > 0 else math.inf))
            for d in slosh_modes(A)
        ]
        result["points"].append(entry)
    result["pass"] = bool(all_pass)
    result["wall_s"] = round(time.perf_counter() - wall0, 3)
    if out_dir:
        with open(os.path.join(out_dir, "margins.json"), "w") as fh:
            json.dump(json_safe(result), fh, indent=1, default=float, allow_nan=False)
        if plots:
            with open(os.path.join(out_dir, "report.html"), "w") as fh:
                fh.write(lplots.report(result, files, f"atlas linearize: {scen.name}"))
    return result


def _open_margins() -> dict:
    return {
        "gain_margin_db": None,
        "phase_margin_deg": None,
        "delay_margin_s": None,
        "crossover_radps": None,
        "phase_crossover_radps": None,
        "closed_loop_stable": True,
    }


def render(result: dict) -> str:
    """The terminal table of a result."""
    lines = [
        f"linearize {result['scenario']}: requirements GM >= {result['requirements']['gain_margin_min_db']} dB, "
        f"PM >= {result['requirements']['phase_margin_min_deg']} deg"
    ]
    lines.append(
        f"{'point':28s} {'loop':22s} {'GM [dB]':>8s} {'PM [deg]':>9s} {'DM [s]':>8s} {'wc [rad/s]':>10s}  verdict"
    )

    def f(v, w, p):
        return f"{'inf':>{w}s}" if v is None else f"{v:{w}.{p}f}"

    for pt in result["points"]:
        for name, lp in pt["loops"].items():
            m = lp["margins"]
            verdict = "open" if lp.get("open") else ("pass" if all(lp["pass"].values()) else "FAIL")
            lines.append(
                f"{pt['label'][:28]:28s} {name:22s} {f(m['gain_margin_db'], 8, 1)} "
                f"{f(m['phase_margin_deg'], 9, 1)} {f(m['delay_margin_s'], 8, 3)} "
                f"{f(m['crossover_radps'], 10, 3)}  {verdict}"
            )
        for sm in pt.get("slosh_modes", []):
            lines.append(
                f"{'':28s} slosh mode {sm['frequency_radps']:.3f} rad/s, damping {sm['damping']:.3f}, "
                f"{sm['ratio_to_attitude_crossover']:.1f} x the attitude crossover"
            )
    lines.append(f"verdict: {'PASS' if result['pass'] else 'FAIL'}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="./atlas linearize", description="Stability margins of the control loops along the descent."
    )
    ap.add_argument("scenario", nargs="?", default=os.path.join(ROOT, "scenarios", "nominal.yaml"))
    ap.add_argument("--at", nargs="+", metavar="PHASE|TIME_S", help="points: phase names or times [s]")
    ap.add_argument("--out", help="output directory (default runs/linearize-<scenario>-<time>)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    from atlas_core.config import ConfigError

    try:
        check_at(args.at)
    except ValueError as exc:
        print(f"atlas: linearize: {exc}", file=sys.stderr)
        return 2
    try:
        scen, req = load_with_requirements(args.scenario, args.set)
    except (ConfigError, OSError) as exc:
        print(f"atlas: scenario refused: {exc}", file=sys.stderr)
        return 2
    out = args.out or os.path.join(ROOT, "runs", f"linearize-{scen.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        print(f"atlas: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        result = analyse(scen, args.at, out, plots=not args.no_plots, requirements=req)
    except ValueError as exc:
        print(f"atlas: {exc}", file=sys.stderr)
        return 2
    print(render(result))
    print(f"margins.json, plots and report.html in {out}")
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
