"""An event of ``/atlas/events`` in words: one line with its detail.

Purpose
    ``describe(kind, detail)`` turns an Event's ``kind`` and parsed ``detail_json`` into
    the line a person reads: ``mode braking -> approach at 1523.4 m, engines 0, 2 on``,
    ``divert 1 accepted: target E 45.0 N -12.0 U 0.0 m, t_go 38.2 s``, ``touchdown landed:
    v_vertical -1.01 m/s, ...``. It is the one text of an event in the terminal summary,
    ``run.events`` (column ``text``), report.html and ``/rosout`` (the Foxglove log).
Assumptions
    The detail keys are those the atlas modules write (atlas_gnc flight_software,
    atlas_dke model, atlas_sen module, atlas_act module); units are in the key names. A kind or a key this
    module does not know is still shown, as ``key value`` pairs in key order, so any
    module's (or candidate's) events read the same way.
Limitations
    The line shows the figures a reader needs to follow the run; the full detail stays in
    the Event (``detail_json``) and in ``run.events.detail``.
"""

from __future__ import annotations

from typing import Any
from collections.abc import Mapping


def _num(x: Any) -> str:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _value(x: Any) -> str:
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, Mapping):
        return "{" + ", ".join(f"{k} {_value(v)}" for k, v in x.items()) + "}"
    return _num(x)


def _enu(r: Any) -> str:
    """A site-frame position [m] (east, north, up) in words."""
    try:
        e, n, u = (float(v) for v in r)
    except (TypeError, ValueError):
        return _value(r)
    return f"E {e:.1f} N {n:.1f} U {u:.1f} m"


def _engines(mask: Any) -> str:
    on = [str(i) for i, v in enumerate(mask or ()) if v]
    return f"engines {', '.join(on)} on" if on else "engines off"


_PLANNED = ("pitch_up", "approach")  # modes entered with a new guidance plan (its t_go_plan_s)


def _mode(d: Mapping[str, Any]) -> str:
    text = f"mode {d.get('from', '?')} -> {d.get('to', '?')}"
    if d.get("gate"):
        text += f" at gate {d['gate']}"
    parts = []
    if isinstance(d.get("altitude_m"), (int, float)):
        parts.append(f"height {d['altitude_m']:.1f} m")
    if "engines" in d:
        parts.append(_engines(d["engines"]))
    if d.get("to") in _PLANNED and isinstance(d.get("t_go_plan_s"), (int, float)) and d["t_go_plan_s"] > 0:
        parts.append(f"new plan of {d['t_go_plan_s']:.1f} s")
    return text + (", " + ", ".join(parts) if parts else "")


def _divert(d: Mapping[str, Any]) -> str:
    verdict = "accepted" if d.get("accepted") else "refused"
    text = f"divert {d.get('divert_index', '?')} {verdict}"
    parts = [f"target {_enu(d['r_target_l_m'])}"] if "r_target_l_m" in d else []
    if isinstance(d.get("t_go_s"), (int, float)):
        parts.append(f"t_go {d['t_go_s']:.1f} s")
    if isinstance(d.get("tilt_max_deg"), (int, float)):
        parts.append(f"peak tilt {d['tilt_max_deg']:.1f} deg")
    if d.get("reason"):
        parts.append(f"because {d['reason']}")
    return text + (": " + ", ".join(parts) if parts else "")


def _hda(d: Mapping[str, Any]) -> str:
    """atlas_sen's hazard detection: a new landing target offered."""
    text = f"hda target {d.get('divert_index', '?')}"
    parts = [_enu(d["r_target_l_m"])] if "r_target_l_m" in d else []
    if isinstance(d.get("altitude_m"), (int, float)):
        parts.append(f"offered at height {d['altitude_m']:.1f} m")
    return text + (": " + ", ".join(parts) if parts else "")


_TOUCHDOWN = (
    ("v_vertical_mps", "v_vertical", "m/s", 2),
    ("v_horizontal_mps", "v_horizontal", "m/s", 2),
    ("tilt_deg", "tilt", "deg", 2),
    ("rate_dps", "rate", "deg/s", 2),
)


def _terminal(kind: str, d: Mapping[str, Any]) -> str:
    """touchdown, propellant_depleted, slosh_limit (atlas_dke): the outcome and the contact state."""
    outcome = d.get("outcome")
    text = kind + (f" {outcome}" if outcome and outcome != kind else "")
    if "tank" in d:
        text += f" (tank {d['tank']})"
    parts = [f"{label} {d[k]:.{p}f} {unit}" for k, label, unit, p in _TOUCHDOWN if isinstance(d.get(k), (int, float))]
    if "r_BL_L_m" in d:
        parts.append(f"at {_enu(d['r_BL_L_m'])}")
    return text + (": " + ", ".join(parts) if parts else "")


def _fault(d: Mapping[str, Any]) -> str:
    text = "fault" + (f" on {d['topic']}" if d.get("topic") else "") + (f" of {d['sensor']}" if d.get("sensor") else "")
    parts = [str(d[k]) for k in ("reason", "note") if d.get(k)]
    if d.get("action"):
        parts.append(f"action {d['action']}")
    if "fault_count" in d:
        parts.append(f"fault {d['fault_count']}")
    return text + (": " + ", ".join(parts) if parts else "")


def _injected(kind: str):
    """fault_start / fault_end (a scenario fault, atlas_core.faults): the unit, mode and size."""

    def text(d: Mapping[str, Any]) -> str:
        what = "starts" if kind == "fault_start" else "ends"
        mag = f" {_value(d['magnitude'])}" if "magnitude" in d else ""
        unit = f"link {d['topic']}" if d.get("topic") else d.get("unit", "?")
        return f"fault {d.get('fault', '?')} {what}: {unit} {d.get('mode', '?')}{mag}"

    return text


def _fdir(d: Mapping[str, Any]) -> str:
    """atlas_gnc's FDIR: a detection, isolation, recovery, re-admission, reconfiguration or abort
    of a sensor (``sensor``) or an engine or thruster (``unit``)."""
    text = f"fdir {d.get('unit', d.get('sensor', '?'))} {d.get('action', '?')}"
    parts = [str(d[k]) for k in ("mode", "note", "reason") if d.get(k)]
    if isinstance(d.get("latency_s"), (int, float)):
        parts.append(f"latency {d['latency_s']:.2f} s")
    return text + (": " + ", ".join(parts) if parts else "")


_KNOWN = {
    "mode": _mode,
    "divert": _divert,
    "hda": _hda,
    "fault": _fault,
    "fdir": _fdir,
    "fault_start": _injected("fault_start"),
    "fault_end": _injected("fault_end"),
}
_TERMINAL_KINDS = ("touchdown", "propellant_depleted", "slosh_limit")


def describe(kind: str, detail: Mapping[str, Any] | None) -> str:
    """One line of an event: its kind and the detail that matters, in words with units.

    Parameters
    ----------
    kind : str
        The Event's ``kind`` (``mode``, ``divert``, ``touchdown``, ``fault``, ...).
    detail : Mapping or None
        The Event's ``detail_json``, parsed (a non-mapping is shown as it is).

    Returns
    -------
    str
        e.g. ``mode approach -> terminal, height 30.2 m, engines 0, 2 on``.
    """
    d = detail if isinstance(detail, Mapping) else ({} if detail is None else {"detail": detail})
    if kind in _KNOWN:
        return _KNOWN[kind](d)
    if kind in _TERMINAL_KINDS:
        return _terminal(kind, d)
    rest = [f"{k} {_value(v)}" for k, v in d.items()]
    return kind + (": " + ", ".join(rest) if rest else "")
