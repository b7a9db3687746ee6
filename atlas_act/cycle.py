"""One actuator step as one kernel: the command gate, the engines, the RCS pulses, the total
profile and the tanks, on the state arrays of the model.

Purpose
    ``act_cycle`` runs the step of atlas_act.module in the usual case with no Python around the
    arithmetic: the gate on the unpacked commands (atlas_act.command.gate_commands), the
    commands to the engines (atlas_act.main_engine.command_engine), the engines that are off or
    on alike (atlas_act.main_engine.advance_alike, the joint propagation), the PWM pulses of a
    cycle with no tail from the last one (atlas_act.rcs.rcs_quantise, pwm_fresh), the total on
    one grid with the flow per tank (``total_profile``), the tank debit, the gauging when due
    and the outputs, packed as the messages carry them (``O_*``, ``pack_offsets_to``).
Assumptions
    The same operations in the same order as the Python path of atlas_act.model
    (``ActuatorModel.update_py``), so both give the same bits; the matrix products are numpy's
    (``@``, the BLAS both call).
Limitations
    The rare cases return ``FALLBACK`` with the state as after the commands (the engines and
    the RCS carry restored), and the model finishes the cycle with the Python path: engines in
    different states (ignition, shutdown, an engine stopping inside the cycle), PWM tails
    across cycles, PAM, a propellant cut, an empty RCS tank.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_act.command import IN_GAUGE_ROW, gate_commands
from atlas_act.main_engine import (
    F_TARGET,
    F_U,
    F_Y,
    I_PHASE,
    I_T_EVENT,
    OFF,
    ON,
    STOPPING,
    advance_alike,
    command_engine,
)
from atlas_act import profile as pl
from atlas_act.rcs import pwm_fresh, rcs_quantise
from atlas_core.jit import kernel

NS = 1_000_000_000
FALLBACK = -1

# integer parameters ``ci``
# (C_PYTHON: every cycle takes the Python path, the reference the kernel is tested against)
(C_P, C_ON_DELAY, C_OFF_DELAY, C_T_FIRE, C_CARRY, C_DO, C_DC, C_PWM, C_SHUTOFF, C_PYTHON) = range(10)
C_SIZE = 10
# float parameters ``cf``
(CF_TAU_ON, CF_TOL, CF_RATE, CF_F_MAX, CF_TMIN, CF_TMAX, CF_PERIOD_S) = range(7)
CF_SIZE = 7
# model flags ``mflags``
M_MAIN_DEPLETED, M_RCS_DEPLETED = 0, 1
# integer outputs ``out_i``: faults (main engines, RCS), non-finite replaced, engines on (bits),
# then the 10 offsets of the packed outputs (``pack_offsets_to``)
O_ME_FAULT, O_RCS_FAULT, O_NONFINITE, O_ON_BITS, O_OFFSETS = 0, 1, 2, 3, 4
O_I_SIZE = 14
# the engines' health ``enabled`` (n,): 0 disabled by the scenario (an on command is refused),
# 1 healthy, then the faults of atlas_core.faults: failed off (commands taken, no thrust), stuck
# (commands taken, ignored: the engine holds its state), slow response (its own lag and rate:
# the Python path)
ENG_DISABLED, ENG_OK, ENG_FAILED_OFF, ENG_STUCK, ENG_SLOW = 0, 1, 2, 3, 4


@kernel
def pack_offsets_to(n_eng, n_rcs, n_tanks, n_seg, out):
    """The layout of ``out_f``, as 10 offsets written to ``out``: thrust per engine [N],
    realised RCS on-time per thruster [s], impulse of the cycle (3,) [N s], then force
    start, force end, torque start, torque end (3 n_seg each, row by row), mass flow start,
    end per tank (n_tanks n_seg each), and the end."""
    out[0] = 0
    out[1] = n_eng
    out[2] = n_eng + n_rcs
    out[3] = n_eng + n_rcs + 3
    for j in range(4):
        out[4 + j] = out[3 + j] + 3 * n_seg
    out[8] = out[7] + n_tanks * n_seg
    out[9] = out[8] + n_tanks * n_seg


def pack_layout(n_eng: int, n_rcs: int, n_tanks: int, n_seg: int) -> list[int]:
    """The 10 offsets of ``pack_offsets_to`` as a list."""
    o = np.zeros(10, dtype=np.int64)
    pack_offsets_to(n_eng, n_rcs, n_tanks, n_seg, o)
    return o.tolist()


@kernel
def total_profile(mb, mS, mE, rb, rS, w_main, grid, S, E, mdot_S, mdot_E, integ):
    """The cycle output of the main-engine profile (mb, mS, mE) and the piecewise-constant
    RCS profile (rb, rS): their sum on one grid (grid, S, E), the mass flow per tank
    (main flow split by the feed weights w_main, then the RCS flow) and the integral of
    every channel over the cycle (integ, (8,)). Buffers preallocated; returns the number
    of segments."""
    n = pl.merge_linear_constant_into(mb, mS, mE, rb, rS, grid, S, E)
    m = S.shape[1]
    n_main = w_main.shape[0]
    for c in range(m):
        integ[c] = 0.0
    for k in range(n):
        h = (grid[k + 1] - grid[k]) * (0.5 / NS)
        for c in range(m):
            integ[c] += h * (S[k, c] + E[k, c])
        for t in range(n_main):
            mdot_S[k, t] = S[k, 6] * w_main[t]
            mdot_E[k, t] = E[k, 6] * w_main[t]
        mdot_S[k, n_main] = S[k, 7]
        mdot_E[k, n_main] = E[k, 7]
    return n


@kernel
def act_cycle(
    t0_ns,
    recommand,
    ci,
    cf,
    inp_i,
    inp_f,
    gate_me,
    gate_rcs,
    gate_count,
    enabled,
    ei,
    ef,
    gains,
    biases,
    g_eng,
    GT,
    rcs_state,
    rcs_flags,
    cmd_rcs,
    rcs_forced,
    tanks,
    mflags,
    wb,
    wys,
    wye,
    r_work,
    r_rows,
    r_b,
    r_v,
    grid,
    S,
    E,
    mdot_S,
    mdot_E,
    integ,
    gauge_par,
    gauge_draws,
    out_i,
    out_f,
    gauge_out,
):
    """One actuator cycle [t0, t0 + P) from the unpacked commands; returns the number of
    segments n, or ``FALLBACK``.

    ci, cf: parameters (``C_*``, ``CF_*``); inp_i, inp_f: the commands of the step
    (atlas_act.command ``IN_*``); gate_me, gate_rcs, gate_count: the gate's state; enabled
    (n,) int64; ei (n, 2), ef (n, 3): the engines' state (atlas_act.main_engine); gains,
    biases (n,); g_eng (n, 8) channels per unit thrust fraction; GT (n_rcs, 8) per thruster;
    rcs_state (5, n_rcs) int64 [carry, open_until, cont, spill, prev_tau]; rcs_flags (2,)
    [tail, held]; cmd_rcs (n_rcs,) the on-times of the cycle [s]; rcs_forced (n_rcs,) the on-time
    a failed thruster gives whatever it is commanded (stuck on: the cycle; a leak: part of it;
    0: healthy) [s]; tanks (n_tanks + 1,) [main
    tanks, RCS, main total] [kg]; mflags (2,) [main, RCS depleted]. ``recommand``: the engines
    and the RCS take the gate's command in force (the module's step) or keep theirs (a model
    commanded directly). Work: wb, wys, wye (main_engine.advance_group), r_work (4, n_rcs)
    int64, r_rows, r_b, r_v (rcs.pwm_fresh). Results: grid, S, E, mdot_S, mdot_E, integ as
    ``total_profile``; out_i (``O_*``); out_f packed as ``pack_offsets_to``. With a
    gauging due (``inp_i[IN_GAUGE_ROW]`` >= 0): the tanks after the cycle measured as
    atlas_act.propellant.Gauge.measure does with the draws of that row of ``gauge_draws``
    (gauge_par: [bias, noise sigma] per tank), into ``gauge_out`` [per tank, total] [kg].
    """
    P = ci[C_P]
    n_eng = ei.shape[0]
    n_rcs = GT.shape[0]
    n_main = tanks.shape[0] - 2
    t1 = t0_ns + P
    # ---- the gate, then the command in force to the engines and the RCS
    gate_commands(
        inp_i,
        inp_f,
        gate_me,
        gate_rcs,
        gate_count,
        enabled,
        cf[CF_TMIN],
        cf[CF_TMAX],
        cf[CF_PERIOD_S],
        ci[C_SHUTOFF] != 0,
        out_i,
    )
    if recommand:
        if mflags[M_MAIN_DEPLETED] == 0:
            for i in range(n_eng):
                h = enabled[i]
                if h == ENG_STUCK:
                    continue
                on = gate_me[i] != 0.0 and (h == ENG_OK or h == ENG_SLOW)
                command_engine(ei, ef, i, t0_ns, on, gate_me[n_eng + i], ci[C_ON_DELAY], ci[C_OFF_DELAY])
        for i in range(n_rcs):
            cmd_rcs[i] = max(gate_rcs[i], rcs_forced[i])
    out_i[O_NONFINITE] = 0
    # ---- the cases of the Python path
    if ci[C_PYTHON] != 0 or ci[C_PWM] == 0 or rcs_flags[0] != 0 or rcs_flags[1] != 0 or mflags[M_RCS_DEPLETED] != 0:
        return FALLBACK
    for i in range(n_eng):
        if enabled[i] == ENG_SLOW and ei[i, I_PHASE] != OFF:
            return FALLBACK
    k = 0
    first = -1
    for i in range(n_eng):
        if ei[i, I_PHASE] != OFF:
            k += 1
            if first < 0:
                first = i
    if k > 0:
        ph = ei[first, I_PHASE]
        if ph != ON and not (ph == STOPPING and ei[first, I_T_EVENT] >= t1):
            return FALLBACK
        for i in range(first + 1, n_eng):
            if ei[i, I_PHASE] == OFF:
                continue
            if (
                ei[i, I_PHASE] != ph
                or ef[i, F_U] != ef[first, F_U]
                or ef[i, F_TARGET] != ef[first, F_TARGET]
                or ei[i, I_T_EVENT] != ei[first, I_T_EVENT]
            ):
                return FALLBACK
    # ---- engines: one linear piece (lin) or a multi-piece profile on common pieces
    P_s = P / NS
    idx = np.empty(k, dtype=np.int64)
    y_save = np.empty(n_eng)
    u_save = np.empty(n_eng)
    for i in range(n_eng):
        y_save[i] = ef[i, F_Y]
        u_save[i] = ef[i, F_U]
    if k == 0:
        m = 1
        wb[0] = t0_ns
        wb[1] = t1
        mS = np.zeros((1, 8))
        mE = np.zeros((1, 8))
        m_need = 0.0
    else:
        j = 0
        for i in range(n_eng):
            if ei[i, I_PHASE] != OFF:
                idx[j] = i
                j += 1
        g = np.empty((k, 8))
        ga = np.empty(k)
        bi = np.empty(k)
        y = np.empty(k)
        for j in range(k):
            g[j] = g_eng[idx[j]]
            ga[j] = gains[idx[j]]
            bi[j] = biases[idx[j]]
            y[j] = ef[idx[j], F_Y]
        uv = np.empty(2)
        uv[0] = ef[first, F_U]
        uv[1] = ef[first, F_TARGET]
        m = advance_alike(ga, bi, y, uv, cf[CF_TAU_ON], cf[CF_TOL], cf[CF_RATE], t0_ns, t1, wb, wys, wye)
        for j in range(k):
            ef[idx[j], F_Y] = y[j]
            ef[idx[j], F_U] = uv[0]
        ys = np.ascontiguousarray(wys[:m, :k])
        ye = np.ascontiguousarray(wye[:m, :k])
        if m == 1:
            mS = np.empty((1, 8))
            mE = np.empty((1, 8))
            mS[0] = ys[0] @ g
            mE[0] = ye[0] @ g
            m_need = (0.5 * P_s) * (mS[0, 6] + mE[0, 6])
        else:
            mS = ys @ g
            mE = ye @ g
            h = (wb[1 : m + 1] - wb[:m]) * (0.5 / NS)
            m_need = (h @ (mS + mE))[6]
    if m_need > tanks[n_main + 1]:  # the main tanks run dry in this cycle: the cut
        for i in range(n_eng):
            ef[i, F_Y] = y_save[i]
            ef[i, F_U] = u_save[i]
        return FALLBACK
    # ---- RCS: minimum impulse bit, then the PWM edges
    carry = rcs_state[0]
    tau = r_work[0]
    order = r_work[1]
    falls = r_work[2]
    carry_save = r_work[3]
    for i in range(n_rcs):
        carry_save[i] = carry[i]
    rcs_quantise(cmd_rcs, carry, P, ci[C_T_FIRE], ci[C_CARRY] != 0, tau)
    on_s = out_f[n_eng : n_eng + n_rcs]
    nb, last = pwm_fresh(tau, t0_ns, P, ci[C_DO], ci[C_DC], GT, order, r_rows, r_b, r_v, on_s, falls)
    need = 0.0
    for i in range(n_rcs):
        need += on_s[i] * GT[i, 7]
    if need > tanks[n_main] * (1.0 - 1e-9):  # the RCS tank runs dry (or nearly): the cut
        for i in range(n_rcs):
            carry[i] = carry_save[i]
        for i in range(n_eng):
            ef[i, F_Y] = y_save[i]
            ef[i, F_U] = u_save[i]
        return FALLBACK
    if last >= t0_ns + P + ci[C_DC]:  # some pulse held through the cycle end
        for i in range(n_rcs):
            rcs_state[2, i] = 1 if tau[i] >= P else 0
        rcs_flags[1] = 1
    if last > t1:  # a tail runs into the next cycle
        for i in range(n_rcs):
            rcs_state[1, i] = falls[i]
        rcs_flags[0] = 1
    # ---- total on one grid, its integral and the flow per tank
    w = np.zeros(n_main)
    total = tanks[n_main + 1]
    if total > 0.0:
        for t in range(n_main):
            w[t] = tanks[t] * (1.0 / total)
    n = total_profile(wb[: m + 1], mS, mE, r_b[:nb], r_v[: nb - 1], w, grid, S, E, mdot_S, mdot_E, integ)
    # ---- tanks: debit exactly the emitted flows (what DKE integrates)
    main_kg = integ[6]
    if main_kg > 0.0 and total > 0.0:
        f = max(1.0 - main_kg / total, 0.0)
        s = 0.0
        for t in range(n_main):
            tanks[t] = tanks[t] * f
            s += tanks[t]
        tanks[n_main + 1] = s if f > 0.0 else 0.0
    tanks[n_main] = max(tanks[n_main] - integ[7], 0.0)
    if mflags[M_MAIN_DEPLETED] != 0:
        for t in range(n_main):
            tanks[t] = 0.0
        tanks[n_main + 1] = 0.0
    # ---- outputs: thrust, engines on, impulse, the profile packed as the messages hold it
    bits = 0
    s_thr = 0.0
    for i in range(n_eng):
        out_f[i] = ef[i, F_Y] * cf[CF_F_MAX]
        s_thr += out_f[i]
        if ei[i, I_PHASE] != OFF:
            bits |= 1 << i
    out_i[O_ON_BITS] = bits
    s_int = 0.0
    for c in range(8):
        s_int += integ[c]
    nt = n_main + 1
    if not (math.isfinite(s_int) and math.isfinite(s_thr)):
        out_i[O_NONFINITE] = 1
        for i in range(n_eng):
            if not math.isfinite(out_f[i]):
                out_f[i] = 0.0
        for c in range(8):
            if not math.isfinite(integ[c]):
                integ[c] = 0.0
        for r in range(n):
            for c in range(8):
                if not math.isfinite(S[r, c]):
                    S[r, c] = 0.0
                if not math.isfinite(E[r, c]):
                    E[r, c] = 0.0
            for c in range(nt):
                if not math.isfinite(mdot_S[r, c]):
                    mdot_S[r, c] = 0.0
                if not math.isfinite(mdot_E[r, c]):
                    mdot_E[r, c] = 0.0
    offs = out_i[O_OFFSETS:]
    pack_offsets_to(n_eng, n_rcs, nt, n, offs)
    for c in range(3):
        out_f[offs[2] + c] = integ[c]
    for r in range(n):
        for c in range(3):
            out_f[offs[3] + 3 * r + c] = S[r, c]
            out_f[offs[4] + 3 * r + c] = E[r, c]
            out_f[offs[5] + 3 * r + c] = S[r, 3 + c]
            out_f[offs[6] + 3 * r + c] = E[r, 3 + c]
        for c in range(nt):
            out_f[offs[7] + nt * r + c] = mdot_S[r, c]
            out_f[offs[8] + nt * r + c] = mdot_E[r, c]
    row = inp_i[IN_GAUGE_ROW]
    if row >= 0:
        tot = 0.0
        for t in range(nt):
            noise = gauge_draws[row, t] * gauge_par[nt + t]
            v = tanks[t] + gauge_par[t] + noise
            gauge_out[t] = max(v, 0.0) if not math.isnan(v) else v
            tot += gauge_out[t]
        gauge_out[nt] = tot
    return n
