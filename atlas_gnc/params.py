"""Parameters of the atlas flight software: the schema of ``modules.gnc.params``.

Frozen dataclasses built with ``atlas_core.config.build(Params, mapping,
"modules.gnc.params")``; every key carries its unit, every key has a default, so an
empty mapping gives the nominal flight software. Angles are given in degrees and
converted once, by the models, at construction.

Sections: ``gates`` (waypoints S0..S3 and phase transitions), ``divert`` (HDA retarget
limits), ``guidance``, ``control`` (gains per phase), ``nav`` (filter tuning, sensor use
per phase, gating), ``init`` (initial estimate error), ``command`` (RCS modulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from atlas_core.constants import C22_MOON, J2_MOON


@dataclass(frozen=True)
class RcsFdirParams:
    """RCS FDIR (gnc ``params.rcs_fdir``)."""

    enabled: bool = True
    thrust_scale_sigma: float = 0.02  # per-run thrust error of a thruster, 1-sigma (ACT rcs) [-]
    misalignment_sigma_deg: float = 0.5  # per-run direction error, per cross axis (ACT rcs) [deg]
    k_sigma: float = 3.0  # the thruster errors up to k sigma are never a fault [-]
    sigma_torque_Nm: float = 30.0  # torque innovation scale, per axis [N m]
    sigma_force_N: float = 80.0  # lateral (y_B, z_B) force innovation scale (IMU lever arm) [N]
    sigma_force_axial_N: float = 100.0  # axial (x_B) one (throttle transients) [N]
    cusum_threshold: float = 24.0  # log-likelihood ratio of an isolation [-]
    increment_max: float = 6.0  # largest CUSUM step per cycle: 4 cycles at least [-]
    # an isolation needs its hypothesis to explain the residual: the last cycles' mean innovation
    # less the thruster's signature within this many innovation scales on every axis [-]
    explained_max: float = 3.0
    floor_torque_Nm: float = 120.0  # reported threshold: floor plus the k-sigma thruster errors [N m]
    baseline_tau_s: float = 20.0  # low-pass of the residual's slow part [s]
    inhibit_s: float = 3.0  # test masked after a main-engine switch [s]
    valve_delay_s: float = 0.010  # thrust onset after the cycle start (ACT rcs open delay) [s]
    command_lag_cycles: int = 0  # cycles from a command to the cycle it is flown in [-]

    def __post_init__(self):
        for key in ("thrust_scale_sigma", "misalignment_sigma_deg", "k_sigma", "valve_delay_s", "inhibit_s"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) >= 0.0):
                raise ValueError(f"rcs_fdir.{key}: must be finite and >= 0")
        for key in (
            "sigma_torque_Nm",
            "sigma_force_N",
            "sigma_force_axial_N",
            "cusum_threshold",
            "increment_max",
            "explained_max",
            "floor_torque_Nm",
            "baseline_tau_s",
        ):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) > 0.0):
                raise ValueError(f"rcs_fdir.{key}: must be finite and > 0")
        if self.command_lag_cycles < 0:
            raise ValueError("rcs_fdir.command_lag_cycles: must be >= 0")


@dataclass(frozen=True)
class Gates:
    """Waypoints of the descent, relative to the landing target in L (ENU)."""

    # S1: end of braking (high gate), start of the pitch-up.
    s1_downrange_m: float = 6500.0  # ground distance to go to the target at S1 [m]
    s1_altitude_m: float = 3300.0  # altitude above the site at S1 [m] (crater fixes end at ~3 km)
    s1_v_horizontal_mps: float = 75.0  # horizontal speed towards the target at S1 [m/s]
    s1_v_vertical_mps: float = -30.0  # vertical speed at S1 [m/s]
    braking_tgo_end_s: float = 6.0  # braking ends when its time-to-go falls below this [s]
    # S2: end of the pitch-up, two-engine staging, start of the approach.
    pitchup_rate_dps: float = 4.0  # pitch-up slew rate limit [deg/s]
    pitchup_done_deg: float = 2.0  # pitch-up ends within this angle of the approach thrust axis [deg]
    pitchup_max_s: float = 40.0  # pitch-up ends at the latest after this [s]
    # LG: low gate, end of the first approach leg, nearly above the target so that the
    # HDA lidar (around -x_B) sees the site from there down (Apollo P64 low gate)
    lg_height_m: float = 560.0  # height of LG above the target [m]
    lg_uprange_m: float = 60.0  # horizontal distance before the target at LG [m]
    lg_v_horizontal_mps: float = 3.0  # horizontal speed towards the target at LG [m/s]
    lg_v_vertical_mps: float = -16.0  # vertical speed at LG [m/s]
    # S3: end of the approach, start of the vertical terminal descent, above the target.
    s3_height_m: float = 30.0  # height of S3 above the target [m]
    terminal_speed_mps: float = 1.0  # constant descent speed of the terminal phase [m/s]
    approach_tgo_min_s: float = 4.0  # approach ends when its time-to-go falls below this [s]
    approach_duration_s: float = 0.0  # approach time S2 -> S3; 0: computed from the S2 state [s]
    approach_af_z_mps2: float = 0.0  # net vertical acceleration at S3 [m/s^2]
    # touchdown: engines off when the feet are this close to the terrain (altimeter
    # estimate); 0: at contact, as Apollo's contact-light shutdown [m]
    shutdown_height_m: float = 0.0
    leg_height_m: float = 1.5  # body origin height above the terrain when landed [m]
    engines_braking: int = 3  # engines from S0 to S2
    engines_approach: int = 2  # engines from S2 to touchdown


@dataclass(frozen=True)
class Divert:
    """HDA retargeting (Apollo P64 landing-point redesignation)."""

    enabled: bool = True
    max_shift_m: tuple[float, float] = (120.0, 80.0)  # largest horizontal shift per divert [m]
    max_total_shift_m: float = 120.0  # largest combined shift from the nominal target [m]
    tilt_max_deg: float = 25.0  # largest thrust tilt on the new trajectory [deg]
    thrust_margin: float = 0.95  # the new trajectory must fit this fraction of max thrust [-]
    min_tgo_s: float = 8.0  # no divert with less time to go [s]


@dataclass(frozen=True)
class Guidance:
    tilt_max_deg: float = 12.0  # largest thrust tilt from vertical in the terminal descent [deg]
    approach_tilt_limit_deg: float = 45.0  # largest thrust tilt in the pitch-up and approach [deg]
    throttle_margin: float = 0.97  # braking uses this fraction of maximum thrust [-]


@dataclass(frozen=True)
class Channel:
    """One SISO channel: PID on position (or angle) and rate, with a clamped integrator."""

    kp: float = 0.0  # [1/s^2] on position (or angle)
    kd: float = 0.0  # [1/s] on rate
    ki: float = 0.0  # [1/s^3]
    i_limit: float = 0.0  # integrator clamp, in units of the command [m/s^2 or rad/s^2]


def _ch(kp, kd, ki=0.0, il=0.0):
    return field(default_factory=lambda: Channel(kp, kd, ki, il))


@dataclass(frozen=True)
class PhaseGains:
    vertical: Channel = _ch(0.02, 0.4, 0.0005, 0.3)
    lateral: Channel = _ch(0.01, 0.25, 0.0002, 0.2)
    attitude: Channel = _ch(0.36, 1.1, 0.0, 0.0)  # tilt (pitch/yaw) inner loop [1/s^2, 1/s]
    roll: Channel = _ch(0.16, 0.8, 0.0, 0.0)


@dataclass(frozen=True)
class Control:
    braking: PhaseGains = field(
        default_factory=lambda: PhaseGains(vertical=Channel(0.0, 0.0), lateral=Channel(0.0, 0.0))
    )
    pitchup: PhaseGains = field(
        default_factory=lambda: PhaseGains(vertical=Channel(0.0, 0.3), lateral=Channel(0.0, 0.2))
    )
    approach: PhaseGains = field(default_factory=PhaseGains)
    terminal: PhaseGains = field(
        default_factory=lambda: PhaseGains(
            vertical=Channel(0.0, 0.8, 0.0, 0.0), lateral=Channel(0.0175, 0.3, 0.0005, 0.05)
        )
    )
    rate_max_dps: float = 6.0  # body-rate command limit [deg/s]


@dataclass(frozen=True)
class NavNoise:
    gyro_arw_deg_rthr: float = 0.125  # angle random walk [deg/sqrt(h)]
    gyro_bias_deg_hr: float = 1.0  # gyro bias (initial 1-sigma) [deg/h]
    gyro_bias_rw_deg_hr_rthr: float = 0.05  # bias instability as a random walk [deg/h/sqrt(h)]
    accel_vrw_mps_rs: float = 3.3e-4  # velocity random walk [m/s/sqrt(s)]
    accel_bias_mg: float = 1.0  # accelerometer bias (initial 1-sigma) [mg]
    accel_bias_rw_mps2_rs: float = 2.0e-5  # bias random walk [m/s^2/sqrt(s)]
    # unmodelled accelerations as white noise, sqrt of the PSD [m/s^2 sqrt(s)]:
    # slosh and vibration, and the gravity field above J2/C22 (the DKE flies 20 x 20)
    accel_process_mps2: float = 2.0e-3
    gravity_process_mps2: float = 6.0e-3


@dataclass(frozen=True)
class NavUse:
    """Which sensors the filter uses, per phase (braking, pitch-up, approach, terminal)."""

    star_tracker: tuple[bool, bool, bool, bool] = (True, True, True, True)
    craters: tuple[bool, bool, bool, bool] = (True, True, True, False)
    vo: tuple[bool, bool, bool, bool] = (False, True, True, True)
    radar_altimeter: tuple[bool, bool, bool, bool] = (True, True, True, False)
    laser_altimeter: tuple[bool, bool, bool, bool] = (False, True, True, True)
    doppler: tuple[bool, bool, bool, bool] = (False, True, True, True)
    lcns: tuple[bool, bool, bool, bool] = (True, True, True, True)


@dataclass(frozen=True)
class Nav:
    noise: NavNoise = field(default_factory=NavNoise)
    use: NavUse = field(default_factory=NavUse)
    gate_sigma: float = 4.0  # innovation gate, per scalar-equivalent chi^2 [sigma]
    map_tie_near_sigma_m: float = 1.5  # crater map-tie error near the site, consider, per axis [m]
    map_tie_far_sigma_m: float = 75.0  # crater map-tie error far from the site, consider, per axis [m]
    map_tie_near_radius_m: float = 10000.0  # Gaussian blend radius of the two around the site [m]
    alt_scale_sigma: float = 0.002  # altimeter scale error, consider state [-]
    terrain_sigma_m: float = 5.0  # terrain height under the vehicle, consider state [m]
    crater_sigma_floor_rad: float = 2.0e-4  # bearing noise floor added to the sensor figure [rad]
    crater_max_per_update: int = 12  # craters used per image (the first accepted ones) [-]
    crater_catalogue_sigma_m: float = 3.0  # catalogue crater-centre error, as bearing noise [m]
    crater_max_outliers: int = 6  # false matches dropped per image at most [-]
    vo_sigma_scale: float = 3.0  # VO direction noise inflation (approximate model) [-]
    vo_min_baseline_m: float = 2.0  # smallest key-frame baseline used [m]
    alt_max_incidence_deg: float = 55.0  # altimeter beam angle to the vertical, largest used [deg]
    alt_sigma_floor_m: float = 0.5  # altimeter noise floor (flat-terrain model) [m]
    alt_rel_sigma: float = 0.01  # relative altimeter noise for terrain roughness [-]
    doppler_sigma_floor_mps: float = 0.05  # Doppler noise floor [m/s]
    doppler_scale_sigma: float = 6.0e-4  # Doppler scale error per beam, consider state [-]
    radar_position_b_m: tuple[float, float, float] = (0.0, 0.0, -0.5)  # mounts (vehicle knowledge) [m]
    laser_position_b_m: tuple[float, float, float] = (-0.2, 0.3, 0.0)
    doppler_position_b_m: tuple[float, float, float] = (-0.2, 0.0, 0.3)
    radar_beamwidth_deg: float = 20.0  # full beam of the radar altimeter [deg]
    lcns_ephemeris_sigma_m: float = 5.0  # broadcast ephemeris error, as noise [m]
    clock_bias_sigma_s: float = 1.0e-6  # receiver clock bias, initial 1-sigma [s]
    clock_drift_sigma: float = 1.0e-9  # receiver clock drift, initial 1-sigma [s/s]
    clock_bias_psd_s2ps: float = 1.0e-19  # clock white frequency noise [s^2/s]
    clock_drift_psd_ps: float = 4.0e-19  # clock random-walk frequency noise [1/s]
    star_sigma_floor_rad: float = 1.0e-5  # star-tracker noise floor [rad]
    star_bias_arcsec: float = 3.0  # star-tracker alignment bias, consider, per axis [arcsec]
    # sensor FDIR (measurements.Fdir): persistence of gate rejections, re-admission, and the
    # largest 1-sigma a recovery may inflate the covariance of a sensor's states to
    fdir_persistence: int = 4  # consecutive gate rejections that declare a sensor suspect [-]
    fdir_readmit: int = 4  # consecutive consistent innovations that re-admit an isolated sensor [-]
    # recoveries (an inflation, then a reset to the plausible bounds) before a suspect sensor is isolated [-]
    fdir_recoveries: int = 2
    fdir_cross_check_s: float = 2.0  # another sensor of the same states accepted this recently: the filter holds [s]
    fdir_max_position_m: float = 1000.0  # per axis [m]
    fdir_max_velocity_mps: float = 5.0  # per axis [m/s]
    fdir_max_attitude_deg: float = 1.0  # per axis [deg]
    fdir_max_gyro_bias_dps: float = 0.2  # per axis [deg/s]
    history_s: float = 12.0  # state history kept for delayed measurements [s]
    # on-board gravity: point mass + J2 + C22 (atlas_core.gravity.low_degree_I), unnormalised [-]
    gravity_j2: float = J2_MOON
    gravity_c22: float = C22_MOON
    mass_flow_sigma: float = 0.02  # relative error of the commanded mass flow [-]


@dataclass(frozen=True)
class InitError:
    """Initial estimate error: 1-sigma, drawn from the ``init`` stream."""

    position_m: float = 200.0  # per axis [m]
    velocity_mps: float = 0.3  # per axis [m/s]
    attitude_deg: float = 0.05  # per axis [deg]
    draw: bool = True  # false: the estimate starts on the nominal state
    # optional start away from the orbit (short scenarios): estimate of position,
    # velocity in L and attitude q_LB; None: atlas_core.mission.initial_state
    start_r_L_m: tuple[float, float, float] | None = None
    start_v_L_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_q_LB: tuple[float, float, float, float] = (0.7071067811865476, 0.0, -0.7071067811865476, 0.0)


@dataclass(frozen=True)
class Command:
    rcs_cycle_s: float = 0.25  # actuator cycle [s]
    rcs_min_impulse_Ns: float = 5.0  # minimum impulse bit [N s]
    rcs_force_demand: bool = True  # include the force demand (3) in the allocation
    allocator: str = "simplex"  # simplex (bounded simplex kernel) | facet (precomputed bases) | linprog
    throttle_min: float = 0.5  # engine throttle range [-]
    throttle_max: float = 1.0


@dataclass(frozen=True)
class Fdir:
    """Main-engine fault detection, isolation and recovery (fdir.py).

    The engine response is vehicle knowledge (REFERENCE.md: time constant 0.1-0.3 s,
    switch-on/off delays; the engine's throttle-rate limit)."""

    enabled: bool = True
    force_threshold: float = 0.15  # relative specific-force shortfall declared an exceedance [-]
    persistence: int = 3  # consecutive exceedances (GNC steps) that declare a fault [-]
    settle_s: float = 1.0  # no test this long after an engine switch or a slew at the rate limit [s]
    min_thrust_frac: float = 0.4  # no test below this expected thrust, in engines at full thrust [-]
    on_delay_s: float = 0.10  # on-command -> thrust build-up [s]
    off_delay_s: float = 0.05  # off-command -> tail-off [s]
    buildup_tau_s: float = 0.20  # first-order time constant of the build-up [s]
    tailoff_tau_s: float = 0.15  # of the tail-off [s]
    throttle_rate_max_ps: float = 0.5  # throttle-rate limit [1/s]
    # largest offset torque at full thrust of an engine set flown after a failure: about half
    # the RCS's pitch/yaw authority (1850 N m) [N m]
    torque_limit_Nm: float = 900.0
    landing_margin: float = 1.1  # maximum thrust / weight at the landing mass required to fly on [-]
    # braking re-plan after an engine out (retarget.py): land long with the thrust left
    replan_thrust_frac: float = 0.99  # fraction of the thrust left the shift is solved with (the margin: the thrust scale error, 1 % 1-sigma per engine) [-]
    replan_speed_tol_mps: float = 15.0  # horizontal speed at the end of braking above the S1 gate's accepted [m/s]
    replan_shift_max_m: float = 400000.0  # longest downrange shift of the site searched [m]
    replan_shift_tol_m: float = 50.0  # resolution of the shift [m]
    replan_step_s: float = 0.5  # step of the fast-time braking prediction [s]
    replan_t_max_s: float = 1500.0  # longest braking predicted [s]
    # delta-v from S1 to touchdown: the nominal approach and terminal descent use 422 m/s
    # (4965 -> 4340 kg at Isp 320 s, RCS included) [m/s]
    replan_approach_dv_mps: float = 440.0
    replan_reserve_kg: float = 50.0  # main propellant predicted at touchdown required to fly on [kg]


@dataclass(frozen=True)
class TestInput:
    """A step on the attitude reference (loop identification, checks of the linear models)."""

    t_s: float = -1.0  # start of the step [s]; negative: off
    attitude_step_B_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # reference rotation, body axes [deg]

    def __post_init__(self):
        import math

        if not math.isfinite(self.t_s):
            raise ValueError(f"test_input.t_s: must be finite, got {self.t_s!r}")
        if len(self.attitude_step_B_deg) != 3 or not all(
            math.isfinite(a) and abs(a) <= 30.0 for a in self.attitude_step_B_deg
        ):
            raise ValueError("test_input.attitude_step_B_deg: three finite angles of at most 30 deg")


@dataclass(frozen=True)
class Params:
    gates: Gates = field(default_factory=Gates)
    divert: Divert = field(default_factory=Divert)
    guidance: Guidance = field(default_factory=Guidance)
    control: Control = field(default_factory=Control)
    nav: Nav = field(default_factory=Nav)
    init: InitError = field(default_factory=InitError)
    command: Command = field(default_factory=Command)
    test_input: TestInput = field(default_factory=TestInput)
    fdir: Fdir = field(default_factory=Fdir)
    rcs_fdir: RcsFdirParams = field(default_factory=RcsFdirParams)
    start_mode: str = "braking"  # braking | approach | terminal (short scenarios)
    telemetry_full_cov: bool = False  # also publish the full covariance (31 x 31) in telemetry
