"""report.html: the run's key figures as tables and its PNG plots, one self-contained page
(images referenced by relative file name, next to it)."""

from __future__ import annotations

import html
import json
import os

from atlas_sim.analysis.camera_nav import camera_nav_lines
from atlas_sim.analysis.faults import timeline_lines
from atlas_sim.analysis.metrics import OUTLIER_FACTOR


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return html.escape(json.dumps(v, default=float)[:300])
    return html.escape(str(v))


def _table(rows: list[tuple[str, object]]) -> str:
    return "<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in rows) + "</table>"


def _compute_table(ct: dict) -> str:
    """The compute time per step of every module: median, p95, max and mean, the outliers
    named (sim time and value), and what they do to the mean."""
    rows = []
    for n, d in ct.items():
        o = d.get("outliers") or {}
        named = "; ".join(f"t = {x['t_s']:.3f} s: {x['ms']:.3f}" for x in o.get("largest", []))
        more = o.get("count", 0) - len(o.get("largest", []))
        named += f"; {more} more" if more > 0 else ""
        wo = o.get("mean_without_ms")
        rows.append(
            f"<tr><td>{html.escape(n)}</td><td>{d['steps']}</td><td>{d['p50_ms']:.3f}</td>"
            f"<td>{d['p95_ms']:.3f}</td><td>{d['max_ms']:.3f}</td><td>{d['mean_ms']:.3f}</td>"
            f"<td>{'' if wo is None else f'{wo:.3f}'}</td><td>{d['total_s']:.3f}</td>"
            f"<td>{o.get('count', 0)} ({100 * o.get('share_of_total', 0.0):.0f} % of the total)"
            f"{': ' + html.escape(named) if named else ''}</td></tr>"
        )
    skewed = [n for n, d in ct.items() if d["mean_ms"] > d["p95_ms"]]
    note = (
        f" The mean of {', '.join(map(html.escape, skewed))} is above its p95: the outlier steps pull "
        "it up (their share of the total is in the last column); the median is the typical step."
        if skewed
        else ""
    )
    return (
        "<h2>Compute time per step [ms]</h2><table><tr><th>module</th><th>steps</th><th>median</th>"
        "<th>p95</th><th>max</th><th>mean</th><th>mean without outliers</th><th>total [s]</th>"
        f"<th>outliers (steps above {OUTLIER_FACTOR:g} medians): sim time and value [ms]</th></tr>"
        + "".join(rows)
        + "</table>"
        f"<p>Wall-clock compute time of each module step on this machine.{note}</p>"
    )


def render_report(metrics: dict, plots: dict[str, str], title: str) -> str:
    """HTML text of the report; ``plots`` maps a plot name to its PNG file name."""
    s = metrics.get("summary", {})
    td = s.get("touchdown") or {}
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
        "td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}img{max-width:100%}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<h2>Summary</h2>",
        _table(
            [
                (k, s.get(k))
                for k in (
                    "scenario",
                    "seed",
                    "mode",
                    "outcome",
                    "reason",
                    "t_end_s",
                    "propellant_used_kg",
                    "final_mode",
                    "digest",
                )
                if k in s
            ]
            + [(f"touchdown.{k}", v) for k, v in td.items()]
        ),
    ]
    ne = metrics.get("nav_error")
    if ne:
        parts.append(
            "<h2>Navigation error per phase</h2><table><tr><th>phase</th><th>t [s]</th>"
            "<th>pos RMS [m]</th><th>pos max [m]</th><th>vel RMS [m/s]</th><th>att RMS [deg]</th>"
            "<th>inside 3-sigma (pos/vel/att)</th></tr>"
        )
        for ph, d in ne.items():
            p, v, a = d["position_m"], d["velocity_mps"], d["attitude_deg"]
            ins = "/".join(_fmt(x.get("inside_3sigma_frac", "-")) for x in (p, v, a))
            parts.append(
                f"<tr><td>{html.escape(ph)}</td><td>{d['t_start_s']:.1f}-{d['t_end_s']:.1f}</td>"
                f"<td>{_fmt(p.get('rms'))}</td><td>{_fmt(p.get('max'))}</td><td>{_fmt(v.get('rms'))}</td>"
                f"<td>{_fmt(a.get('rms'))}</td><td>{ins}</td></tr>"
            )
        parts.append(
            "</table><p>Position and velocity errors per axis in the inertial frame I, attitude in "
            "body axes B (the frames of atlas_gnc's error-state covariance).</p>"
        )
    pp = metrics.get("propellant_per_phase_kg")
    if pp:
        parts.append("<h2>Propellant per phase [kg]</h2>" + _table([(k, v.get("total_kg")) for k, v in pp.items()]))
    rows = []
    if metrics.get("slosh"):
        rows.append(("peak slosh [m]", metrics["slosh"]["peak_m"]))
    if metrics.get("tilt"):
        rows += [("peak tilt [deg]", metrics["tilt"]["peak_deg"]), ("final tilt [deg]", metrics["tilt"]["final_deg"])]
    dv = metrics.get("divert") or {}
    rows += [(f"divert.{k}", v) for k, v in dv.items() if k != "divert_events"]
    if rows:
        parts.append("<h2>Peaks and diverts</h2>" + _table(rows))
    ct = metrics.get("compute_time_per_step")
    if ct:
        parts.append(_compute_table(ct))
    for key, title, lines, note in (
        (
            "faults",
            "Faults and FDIR",
            timeline_lines,
            "Detection latency: from the fault's start to the first FDIR detection of a unit of its kind; a "
            "detection with no such fault in force is a false alarm.",
        ),
        (
            "camera_nav",
            "Camera navigation: images against the performance models",
            camera_nav_lines,
            "Crater bearings: angle between each measured line of sight and the direction to its catalogue "
            "position from the true camera (false matches counted apart); VO: angle between the reported and "
            "the true direction of motion between key-frames. The error over sigma compares the angle with "
            "sqrt(2) sigma (craters, per-axis sigma) or sigma (VO).",
        ),
    ):
        if metrics.get(key):
            text = html.escape("\n".join(lines(metrics[key])))
            parts.append(f"<h2>{title}</h2><pre>{text}</pre><p>{note}</p>")
    events = metrics.get("events")
    if events:
        parts.append(
            "<h2>Events</h2><table><tr><th>t [s]</th><th>source</th><th>event</th></tr>"
            + "".join(
                f"<tr><td>{e['t_s']:.3f}</td><td>{html.escape(e['source'])}</td><td>{html.escape(e['text'])}</td></tr>"
                for e in events
            )
            + "</table>"
        )
    parts.append("<h2>Plots</h2>")
    for name, fname in plots.items():
        parts.append(f"<h3>{html.escape(name)}</h3><img src='{html.escape(os.path.basename(fname))}' alt='{name}'>")
    parts.append("<p>All figures: metrics.json.</p></body></html>")
    return "\n".join(parts)
