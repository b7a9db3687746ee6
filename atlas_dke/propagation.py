"""The DKE step as one kernel: profile pieces, sub-steps, propellant draw, events, truth.

Purpose
    ``propagate_split`` integrates the state from t0 to t1 across the actuator-profile
    segments (split at every segment boundary, then into equal sub-steps no longer than the
    maximum step), draws the propellant exactly, locates propellant depletion exactly and
    touchdown / slosh limit by Illinois root finding on re-integrated partial steps, and
    refreshes the mass properties and the held harmonics when due. ``truth_to`` fills the
    truth record. Everything lives in one preallocated float64 arena (``Arena``), updated in
    place: a DKE step allocates nothing.
Assumptions
    As atlas_dke.model.
Layout of the arena
    Views at the offsets of ``Arena.L``: x (N_STATE) the state, prop (n_tanks) [kg], F the
    forcing (atlas_dke.dynamics), M the mass properties (atlas_dke.massprops), D the dynamic
    scalars (D_*), P the parameters (P_*), K the integrator stages (8, N_STATE), XB two state
    buffers (2, N_STATE), MD the mass flow per tank at the piece start and its slope (2, n_tanks),
    C3 and JW (3, 3) work, BR the root bracket (5), T the truth record (T_*), feet (n_feet, 3) in B
    [m], site (4) q_LM, imu the ideal IMU record (O_*).
The step kernel
    ``dke_step`` is a whole DKE step on the arena and the integer state S (S_*): the staged
    profile added (``profile_stage_size`` floats of the staging buffer), the propagation,
    the pruning of the segments passed, the truth record and the ideal IMU increments when due.
    It stops at a terminal event and returns its code; the caller completes the event.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core import frames
from atlas_core.jit import kernel
from atlas_dke import massprops
from atlas_dke.dynamics import (
    D_PERT,
    D_PERT_T,
    F_SIZE,
    GRAV_SH,
    I_DTH,
    I_DV,
    I_SLOSH,
    N_MODES,
    N_STATE,
    P_GRAV,
    P_RHS_SIZE,
    P_SH_DEG,
    P_SH_MU,
    P_SH_R,
    P_SH_STAGE,
    rhs_to,
    set_piece_to,
)
from atlas_dke.events import DEPLETED, NO_EVENT, event_check, event_value, illinois_init, illinois_next, illinois_update
from atlas_dke.integrators import HEUN, K_ROWS, step_to
from atlas_dke.massprops import I_C, I_MTOT, I_TANK, TANK_STRIDE
from atlas_dke.profile import S_MD0, S_T0, add_to, pieces_to, prune_to
from atlas_dke.terrain import TP_C_LM, TP_POS, TP_SIZE, altitude_I_k
from atlas_core.gravity import sh_I_to

# parameters after the right-hand side's
(P_SLOSH_EN, P_AMP_MAX, P_FOOT_REACH, P_MAX_STEP_NS, P_SHORT, P_METHOD, P_MASS_UPD, P_SH_UPD_NS, P_OMEGA) = range(
    P_RHS_SIZE, P_RHS_SIZE + 9
)
P_TERR = P_RHS_SIZE + 9
P_VEH = P_TERR + TP_SIZE
P_TANKS = P_VEH + 12
# dynamic scalars after the held perturbation
D_PROP_SUM, D_TAU, D_SH_NEXT_NS, D_TANK = 7, 8, 9, 10
D_SIZE = 11
# truth record
(T_R, T_V, T_Q_IB, T_W, T_RL, T_VL, T_Q_LB, T_ALT, T_MASS, T_CB, T_J, T_SLOSH, T_SF, T_PROP) = (
    0,
    3,
    6,
    10,
    13,
    16,
    19,
    23,
    24,
    25,
    28,
    37,
    49,
    52,
)

(L_X, L_PROP, L_F, L_M, L_D, L_P, L_K, L_XB, L_MD, L_C3, L_JW, L_BR, L_T, L_FEET, L_SITE, L_IMU, L_END) = range(17)
# the ideal IMU record: interval [s], then dtheta_B [rad] (3) and dv_B [m/s] (3) over it
O_DT, O_DTH, O_DV, O_SIZE = 0, 1, 4, 7
# the step's integer state (DkeModel.S): times [ns], flags, segment count, the staged profile's boundaries
S_T_NS, S_T_IMU_NS, S_STAGE_VALID, S_DONE, S_N_SEG, S_PROF_NB = range(6)
S_SIZE = 6
# what a step outputs (the ``due`` bits of ``dke_step``)
DUE_TRUTH, DUE_IMU = 1, 2


class Arena:
    """The preallocated float64 arena of one DKE model and its named views."""

    def __init__(self, n_tanks: int, n_feet: int):
        n_main = n_tanks - 1
        sizes = [
            N_STATE,
            n_tanks,
            F_SIZE,
            massprops.mass_array_size(n_main),
            D_SIZE,
            P_TANKS + 3 * n_main,
            K_ROWS * N_STATE,
            2 * N_STATE,
            2 * n_tanks,
            9,
            9,
            5,
            T_PROP + n_tanks,
            3 * n_feet,
            4,
            O_SIZE,
        ]
        L = np.zeros(len(sizes) + 1, dtype=np.int64)
        L[1:] = np.cumsum(sizes)
        self.L = L
        self.A = np.zeros(int(L[-1]))

        def v(i):
            return self.A[L[i] : L[i + 1]]

        self.x, self.prop, self.F, self.M, self.D, self.P = v(L_X), v(L_PROP), v(L_F), v(L_M), v(L_D), v(L_P)
        self.K = v(L_K).reshape(K_ROWS, N_STATE)
        self.T = v(L_T)
        self.feet = v(L_FEET).reshape(n_feet, 3)
        self.site = v(L_SITE)
        self.imu = v(L_IMU)


@kernel
def _view(A, L, i):
    return A[L[i] : L[i + 1]]


@kernel
def _feet(A, L):
    f = _view(A, L, L_FEET)
    return f.reshape((f.shape[0] // 3, 3))


@kernel
def mass_now(M, D, prop):
    """Total mass [kg] now: the mass properties' total less the propellant drawn since."""
    return M[I_MTOT] - (D[D_PROP_SUM] - np.sum(prop))


@kernel
def depletion_time(m, md0, mds, dur):
    """Smallest s in (0, dur] with md0 s + mds s^2 / 2 = m (mass drawn reaches m), or -1."""
    if md0 <= 0.0 and mds <= 0.0:
        return -1.0
    drawn = dur * (md0 + 0.5 * dur * mds)
    if drawn < m:
        return -1.0
    if m <= 0.0:
        return 0.0
    if abs(mds) < 1e-15:
        return m / md0
    disc = md0 * md0 + 2.0 * mds * m
    if disc < 0.0:
        return -1.0
    sq = math.sqrt(disc)
    # numerically stable root
    s = (2.0 * m) / (md0 + sq) if md0 + sq != 0.0 else (-md0 + sq) / mds
    return s if 0.0 < s <= dur * (1.0 + 1e-12) else -1.0


@kernel
def first_depletion(prop, md_a, md_s, dur, D):
    """Time from the piece start [s] of the first tank to empty within dur (-1: none); tank in D[D_TANK]."""
    t_dep = -1.0
    for k in range(prop.shape[0]):
        if dur * (md_a[k] + 0.5 * dur * md_s[k]) < prop[k]:
            continue
        s_k = depletion_time(prop[k], md_a[k], md_s[k], dur)
        if s_k >= 0.0 and (t_dep < 0.0 or s_k < t_dep):
            t_dep = s_k
            D[D_TANK] = k
    return t_dep


@kernel
def draw(prop, md_a, md_s, s):
    """Draw the propellant of s seconds of a piece from each tank (never below zero)."""
    for k in range(prop.shape[0]):
        if md_a[k] != 0.0 or md_s[k] != 0.0:
            prop[k] -= s * (md_a[k] + 0.5 * s * md_s[k])
            if prop[k] < 0.0:
                prop[k] = 0.0


@kernel
def mdot_at(seg_v, row, t_s, nt, MD):
    """MD[0] = mass flow per tank at t_s, MD[1] its slope, of segment row ``row`` (zeros for -1)."""
    for j in range(nt):
        if row < 0:
            MD[0, j], MD[1, j] = 0.0, 0.0
        else:
            s = seg_v[row, S_MD0 + 2 * nt + j]
            MD[0, j] = seg_v[row, S_MD0 + j] + (t_s - seg_v[row, S_T0]) * s
            MD[1, j] = s


@kernel
def update_sh(t_ns, x, M, P, G, D, C):
    """Harmonic perturbation at the CoM now and at its straight-line prediction ahead (held in D)."""
    t = t_ns * 1e-9
    frames.dcm_to(x[6:10], C)
    c0, c1, c2 = M[I_C], M[I_C + 1], M[I_C + 2]
    R0 = x[0] + C[0, 0] * c0 + C[0, 1] * c1 + C[0, 2] * c2
    R1 = x[1] + C[1, 0] * c0 + C[1, 1] * c1 + C[1, 2] * c2
    R2 = x[2] + C[2, 0] * c0 + C[2, 1] * c1 + C[2, 2] * c2
    d = P[P_SH_UPD_NS] * 1e-9
    deg, R, mu = int(P[P_SH_DEG]), P[P_SH_R], P[P_SH_MU]
    a = D[D_PERT : D_PERT + 3]
    ad = D[D_PERT + 3 : D_PERT + 6]
    sh_I_to(t + d, R0 + d * x[3], R1 + d * x[4], R2 + d * x[5], G[0], G[1], deg, R, mu, G[2], G[3], ad)
    sh_I_to(t, R0, R1, R2, G[0], G[1], deg, R, mu, G[2], G[3], a)
    for i in range(3):
        ad[i] = (ad[i] - a[i]) / d
    D[D_PERT_T] = t
    D[D_SH_NEXT_NS] = t_ns + P[P_SH_UPD_NS]


@kernel
def begin_step(t0_ns, A, L, G):
    """At the start of a DKE step: refresh the mass properties and the held harmonics when due."""
    x, prop, M, D, P = _view(A, L, L_X), _view(A, L, L_PROP), _view(A, L, L_M), _view(A, L, L_D), _view(A, L, L_P)
    s = np.sum(prop)
    if D[D_PROP_SUM] - s >= P[P_MASS_UPD]:
        n_main = prop.shape[0] - 1
        massprops.evaluate_to(
            prop,
            P[P_VEH : P_VEH + 12],
            P[P_TANKS : P_TANKS + 3 * n_main].reshape((n_main, 3)),
            P[P_SLOSH_EN] != 0.0,
            M,
            _view(A, L, L_JW).reshape((3, 3)),
        )
        D[D_PROP_SUM] = s
    if P[P_GRAV] == GRAV_SH and P[P_SH_STAGE] == 0.0 and t0_ns >= D[D_SH_NEXT_NS]:
        update_sh(t0_ns, x, M, P, G, D, _view(A, L, L_C3).reshape((3, 3)))


@kernel
def restep(method, tt, x0, tau, xr, A, L, G):
    """xr = the state at tau from x0 at tt on the forcing held (x0 itself if tau <= tt), normalised."""
    if tau > tt:
        step_to(
            method,
            tt,
            x0,
            tau - tt,
            xr,
            _view(A, L, L_F),
            _view(A, L, L_M),
            _view(A, L, L_P),
            G,
            _view(A, L, L_D),
            _view(A, L, L_K).reshape((K_ROWS, N_STATE)),
        )
    else:
        xr[:] = x0
    frames.qnormalize_to(xr[6:10], xr[6:10])
    return xr


@kernel
def check(t, x, A, L, E, N, H):
    """The terminal event reached at (t, x), or NO_EVENT."""
    M, P = _view(A, L, L_M), _view(A, L, L_P)
    m1 = 0.0
    for k in range(N_MODES):
        m1 += M[I_TANK + TANK_STRIDE * k]
    return event_check(
        t,
        x,
        P[P_SLOSH_EN] != 0.0 and m1 > 0.0,
        P[P_AMP_MAX],
        _feet(A, L),
        P[P_FOOT_REACH],
        P[P_OMEGA],
        P[P_TERR : P_TERR + TP_SIZE],
        E,
        N,
        H,
        _view(A, L, L_C3).reshape((3, 3)),
    )


@kernel
def value(kind, t, x, A, L, E, N, H):
    """The event function of ``kind`` at (t, x)."""
    P = _view(A, L, L_P)
    return event_value(
        kind,
        t,
        x,
        P[P_AMP_MAX],
        _feet(A, L),
        P[P_FOOT_REACH],
        P[P_OMEGA],
        P[P_TERR : P_TERR + TP_SIZE],
        E,
        N,
        H,
        _view(A, L, L_C3).reshape((3, 3)),
    )


@kernel
def locate(kind, method, ta, te, x0, xn, A, L, G, E, N, H):
    """Event time in (ta, te] (Illinois on re-steps from x0 at ta); xn receives the state there."""
    g0 = value(kind, ta, x0, A, L, E, N, H)
    g1 = value(kind, te, xn, A, L, E, N, H)
    if g0 <= 0.0:
        xn[:] = x0
        return ta
    br = _view(A, L, L_BR)
    illinois_init(br, ta, te, g0, g1)
    for _ in range(60):
        t = illinois_next(br)
        restep(method, ta, x0, t, xn, A, L, G)
        if illinois_update(br, t, value(kind, t, xn, A, L, E, N, H), 1e-9):
            break
    tau = br[1]
    restep(method, ta, x0, tau, xn, A, L, G)
    return tau


@kernel
def propagate_split(t0_ns, t1_ns, A, L, G, seg_t, seg_v, n_seg, pieces, E, N, H):
    """Integrate the arena's state from t0_ns to t1_ns; returns the event code (NO_EVENT if none).

    On an event the state is left at the event time D[D_TAU] [s] (tank in D[D_TANK] on depletion).
    """
    begin_step(t0_ns, A, L, G)
    x, prop, F, M, D, P = (
        _view(A, L, L_X),
        _view(A, L, L_PROP),
        _view(A, L, L_F),
        _view(A, L, L_M),
        _view(A, L, L_D),
        _view(A, L, L_P),
    )
    XB = _view(A, L, L_XB).reshape((2, N_STATE))
    nt = prop.shape[0]
    MD = _view(A, L, L_MD).reshape((2, nt))
    md_a, md_s = MD[0], MD[1]
    main = int(P[P_METHOD])
    max_step_ns = int(P[P_MAX_STEP_NS])
    xc, xn = XB[0], XB[1]
    xc[:] = x
    npc = pieces_to(seg_t, n_seg, t0_ns, t1_ns, pieces)
    for pi in range(npc):
        a_ns, b_ns, row = pieces[pi, 0], pieces[pi, 1], pieces[pi, 2]
        ta = a_ns * 1e-9
        dur = (b_ns - a_ns) * 1e-9
        mdot_at(seg_v, row, ta, nt, MD)
        set_piece_to(F, ta, seg_v, row, mass_now(M, D, prop), np.sum(md_a), np.sum(md_s))
        t_dep = first_depletion(prop, md_a, md_s, dur, D)
        t_end_piece = ta + (t_dep if t_dep >= 0.0 else dur)
        method = main if dur >= P[P_SHORT] else HEUN
        n = max(1, -(-(b_ns - a_ns) // max_step_ns))
        h = dur / n
        t = ta
        for i in range(n):
            te = ta + (i + 1) * h
            if te > t_end_piece:
                te = t_end_piece
            if te <= t:
                break
            restep(method, t, xc, te, xn, A, L, G)
            kind = check(te, xn, A, L, E, N, H)
            if kind != NO_EVENT:
                tau = locate(kind, method, t, te, xc, xn, A, L, G, E, N, H)
                draw(prop, md_a, md_s, tau - ta)
                x[:] = xn
                D[D_TAU] = tau
                return kind
            xc, xn = xn, xc
            t = te
        draw(prop, md_a, md_s, t - ta)
        if t_dep >= 0.0:
            prop[int(D[D_TANK])] = 0.0
            x[:] = xc
            D[D_TAU] = ta + t_dep
            return DEPLETED
    x[:] = xc
    return NO_EVENT


@kernel
def truth_to(t_s, A, L, E, N, H, site):
    """Fill the truth record T of the arena at t_s from the state (the layout T_*).

    ``site``: (4,) q_LM.
    """
    x, prop, M, D, P, T = (
        _view(A, L, L_X),
        _view(A, L, L_PROP),
        _view(A, L, L_M),
        _view(A, L, L_D),
        _view(A, L, L_P),
        _view(A, L, L_T),
    )
    om = P[P_OMEGA]
    r0, r1, r2 = x[0], x[1], x[2]
    # I -> M, Moon-relative velocity, then L
    c, s = frames.moon_turn(t_s, om)
    rm0, rm1, rm2, vm0, vm1, vm2 = frames.state_I_to_M(c, s, om, x[0:3], x[3:6])
    TP = P[P_TERR : P_TERR + TP_SIZE]
    p, C_LM = TP[TP_POS : TP_POS + 3], TP[TP_C_LM : TP_C_LM + 9].reshape((3, 3))
    for i in range(6):
        T[T_R + i] = x[i]
    for i in range(7):
        T[T_Q_IB + i] = x[6 + i]
    T[T_RL], T[T_RL + 1], T[T_RL + 2] = frames.M_to_L(C_LM, rm0 - p[0], rm1 - p[1], rm2 - p[2])
    T[T_VL], T[T_VL + 1], T[T_VL + 2] = frames.M_to_L(C_LM, vm0, vm1, vm2)
    # q_LB = q_LM (x) q_MI (x) q_IB, scalar part >= 0
    q = T[T_Q_LB : T_Q_LB + 4]
    C3 = _view(A, L, L_C3)
    q_MI = frames.q_MI_to(t_s, om, C3[0:4])
    q_LI = C3[4:8]
    frames.qmul_to(site[0:4], q_MI, q_LI)
    frames.qmul_to(q_LI, x[6:10], q)
    if q[0] < 0.0:
        for i in range(4):
            q[i] = -q[i]
    T[T_ALT] = altitude_I_k(t_s, r0, r1, r2, om, TP, E, N, H)
    S = T[T_MASS : T_MASS + 13]
    massprops.system_properties_to(M, prop.shape[0] - 1, x, I_SLOSH, mass_now(M, D, prop), S)
    for i in range(prop.shape[0]):
        T[T_PROP + i] = prop[i]
    for k in range(N_MODES):
        T[T_SLOSH + 3 * k] = 0.0
        T[T_SLOSH + 3 * k + 1] = x[I_SLOSH + 4 * k]
        T[T_SLOSH + 3 * k + 2] = x[I_SLOSH + 4 * k + 1]
    K = _view(A, L, L_K).reshape((K_ROWS, N_STATE))
    for i in range(3):
        T[T_SF + i] = K[7, I_DV + i]
    return T


def profile_stage_size(k_seg: int, n_tanks: int) -> int:
    """Floats of a profile of k_seg segments in the staging buffer (the layout of ``dke_step``)."""
    return (12 + 2 * n_tanks) * k_seg + 3


@kernel
def dke_step(t1_ns, due, A, L, G, seg_t, seg_v, pieces, S, PB_t, PB_v, E, N, H):
    """One DKE step to t1_ns on the arena A and the integer state S; returns the event code.

    In order: the profile staged in PB_t / PB_v (S[S_PROF_NB] = k + 1 boundaries, 0: none;
    PB_v holds force start and end (3k each) [N], torque start and end (3k each) [N m], r_ref
    (3) [m], mass flow start and end (n_tanks k each) [kg/s], packed) is added to the segments;
    the state is propagated from S[S_T_NS] to t1_ns (unless a terminal event was met before);
    the segments that end by t1_ns are forgotten; then, as the ``due`` bits
    say, the truth record T (DUE_TRUTH) and the ideal IMU record (DUE_IMU, the accumulators
    reset) are written at S[S_T_NS]. On a terminal event it returns its code before the
    outputs, the state at the event time D[D_TAU] (atlas_dke.model completes the event).
    """
    nt = L[L_PROP + 1] - L[L_PROP]
    nb = S[S_PROF_NB]
    if nb > 0:
        k = nb - 1
        o_rr = 12 * k
        o_ms = o_rr + 3
        o_me = o_ms + nt * k
        S[S_N_SEG] = add_to(
            seg_t,
            seg_v,
            S[S_N_SEG],
            PB_t[:nb],
            PB_v[0 : 3 * k],
            PB_v[3 * k : 6 * k],
            PB_v[6 * k : 9 * k],
            PB_v[9 * k : 12 * k],
            PB_v[o_rr : o_rr + 3],
            PB_v[o_ms : o_ms + nt * k],
            PB_v[o_me : o_me + nt * k],
            nt,
        )
        S[S_PROF_NB] = 0
    if S[S_DONE] == 0 and t1_ns > S[S_T_NS]:
        code = propagate_split(S[S_T_NS], t1_ns, A, L, G, seg_t, seg_v, S[S_N_SEG], pieces, E, N, H)
        S[S_STAGE_VALID] = 1
        if code != NO_EVENT:
            return code
        S[S_T_NS] = t1_ns
        S[S_N_SEG] = prune_to(seg_t, seg_v, S[S_N_SEG], t1_ns)
    t_s = S[S_T_NS] * 1e-9
    if due & DUE_TRUTH:
        if S[S_STAGE_VALID] == 0:
            # no step yet: one evaluation at t on the forcing held gives the specific force
            K = _view(A, L, L_K).reshape((K_ROWS, N_STATE))
            rhs_to(
                t_s, _view(A, L, L_X), _view(A, L, L_F), _view(A, L, L_M), _view(A, L, L_P), G, _view(A, L, L_D), K[7]
            )
            S[S_STAGE_VALID] = 1
        truth_to(t_s, A, L, E, N, H, _view(A, L, L_SITE))
    if due & DUE_IMU:
        x, O = _view(A, L, L_X), _view(A, L, L_IMU)
        O[O_DT] = (S[S_T_NS] - S[S_T_IMU_NS]) * 1e-9
        for i in range(3):
            O[O_DTH + i] = x[I_DTH + i]
            O[O_DV + i] = x[I_DV + i]
        for i in range(I_DTH, I_DV + 3):
            x[i] = 0.0
        S[S_T_IMU_NS] = S[S_T_NS]
    return NO_EVENT
