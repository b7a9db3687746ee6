"""Main-engine fault detection, isolation and recovery (FDIR) of the flight software.

Purpose
    Sees an engine out (or a large thrust loss) through the IMU alone, names the engine,
    and says what the flight software does about it: fly on with the engines left, or
    abort when they cannot land the vehicle. It never reads the truth or the scenario's
    faults.

Detection (residual test with a threshold and a persistence count)
    The expected specific force along +x_B over a GNC step is the thrust of the engines
    commanded on, from an on-board model of their response (ignition delay, first-order
    build-up and tail-off, the throttle-rate limit: vehicle knowledge of the engine, see
    ``params.Fdir``), over the estimated mass: f_exp = sum_i y_i F_max / m. The measured
    one is the IMU's dv_x over dt. The residual r = (f_exp - f_meas) / f_exp (a thrust
    shortfall, relative) is tested against ``force_threshold``; ``persistence``
    consecutive exceedances declare a fault. No test while an engine is within
    ``settle_s`` of a switch-on or switch-off, or of a throttle slew at the rate limit
    (the model's timing is least certain there), or with less than ``min_thrust_frac``
    of one engine's thrust expected.
    Threshold: the per-run thrust scale errors (1 % per engine, 1-sigma) and biases (20 N
    per engine) give 0.6 % of the three-engine thrust, the accelerometer bias (1 mg)
    0.5-0.8 % of the thrust acceleration, the IMU noise (VRW 3.3e-4 m/s/sqrt(s)) 0.05 %
    per step, the mass estimate about 1 %; the RCS's axial force and the slosh add a few
    per cent at times. One engine of three is 33 % of the thrust, one of two 50 %; the
    threshold of 15 % sits between those and the 3-sigma of the dispersions (about 5 %).

Isolation (torque signature)
    The engines sit off the x_B axis (``engine_positions_B_m``): the thrust lost at
    (y, z) adds the torque (0, -z dF, y dF) about the centre of mass. Over the window
    from the step before the first exceedance to the detection, the disturbance angular
    impulse is J (omega_end - omega_start) + omega x J omega dt minus the impulse of the
    commanded torques (the engines' modelled thrust at their lever arms, the RCS's last
    commanded on-times), and the impulse lost is m sum r f_exp dt (both with the same
    trapezoid weights: the IMU's rates are step means). The lost thrust's line is then
    y = H_z / dI, z = -H_y / dI, and the engine is the one commanded on nearest it.

Recovery (``FlightSoftware`` applies it)
    The engine is excluded from every later engine set (``modes.ModeManager.exclude``):
    the set of each phase becomes the largest one of the healthy engines whose offset
    torque at full thrust the RCS holds (``torque_limit_Nm``); the engines left throttle
    up, guidance takes the thrust limits of the new set, the thrust-vector control trims
    for the new thrust line (its feed-forward is that of the active engines). When the
    new set's maximum thrust is below ``landing_margin`` times the weight at the landing
    mass (bounded above by the rocket equation over the speed to lose), the flight
    software says so and ends the run (outcome ``abort_engine_out``).

Assumptions: the thrust along +x_B at each engine; an engine fails once and stays
failed. Limitations: one engine isolated per detection; a partial loss below the
threshold (about 45 % of one engine of three) is not seen; a stuck-on engine (thrust
above the expected) is not tested; no detection of the RCS's faults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.frames import G0_MPS2
from atlas_core.jit import kernel
from atlas_core.rcs_geometry import cross_rows


@dataclass(slots=True)
class Detection:
    """An engine-out declared at t_ns: the engine, the evidence, the latency."""

    t_ns: int
    engine: int
    residual: float  # relative thrust shortfall at the detection step [-]
    residual_mean: float  # over the window [-]
    latency_s: float  # from the first exceedance to the detection [s]
    t_first_s: float  # the first exceedance [s]
    lost_thrust_N: float  # mean thrust shortfall over the window [N]
    y_lost_m: float  # the lost thrust's line in B [m]
    z_lost_m: float

    def detail(self, threshold: float, persistence: int) -> dict:
        return {
            "action": "isolated",
            "unit": f"main_engine.{self.engine}",
            "detected": "thrust shortfall",
            "residual": round(self.residual, 4),
            "residual_mean": round(self.residual_mean, 4),
            "threshold": threshold,
            "persistence": persistence,
            "latency_s": round(self.latency_s, 4),
            "t_first_exceedance_s": round(self.t_first_s, 4),
            "t_s": self.t_ns * 1e-9,
            "lost_thrust_N": round(self.lost_thrust_N, 1),
            "thrust_line_B_m": [0.0, round(self.y_lost_m, 3), round(self.z_lost_m, 3)],
        }


@kernel
def engine_advance(on, t_switch, thr, u, y, t_s, dt, on_delay, off_delay, buildup_tau, tailoff_tau, rate_max):
    """The on-board engine model over (t - dt, t]: the throttle references u and thrust
    fractions y (n,) advanced in place; returns (the mean of sum_i y_i over the interval [-],
    whether a reference slewed at the rate limit)."""
    mean = 0.0
    slewed = False
    du_max = rate_max * dt
    for i in range(y.shape[0]):
        y0 = y[i]
        target, tau = y0, 0.0  # held through the ignition and shutdown delays
        if on[i] and t_s - t_switch[i] >= on_delay:
            du = thr[i] - u[i]
            if abs(du) > du_max:
                du = math.copysign(du_max, du)
                slewed = True
            u[i] += du
            target, tau = u[i], buildup_tau
        elif not on[i] and t_s - t_switch[i] >= off_delay:
            target, tau = 0.0, tailoff_tau
        a = math.exp(-dt / tau) if tau > 0.0 else 1.0
        # the mean of y(s) = target + (y0 - target) exp(-s / tau) over the interval
        mean += target + (y0 - target) * ((1.0 - a) * tau / dt if tau > 0.0 else 1.0)
        y[i] = target + (y0 - target) * a
    return mean, slewed


@kernel
def commanded_torque(y, F, pos, com, rcs_fired, R, D, u, tau):
    """The commanded torque about the CoM into tau (3,) [N m]: the engines' modelled thrust
    y F at their positions pos (n, 3), and, if ``rcs_fired``, the RCS's cycle-mean thrusts u
    [N] through R u - com x (D u) (R the torques about the origin, D the directions, (3, m))."""
    tau[0] = 0.0
    tau[1] = 0.0
    tau[2] = 0.0
    for i in range(y.shape[0]):
        Fi = y[i] * F
        tau[1] += (pos[i, 2] - com[2]) * Fi
        tau[2] -= (pos[i, 1] - com[1]) * Fi
    if rcs_fired:
        f0 = f1 = f2 = 0.0
        for j in range(u.shape[0]):
            tau[0] += R[0, j] * u[j]
            tau[1] += R[1, j] * u[j]
            tau[2] += R[2, j] * u[j]
            f0 += D[0, j] * u[j]
            f1 += D[1, j] * u[j]
            f2 += D[2, j] * u[j]
        tau[0] -= com[1] * f2 - com[2] * f1
        tau[1] -= com[2] * f0 - com[0] * f2
        tau[2] -= com[0] * f1 - com[1] * f0


class EngineModel:
    """The on-board model of the engines' response to their commands (fractions of F_max)."""

    def __init__(self, cfg, n: int):
        self.cfg = cfg
        self.n = n
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.on = np.zeros(n, dtype=np.bool_)  # commanded
        self.thr = np.full(n, 0.5)
        self.t_switch = np.full(n, -math.inf)  # last on/off command change [s]
        self.t_slew = -math.inf  # last step at the throttle-rate limit [s]
        self.u = np.zeros(n)  # throttle reference
        self.y = np.zeros(n)  # thrust fraction

    def command(self, t_s: float, on, thr) -> None:
        for i in range(self.n):
            o = bool(on[i])
            if o != self.on[i]:
                self.t_switch[i] = t_s
                self.on[i] = o
                if o:
                    self.u[i] = thr[i]  # at ignition the reference jumps to the command
            self.thr[i] = thr[i]

    def advance(self, t_s: float, dt: float) -> float:
        """Advance over (t - dt, t]; the mean of sum_i y_i over the interval [-]."""
        c = self.cfg
        mean, slewed = engine_advance(
            self.on, self.t_switch, self.thr, self.u, self.y, t_s, dt,
            c.on_delay_s, c.off_delay_s, c.buildup_tau_s, c.tailoff_tau_s, c.throttle_rate_max_ps,
        )  # fmt: skip
        if slewed:
            self.t_slew = t_s
        return mean

    def settled(self, t_s: float) -> bool:
        if t_s - self.t_slew < self.cfg.settle_s:
            return False
        return bool((t_s - self.t_switch >= self.cfg.settle_s).all())


class EngineFdir:
    """Parameters: ``cfg`` (params.Fdir), ``vehicle`` (atlas_core.vehicle.Vehicle), the RCS
    geometry (r_B_m, d_B) (n, 3) each, its thrust [N] and cycle [s]."""

    def __init__(self, cfg, vehicle, rcs_r_B_m, rcs_d_B, rcs_thrust_N: float, rcs_cycle_s: float):
        self.cfg = cfg
        self.pos = np.asarray(vehicle.engine_positions_B_m, dtype=float)
        self.n = self.pos.shape[0]
        self.F = float(vehicle.engine_thrust_max_N)
        self.rcs_r = np.asarray(rcs_r_B_m, dtype=float)
        self.rcs_d = np.asarray(rcs_d_B, dtype=float)
        self.rcs_F = float(rcs_thrust_N)
        self.rcs_cycle = float(rcs_cycle_s)
        # the RCS torque about a point c is sum_i u_i (r_i - c) x d_i = R u - c x (D u):
        # R (3, n) the torques about the body origin, D (3, n) the directions
        self.rcs_R = cross_rows(self.rcs_r, self.rcs_d, np.empty((3, self.rcs_r.shape[0])))
        self.rcs_D = np.ascontiguousarray(self.rcs_d.T)
        self.model = EngineModel(cfg, self.n)
        self.reset()

    def reset(self) -> None:
        self.model.reset()
        self.failed = [False] * self.n
        self.t_ns = None  # last IMU sample used
        self.omega = None  # mean body rate of the last step [rad/s]
        self.rcs_u = np.zeros(self.rcs_r.shape[0])  # RCS thrust of the last command, cycle mean [N]
        self.rcs_fired = False
        self.count = 0
        self.window = []  # (dt, r, f_exp, m, tau_exp (3,)) of the steps since the first exceedance
        self.omega_start = None
        self.t_first_s = 0.0
        self._prev = None  # the step before the window: (dt, r, f_exp, m, tau_exp)
        self.residual = 0.0  # of the last tested step (telemetry, tests)
        self.tested = False

    # ------------------------------------------------------------------------------
    def commanded(self, t_ns: int, on, thr, rcs_on_time_s=None) -> None:
        """The commands issued at t_ns (engine switches and throttles, RCS on-times [s])."""
        self.model.command(t_ns * 1e-9, on, thr)
        if rcs_on_time_s is not None:
            u = self.rcs_u
            u[:] = rcs_on_time_s
            u *= self.rcs_F / self.rcs_cycle
            self.rcs_fired = bool(u.any())

    def update(self, t_ns: int, imu, mass_kg: float, com_B, J_B) -> Detection | None:
        """Test the IMU samples of a step (samples.ImuSample, in time order); the detection,
        if this step declares one."""
        dv = np.zeros(3)
        dth = np.zeros(3)
        dt = 0.0
        for s in imu:
            if self.t_ns is None or s.t_ns > self.t_ns:
                dv += s.dv_B_mps
                dth += s.dtheta_B_rad
                dt += s.dt_s
                self.t_ns = s.t_ns
        if dt <= 0.0:
            return None
        t_s = self.t_ns * 1e-9
        cfg = self.cfg
        model = self.model
        settled = model.settled(t_s - dt)
        ysum = model.advance(t_s, dt)
        omega = dth / dt
        f_exp = ysum * self.F / mass_kg
        f_meas = dv[0] / dt
        # the commanded torque about the CoM: engines (modelled thrust) and the RCS's last command
        tau = np.empty(3)
        com = np.ascontiguousarray(com_B, dtype=float)
        commanded_torque(model.y, self.F, self.pos, com, self.rcs_fired, self.rcs_R, self.rcs_D, self.rcs_u, tau)
        step = (dt, 0.0, f_exp, mass_kg, tau)
        omega_prev, self.omega = self.omega, omega
        self.tested = bool(cfg.enabled and settled and ysum >= cfg.min_thrust_frac and omega_prev is not None)
        if not self.tested:
            self.count, self.window, self._prev = 0, [], step
            return None
        r = (f_exp - f_meas) / f_exp
        self.residual = r
        step = (dt, r, f_exp, mass_kg, tau)
        if r <= cfg.force_threshold:
            self.count, self.window, self._prev = 0, [], step
            return None
        if self.count == 0:
            self.omega_start = omega_prev
            self.t_first_s = t_s
            self.window = [self._prev] if self._prev is not None else []
        self.count += 1
        self.window.append(step)
        self._prev = step
        if self.count < cfg.persistence:
            return None
        return self._isolate(t_ns, t_s, r, omega, np.asarray(J_B, dtype=float))

    def _isolate(self, t_ns: int, t_s: float, r: float, omega, J) -> Detection | None:
        # trapezoid weights: the rates are step means, so omega_end - omega_start spans the
        # middle of the step before the window to the middle of the last
        w = self.window
        H = J @ (omega - self.omega_start)
        dI = 0.0
        T = 0.0
        rs = 0.0
        for k, (dt, rk, f_exp, m, tau) in enumerate(w):
            wt = 0.5 if k in (0, len(w) - 1) else 1.0
            H -= wt * dt * (tau - np.cross(omega, J @ omega))
            dI += wt * dt * rk * f_exp * m
            T += wt * dt
            rs += wt * dt * rk
        y_lost = H[2] / dI if dI > 0.0 else 0.0
        z_lost = -H[1] / dI if dI > 0.0 else 0.0
        cands = [i for i in range(self.n) if self.model.on[i] and not self.failed[i]]
        self.count, self.window = 0, []
        if not cands:
            return None  # the shortfall of engines already declared failed (still commanded on)
        eng = min(cands, key=lambda i: (math.hypot(self.pos[i, 1] - y_lost, self.pos[i, 2] - z_lost), i))
        self.failed[eng] = True
        return Detection(
            t_ns, eng, r, rs / T if T > 0 else r, t_s - self.t_first_s, self.t_first_s, dI / T, y_lost, z_lost
        )


def landing_check(F_max_N: float, mass_kg: float, speed_mps: float, g_mps2: float, isp_s: float, margin: float):
    """Whether a maximum thrust can land: (ok, thrust needed [N], landing-mass bound [kg]).

    The landing mass is at most m exp(-|v| / (Isp g0)) (the propellant of the speed still to
    lose, without gravity losses); the terminal descent needs ``margin`` times its weight.
    """
    m_land = mass_kg * math.exp(-speed_mps / (isp_s * G0_MPS2))
    need = margin * m_land * g_mps2
    return F_max_N >= need, need, m_land
