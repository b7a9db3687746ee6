"""One kernel call a step for the sensors that take a fixed number of draws per sample.

Purpose
    The IMU, the star tracker, the radar and laser altimeters and the Doppler radar each take
    the same number of random draws at every sample (12, 3 + 1, 1, 1, one per beam) and write
    a few numbers. ``FixedSensors.step`` takes the draws of the due ones from their blocks
    (atlas_sen.draws, in each model's own order) and calls ``fixed_sensors_step`` once, which
    runs each due sensor's own kernel (``imu_sample``, ``star_tracker_measure``,
    ``altimeter_measure``, ``doppler_measure``) on the packed pose into one preallocated output
    arena (``O_*`` offsets). The models keep their state and parameters; their ``measure``
    entries stay the way to sample one sensor alone (tests, bench) and give the same numbers.
Assumptions
    The models are those of atlas_sen (ImuModel, StarTrackerModel, AltimeterModel,
    DopplerModel); a sensor that does not fly is None and gets placeholder arrays it never
    reads. The pose is the adapter's preallocated one (``Pose.buffer``).
Limitations
    The crater, VO, HDA and LCNS models take variable numbers of draws and stay separate calls.
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.imu import S_DT, imu_sample
from atlas_sen.ranging import altimeter_measure, doppler_measure
from atlas_sen.star_tracker import star_tracker_measure

# which sensors are due (int64 flags) and their draw start indices
F_IMU, F_ST, F_RALT, F_LALT, F_DOP, F_SIZE = range(6)
K_IMU, K_ST_W, K_ST_U, K_RALT, K_LALT, K_DOP, K_SIZE = range(7)
# output arena: IMU [dt, dtheta (3), dv (3)], star tracker q_IB (4), altimeters [valid, range,
# sigma, true range], then the Doppler beam velocities and their true values (n_beams each)
O_IMU, O_ST, O_RALT, O_LALT, O_DOP = 0, 7, 11, 15, 19
# results: star tracker valid, number of valid Doppler beams
R_ST, R_DOP, R_SIZE = 0, 1, 2


@kernel
def fixed_sensors_step(
    due,
    k,
    x,
    imu_s,
    imu_cfg,
    E_g,
    E_a,
    imu_w,
    st_bore_B,
    st_sun_I,
    st_cfg,
    q_BS,
    q_SB,
    st_bias_S,
    st_sig,
    st_w,
    st_u,
    ra_r_SB_B,
    ra_bore_B,
    ra_cfg,
    ra_w,
    la_r_SB_B,
    la_bore_B,
    la_cfg,
    la_w,
    dop_r_SB_B,
    dop_beams_B,
    dop_scale,
    dop_cfg,
    dop_w,
    out,
    dop_ok,
    res,
):
    """The due sensors' samples at pose x into out / dop_ok / res (layout O_*, R_*)."""
    if due[F_IMU]:
        imu_sample(imu_s, imu_cfg, E_g, E_a, imu_w, k[K_IMU], out[O_IMU : O_IMU + 7])
    if due[F_ST]:
        res[R_ST] = star_tracker_measure(
            x,
            st_bore_B,
            st_sun_I,
            st_cfg,
            q_BS,
            q_SB,
            st_bias_S,
            st_sig,
            st_w,
            k[K_ST_W],
            st_u[k[K_ST_U]],
            out[O_ST : O_ST + 4],
        )
    if due[F_RALT]:
        altimeter_measure(x, ra_r_SB_B, ra_bore_B, ra_cfg, ra_w, k[K_RALT], out[O_RALT : O_RALT + 4])
    if due[F_LALT]:
        altimeter_measure(x, la_r_SB_B, la_bore_B, la_cfg, la_w, k[K_LALT], out[O_LALT : O_LALT + 4])
    if due[F_DOP]:
        nb = dop_beams_B.shape[0]
        res[R_DOP] = doppler_measure(
            x,
            dop_r_SB_B,
            dop_beams_B,
            dop_scale,
            dop_cfg,
            dop_w,
            k[K_DOP],
            out[O_DOP : O_DOP + nb],
            dop_ok,
            out[O_DOP + nb : O_DOP + 2 * nb],
        )


_V3, _M3, _W = np.zeros(3), np.zeros((3, 3)), np.zeros(1)  # placeholders of a sensor that does not fly


class FixedSensors:
    """The arrays of the fixed-draw sensors, gathered once, and their step.

    ``x`` is the packed buffer of the adapter's pose. ``step(imu, st, ralt, lalt, dop,
    have_pose)`` (flags: the sensor's topic is due; have_pose: x holds the latest truth, False
    before the first) samples them; then ``imu_valid``,
    ``st_valid`` and the O_* entries of ``out`` (and ``dop_ok``, ``n_dop_ok``) hold the results.
    """

    def __init__(self, imu, st, ralt, lalt, dop, x):
        self.imu, self.st, self.ralt, self.lalt, self.dop = imu, st, ralt, lalt, dop
        nb = dop.beams_B.shape[0] if dop is not None else 0
        self.out = np.zeros(O_DOP + 2 * nb)
        self.dop_ok = np.zeros(nb, dtype=np.bool_)
        self.res = np.zeros(R_SIZE, dtype=np.int64)
        self.due = np.zeros(F_SIZE, dtype=np.int64)
        self.k = np.zeros(K_SIZE, dtype=np.int64)
        self.imu_valid = False
        self._args = None  # the kernel's arguments, built at the first call
        self._x = x

    def _arguments(self, x):
        imu, st, ra, la, dop = self.imu, self.st, self.ralt, self.lalt, self.dop
        a = [self.due, self.k, x]
        a += (
            [imu.s, imu.cfg, imu.gyro_error_matrix, imu.accel_error_matrix, imu._w.buf]
            if imu
            else [_W, _W, _M3, _M3, _W]
        )
        if st is not None:
            a += [st.boresight_B, st._sun_I, st._cfg, st.q_BS, st.q_SB, st.bias_S_rad, st._sig, st._w.buf, st._u.buf]
        else:
            a += [_V3, _V3, _W, _W, _W, _V3, _V3, _W, _W]
        for m in (ra, la):
            a += [m.r_SB_B, m.boresight_B, m.cfg, m._w.buf] if m is not None else [_V3, _V3, _W, _W]
        if dop is not None:
            a += [dop.r_SB_B, dop.beams_B, dop.scale_error, dop.cfg, dop._w.buf]
        else:
            a += [_V3, _M3, _W, _W, _W]
        return a + [self.out, self.dop_ok, self.res]

    def step(self, imu: bool, st: bool, ralt: bool, lalt: bool, dop: bool, have_pose: bool) -> None:
        due, k = self.due, self.k
        any_due = self.imu_valid = False
        if imu and self.imu is not None and self.imu.s[S_DT] > 0.0:  # an empty interval takes no draws
            k[K_IMU] = self.imu._w.take(12)
            any_due = self.imu_valid = True
        due[F_IMU] = self.imu_valid
        if have_pose:
            st, ralt = st and self.st is not None, ralt and self.ralt is not None
            lalt, dop = lalt and self.lalt is not None, dop and self.dop is not None
            if st:  # the order of each model's own measure
                k[K_ST_W] = self.st._w.take(3)
                k[K_ST_U] = self.st._u.take(1)
            if ralt:
                k[K_RALT] = self.ralt._w.take(1)
            if lalt:
                k[K_LALT] = self.lalt._w.take(1)
            if dop:
                k[K_DOP] = self.dop._w.take(self.dop.beams_B.shape[0])
            due[F_ST], due[F_RALT], due[F_LALT], due[F_DOP] = st, ralt, lalt, dop
            any_due = any_due or st or ralt or lalt or dop
        else:
            due[F_ST] = due[F_RALT] = due[F_LALT] = due[F_DOP] = 0
        if any_due:
            # every argument is an array that stays in place (blocks refill their buffers, the
            # pose is reloaded into its own), so the list is built once
            if self._args is None:
                self._args = self._arguments(self._x)
            fixed_sensors_step(*self._args)
