"""Thrust-vector control core: thrust axis and magnitude in, torque demand out.

Purpose
    The attitude side of the flight software in the shape of PX4's ``PositionControl``:
    setters (``set_state``, ``set_setpoint``), one ``update(dt)`` (one kernel call), and
    getters. From the guidance's thrust axis x_ref (L) and thrust F it forms the
    reference attitude (+x_B along x_ref, +y_B along the side axis), its rate (finite
    difference of successive references, rate limited, lightly smoothed), the engine
    offset torque feed-forward of the active engines about the centre of mass, and the
    torque demand of the rate-limited attitude loop (control.attitude_torque).
Assumptions: thrust along +x_B at each active engine, shared equally.
Limitations: no thrust-vector gimbal; the torque is the RCS's to produce.
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel

from atlas_core.frames import qconj_to, qmul_to, rotvec_from_quat_to

from atlas_gnc.control import attitude_torque, reference_attitude

# buffer layout
QREF, WREF, TFF, FFF, TAU, TH, QPREV, XREF, SIDE, QLB, OMB, COM, JB, KP, KD, SC, QSTEP = (
    0,
    4,
    7,
    10,
    13,
    16,
    19,
    23,
    26,
    29,
    33,
    36,
    39,
    48,
    51,
    54,
    60,
)
NB = 64
# scalars at SC: dt, thrust [N], rate limit [rad/s], has a previous reference, reference offset on


@kernel
def tvc_update(b, x_ref_L, q_LB, omega_B, com_B, J_B, eng_pos_B, eng_on, wk):
    """One update of the core on its buffer b (layout above), from the thrust axis x_ref_L
    (3,), the estimate q_LB (4,), omega_B (3,) and the mass properties com_B (3,), J_B (3, 3)."""
    dt, F, rate_max, has_prev = b[SC], b[SC + 1], b[SC + 2], b[SC + 3]
    n_on = 0.0
    for i in range(eng_on.shape[0]):
        n_on += eng_on[i]
    b[XREF : XREF + 3] = x_ref_L
    q_ref = b[QREF : QREF + 4]
    reference_attitude(b[XREF : XREF + 3], b[SIDE : SIDE + 3], q_ref, wk[8:17])
    w = b[WREF : WREF + 3]
    if has_prev > 0.0:
        dq = wk[0:4]
        qc = wk[4:8]
        qconj_to(b[QPREV : QPREV + 4], qc)
        qmul_to(qc, q_ref, dq)
        wn = wk[4:7]
        rotvec_from_quat_to(dq, wn)
        nw = 0.0
        for i in range(3):
            wn[i] /= dt
            nw += wn[i] * wn[i]
        nw = np.sqrt(nw)
        s = rate_max / nw if nw > rate_max else 1.0
        for i in range(3):
            w[i] = 0.5 * (wn[i] * s + w[i])  # light smoothing of the difference
    else:
        w[0], w[1], w[2] = 0.0, 0.0, 0.0
    b[QPREV : QPREV + 4] = q_ref
    b[SC + 3] = 1.0
    if b[SC + 4] > 0.0:
        # a test input: the reference rotated by QSTEP (body axes), after the reference rate
        # (the step is not differentiated into a rate feed-forward)
        qa = wk[28:32]
        qa[0], qa[1], qa[2], qa[3] = q_ref[0], q_ref[1], q_ref[2], q_ref[3]
        qmul_to(qa, b[QSTEP : QSTEP + 4], q_ref)
    # engine offset torque feed-forward (thrust along x_B at each active engine)
    ty = 0.0
    tz = 0.0
    if n_on > 0.0 and F > 0.0:
        Fi = F / n_on
        cy, cz = com_B[1], com_B[2]
        for i in range(eng_pos_B.shape[0]):
            if eng_on[i] > 0.0:
                # lever x (Fi e_x) = (0, lever_z Fi, -lever_y Fi)
                ty += (eng_pos_B[i, 2] - cz) * Fi
                tz -= (eng_pos_B[i, 1] - cy) * Fi
    b[TFF], b[TFF + 1], b[TFF + 2] = 0.0, -ty, -tz
    b[FFF], b[FFF + 1], b[FFF + 2] = F, 0.0, 0.0
    attitude_torque(
        q_LB,
        q_ref,
        omega_B,
        w,
        J_B,
        b[TFF : TFF + 3],
        b[KP : KP + 3],
        b[KD : KD + 3],
        rate_max,
        b[TAU : TAU + 3],
        b[TH : TH + 3],
        wk[8:28],
    )


class ThrustVectorControl:
    """Parameters: ``rate_max_rad`` [rad/s] body-rate limit; ``engine_positions_B_m`` (n, 3)."""

    def __init__(self, rate_max_rad: float, engine_positions_B_m):
        self.b = np.zeros(NB)
        self.eng_pos = np.ascontiguousarray(engine_positions_B_m, dtype=float)
        self._masks = {}
        self._mask = np.zeros(self.eng_pos.shape[0])
        self._wk = np.zeros(32)
        self.rate_max = float(rate_max_rad)
        self.reset(np.array([0.0, 1.0, 0.0]))

    def reset(self, side_L) -> None:
        """Forget the reference history; ``side_L`` (3,) the +y_B reference axis in L."""
        b = self.b
        b[:] = 0.0
        b[QREF] = b[QPREV] = b[QLB] = 1.0
        b[SIDE : SIDE + 3] = side_L
        b[XREF] = 1.0
        b[QSTEP] = 1.0
        b[SC + 2] = self.rate_max
        self._x_ref = b[XREF : XREF + 3]
        self._state = (b[QLB : QLB + 4], b[OMB : OMB + 3], b[COM : COM + 3], b[JB : JB + 9].reshape((3, 3)))

    def set_reference_offset(self, q_step) -> None:
        """Rotate the reference attitude by q_step (4,) in its own axes from the next update
        on (a test input; the identity switches it off)."""
        self.b[QSTEP : QSTEP + 4] = q_step
        self.b[SC + 4] = 0.0 if abs(q_step[0] - 1.0) < 1e-15 else 1.0

    def set_gains(self, attitude, roll) -> None:
        """Tilt (pitch/yaw) and roll channels (params.Channel)."""
        self.b[KP : KP + 3] = (roll.kp, attitude.kp, attitude.kp)
        self.b[KD : KD + 3] = (roll.kd, attitude.kd, attitude.kd)

    def set_state(self, q_LB, omega_B, com_B, J_B) -> None:
        """Estimated attitude q_LB (4,), body rate relative to L (3,) [rad/s], centre of
        mass in B (3,) [m] and inertia about it (3, 3) [kg m^2] (arrays read at update)."""
        self._state = (q_LB, omega_B, com_B, J_B)

    def set_setpoint(self, x_ref_L, thrust_N: float, engines) -> None:
        """Thrust axis (unit, L) (read at update), thrust magnitude [N], active engine mask."""
        self._x_ref = x_ref_L
        self.b[SC + 1] = thrust_N
        mask = self._masks.get(engines)
        if mask is None:
            mask = self._masks[engines] = np.array([1.0 if e else 0.0 for e in engines])
        self._mask = mask

    def update(self, dt: float) -> None:
        b = self.b
        b[SC] = dt
        tvc_update(b, self._x_ref, *self._state, self.eng_pos, self._mask, self._wk)

    # getters (views, refilled by every update)
    @property
    def torque_B(self) -> np.ndarray:
        return self.b[TAU : TAU + 3]

    @property
    def attitude_error_B(self) -> np.ndarray:
        return self.b[TH : TH + 3]

    @property
    def q_ref_L(self) -> np.ndarray:
        return self.b[QREF : QREF + 4]

    @property
    def omega_ref_B(self) -> np.ndarray:
        return self.b[WREF : WREF + 3]

    @property
    def x_ref_L(self) -> np.ndarray:
        return self.b[XREF : XREF + 3]

    @property
    def thrust_ff_B(self) -> np.ndarray:
        return self.b[FFF : FFF + 3]

    @property
    def torque_ff_B(self) -> np.ndarray:
        return self.b[TFF : TFF + 3]

    @property
    def thrust_N(self) -> float:
        return float(self.b[SC + 1])
