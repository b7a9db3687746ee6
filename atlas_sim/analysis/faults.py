"""The fault timeline of a run: the faults injected, what the flight software's FDIR said, the
detection latency of each fault and the false alarms.

Purpose
    ``fault_timeline(events)`` reads the events of a run (summary.json or the bag, as
    ``recorder.event_dict`` gives them): the truth side's ``fault_start`` / ``fault_end``
    (atlas_core.faults) and the GNC's ``fdir`` events, whose detail names the ``unit`` (as the
    scenario's faults do: ``main_engine.1``, ``star_tracker``, ...) and the ``action``. A
    detection (``action`` in ``DETECTIONS``) of a unit while a fault of that unit's kind is in
    force detects it: the first one gives its latency, and whether FDIR isolated the right unit
    (``main_engine.2`` for a fault of ``main_engine.1`` is detected, wrongly isolated). A
    detection with no fault of its kind in force is a false alarm. Recoveries of a healthy
    sensor's filter (covariance inflation, re-initialisation) are listed, not counted as alarms.
Assumptions
    A fault's end is its ``fault_end`` (a permanent one: the end of the run); a detection within
    ``GRACE_S`` after a fault ended still belongs to it (FDIR's persistence).
"""

from __future__ import annotations

import math

#: FDIR actions that say a unit has failed (the ones that count as detections or false alarms):
#: an engine's or thruster's isolation, a sensor's isolation (its persistent rejection alone,
#: ``detect``, may be the filter's own inconsistency, recovered by ``inflate``: not an alarm)
DETECTIONS = ("detected", "isolated", "isolate")
GRACE_S = 5.0


def _kind(unit: str) -> str:
    return str(unit).partition(".")[0]


def fault_timeline(events) -> dict | None:
    """{faults: [...], fdir: [...], false_alarms, detected, missed} of a run's events, or None
    when the run had neither faults nor FDIR events. Per fault: fault, unit, mode, magnitude,
    t_start_s, t_end_s, detected_s, latency_s, isolated_unit, isolated_right."""
    faults: dict[int, dict] = {}
    fdir: list[dict] = []
    alarms = 0
    for e in sorted(events, key=lambda e: e["t_s"]):
        kind, d, t = e["kind"], e.get("detail") or {}, float(e["t_s"])
        if kind == "fault_start":
            faults[d["fault"]] = {
                "fault": d["fault"],
                "unit": d["unit"],
                "mode": d["mode"],
                "magnitude": d.get("magnitude"),
                "t_start_s": t,
                "t_end_s": None,
                "detected_s": None,
                "latency_s": None,
                "isolated_unit": None,
                "isolated_right": None,
            }
        elif kind == "fault_end" and d.get("fault") in faults:
            faults[d["fault"]]["t_end_s"] = t
        elif kind == "fdir":
            unit, action = str(d.get("unit", d.get("sensor", ""))), str(d.get("action", ""))
            entry = {"t_s": t, "unit": unit, "action": action, "false_alarm": False}
            if action in DETECTIONS:
                hit = [
                    f
                    for f in faults.values()
                    if _kind(f["unit"]) == _kind(unit)
                    and f["t_start_s"] <= t
                    and (f["t_end_s"] is None or t <= f["t_end_s"] + GRACE_S)
                ]
                if not hit:
                    entry["false_alarm"] = True
                    alarms += 1
                for f in hit:
                    if f["detected_s"] is None:
                        f["detected_s"], f["latency_s"] = t, t - f["t_start_s"]
                        f["isolated_unit"], f["isolated_right"] = unit, unit == f["unit"]
            fdir.append(entry)
    if not faults and not fdir:
        return None
    listed = [faults[k] for k in sorted(faults)]
    return {
        "faults": listed,
        "fdir": fdir,
        "false_alarms": alarms,
        "detected": sum(1 for f in listed if f["detected_s"] is not None),
        "missed": sum(1 for f in listed if f["detected_s"] is None),
    }


def table_columns(timeline: dict | None) -> dict:
    """The campaign table's fault columns of a run (the first fault: campaigns disperse one)."""
    f = (timeline or {}).get("faults") or [{}]
    first = f[0]
    lat = first.get("latency_s")
    return {
        "fault_unit": first.get("unit") or "",
        "fault_mode": first.get("mode") or "",
        "fault_t_s": math.nan if first.get("t_start_s") is None else float(first["t_start_s"]),
        "fault_detected": lat is not None,
        "fault_latency_s": math.nan if lat is None else float(lat),
        "fault_isolated_right": bool(first.get("isolated_right")),
        "fdir_false_alarms": int((timeline or {}).get("false_alarms", 0)),
    }


def timeline_lines(timeline: dict | None) -> list[str]:
    """The timeline in words, a line a fault and a line an FDIR event."""
    if not timeline:
        return []
    out = []
    for f in timeline["faults"]:
        mag = "" if f["magnitude"] is None else f" {f['magnitude']}"
        end = "permanent" if f["t_end_s"] is None else f"to {f['t_end_s']:.3f} s"
        det = (
            f"detected at {f['detected_s']:.3f} s (latency {f['latency_s']:.3f} s), isolated "
            f"{f['isolated_unit']} ({'right' if f['isolated_right'] else 'WRONG'})"
            if f["detected_s"] is not None
            else "not detected"
        )
        out.append(f"fault {f['fault']}: {f['unit']} {f['mode']}{mag} from {f['t_start_s']:.3f} s, {end}; {det}")
    for e in timeline["fdir"]:
        out.append(f"  {e['t_s']:9.3f} s  fdir {e['unit']} {e['action']}{'  FALSE ALARM' if e['false_alarm'] else ''}")
    out.append(f"false alarms: {timeline['false_alarms']}, missed faults: {timeline['missed']}")
    return out
