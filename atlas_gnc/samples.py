"""Typed sensor samples: what the flight software receives at one step.

Purpose
    One record per sensor reading (slotted dataclasses, treated as read-only), with named fields in the frame and unit of
    their names, built by the adapter (module.py) from the atlas_msgs messages and read
    by the navigation (measurements.py) and the mode manager. Arrays are float64 numpy
    arrays (C order) that the kernels take as they are.
Frames: B body, C camera, I inertial, M Moon-fixed, L landing site (atlas_core.frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SENSOR_NAMES = ("star_tracker", "craters", "vo", "radar_altimeter", "laser_altimeter", "doppler", "lcns")


@dataclass(slots=True)
class ImuSample:
    t_ns: int
    dt_s: float
    dtheta_B_rad: np.ndarray  # (3,) angle increment over (t - dt, t]
    dv_B_mps: np.ndarray  # (3,) velocity increment over (t - dt, t]


@dataclass(slots=True)
class StarSample:
    t_ns: int
    q_IB: np.ndarray  # (4,) measured attitude
    sigma_cross_rad: float
    sigma_about_rad: float
    boresight_B: np.ndarray  # (3,)


@dataclass(slots=True)
class CraterSample:
    t_ns: int
    los_C: np.ndarray  # (n, 3) unit lines of sight in C
    r_M: np.ndarray  # (n, 3) matched catalogue positions in M [m]
    sigma_rad: np.ndarray  # (n,) bearing noise
    q_BC: np.ndarray  # (4,) camera mount
    r_CB_B: np.ndarray  # (3,) camera position in B [m]


@dataclass(slots=True)
class VoSample:
    t_ns: int
    t_key_ns: int  # epoch of the previous key-frame
    u_C: np.ndarray  # (3,) unit direction of the camera displacement in C
    sigma_rad: float
    q_BC: np.ndarray  # (4,)


@dataclass(slots=True)
class HdaSample:
    t_ns: int
    divert_index: int
    r_target_L_m: np.ndarray  # (3,) proposed landing target in L


@dataclass(slots=True)
class AltimeterSample:
    t_ns: int
    name: str  # "radar_altimeter" | "laser_altimeter"
    range_m: float
    sigma_m: float
    boresight_B: np.ndarray  # (3,)


@dataclass(slots=True)
class DopplerSample:
    t_ns: int
    v_beam_mps: np.ndarray  # (n,) velocity along each beam
    beam_valid: np.ndarray  # (n,) bool
    beam_dir_B: np.ndarray  # (3 n,) beam unit directions in B, row-major
    sigma_mps: float


@dataclass(slots=True)
class LcnsSample:
    t_ns: int
    range_m: np.ndarray  # (n,) pseudoranges
    range_rate_mps: np.ndarray  # (n,)
    r_sat_I_m: np.ndarray  # (3 n,) satellite positions in I, row-major
    v_sat_I_mps: np.ndarray  # (3 n,)
    sigma_range_m: float
    sigma_range_rate_mps: float


@dataclass(slots=True)
class GaugeSample:
    t_ns: int
    propellant_kg: np.ndarray  # (n_tanks,) per tank
    total_kg: float
    sigma_kg: float


@dataclass(slots=True)
class SensorFrame:
    """The samples due at one GNC step, per sensor, oldest first."""

    imu: list[ImuSample] = field(default_factory=list)
    star: list[StarSample] = field(default_factory=list)
    craters: list[CraterSample] = field(default_factory=list)
    vo: list[VoSample] = field(default_factory=list)
    hda: list[HdaSample] = field(default_factory=list)
    alt: list[AltimeterSample] = field(default_factory=list)
    doppler: list[DopplerSample] = field(default_factory=list)
    lcns: list[LcnsSample] = field(default_factory=list)
    gauging: list[GaugeSample] = field(default_factory=list)
