"""Sensor faults: what a failed sensor outputs instead of its healthy measurement.

Purpose
    ``SensorFaults`` applies the scenario's faults of the sensor units (atlas_core.faults) to the
    messages of a SEN step after the healthy models have sampled them: every model draws its
    random numbers as in a healthy run, so a fault of one sensor leaves every other sensor's
    output bit for bit as it was. Per unit and mode (``magnitude`` as atlas_core.faults says):

    imu            gyro_bias_step / accel_bias_step: a bias [deg/s] / [m/s^2] per body axis added
                   to the rate / specific force; gyro_scale_step / accel_scale_step: the scale
                   factor error raised by s; gyro_saturation / accel_saturation: each axis
                   clipped to +-L; frozen: the output of the fault's first step, repeated;
                   dropout: no valid sample.
    star_tracker   dropout, blinding: no valid attitude; bias: the measured attitude rotated by
                   a rotation vector [deg] in body axes (q_IB (x) dq_B).
    radar_altimeter, laser_altimeter
                   dropout; bias: the range plus b [m].
    doppler        dropout; bias: every beam's velocity plus b [m/s]; beam_lost: beam k invalid
                   (the measurement invalid with fewer beams than its minimum).
    craters        outliers: each match, with probability f, gets the catalogue position of another
                   match of the image (a wrong association: a real crater, the wrong catalogue
                   entry), drawn from the fault's own stream; dropout: no valid image.
    vo             dropout; drift: the motion direction rotated by a degrees about the camera x axis.
    lcns           outage: no valid measurement.
    hda            no_site: no safe site found (no target, no divert event).

Pure numpy; no ROS import.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.faults import FaultClock
from atlas_core.frames import qmul, qnormalize, quat_from_rotvec
from atlas_core.interfaces import T_CRATERS, T_DOPPLER, T_HDA, T_IMU, T_LALT, T_LCNS, T_RALT, T_ST, T_VO
from atlas_core.seeding import stream

TOPIC = {
    "imu": T_IMU,
    "star_tracker": T_ST,
    "radar_altimeter": T_RALT,
    "laser_altimeter": T_LALT,
    "doppler": T_DOPPLER,
    "craters": T_CRATERS,
    "vo": T_VO,
    "lcns": T_LCNS,
    "hda": T_HDA,
}
_RAD = math.pi / 180.0


class SensorFaults:
    """The sensor faults of one SEN module: ``step`` at each SEN step, then ``apply`` to its messages.

    Parameters
    ----------
    faults : sequence of atlas_core.faults.Fault
        The scenario's faults of the sensor units.
    seed, name : int, str
        The run seed and the module name (the streams of the faults that draw).
    doppler_min_beams : int
        The Doppler's minimum number of valid beams for a valid measurement.
    """

    def __init__(self, faults, seed: int, name: str, doppler_min_beams: int = 3):
        self.clock = FaultClock(faults)
        self.min_beams = int(doppler_min_beams)
        self._rng = {f.index: stream(seed, name, f"fault_{f.index}") for f in faults if f.mode == "outliers"}
        self._frozen: dict[int, tuple] = {}

    @property
    def idle(self) -> bool:
        return self.clock.idle

    def step(self, t_ns: int, altitude_m: float | None):
        """The faults that start and end at this step (atlas_core.faults.FaultClock.step)."""
        started, ended = self.clock.step(t_ns, altitude_m)
        for f in ended:
            self._frozen.pop(f.index, None)
        return started, ended

    def apply(self, msgs: dict, events: list) -> None:
        """Replace, in the step's due messages ``msgs`` (topic -> message, built this step), the
        outputs of the sensors that have failed; ``events``: the step's events (an HDA with no
        site found reports none)."""
        for f in self.clock.active:
            msg = msgs.get(TOPIC[f.kind])
            if msg is None:
                continue
            getattr(self, "_" + f.kind)(f, msg, events)

    # ------------------------------------------------------------------ per unit
    def _imu(self, f, m, _events) -> None:
        mode = f.mode
        if mode == "dropout":
            m.valid = False
            return
        if not m.valid:
            return
        dt = float(m.dt_s)
        if mode == "frozen":
            hold = self._frozen.setdefault(f.index, (m.dtheta_b_rad.copy(), m.dv_b_mps.copy()))
            m.dtheta_b_rad, m.dv_b_mps = hold[0].copy(), hold[1].copy()
        elif mode == "gyro_bias_step":
            m.dtheta_b_rad = m.dtheta_b_rad + np.asarray(f.magnitude) * _RAD * dt
        elif mode == "accel_bias_step":
            m.dv_b_mps = m.dv_b_mps + np.asarray(f.magnitude) * dt
        elif mode == "gyro_scale_step":
            m.dtheta_b_rad = m.dtheta_b_rad * (1.0 + f.magnitude)
        elif mode == "accel_scale_step":
            m.dv_b_mps = m.dv_b_mps * (1.0 + f.magnitude)
        elif mode == "gyro_saturation":
            lim = f.magnitude * _RAD * dt
            m.dtheta_b_rad = np.clip(m.dtheta_b_rad, -lim, lim)
        elif mode == "accel_saturation":
            lim = f.magnitude * dt
            m.dv_b_mps = np.clip(m.dv_b_mps, -lim, lim)

    def _star_tracker(self, f, m, _events) -> None:
        if f.mode in ("dropout", "blinding"):
            m.valid = False
        elif m.valid:  # bias
            dq = quat_from_rotvec(np.asarray(f.magnitude) * _RAD)
            m.q_ib_meas = qnormalize(qmul(np.asarray(m.q_ib_meas, dtype=float), dq))

    def _altimeter(self, f, m, _events) -> None:
        if f.mode == "dropout":
            m.valid = False
        elif m.valid:  # bias
            m.range_m = float(m.range_m) + f.magnitude

    _radar_altimeter = _laser_altimeter = _altimeter

    def _doppler(self, f, m, _events) -> None:
        if f.mode == "dropout":
            m.valid = False
        elif f.mode == "bias":
            m.v_beam_mps = np.asarray(m.v_beam_mps, dtype=float) + f.magnitude
        elif f.mode == "beam_lost":
            ok = list(m.beam_valid)
            if f.magnitude < len(ok):
                ok[f.magnitude] = False
            m.beam_valid = ok
            m.valid = bool(m.valid) and sum(ok) >= self.min_beams

    def _craters(self, f, m, _events) -> None:
        if f.mode == "dropout":
            m.valid = False
            return
        n = int(m.n)
        if not m.valid or n < 2:
            return
        rng = self._rng[f.index]
        pick = np.flatnonzero(rng.random(n) < f.magnitude)
        if pick.size == 0:
            return
        r = np.asarray(m.r_crater_m_m, dtype=float).reshape(n, 3).copy()
        if pick.size == 1:  # its position goes to another match's
            other = (pick[0] + 1 + int(rng.integers(n - 1))) % n
            r[pick[0]] = r[other]
        else:  # the chosen matches' positions shifted among them
            r[pick] = r[np.roll(pick, 1)]
        m.r_crater_m_m = r.ravel()
        fm = list(m.false_match)
        for k in pick:
            fm[k] = True
        m.false_match = fm

    def _vo(self, f, m, _events) -> None:
        if f.mode == "dropout":
            m.valid = False
        elif m.valid:  # drift
            a = f.magnitude * _RAD
            c, s = math.cos(a), math.sin(a)
            u = np.asarray(m.u_motion_c, dtype=float)
            m.u_motion_c = np.array([u[0], c * u[1] - s * u[2], s * u[1] + c * u[2]])

    def _lcns(self, f, m, _events) -> None:
        m.valid = False

    def _hda(self, f, m, events) -> None:
        m.valid = False
        events[:] = [e for e in events if e.kind != "hda"]
