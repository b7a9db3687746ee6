"""Sensor FDIR of the navigation filter (measurements.Fdir) on the production NavFilter and
Sensors: a filter more wrong than its covariance recovers the star tracker; a star tracker
with a bias far outside its noise is isolated, does not pull the filter, and is re-admitted
once its output is right again."""

import math

import numpy as np

from atlas_core.frames import dcm, dcm_to_quat, qconj, qmul, qnormalize, quat_from_rotvec, rotvec_from_quat
from atlas_core.gravity import low_degree_I as gravity_I
from atlas_gnc.measurements import ISOLATED, OK, Sensors
from atlas_gnc.navigation import IR, ITH, NavFilter, initial_covariance
from atlas_gnc.params import InitError, Nav
from atlas_gnc.samples import AltimeterSample, StarSample

R_MOON = 1737.4e3
SITE_M = np.array([R_MOON, 0.0, 0.0])
DT = 0.125
BORE = np.array([0.7071, 0.0, 0.7071])
STAR_SIGMA = 2e-5  # [rad]


class Arc:
    """Truth arc (constant body rate and specific force), the IMU increments, and a filter
    with its Sensors fed with the IMU and a 2 Hz star tracker."""

    def __init__(self, seed: int, att_err_rad: np.ndarray, nav=None):
        self.rng = np.random.default_rng(seed)
        self.nav = nav or Nav()
        r = (R_MOON + 5000.0) * np.array([math.cos(0.01), math.sin(0.01), 0.0])
        x = r / np.linalg.norm(r)
        y = np.array([0.0, 0.0, 1.0])
        self.r, self.v = r, np.array([-20.0, 300.0, 5.0])
        self.q = qmul(dcm_to_quat(np.column_stack([x, y, np.cross(x, y)])), quat_from_rotvec(np.radians([3, 20, -5])))
        self.w_B = np.radians([0.2, -0.1, 0.15])
        self.f_B = np.array([2.0, 0.1, -0.05])
        self.sa = math.radians(InitError().attitude_deg)  # the prior: 0.05 deg per axis
        P0 = initial_covariance(self.nav, 50.0, 0.2, self.sa)
        q0 = qmul(self.q, quat_from_rotvec(-np.asarray(att_err_rad, dtype=float)))
        self.f = NavFilter(self.nav, self.r + 20.0, self.v + 0.05, q0, P0, 0, DT)
        self.s = Sensors(self.nav, SITE_M)
        self.k = 0
        self.t = 0.0
        self.star_ok = []  # per star update: accepted
        self.inside = []  # per step: attitude error inside 3 sigma on all axes
        self.events = []
        self.alt_ok = {"laser_altimeter": [], "radar_altimeter": []}

    def att_error(self) -> np.ndarray:
        """Attitude error (body axes) [rad]: truth relative to the estimate."""
        return rotvec_from_quat(qmul(qconj(self.f.q), self.q))

    def altimeters(self, t_ns: int, radar_bias_m: float) -> None:
        """Laser and radar altimeters looking at the nadir of their mounts (sphere R_MOON)."""
        C = dcm(self.q)
        for name, pos, sigma, bias in (
            ("laser_altimeter", self.nav.laser_position_b_m, 1.0, 0.0),
            ("radar_altimeter", self.nav.radar_position_b_m, 5.0, radar_bias_m),
        ):
            r_s = self.r + C @ np.asarray(pos)
            up = r_s / np.linalg.norm(r_s)
            rng = np.linalg.norm(r_s) - R_MOON + bias + sigma * self.rng.standard_normal()
            self.alt_ok[name].append(self.s.altimeter(self.f, AltimeterSample(t_ns, name, rng, sigma, C.T @ -up)))

    def fly(self, seconds: float, star_bias_rad=None, radar_bias_m=None) -> None:
        n = self.nav.noise
        arw = math.radians(n.gyro_arw_deg_rthr) / 60.0
        for _ in range(int(round(seconds / DT))):
            h = DT / 10
            for _ in range(10):
                r, v, q, t = self.r, self.v, self.q, self.t
                a1 = dcm(q) @ self.f_B + gravity_I(r, t)
                q_half = qmul(q, quat_from_rotvec(self.w_B * h / 2))
                a2 = dcm(q_half) @ self.f_B + gravity_I(r + v * h / 2, t + h / 2)
                self.r = r + (v + a1 * h / 2) * h
                self.v = v + a2 * h
                self.q = qnormalize(qmul(q, quat_from_rotvec(self.w_B * h)))
                self.t = t + h
            self.k += 1
            t_ns = self.k * 125_000_000
            dth = self.w_B * DT + arw * math.sqrt(DT) * self.rng.standard_normal(3)
            dv = self.f_B * DT + n.accel_vrw_mps_rs * math.sqrt(DT) * self.rng.standard_normal(3)
            self.f.propagate(dth, dv, DT, t_ns)
            if self.k % 4 == 0:
                qm = qmul(self.q, quat_from_rotvec(STAR_SIGMA * self.rng.standard_normal(3)))
                if star_bias_rad is not None:
                    qm = qmul(qm, quat_from_rotvec(np.asarray(star_bias_rad, dtype=float)))
                self.star_ok.append(self.s.star_tracker(self.f, StarSample(t_ns, qm, STAR_SIGMA, STAR_SIGMA, BORE)))
            if radar_bias_m is not None and self.k % 2 == 0:
                self.altimeters(t_ns, radar_bias_m)
            sig = self.f.sigma()[ITH : ITH + 3]
            self.inside.append(bool(np.all(np.abs(self.att_error()) <= 3.0 * sig)))
            self.events += [e for e in self.s.fdir.events]
            self.s.fdir.events.clear()

    def actions(self, sensor="star_tracker") -> list[str]:
        return [e[2]["action"] for e in self.events if e[1] == "fdir" and e[2]["sensor"] == sensor]


def test_inconsistent_filter_readmits_the_star_tracker():
    # GIVEN a filter started with an attitude error 10 x its prior sigma (0.05 deg per axis)
    err = np.radians([0.5, -0.5, 0.5])
    arc = Arc(1, err)
    # WHEN it flies 60 s with a healthy 2 Hz star tracker
    arc.fly(60.0)
    ok = np.array(arc.star_ok)
    p = arc.nav.fdir_persistence
    # THEN the first updates are rejected, the FDIR detects it and inflates the attitude
    # covariance, and the star tracker is in use again within persistence + 2 updates
    first = int(np.argmax(ok))
    assert ok.any() and first <= p + 2, (first, ok[:12])
    assert arc.actions()[:3] == ["detect", "inflate", "recovered"], arc.actions()
    # and it stays in use: no more than 10 % of its updates rejected, none after the recovery
    assert (~ok).mean() <= 0.10 and ok[first:].all(), (~ok).sum()
    # the filter ends consistent: attitude error inside 3 sigma at the end and 95 % of the
    # steps since the recovery, and at the star tracker's accuracy (not the 0.87 deg start)
    assert arc.inside[-1]
    assert np.mean(arc.inside[4 * (first + 1) :]) >= 0.95
    assert math.degrees(np.linalg.norm(arc.att_error())) < 0.01
    assert arc.s.fdir.state[0] == OK


def test_biased_star_tracker_is_isolated_and_readmitted():
    # GIVEN a consistent filter and a star tracker whose output has a constant 5 deg bias about
    # one axis (~4000 sigma of its noise; beyond the plausible attitude error of the filter)
    arc = Arc(2, np.radians([0.03, -0.02, 0.04]))
    bias = np.radians([5.0, 0.0, 0.0])
    # WHEN the filter flies 40 s with it
    arc.fly(40.0, star_bias_rad=bias)
    # THEN the sensor is detected and isolated (reported), never applied, and the filter is not
    # pulled: its attitude error stays at the gyro drift level, inside 3 sigma
    assert arc.actions()[:2] == ["detect", "isolate"], arc.actions()
    assert arc.s.fdir.state[0] == ISOLATED
    assert not any(arc.star_ok)
    assert arc.s.accepted[0] == 0 and arc.s.rejected[0] == len(arc.star_ok)
    assert math.degrees(np.linalg.norm(arc.att_error())) < 0.1
    assert arc.inside[-1]
    # WHEN its output is right again
    n_before = len(arc.star_ok)
    arc.fly(20.0)
    # THEN it is re-admitted after fdir_readmit consistent innovations and used again
    assert arc.actions()[2:] == ["readmit"], arc.actions()
    ok = np.array(arc.star_ok[n_before:])
    assert not ok[: arc.nav.fdir_readmit].any() and ok[arc.nav.fdir_readmit + 1 :].all(), ok
    assert arc.s.fdir.state[0] == OK
    assert math.degrees(np.linalg.norm(arc.att_error())) < 0.01 and arc.inside[-1]


def test_fdir_is_deterministic():
    # GIVEN the same arc twice WHEN flown THEN the same decisions at the same times
    runs = []
    for _ in range(2):
        arc = Arc(3, np.radians([0.5, 0.4, -0.3]))
        arc.fly(10.0)
        runs.append(([(e[0], e[2]["action"]) for e in arc.events], arc.f.x.copy()))
    assert runs[0][0] == runs[1][0] and runs[0][0]
    assert np.array_equal(runs[0][1], runs[1][1])


def test_biased_radar_altimeter_is_isolated_by_its_peer():
    # GIVEN a consistent filter (50 m position prior) with a healthy laser altimeter and a radar
    # altimeter reading 1000 m long (200 sigma of its noise, inside the plausible position
    # error: covariance inflation would let it in and pull the height)
    arc = Arc(4, np.radians([0.01, -0.01, 0.01]))
    # WHEN the filter flies 20 s with both at 4 Hz
    arc.fly(20.0, radar_bias_m=1000.0)
    # THEN the radar is isolated because the laser, measuring the same height, is accepted
    assert arc.actions("radar_altimeter") == ["detect", "isolate"], arc.events
    assert arc.actions("laser_altimeter") == []
    assert all(arc.alt_ok["laser_altimeter"]) and not any(arc.alt_ok["radar_altimeter"])
    assert arc.s.fdir.state[3] == ISOLATED
    # the height is the laser's, the radar did not pull it, and it feeds no foot height
    up = arc.r / np.linalg.norm(arc.r)
    assert abs(float(up @ (arc.r - arc.f.r))) < 3.0 * arc.f.sigma()[IR : IR + 3].max()
    assert abs(float(up @ (arc.r - arc.f.r))) < 10.0
    assert "radar_altimeter" not in arc.s.last_agl
