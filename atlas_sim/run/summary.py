"""The run summary (summary.json) and its terminal rendering.

Built from what the recorder kept (events, last truth, last GNC telemetry, the filter
health of the run), so the same code serves every run mode and any GNC that publishes
the standard telemetry.
"""

from __future__ import annotations

import json
import math

import numpy as np

from atlas_core import frames
from atlas_sim.analysis.faults import fault_timeline
from atlas_sim.analysis.metrics import miss_m

# Touchdown criteria defaults (REFERENCE.md), used to flag a landing outside them.
CRITERIA = {"v_vertical_mps": 1.5, "v_horizontal_mps": 0.5, "tilt_deg": 5.0, "rate_dps": 3.0, "miss_m": 250.0}

#: events kept in summary.json (and shown at the end of a run) at most
EVENTS_MAX = 50

# nav_error: key -> (GncTelemetry field, TruthState field, how they are compared); the ICD
# (atlas_sim.run.icd) publishes this table to candidate GNC teams.
NAV_ERROR_FIELDS = {
    "position_m": ("r_bl_l_est_m", "r_bl_l_m", "norm of the difference [m]"),
    "velocity_mps": ("v_bl_l_est_mps", "v_bl_l_mps", "norm of the difference [m/s]"),
    "attitude_deg": ("q_lb_est", "q_lb", "angle of q_lb_est* q_lb [deg]"),
}


TRUTH_TOPIC, TELEMETRY_TOPIC = "/atlas/dke/truth", "/atlas/gnc/telemetry"
# the columns filter_health needs (atlas_sim.analysis.metrics.nav_errors): errors in I and B
HEALTH_FIELDS = {
    TRUTH_TOPIC: ("r_bi_i_m", "v_bi_i_mps", "q_ib"),
    TELEMETRY_TOPIC: ("r_bi_i_est_m", "v_bi_i_est_mps", "q_ib_est", "cov_diag"),
}


def health_from_cdr(raws: dict[str, list], types: dict[str, str]) -> dict | None:
    """``filter_health`` (atlas_sim.analysis.metrics, the function of ./atlas analyze too)
    of a recording: ``raws`` holds the canonical CDR bytes of the truth and telemetry
    topics in recorded order, ``types`` their message types. None without telemetry."""
    from atlas_io import cdr
    from atlas_io import cdrbulk
    from atlas_sim.analysis import metrics
    from atlas_io.typestore import typestore

    tel_raw = raws.get(TELEMETRY_TOPIC) or []
    if not tel_raw or TELEMETRY_TOPIC not in types:
        return None
    last = cdr.decoder(types[TELEMETRY_TOPIC])(tel_raw[-1])
    cols = {}
    for topic, fields in HEALTH_FIELDS.items():
        if raws.get(topic) and topic in types:
            cols[topic] = cdrbulk.decode(typestore(), types[topic], raws[topic], fields)
    ne = metrics.nav_errors(cols.get(TRUTH_TOPIC), cols.get(TELEMETRY_TOPIC))
    return metrics.filter_health(ne, list(last.sensor_names), list(last.accepted), list(last.rejected))


def _quat_angle_deg(q_a, q_b) -> float:
    dq = frames.qmul(frames.qconj(np.asarray(q_a, float)), np.asarray(q_b, float))
    return math.degrees(float(np.linalg.norm(frames.rotvec_from_quat(dq))))


def build_summary(
    rec, scen, mode: str, outcome: str, reason: str, t_end_ns: int, wall_s: float, extra: dict | None = None
) -> dict:
    truth = rec.last_message("/atlas/dke/truth")
    tel = rec.last_message("/atlas/gnc/telemetry")
    act = rec.last_message("/atlas/act/telemetry")
    touchdown_ev = next((e for e in rec.events if e["kind"] == "touchdown"), None)
    summary = {
        "outcome": outcome,
        "reason": reason,
        "t_end_s": t_end_ns / 1e9,
        "wall_s": round(wall_s, 4),
        "mode": mode,
        "seed": scen.seed,
        "scenario": scen.name,
        "scenario_path": scen.path,
    }
    target = np.zeros(3)
    if tel is not None:
        target = np.asarray(tel.r_target_l_m, float)
        summary["diverts_done"] = int(tel.diverts_done)
        summary["final_mode"] = tel.mode_name
    td = None
    if touchdown_ev is not None:
        d = touchdown_ev["detail"]
        r = np.asarray(d.get("r_BL_L_m", [0.0, 0.0, 0.0]), float)
        td = {k: d.get(k) for k in ("v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps")}
        td["t_s"] = touchdown_ev["t_s"]
        td["r_BL_L_m"] = r.tolist()
        td["target_L_m"] = target.tolist()
        td["miss_m"] = miss_m(r, target)
        failed = [k for k, lim in CRITERIA.items() if td.get(k) is not None and abs(td[k]) > lim]
        td["within_criteria"] = not failed
        td["criteria_failed"] = failed
    summary["touchdown"] = td
    if truth is not None:
        prop = list(truth.propellant_kg)
        first = rec.last_message("/atlas/dke/truth", first=True)
        initial = float(sum(first.propellant_kg))
        summary["propellant_remaining_kg"] = float(sum(prop))
        summary["propellant_used_kg"] = initial - float(sum(prop))
        summary["mass_end_kg"] = float(truth.mass_kg)
    if truth is not None and tel is not None:
        ne = {"t_s": (tel.header.stamp.sec * 1e9 + tel.header.stamp.nanosec) / 1e9}
        for key, (est, tru, _how) in NAV_ERROR_FIELDS.items():
            e, t = getattr(tel, est), getattr(truth, tru)
            ne[key] = (
                _quat_angle_deg(e, t) if key == "attitude_deg" else float(np.linalg.norm(np.asarray(e) - np.asarray(t)))
            )
        summary["nav_error"] = ne
    else:
        summary["nav_error"] = None
    if act is not None:
        summary["act_faults"] = int(act.fault_count)
    summary["filter_health"] = rec.filter_health()
    summary["events"] = list(rec.events[:EVENTS_MAX])
    timeline = fault_timeline(rec.events)  # every event, not only those kept above
    if timeline is not None:
        summary["faults"] = timeline
    summary["messages"] = dict(sorted(rec.counts.items()))
    summary["digest"] = rec.digest()
    if extra:
        summary.update(extra)
    return summary


def write_summary(path: str, summary: dict) -> None:
    """summary.json, atomically (a temporary file, then a rename): whole or not at all."""
    from atlas_sim.run.files import write_atomic

    write_atomic(path, json.dumps(summary, indent=2, sort_keys=False, default=float) + "\n")


def write_timing(path: str, timing: dict) -> None:
    """Per-module compute time of every step: {module: {"t_ns": [...], "compute_ns": [...]}}."""
    from atlas_sim.run.files import write_atomic

    write_atomic(path, json.dumps(timing))


def save_run_files(out_dir: str, summary: dict, timing: dict) -> None:
    """Write summary.json and timing.json of a run. A write error (a full disk, a read-only
    directory) is said in one line on stderr and in the returned summary (outcome
    ``aborted``); no half-written file is left."""
    import os
    import sys

    from atlas_sim.run.files import is_disk_full

    for name, write in (
        ("summary.json", lambda p: write_summary(p, summary)),
        ("timing.json", lambda p: write_timing(p, timing)),
    ):
        path = os.path.join(out_dir, name)
        try:
            write(path)
        except OSError as exc:
            why = "no space left on device" if is_disk_full(exc) else (exc.strerror or str(exc))
            print(f"atlas: cannot write {path}: {why}", file=sys.stderr)
            if summary.get("outcome") != "aborted":
                summary["outcome"], summary["reason"] = "aborted", why
            return


def render(summary: dict) -> str:
    lines = [
        f"atlas run {summary['scenario']} ({summary['mode']}, seed {summary['seed']}): "
        f"{summary['outcome'].upper()}" + (f" - {summary['reason']}" if summary.get("reason") else ""),
        f"  sim time {summary['t_end_s']:.3f} s, wall {summary['wall_s']:.2f} s",
    ]
    td = summary.get("touchdown")
    if td:
        lines.append(
            f"  touchdown: v_vert {td['v_vertical_mps']:.2f} m/s, v_hor {td['v_horizontal_mps']:.2f} m/s, "
            f"tilt {td['tilt_deg']:.2f} deg, rate {td['rate_dps']:.2f} deg/s, miss {td['miss_m']:.1f} m"
            + ("" if td["within_criteria"] else f"  OUTSIDE CRITERIA: {', '.join(td['criteria_failed'])}")
        )
    if "propellant_used_kg" in summary:
        lines.append(
            f"  propellant used {summary['propellant_used_kg']:.1f} kg, left {summary['propellant_remaining_kg']:.1f} kg"
        )
    ne = summary.get("nav_error")
    if ne:
        lines.append(
            f"  nav error at end: {ne['position_m']:.2f} m, {ne['velocity_mps']:.3f} m/s, {ne['attitude_deg']:.3f} deg"
        )
    events = summary.get("events") or []
    if events:
        from atlas_sim.events import describe

        lines.append("  events:")
        lines += [f"    {e['t_s']:9.3f} s  {e['source']:<4} {describe(e['kind'], e['detail'])}" for e in events]
    n = sum(summary["messages"].values())
    lines.append(f"  {n} messages on {len(summary['messages'])} topics, digest {summary['digest'][:16]}")
    if summary.get("bag"):
        lines.append(f"  bag: {summary['bag']}")
    return "\n".join(lines)
