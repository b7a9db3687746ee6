"""Benchmark of the ACT module: microseconds per 0.25 s step, PWM and PAM.

``bench()`` runs the adapter (validation, model, message building) over 3600 steps
(a 900 s descent) with representative commands: three engines at full thrust, from
300 s a new throttle every cycle, 2 engines from 600 s, and fresh RCS on-times every
cycle (a third of the thrusters firing). The figure is the best of ``repeats`` runs
(the reference machine is shared; the best run is the one least disturbed).
Used by ``./atlas bench``.
"""

from __future__ import annotations

import time

import numpy as np

N_STEPS = 3600
PERIOD_NS = 250_000_000


def _context():
    from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_PROFILE
    from atlas_core.module import RunContext

    return RunContext(
        name="act",
        seed=7,
        period_ns=PERIOD_NS,
        offset_ns=0,
        output_period_ns={T_PROFILE: PERIOD_NS, T_ACT_TEL: PERIOD_NS, T_GAUGE: 4 * PERIOD_NS},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
    )


def _commands(n: int, seed: int = 3):
    from atlas_msgs.msg import MainEngineCommand, RcsCommand

    rng = np.random.default_rng(seed)
    me, rcs = [], []
    for k in range(n):
        t_s = k * PERIOD_NS / 1e9
        # full thrust, then a new throttle every cycle (as a guidance loop commands it)
        thr = 1.0 if t_s < 300 else 0.75 + 0.2 * np.sin(2 * np.pi * t_s / 30.0) + 0.01 * rng.standard_normal()
        on = [True, True, t_s < 600]
        me.append(MainEngineCommand(on=on, throttle=np.array([thr, thr, thr if on[2] else 0.0])))
        u = np.where(rng.random(24) < 0.33, rng.uniform(0.0, 0.12, 24), 0.0)
        rcs.append(RcsCommand(cycle_s=0.25, on_time_s=u))
    return me, rcs


def run(modulation: str, n: int = N_STEPS, repeats: int = 3, clock=time.perf_counter) -> float:
    """Time per ACT step [us] with the given RCS modulation (best of ``repeats``);
    ``clock``: time.perf_counter (wall) or time.process_time (CPU)."""
    from atlas_act.module import ActModule
    from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS

    me, rcs = _commands(n)
    inboxes = [{T_ME: [me[k]], T_RCS: [rcs[k]]} for k in range(n)]
    base = frozenset([T_PROFILE, T_ACT_TEL])
    with_g = base | {T_GAUGE}
    best = float("inf")
    for _ in range(repeats):
        mod = ActModule({"rcs": {"modulation": modulation}}, _context())
        t0 = clock()
        for k in range(n):
            mod.step(k * PERIOD_NS, inboxes[k], with_g if k % 4 == 0 else base)
        best = min(best, clock() - t0)
    return best / n * 1e6


def bench() -> dict:
    """Figures: wall and CPU us per step (PWM, PAM) and the 900 s run total [s]."""
    pwm = run("pwm")
    pam = run("pam")
    return {
        "act_step_pwm_us": round(pwm, 1),
        "act_step_pam_us": round(pam, 1),
        "act_step_pwm_cpu_us": round(run("pwm", clock=time.process_time), 1),
        "act_step_pam_cpu_us": round(run("pam", clock=time.process_time), 1),
        "act_900s_run_pwm_s": round(pwm * N_STEPS / 1e6, 4),
        "act_900s_run_pam_s": round(pam * N_STEPS / 1e6, 4),
    }


if __name__ == "__main__":
    print(bench())
