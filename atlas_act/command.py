"""Validation of GNC commands and the safe behaviour on an invalid one.

Purpose
    Every command ACT receives is checked before it can reach a model: a command with a
    NaN or infinite value, a value out of range, a wrong length, or an on-command for an
    engine declared off-line is refused as a whole, with a reason. The gate then applies
    the scenario's policy: ``hold`` keeps the last valid command, ``shutoff`` commands
    the main engines off (normal shutdown: off delay and tail-off) or the RCS to zero
    on-times. Nothing in a refused command is used, so no NaN can reach an output.

Checks
    main engines: len(on) == len(throttle) == n_engines; throttle finite; for each
    engine commanded on: enabled, and throttle_min <= throttle <= throttle_max (within
    1e-9). The throttle of an engine commanded off is ignored (but must be finite).
    RCS: len(on_time_s) == 24; cycle_s and on-times finite; cycle_s equal to the ACT
    period (within 1 us); 0 <= on_time <= cycle_s (within 1 ns).

Kernel
    ``gate_commands`` is the same gate on a command already unpacked into arrays (the
    adapter's fast path; atlas_act.cycle calls it): it decides valid or refused and applies
    the policy; the reason text of a refused command is built in Python, by ``check_me`` /
    ``check_rcs``, only when one is refused. The gate's state is held in arrays shared with
    it (``CommandGate.me_state``, ``.rcs_on_time_s``, ``.count``).

Pure Python/numpy; no ROS import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.interfaces import T_ME, T_RCS
from atlas_core.jit import kernel

TOL_THROTTLE = 1e-9
TOL_CYCLE_S = 1e-6
TOL_ON_TIME_S = 1e-9


def _as_float_array(x):
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    return a if a.ndim == 1 else None


def check_me(on, throttle, enabled, throttle_min: float, throttle_max: float):
    """Check a main-engine command.

    Returns
    -------
    (reason, on, throttle) : reason is None for a valid command, else a text and
    (None, None). For a valid command: list of bool and float64 array (n,), the
    throttle of an engine commanded off set to 0 and the others clipped to the range.
    """
    n = len(enabled)
    try:
        on_l = [bool(v) for v in on]
        thr_l = [float(v) for v in throttle]
    except (TypeError, ValueError):
        return "me_cmd: 'on' or 'throttle' is not a sequence of numbers", None, None
    if len(on_l) != n:
        return f"me_cmd: wrong length of 'on' ({len(on_l)}, expected {n})", None, None
    if len(thr_l) != n:
        return f"me_cmd: wrong length of 'throttle' ({len(thr_l)}, expected {n})", None, None
    lo, hi = throttle_min - TOL_THROTTLE, throttle_max + TOL_THROTTLE
    out = [0.0] * n
    for i in range(n):
        x = thr_l[i]
        if not math.isfinite(x):
            return f"me_cmd: non-finite throttle {x!r} for engine {i}", None, None
        if on_l[i]:
            if not enabled[i]:
                return f"me_cmd: engine {i} is off-line and cannot be commanded on", None, None
            if not lo <= x <= hi:
                return (
                    (f"me_cmd: throttle {x!r} of engine {i} out of range [{throttle_min}, {throttle_max}]"),
                    None,
                    None,
                )
            out[i] = min(max(x, throttle_min), throttle_max)
    return None, on_l, np.array(out)


def check_rcs(cycle_s, on_time_s, n_thrusters: int, period_s: float):
    """Check an RCS command.

    Returns
    -------
    (reason, on_time_s) : reason None and the float64 array (n,) clipped to [0, P] for
    a valid command, else a text and None.
    """
    try:
        cyc = float(cycle_s)
    except (TypeError, ValueError):
        return "rcs_cmd: 'cycle_s' is not a number", None
    t = _as_float_array(on_time_s)
    if t is None:
        return "rcs_cmd: 'on_time_s' is not a 1-D numeric sequence", None
    if len(t) != n_thrusters:
        return f"rcs_cmd: wrong length of 'on_time_s' ({len(t)}, expected {n_thrusters})", None
    if not math.isfinite(cyc):
        return f"rcs_cmd: non-finite cycle_s ({cyc!r})", None
    if abs(cyc - period_s) > TOL_CYCLE_S:
        return f"rcs_cmd: cycle_s {cyc!r} differs from the actuator period {period_s}", None
    lo = float(t.min())  # NaN propagates through min/max: one test catches it
    hi = float(t.max())
    if lo >= -TOL_ON_TIME_S and hi <= cyc + TOL_ON_TIME_S:
        if lo < 0.0 or hi > period_s:
            t = np.clip(t, 0.0, period_s)
        return None, t
    if not np.isfinite(t).all():
        bad = [i for i in range(n_thrusters) if not math.isfinite(t[i])]
        return f"rcs_cmd: non-finite on-time for thruster(s) {bad}", None
    i = int(np.argmin(t)) if lo < -TOL_ON_TIME_S else int(np.argmax(t))
    return f"rcs_cmd: on-time {t[i]!r} of thruster {i} out of range [0, {cyc}]", None


# the unpacked commands of a step (``gate_commands``): integers [has a main-engine command,
# its on flags as bits (engine i: bit i), has an RCS command, and for atlas_act.cycle the
# row of the gauging draws, -1: no gauging due]; floats [throttle (n), cycle_s, on-times (n_rcs)]
IN_HAS_ME, IN_ON_BITS, IN_HAS_RCS, IN_GAUGE_ROW = 0, 1, 2, 3
IN_I_SIZE = 4


@kernel
def gate_commands(inp_i, inp_f, me, rcs, count, enabled, throttle_min, throttle_max, period_s, shutoff, faults):
    """The gate on the unpacked commands of a step (layout ``IN_*``; lengths already checked).

    ``me`` (2 n,): the main-engine command in force [on as 0/1 (n), throttle (n)]; ``rcs``
    (n_rcs,): the RCS on-times in force [s]; ``count`` (1,): refused commands so far. Each
    updated in place as ``CommandGate.me`` / ``.rcs`` / ``.refuse_*`` do. ``faults`` (2,):
    1 where the main-engine / RCS command was refused (the caller builds the reason).
    """
    n = enabled.shape[0]
    n_rcs = rcs.shape[0]
    faults[0] = 0
    faults[1] = 0
    if inp_i[IN_HAS_ME] != 0:
        bits = inp_i[IN_ON_BITS]
        lo = throttle_min - TOL_THROTTLE
        hi = throttle_max + TOL_THROTTLE
        ok = True
        for i in range(n):
            x = inp_f[i]
            on = (bits >> i) & 1
            if not math.isfinite(x):
                ok = False
            elif on != 0 and (enabled[i] == 0 or not lo <= x <= hi):
                ok = False
        if ok:
            for i in range(n):
                on = (bits >> i) & 1
                me[i] = 1.0 if on != 0 else 0.0
                me[n + i] = min(max(inp_f[i], throttle_min), throttle_max) if on != 0 else 0.0
        else:
            faults[0] = 1
            count[0] += 1
            if shutoff:
                for i in range(2 * n):
                    me[i] = 0.0
    if inp_i[IN_HAS_RCS] != 0:
        cyc = inp_f[n]
        ok = math.isfinite(cyc) and not abs(cyc - period_s) > TOL_CYCLE_S
        clip = False
        if ok:
            for i in range(n_rcs):
                t = inp_f[n + 1 + i]
                if not (t >= -TOL_ON_TIME_S and t <= cyc + TOL_ON_TIME_S):
                    ok = False
                elif t < 0.0 or t > period_s:
                    clip = True
        if ok:
            for i in range(n_rcs):
                t = inp_f[n + 1 + i]
                rcs[i] = min(max(t, 0.0), period_s) if clip else t
        else:
            faults[1] = 1
            count[0] += 1
            if shutoff:
                for i in range(n_rcs):
                    rcs[i] = 0.0


@dataclass
class Fault:
    topic: str
    reason: str
    action: str  # "hold" or "shutoff"


class CommandGate:
    """Keeps the command in force; refuses invalid ones by the policy.

    Parameters
    ----------
    policy : "hold" | "shutoff"
    enabled : sequence of bool, engines on-line
    throttle_min, throttle_max : float
    n_thrusters : int
    period_s : float, actuator cycle [s]

    The state is held in arrays updated in place (``gate_commands`` shares them):
    ``me_state`` (2 n,) [on as 0/1, throttle], ``rcs_on_time_s`` (n_thrusters,) [s],
    ``count`` (1,).
    """

    def __init__(
        self, policy: str, enabled, throttle_min: float, throttle_max: float, n_thrusters: int, period_s: float
    ):
        self.policy = policy
        self.enabled = tuple(bool(e) for e in enabled)
        self.tmin, self.tmax = throttle_min, throttle_max
        self.n_rcs = n_thrusters
        self.period_s = period_s
        n = len(self.enabled)
        self.me_state = np.zeros(2 * n)
        self.rcs_on_time_s = np.zeros(self.n_rcs)  # the on-times in force [s] (in place)
        self.count = np.zeros(1, dtype=np.int64)
        self.reset()

    me_on = property(lambda s: [bool(v) for v in s.me_state[: len(s.enabled)]])
    me_throttle = property(lambda s: s.me_state[len(s.enabled) :])
    fault_count = property(lambda s: int(s.count[0]))

    def reset(self) -> None:
        self.me_state[:] = 0.0
        self.rcs_on_time_s[:] = 0.0
        self.count[0] = 0

    def me(self, on, throttle):
        """Offer a main-engine command; returns a Fault or None."""
        reason, on_l, thr = check_me(on, throttle, self.enabled, self.tmin, self.tmax)
        if reason is None:
            n = len(self.enabled)
            self.me_state[:n] = on_l
            self.me_state[n:] = thr
            return None
        return self.refuse_me(reason)

    def rcs(self, cycle_s, on_time_s):
        """Offer an RCS command; returns a Fault or None."""
        reason, t = check_rcs(cycle_s, on_time_s, self.n_rcs, self.period_s)
        if reason is None:
            self.rcs_on_time_s[:] = t
            return None
        return self.refuse_rcs(reason)

    def refuse_me(self, reason: str) -> Fault:
        """Count a refused main-engine command and apply the policy."""
        self.count[0] += 1
        if self.policy == "shutoff":
            self.me_state[:] = 0.0
        return Fault(T_ME, reason, self.policy)

    def refuse_rcs(self, reason: str) -> Fault:
        """Count a refused RCS command and apply the policy."""
        self.count[0] += 1
        if self.policy == "shutoff":
            self.rcs_on_time_s[:] = 0.0
        return Fault(T_RCS, reason, self.policy)
