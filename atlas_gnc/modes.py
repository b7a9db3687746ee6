"""Mode and vehicle manager: the phase state machine, engine staging, sensor use, diverts.

Phases (GncTelemetry.mode)
    0 coast, 1 braking (S0 -> S1), 2 pitch-up (S1 -> S2), 3 approach (S2 -> S3),
    4 terminal descent (S3 -> contact), 5 touchdown / shutdown.
Transitions
    braking -> pitch-up when the braking time to go falls below ``braking_tgo_end_s``
    (high gate S1); pitch-up -> approach when the thrust axis is within
    ``pitchup_done_deg`` of the approach thrust direction or after ``pitchup_max_s``
    (S2, staging from three engines to two); inside the approach, the low gate LG
    switches from the first polynomial leg to the second (flight_software); approach ->
    terminal when the second leg's time to go falls below ``approach_tgo_min_s`` (S3);
    terminal -> touchdown when the altimeter height of the feet falls below
    ``shutdown_height_m`` (engines off; 0 = at contact).
Diverts
    A HDA target is accepted in the approach when its shift from the current target and
    from the nominal site is within the limits of that divert, enough time is left, and
    the retargeted trajectory keeps the thrust and tilt limits (checked by the caller,
    who owns the trajectory); each divert index is taken once.
Staging: the engine set after S2 is the pair whose thrust centre lies closest to the
centre of mass axis (least offset torque). An engine declared failed (fdir.py) is taken
out of both sets (``exclude``).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

COAST, BRAKING, PITCHUP, APPROACH, TERMINAL, TOUCHDOWN = range(6)
MODE_NAMES = ("coast", "braking", "pitch_up", "approach", "terminal", "touchdown")
NAV_PHASE = {COAST: 0, BRAKING: 0, PITCHUP: 1, APPROACH: 2, TERMINAL: 3, TOUCHDOWN: 3}


def engine_sets(engine_positions_B, n_brake: int, n_approach: int, healthy=None, max_offset_Nm=math.inf, F_N=0.0):
    """Boolean masks of the engines used before and after S2.

    The set of each count is the one whose thrust centre is nearest the x_B axis. With
    ``healthy`` (a mask) only those engines are used, and a set must keep its offset
    torque at full thrust (the thrust centre's distance from the axis times its thrust
    ``F_N`` per engine) within ``max_offset_Nm``: the largest such set up to the count.
    """
    pos = np.asarray(engine_positions_B, dtype=float)
    n = pos.shape[0]
    ok = [i for i in range(n) if healthy is None or healthy[i]]

    def best(k):
        for kk in range(max(1, min(k, len(ok))), 0, -1):
            sets = [(float(np.linalg.norm(pos[list(c), 1:].mean(axis=0))), c) for c in itertools.combinations(ok, kk)]
            sets = [sc for sc in sets if sc[0] * kk * F_N <= max_offset_Nm]
            if sets:
                m = [False] * n
                for i in min(sets)[1]:
                    m[i] = True
                return tuple(m)
        return tuple(False for _ in range(n))

    return best(n_brake), best(n_approach)


class ModeManager:
    def __init__(self, gates, divert, vehicle, start_mode: int = BRAKING):
        self.g = gates
        self.dv = divert
        self._pos = vehicle.engine_positions_B_m
        self._off = tuple(False for _ in self._pos)
        self.reset(start_mode)

    def exclude(self, engine: int, max_offset_Nm: float, F_N: float) -> None:
        """Take a failed engine out of every later engine set (the sets chosen again from the
        healthy ones, within the offset torque ``max_offset_Nm`` at full thrust ``F_N`` each);
        the current phase's engines follow."""
        self.healthy[engine] = False
        self.set_brake, self.set_approach = engine_sets(
            self._pos, self.g.engines_braking, self.g.engines_approach, self.healthy, max_offset_Nm, F_N
        )
        self._set(self.mode)

    def reset(self, start_mode: int = BRAKING) -> None:
        self.healthy = [True for _ in self._pos]
        self.set_brake, self.set_approach = engine_sets(self._pos, self.g.engines_braking, self.g.engines_approach)
        self.t_enter = 0.0
        self.diverts_done = 0
        self.divert_taken = set()
        self._set(start_mode)

    def _set(self, mode: int) -> None:
        self.mode = mode
        if mode in (BRAKING, PITCHUP, COAST):
            self.engines = self.set_brake  # engine mask of the phase
        elif mode in (APPROACH, TERMINAL):
            self.engines = self.set_approach
        else:
            self.engines = self._off
        self.n_engines = sum(1 for e in self.engines if e)
        self.nav_phase = NAV_PHASE[mode]  # sensor-use column of params.NavUse

    def enter(self, mode: int, t_s: float) -> bool:
        if mode == self.mode:
            return False
        self._set(mode)
        self.t_enter = t_s
        return True

    def transition(
        self, t_s: float, braking_tgo: float, pitch_err_rad: float, approach_tgo: float, foot_height_m: float
    ) -> int | None:
        """The next mode when a gate is reached, else None."""
        g = self.g
        m = self.mode
        if m == BRAKING and braking_tgo < g.braking_tgo_end_s:
            return PITCHUP
        if m == PITCHUP and (pitch_err_rad < math.radians(g.pitchup_done_deg) or t_s - self.t_enter > g.pitchup_max_s):
            return APPROACH
        if m == APPROACH and approach_tgo < g.approach_tgo_min_s:
            return TERMINAL
        if m in (APPROACH, TERMINAL) and foot_height_m < g.shutdown_height_m:
            return TOUCHDOWN
        return None

    def divert_admissible(self, index: int, new_L, current_L, nominal_L, t_go_s: float) -> tuple[bool, str]:
        """Whether a divert of this index may be flown (limits other than the trajectory's)."""
        d = self.dv
        if not d.enabled:
            return False, "diverts disabled"
        if self.mode != APPROACH:
            return False, f"not in approach ({MODE_NAMES[self.mode]})"
        if index in self.divert_taken or index < 1 or index > len(d.max_shift_m):
            return False, f"divert {index} already taken or unknown"
        step = math.hypot(new_L[0] - current_L[0], new_L[1] - current_L[1])
        total = math.hypot(new_L[0] - nominal_L[0], new_L[1] - nominal_L[1])
        if step > d.max_shift_m[index - 1]:
            return False, f"shift {step:.1f} m above {d.max_shift_m[index - 1]:.1f} m"
        if total > d.max_total_shift_m:
            return False, f"total shift {total:.1f} m above {d.max_total_shift_m:.1f} m"
        if t_go_s < d.min_tgo_s:
            return False, f"time to go {t_go_s:.1f} s below {d.min_tgo_s:.1f} s"
        return True, ""

    def divert_done(self, index: int) -> None:
        self.divert_taken.add(index)
        self.diverts_done += 1
