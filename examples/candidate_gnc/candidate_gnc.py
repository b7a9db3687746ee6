#!/usr/bin/env python3
"""A candidate GNC for atlas, written as an outside team would: rclpy, atlas_msgs, numpy, stdlib.

It plays the ``gnc`` role of a run by the atlas lockstep protocol (atlas_msgs/LOCKSTEP.md)
and flies the terminal descent of scenarios/terminal.yaml (from a few hundred metres to
touchdown) with laws of its own, much simpler than atlas_gnc:

- navigation: attitude q_IB propagated with the gyro increments and pulled to the star
  tracker at its measurement epoch (delay compensated from a short history); velocity in
  the site frame L integrated from the accelerometer increments plus lunar gravity and
  pulled to the Doppler radar solution (least squares over the valid beams); height
  above the terrain integrated from that velocity and pulled to the laser altimeter
  (the radar altimeter when the laser is invalid); horizontal position dead-reckoned
  from the nominal initial state of the vehicle data file;
- guidance: a rate-of-descent law v_z,ref = -min(4, 0.8 + 0.02 h_feet) and a horizontal
  velocity law towards the site, nulled below 12 m;
- control: acceleration demand = gravity + velocity-error gains, thrust axis tilted along
  it (max 12 deg), throttle of the symmetric engine pair for the vertical component;
  attitude by a rate-limited PD on the error to that thrust axis (roll held north);
- command: RCS on-times from the pure couples (thruster pairs with opposite forces whose
  torque lies on one body axis) found in the thruster positions and directions of the
  vehicle data; the engines of the post-staging set on, throttle in the engines' range.

Vehicle knowledge comes from one place: the vehicle data file of the run, a JSON file
named by the environment variable ATLAS_VEHICLE_DATA (docs/ICD.md): Moon constants and
frames, site, mass and inertia at the start, engines and staging set, RCS geometry and
thrust, the initial state, and the role's input and output topics.

Run it in a run:

    ./atlas run scenarios/terminal.yaml --gnc-command "python examples/candidate_gnc/candidate_gnc.py"

or replay it against the bag of another run:

    ./atlas replay RUN/bag --node gnc --command "python examples/candidate_gnc/candidate_gnc.py"

Conventions: quaternions scalar-first [w, x, y, z]; q_XY rotates vectors from Y into X
(v_X = q_XY v_Y q_XY*); frames I (Moon-centred inertial), M (Moon-fixed), L (site
east-north-up), B (body, +x_B the main-engine thrust direction).
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from collections import deque

import numpy as np
import rclpy
from ament_index_python.packages import get_package_share_directory
from atlas_msgs.msg import (
    Altimeter,
    CraterBearings,
    Done,
    DopplerRadar,
    GncTelemetry,
    HdaTarget,
    ImuMeasurement,
    LcnsMeasurement,
    MainEngineCommand,
    PropellantGauging,
    RcsCommand,
    Register,
    StarTracker,
    Step,
    VisualOdometry,
)
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

PROTOCOL = "atlas-lockstep/1"
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# every input the gnc role can have (the run's vehicle data lists the enabled ones), and the outputs
INPUTS = {
    "/atlas/sen/imu": ImuMeasurement,
    "/atlas/sen/star_tracker": StarTracker,
    "/atlas/sen/craters": CraterBearings,
    "/atlas/sen/vo": VisualOdometry,
    "/atlas/sen/hda": HdaTarget,
    "/atlas/sen/radar_altimeter": Altimeter,
    "/atlas/sen/laser_altimeter": Altimeter,
    "/atlas/sen/doppler": DopplerRadar,
    "/atlas/sen/lcns": LcnsMeasurement,
    "/atlas/act/gauging": PropellantGauging,
}
T_ME, T_RCS, T_TEL = "/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry"
OUTPUTS = {T_ME: MainEngineCommand, T_RCS: RcsCommand, T_TEL: GncTelemetry}
EVENTS = "/atlas/events"

# The GNC's own figures (laws and gains). Everything about the vehicle, the Moon and the
# frames comes from the vehicle data file of the run (ATLAS_VEHICLE_DATA, docs/ICD.md).
REPORT_MODES = {3: "approach", 4: "terminal"}


def load_vehicle_data():
    """The run's interface control data (a JSON file named by ATLAS_VEHICLE_DATA)."""
    path = os.environ.get("ATLAS_VEHICLE_DATA")
    if not path or not os.path.exists(path):
        raise SystemExit(f"candidate_gnc: ATLAS_VEHICLE_DATA does not name a file ({path!r})")
    with open(path) as fh:
        data = json.load(fh)
    if data.get("format") != "atlas-icd/1":
        raise SystemExit(f"candidate_gnc: {path}: format {data.get('format')!r}, expected 'atlas-icd/1'")
    return data


# ---------------------------------------------------------------------------- quaternions
def qmul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def qconj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def dcm(q):
    """C_XY of q_XY (v_X = C_XY v_Y)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_of_dcm(C):
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (C[2, 1] - C[1, 2]) / s, (C[0, 2] - C[2, 0]) / s, (C[1, 0] - C[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(C)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + C[i, i] - C[j, j] - C[k, k])
        q = [0.0] * 4
        q[0] = (C[k, j] - C[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (C[j, i] + C[i, j]) / s
        q[1 + k] = (C[k, i] + C[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q) * (1.0 if q[0] >= 0 else -1.0)


def quat_of_rotvec(phi):
    a = float(np.linalg.norm(phi))
    if a < 1e-12:
        return np.array([1.0, 0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2]])
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * phi[0], s * phi[1], s * phi[2]])


def rotvec_of_quat(q):
    q = q if q[0] >= 0 else -q
    v = q[1:]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return 2.0 * v
    return 2.0 * math.atan2(s, q[0]) * v / s


def C_IL(lat_deg, lon_deg, omega_radps, t_s):
    """Site east-north-up frame L to inertial I at sim time t (I = M at t = 0, M turns about +z_I)."""
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    east = [-math.sin(lo), math.cos(lo), 0.0]
    north = [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)]
    up = [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)]
    C_ML = np.array([east, north, up]).T
    th = omega_radps * t_s
    C_IM = np.array([[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0], [0.0, 0.0, 1.0]])
    return C_IM @ C_ML


# ---------------------------------------------------------------------------- RCS couples
def pure_couples(r_B, d_B, tol=1e-9):
    """Pure couples of the thruster set: per body axis and sign, the pairs of thrusters with opposite
    forces whose torque (the same about any point, the net force being zero) lies on that axis.

    Returns {(axis, sign): (indices, torque per newton of each thruster [N m / N])}.
    """
    r, d = np.asarray(r_B, float), np.asarray(d_B, float)
    found = {}
    for i in range(len(r)):
        for j in range(i + 1, len(r)):
            if np.abs(d[i] + d[j]).max() > tol:
                continue
            tau = np.cross(r[i], d[i]) + np.cross(r[j], d[j])
            axis = int(np.argmax(np.abs(tau)))
            others = np.delete(np.abs(tau), axis)
            if abs(tau[axis]) < tol or others.max() > tol * max(1.0, abs(tau[axis])):
                continue
            sign = 1 if tau[axis] > 0 else -1
            idx, arm = found.get((axis, sign), ((), 0.0))
            found[(axis, sign)] = (idx + (i, j), arm + abs(float(tau[axis])))
    missing = [k for k in ((a, s) for a in range(3) for s in (1, -1)) if k not in found]
    if missing:
        raise SystemExit(f"candidate_gnc: the RCS layout has no pure couple for axis/sign {missing}")
    return found


def rcs_on_times(torque_B_Nm, cycle_s, couples, thrust_N, n):
    """On-times [s] of the n thrusters that deliver the torque over one cycle (clipped at the cycle)."""
    on = np.zeros(n)
    for axis in range(3):
        tau = float(torque_B_Nm[axis])
        if tau == 0.0:
            continue
        idx, arm = couples[(axis, 1 if tau > 0 else -1)]
        t_on = min(abs(tau) / arm / thrust_N * cycle_s, cycle_s)
        for i in idx:
            on[i] += t_on
    return np.minimum(on, cycle_s)


# ---------------------------------------------------------------------------- the GNC core
class CandidateCore:
    """Navigation, guidance, control and command; no ROS. ``step`` takes the messages due at t."""

    def __init__(self, icd: dict, module: str):
        site, moon, veh = icd["site"], icd["moon"], icd["vehicle"]
        self.lat, self.lon, self.site_h = float(site["lat_deg"]), float(site["lon_deg"]), float(site["height_m"])
        self.omega_moon = float(moon["omega_radps"])
        self.r_moon = float(moon["radius_mean_m"])
        self.g_moon = float(moon["g_surface_mps2"])
        self.g0 = float(moon["g0_mps2"])
        self.leg_height = float(veh["standing_height_m"])
        self.inertia = np.diag(np.asarray(veh["initial"]["inertia_com_B_kgm2"], float))
        self.mass = float(veh["initial"]["mass_kg"])
        me, rcs = icd["main_engines"], icd["rcs"]
        self.f_max, self.isp = float(me["thrust_max_N"]), float(me["isp_s"])
        self.thr_min, self.thr_max = float(me["throttle_min"]), float(me["throttle_max"])
        pair = set(me["staging"]["after_S2"])  # terminal descent: the engines after staging
        self.engines = [i in pair for i in range(int(me["count"]))]
        self.rcs_thrust = float(rcs["thrust_N"])
        self.n_rcs = int(rcs["count"])
        self.couples = pure_couples(rcs["positions_B_m"], rcs["directions_B"])
        outputs = {o["topic"]: o for o in icd["interface"][module]["outputs"]}
        self.cycle_s = float(outputs[T_RCS]["period_s"]) if T_RCS in outputs else 0.25
        ini = icd["initial_state"]
        self.r_L = np.array(ini["r_BL_L_m"], float)
        self.v_L = np.array(ini["v_BL_L_mps"], float)
        self.h = float(self.r_L[2])  # height of the body origin above the terrain
        self.q_IB = qmul(quat_of_dcm(self.C_IL(0.0)), np.array(ini["q_LB"], float))
        self.omega_B = np.zeros(3)
        self.q_hist = deque([(0, self.q_IB.copy())], maxlen=64)  # (t_ns, q_IB) for delayed star-tracker fixes
        self.star_seen = False
        self.t_prev = None
        self.throttle = self.thr_min
        self.thrust_N = 0.0
        self.torque_B = np.zeros(3)
        self.mode = 3
        self.v_ref = np.zeros(3)

    def C_IL(self, t_s):
        return C_IL(self.lat, self.lon, self.omega_moon, t_s)

    # -- navigation ------------------------------------------------------------------
    def C_LB(self, t_s):
        return self.C_IL(t_s).T @ dcm(self.q_IB)

    def position_L(self):
        """Estimated position relative to the site, in L [m] (height from the altimeter filter)."""
        return np.array([self.r_L[0], self.r_L[1], self.h])

    def inertial(self, t_s):
        """Estimated position and inertial velocity in I [m, m/s]."""
        C = self.C_IL(t_s)
        r_I = C @ (np.array([0.0, 0.0, self.r_moon + self.site_h]) + self.position_L())
        v_I = C @ self.v_L + np.cross([0.0, 0.0, self.omega_moon], r_I)
        return r_I, v_I

    def _imu(self, m):
        dt = float(m.dt_s)
        if not m.valid or dt <= 0.0:
            return
        t_s = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec) * 1e-9
        dth, dv = np.array(m.dtheta_b_rad, float), np.array(m.dv_b_mps, float)
        C_mid = self.C_LB(t_s - 0.5 * dt) @ dcm(quat_of_rotvec(0.5 * dth))
        self.q_IB = qmul(self.q_IB, quat_of_rotvec(dth))
        self.q_IB /= np.linalg.norm(self.q_IB)
        self.omega_B = dth / dt
        v_old = self.v_L.copy()
        self.v_L = self.v_L + C_mid @ dv + np.array([0.0, 0.0, -self.g_moon]) * dt
        step = 0.5 * (v_old + self.v_L) * dt
        self.r_L = self.r_L + step
        self.h += step[2]
        self.q_hist.append((int(round(t_s * 1e9)), self.q_IB.copy()))

    def _star(self, m):
        if not m.valid:
            return
        te = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        q_meas = np.array(m.q_ib_meas, float)
        past = [q for (t, q) in self.q_hist if t == te]
        q_then = past[-1] if past else self.q_IB
        dq = qmul(q_meas, qconj(q_then))  # correction, in I
        gain = 0.5 if self.star_seen else 1.0
        self.star_seen = True
        corr = quat_of_rotvec(gain * rotvec_of_quat(dq))
        self.q_IB = qmul(corr, self.q_IB)
        self.q_hist = deque(((t, qmul(corr, q)) for t, q in self.q_hist), maxlen=64)

    def _doppler(self, m, t_s):
        if not m.valid:
            return
        dirs = np.array(m.beam_dir_b, float).reshape(-1, 3)
        ok = np.array(list(m.beam_valid), bool)
        if ok.sum() < 3:
            return
        v_B, *_ = np.linalg.lstsq(dirs[ok], np.array(m.v_beam_mps, float)[ok], rcond=None)
        self.v_L = self.v_L + 0.5 * (self.C_LB(t_s) @ v_B - self.v_L)

    def _altimeter(self, m, t_s, gain):
        if not m.valid:
            return False
        b_L = self.C_LB(t_s) @ np.array(m.boresight_b, float)
        if b_L[2] > -0.7:  # looking too far off the vertical
            return False
        self.h += gain * (float(m.range_m) * -b_L[2] - self.h)
        return True

    # -- guidance, control, command ----------------------------------------------------
    def _laws(self, t_s, dt):
        h_feet = self.h - self.leg_height
        vz_ref = -min(4.0, 0.8 + 0.02 * max(h_feet, 0.0))
        r_h, v_h = self.r_L[:2], self.v_L[:2]
        if h_feet > 12.0:
            vh_ref = -0.08 * r_h
            n = float(np.linalg.norm(vh_ref))
            if n > 2.0:
                vh_ref *= 2.0 / n
            self.mode = 3
        else:
            vh_ref = np.zeros(2)
            self.mode = 4
        self.v_ref = np.array([vh_ref[0], vh_ref[1], vz_ref])
        a_h = 0.4 * (vh_ref - v_h)
        a_z = self.g_moon + 1.0 * (vz_ref - self.v_L[2])
        a_z = max(a_z, 0.3)
        tilt_max = math.radians(12.0)
        n_h = float(np.linalg.norm(a_h))
        if n_h > a_z * math.tan(tilt_max):
            a_h *= a_z * math.tan(tilt_max) / n_h
        a_L = np.array([a_h[0], a_h[1], a_z])
        u_L = a_L / np.linalg.norm(a_L)
        C_LB = self.C_LB(t_s)
        x_L = C_LB[:, 0]
        f_total = self.mass * a_z / max(x_L[2], 0.8)
        n_on = sum(self.engines)
        self.throttle = min(max(f_total / (n_on * self.f_max), self.thr_min), self.thr_max)
        # attitude reference: x_B along the demand, y_B towards north
        north = np.array([0.0, 1.0, 0.0])
        y_r = north - (north @ u_L) * u_L
        y_r /= np.linalg.norm(y_r)
        C_LBref = np.column_stack([u_L, y_r, np.cross(u_L, y_r)])
        q_err = qmul(qconj(quat_of_dcm(C_LB)), quat_of_dcm(C_LBref))
        theta_B = rotvec_of_quat(q_err)  # rotation body -> reference, in B
        w_ref = np.clip(0.45 * theta_B, -math.radians(3.0), math.radians(3.0))
        self.torque_B = self.inertia * 1.1 * (w_ref - self.omega_B)
        self.thrust_N = self.throttle * self.f_max * n_on
        self.mass -= self.thrust_N / (self.isp * self.g0) * dt

    def step(self, t_ns, inbox):
        t_s = t_ns * 1e-9
        dt = 0.0 if self.t_prev is None else t_s - self.t_prev
        self.t_prev = t_s
        for m in inbox.get("/atlas/sen/imu", ()):
            self._imu(m)
        for m in inbox.get("/atlas/sen/star_tracker", ()):
            self._star(m)
        for m in inbox.get("/atlas/sen/doppler", ()):
            self._doppler(m, t_s)
        laser = False
        for m in inbox.get("/atlas/sen/laser_altimeter", ()):
            laser = self._altimeter(m, t_s, 0.3) or laser
        if not laser:
            for m in inbox.get("/atlas/sen/radar_altimeter", ()):
                self._altimeter(m, t_s, 0.1)
        self._laws(t_s, dt)

    def me_command(self):
        return list(self.engines), [self.throttle if on else self.thr_min for on in self.engines]

    def rcs_command(self):
        return rcs_on_times(self.torque_B, self.cycle_s, self.couples, self.rcs_thrust, self.n_rcs)


# ---------------------------------------------------------------------------- the node
def type_hash(type_name):
    pkg, _, name = type_name.split("/")
    with open(os.path.join(get_package_share_directory(pkg), "msg", name + ".json")) as fh:
        return json.load(fh)["type_hashes"][0]["hash_string"]


def type_name(cls):
    return f"atlas_msgs/msg/{cls.__name__}"


def stamp(t_ns):
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


class CandidateNode:
    def __init__(self):
        self.module = os.environ.get("ATLAS_MODULE", "gnc")
        icd = load_vehicle_data()
        self.core = CandidateCore(icd, self.module)
        self.node = rclpy.create_node(f"candidate_{self.module}")
        n = self.node
        self.inputs = [i["topic"] for i in icd["interface"][self.module]["inputs"] if i["topic"] in INPUTS]
        self.pubs = {tp: n.create_publisher(cls, tp, QOS) for tp, cls in OUTPUTS.items()}
        self.pub_done = n.create_publisher(Done, "/atlas/lockstep/done", QOS)
        self.pub_reg = n.create_publisher(Register, "/atlas/lockstep/register", QOS)
        self.fifo = {tp: deque() for tp in self.inputs}
        self.received = {tp: 0 for tp in self.inputs}
        self.delivered = {tp: 0 for tp in self.inputs}
        self.published = {tp: 0 for tp in (*OUTPUTS, EVENTS)}
        self.subs = [n.create_subscription(INPUTS[tp], tp, self._receiver(tp), QOS) for tp in self.inputs]
        self.sub_step = n.create_subscription(Step, "/atlas/lockstep/step", self.on_step, QOS)
        self.expect = json.loads(os.environ.get("ATLAS_EXPECT_SUBSCRIBERS", "{}"))
        self.reg = Register(
            module=self.module,
            protocol=PROTOCOL,
            pid=os.getpid(),
            pub_topics=list(OUTPUTS),
            pub_types=[type_name(c) for c in OUTPUTS.values()],
            pub_type_hashes=[type_hash(type_name(c)) for c in OUTPUTS.values()],
            sub_topics=list(self.inputs),
            sub_types=[type_name(INPUTS[t]) for t in self.inputs],
            sub_type_hashes=[type_hash(type_name(INPUTS[t])) for t in self.inputs],
        )
        self.pending = deque()  # Steps not yet run: the master may send the next one early
        self.stepped = False
        self.exit = False
        n.create_timer(0.2, self.register)

    def register(self):
        if self.stepped:
            return
        pubs = {**self.pubs, "/atlas/lockstep/done": self.pub_done}
        if all(pubs[t].get_subscription_count() >= c for t, c in self.expect.items() if t in pubs) and all(
            s.get_publisher_count() >= 1 for s in (*self.subs, self.sub_step)
        ):
            self.pub_reg.publish(self.reg)

    def _receiver(self, topic):
        def cb(msg):
            self.fifo[topic].append(msg)
            self.received[topic] += 1
            self.try_step()

        return cb

    def on_step(self, msg):
        self.stepped = True
        if msg.shutdown:
            self.exit = True
            return
        for item in msg.items:
            if item.module == self.module:
                self.pending.append((msg.t_ns, msg.index, item))
                self.try_step()

    def try_step(self):
        """Run the queued steps in order, as far as their due inputs have arrived."""
        while self.pending:
            t_ns, index, item = self.pending[0]
            need = dict(zip(item.input_topics, [int(c) for c in item.input_counts]))
            if any(self.received.get(tp, 0) < c for tp, c in need.items()):
                return  # wait for the due inputs
            self.pending.popleft()
            self.run_step(t_ns, index, item, need)

    def run_step(self, t_ns, index, item, need):
        t0 = time.perf_counter_ns()
        error = ""
        try:
            inbox = {}
            for tp, c in need.items():
                k = c - self.delivered.get(tp, 0)
                inbox[tp] = [self.fifo[tp].popleft() for _ in range(max(k, 0))]
                self.delivered[tp] = max(c, self.delivered.get(tp, 0))
            self.core.step(t_ns, inbox)
            for tp in sorted(item.due_outputs):
                msg = self.output(tp, t_ns)
                self.pubs[tp].publish(msg)
                self.published[tp] += 1
        except Exception as exc:  # noqa: BLE001 - reported to the master, which aborts the run
            error = f"{type(exc).__name__}: {exc}"
        topics = sorted(self.published)
        done = Done(
            module=self.module,
            index=index,
            t_ns=t_ns,
            compute_ns=time.perf_counter_ns() - t0,
            output_topics=topics,
            published_counts=[self.published[t] for t in topics],
            error=error,
        )
        done.header.stamp = stamp(t_ns)
        self.pub_done.publish(done)

    def output(self, topic, t_ns):
        c = self.core
        if topic == T_ME:
            on, thr = c.me_command()
            msg = MainEngineCommand(on=on, throttle=thr)
        elif topic == T_RCS:
            msg = RcsCommand(cycle_s=c.cycle_s, on_time_s=c.rcs_command().tolist())
        elif topic == T_TEL:
            q_LB = quat_of_dcm(c.C_LB(t_ns * 1e-9))
            r_I, v_I = c.inertial(t_ns * 1e-9)
            msg = GncTelemetry(
                mode=c.mode,
                mode_name=REPORT_MODES.get(c.mode, "?"),
                engines_active=sum(c.engines),
                r_bl_l_est_m=c.position_L().tolist(),
                v_bl_l_est_mps=c.v_L.tolist(),
                q_lb_est=q_LB.tolist(),
                q_ib_est=c.q_IB.tolist(),
                r_bi_i_est_m=r_I.tolist(),
                v_bi_i_est_mps=v_I.tolist(),
                mass_est_kg=c.mass,
                v_ref_l_mps=c.v_ref.tolist(),
                thrust_ff_b_n=[c.thrust_N, 0.0, 0.0],
                torque_ff_b_nm=c.torque_B.tolist(),
            )
        else:
            raise RuntimeError(f"output {topic} is not one of the candidate's")
        msg.header.stamp = stamp(t_ns)
        return msg


def main():
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    cand = CandidateNode()
    try:
        while rclpy.ok() and not cand.exit and not stop["now"]:
            rclpy.spin_once(cand.node, timeout_sec=0.2)
    finally:
        cand.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
