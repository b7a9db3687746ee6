"""Faults as scenario data: what can fail, how, when, and for how long.

Purpose
    A scenario's ``faults:`` list says which unit fails during the run, in which mode, from
    which trigger, for how long and how badly. ``parse_faults`` checks the list in the
    scenario's schema pass (unknown unit, mode or key: ConfigError naming the entry);
    ``FaultClock`` tells the module that owns a unit when each of its faults starts and ends.
    The truth side applies the faults in the models that own the units (atlas_act for the
    engines and thrusters, atlas_sen for the sensors); the flight software sees a fault only
    through its sensors.

Format (one mapping per fault)::

    faults:
      - {unit: main_engine.1, mode: off, at_s: 300.0}                       # permanent
      - {unit: rcs.7, mode: stuck_on, at_s: 120.0, duration_s: 20.0}
      - {unit: imu, mode: gyro_bias_step, at_s: 200.0, magnitude: [0.05, 0.0, 0.0]}  # deg/s, body axes
      - {unit: radar_altimeter, mode: dropout, when: {altitude_below_m: 500.0}}
      - {unit: star_tracker, mode: dropout, at_s: 400.0, duration_s: 60.0}

    unit       one of ``UNITS`` (an engine or thruster by its index, from 0)
    mode       one of the unit's modes (``MODES``)
    at_s       the trigger as a sim time [s], or
    when       a condition: ``{altitude_below_m: h}`` (truth altitude above the site; for the
               units whose model sees the truth: the sensors)
    duration_s how long the fault lasts [s] from its start; ``permanent: true`` (the default when
               neither is given) lasts to the end of the run
    magnitude  the size, for the modes that have one (``MODES``: its unit and shape)

Assumptions
    A fault starts at the first step of its owner at or after its trigger and ends at the
    first step at or after its end: the owner's period is the resolution, as on a vehicle
    whose fault appears between two cycles. Several faults may act on one unit; they are
    applied in list order.
Limitations
    Triggers on the GNC's phase or on an event are not supported: the truth-side modules do
    not see the flight software's phase (they would need a link of their own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any
from collections.abc import Mapping, Sequence

from atlas_core.config import ConfigError, check_keys

N_RCS = 24

#: mode -> magnitude: None (no magnitude), "fraction" (a number in [0, 1]), "positive" (a number > 0),
#: "number" (any finite number), "vector3" (a number or 3 numbers, body axes), "index" (an integer >= 0)
ENGINE_MODES = {"off": None, "stuck": None, "thrust_loss": "fraction", "slow_response": "positive"}
RCS_MODES = {"stuck_off": None, "stuck_on": None, "leak": "fraction"}
IMU_MODES = {
    "gyro_bias_step": "vector3",  # [deg/s]
    "accel_bias_step": "vector3",  # [m/s^2]
    "gyro_scale_step": "number",  # fraction added to the scale factor
    "accel_scale_step": "number",
    "gyro_saturation": "positive",  # |rate| limit per axis [deg/s]
    "accel_saturation": "positive",  # |specific force| limit per axis [m/s^2]
    "frozen": None,
    "dropout": None,
}
ST_MODES = {"dropout": None, "blinding": None, "bias": "vector3"}  # bias: rotation vector [deg], body axes
ALT_MODES = {"dropout": None, "bias": "number"}  # [m]
DOPPLER_MODES = {"dropout": None, "bias": "number", "beam_lost": "index"}  # bias on every beam [m/s]
CRATER_MODES = {"outliers": "fraction", "dropout": None}  # outliers: fraction of the matches made false
VO_MODES = {"dropout": None, "drift": "positive"}  # drift: the motion direction rotated [deg]
LCNS_MODES = {"outage": None}
HDA_MODES = {"no_site": None}
#: a link (``unit: link``, ``topic: <the link's topic>``): ``delayed`` adds d [s] to the latency of
#: the messages produced while it acts (later ones wait behind them: a link keeps its order);
#: ``outage`` loses every message produced while it acts; ``lost`` loses one, the first produced
#: at or after the trigger. The lockstep plans them (atlas_sim.run.schedule).
LINK_MODES = {"delayed": "positive", "outage": None, "lost": None}

#: unit -> (owner role, modes); engines and thrusters are ``main_engine.<i>`` / ``rcs.<j>``
UNITS: dict[str, tuple[str, dict]] = {
    "main_engine": ("act", ENGINE_MODES),
    "rcs": ("act", RCS_MODES),
    "imu": ("sen", IMU_MODES),
    "star_tracker": ("sen", ST_MODES),
    "radar_altimeter": ("sen", ALT_MODES),
    "laser_altimeter": ("sen", ALT_MODES),
    "doppler": ("sen", DOPPLER_MODES),
    "craters": ("sen", CRATER_MODES),
    "vo": ("sen", VO_MODES),
    "lcns": ("sen", LCNS_MODES),
    "hda": ("sen", HDA_MODES),
    "link": ("lockstep", LINK_MODES),
}
INDEXED = {"main_engine", "rcs"}
FAULT_KEYS = {"unit", "topic", "mode", "at_s", "when", "duration_s", "permanent", "magnitude"}
WHEN_KEYS = {"altitude_below_m"}
#: the roles whose models see the truth altitude (a ``when: {altitude_below_m}`` trigger)
SEES_ALTITUDE = {"sen"}


@dataclass(frozen=True)
class Fault:
    """One fault of the scenario, checked."""

    index: int  # its place in the scenario's list (named in its events)
    unit: str  # e.g. "main_engine.1", "imu"
    kind: str  # the unit's kind: "main_engine", "rcs", "imu", ...
    number: int  # the engine or thruster index (-1: a unit without one)
    mode: str
    owner: str  # the role of the module that applies it
    t_start_ns: int | None  # the time trigger, or None (a condition)
    altitude_below_m: float | None  # the condition trigger
    duration_ns: int | None  # None: permanent
    magnitude: Any  # float, (3,) tuple, int, or None
    topic: str = ""  # a link fault's topic

    def detail(self) -> dict:
        """The fault as its events describe it."""
        d = {"fault": self.index, "unit": self.unit, "mode": self.mode}
        if self.topic:
            d["topic"] = self.topic
        if self.magnitude is not None:
            d["magnitude"] = list(self.magnitude) if isinstance(self.magnitude, tuple) else self.magnitude
        return d


def _number(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{path}: expected a finite number, got {v!r}")
    return float(v)


def _magnitude(spec: str | None, v: Any, path: str):
    if spec is None:
        if v is not None:
            raise ConfigError(f"{path}: this mode has no magnitude")
        return None
    if v is None:
        raise ConfigError(f"{path}: this mode needs a magnitude")
    if spec == "vector3":
        if isinstance(v, Sequence) and not isinstance(v, str):
            if len(v) != 3:
                raise ConfigError(f"{path}: expected a number or 3 numbers (body axes), got {len(v)}")
            return tuple(_number(x, f"{path}[{i}]") for i, x in enumerate(v))
        x = _number(v, path)
        return (x, x, x)
    if spec == "index":
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"{path}: expected an index >= 0, got {v!r}")
        return int(v)
    x = _number(v, path)
    if spec == "fraction" and not 0.0 <= x <= 1.0:
        raise ConfigError(f"{path}: expected a fraction in [0, 1], got {x}")
    if spec == "positive" and not x > 0.0:
        raise ConfigError(f"{path}: expected a number > 0, got {x}")
    return x


def _unit(name: Any, path: str, n_engines: int) -> tuple[str, int]:
    if not isinstance(name, str):
        raise ConfigError(f"{path}: expected a unit name, got {name!r}")
    kind, dot, num = name.partition(".")
    known = ", ".join(sorted(f"{u}.<i>" if u in INDEXED else u for u in UNITS))
    if kind not in UNITS:
        raise ConfigError(f"{path}: unknown unit {name!r} (units: {known})")
    if kind not in INDEXED:
        if dot:
            raise ConfigError(f"{path}: unknown unit {name!r} (units: {known})")
        return kind, -1
    count = n_engines if kind == "main_engine" else N_RCS
    if not num.isdigit() or not int(num) < count:
        raise ConfigError(f"{path}: {kind} needs an index 0..{count - 1} (e.g. {kind}.0), got {name!r}")
    return kind, int(num)


def parse_faults(raw: Any, n_engines: int, path: str = "faults") -> tuple[Fault, ...]:
    """The checked faults of a scenario's ``faults:`` list (ConfigError names a bad entry)."""
    if raw is None:
        return ()
    if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)):
        raise ConfigError(f"{path}: expected a list of faults")
    out = []
    for i, f in enumerate(raw):
        p = f"{path}[{i}]"
        if not isinstance(f, Mapping):
            raise ConfigError(f"{p}: expected a mapping (unit, mode, at_s or when, ...)")
        check_keys(f, FAULT_KEYS, p)
        for k in ("unit", "mode"):
            if k not in f:
                raise ConfigError(f"{p}: no {k}")
        kind, number = _unit(f["unit"], f"{p}.unit", n_engines)
        owner, modes = UNITS[kind]
        mode = f["mode"]
        if mode is False:  # YAML 1.1 reads a bare ``off`` as false
            mode = "off"
        if not isinstance(mode, str) or mode not in modes:
            raise ConfigError(f"{p}.mode: {kind} has no mode {mode!r} (modes: {', '.join(sorted(modes))})")
        if ("at_s" in f) == ("when" in f):
            raise ConfigError(f"{p}: give the trigger as at_s (a sim time) or when (a condition), one of them")
        t_start = alt = None
        if (kind == "link") != ("topic" in f):
            raise ConfigError(
                f"{p}: " + ("a link fault names its topic" if kind == "link" else "only a link has a topic")
            )
        if kind == "link" and "when" in f:
            raise ConfigError(f"{p}.when: a link fault's trigger is a sim time (at_s): the lockstep plans it")
        if kind == "link" and mode == "lost" and ("duration_s" in f or "permanent" in f):
            raise ConfigError(f"{p}: a lost message is one message: no duration_s or permanent (outage: every message)")
        if "at_s" in f:
            t = _number(f["at_s"], f"{p}.at_s")
            if t < 0.0:
                raise ConfigError(f"{p}.at_s: must be >= 0")
            t_start = int(round(t * 1e9))
        else:
            w = f["when"]
            if not isinstance(w, Mapping) or not w:
                raise ConfigError(f"{p}.when: expected a condition, e.g. {{altitude_below_m: 500}}")
            for k in w:
                if k not in WHEN_KEYS:
                    raise ConfigError(f"{p}.when.{k}: unknown condition (known: {', '.join(sorted(WHEN_KEYS))})")
            if owner not in SEES_ALTITUDE:
                raise ConfigError(
                    f"{p}.when: the {kind} model does not see the altitude; give the trigger as at_s (a sim time)"
                )
            alt = _number(w["altitude_below_m"], f"{p}.when.altitude_below_m")
        if "duration_s" in f and f.get("permanent", False):
            raise ConfigError(f"{p}: give duration_s or permanent: true, not both")
        if "permanent" in f and not isinstance(f["permanent"], bool):
            raise ConfigError(f"{p}.permanent: expected true or false")
        dur = None
        if "duration_s" in f:
            d = _number(f["duration_s"], f"{p}.duration_s")
            if not d > 0.0:
                raise ConfigError(f"{p}.duration_s: must be > 0")
            dur = int(round(d * 1e9))
        elif f.get("permanent") is False:
            raise ConfigError(f"{p}: permanent: false needs a duration_s")
        mag = _magnitude(modes[mode], f.get("magnitude"), f"{p}.magnitude")
        topic = str(f.get("topic", ""))
        out.append(Fault(i, f["unit"], kind, number, mode, owner, t_start, alt, dur, mag, topic))
    return tuple(out)


class FaultClock:
    """When the faults of one module start and end, step by step.

    ``step(t_ns, altitude_m)`` returns the faults that start and the faults that end at this
    step (each in list order); ``active`` is the set in force after it. With no faults it
    costs one attribute test per step.
    """

    def __init__(self, faults: Sequence[Fault]):
        self.faults = tuple(faults)
        self.pending = list(self.faults)
        self.active: list[Fault] = []
        self._end: dict[int, int] = {}  # fault index -> end time [ns] (of the active ones that end)
        self.idle = not self.faults

    def step(self, t_ns: int, altitude_m: float | None = None) -> tuple[list[Fault], list[Fault]]:
        started, ended = [], []
        for f in self.active:
            end = self._end.get(f.index)
            if end is not None and t_ns >= end:
                ended.append(f)
        if ended:
            self.active = [f for f in self.active if f not in ended]
        for f in list(self.pending):
            if f.t_start_ns is not None:
                go = t_ns >= f.t_start_ns
            else:
                go = altitude_m is not None and altitude_m < f.altitude_below_m
            if go:
                self.pending.remove(f)
                self.active.append(f)
                started.append(f)
                if f.duration_ns is not None:
                    self._end[f.index] = t_ns + f.duration_ns
        self.idle = not self.pending and not self.active
        return started, ended
