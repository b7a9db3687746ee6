"""Hand-made truth for tests and benchmarks: poses of the lander relative to the site.

``pose_at`` builds a consistent :class:`Pose` (inertial, site and Moon-fixed quantities)
from a position and surface-relative velocity in the site frame L and an attitude C_LB;
``braking_attitude`` and ``vertical_attitude`` give the two attitudes that the default
sensor mounts assume (+x_B against the velocity with -z_B to nadir; +x_B up).
Spherical Moon of radius R_MOON_MEAN_M + site height; no ROS import.
"""

from __future__ import annotations

import numpy as np

from atlas_sen.geometry import Pose
from atlas_core.frames import Site, dcm_to_quat


def braking_attitude(v_L: np.ndarray) -> np.ndarray:
    """C_LB with +x_B against the horizontal velocity and -z_B down (+z_B up)."""
    v = np.array([v_L[0], v_L[1], 0.0])
    x = -v / np.linalg.norm(v)
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def vertical_attitude(yaw_rad: float = 0.0) -> np.ndarray:
    """C_LB with +x_B up and +y_B at yaw_rad from east."""
    y = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    x = np.array([0.0, 0.0, 1.0])
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


def pose_at(site: Site, t_s: float, r_BL_L, v_BL_L, C_LB, omega_BI_B=(0.0, 0.0, 0.0)) -> Pose:
    """A consistent Pose at sim time t_s from site-frame position, velocity and attitude."""
    r_BL_L = np.asarray(r_BL_L, dtype=float)
    v_BL_L = np.asarray(v_BL_L, dtype=float)
    r_I, v_I = site.site_to_inertial(t_s, r_BL_L, v_BL_L)
    C_IB = site.C_IL(t_s) @ C_LB
    r_M = site.r_LM_M_m + site.C_ML @ r_BL_L
    alt = float(np.linalg.norm(r_M)) - (site.radius_m + site.height_m)
    return Pose(
        t_s=t_s,
        r_BI_I=r_I,
        v_BI_I=v_I,
        q_IB=dcm_to_quat(C_IB),
        omega_BI_B=np.asarray(omega_BI_B, float),
        r_BL_L=r_BL_L,
        v_BL_L=v_BL_L,
        q_LB=dcm_to_quat(C_LB),
        altitude_m=alt,
    )


def truth_msg(pose: Pose, t_ns: int):
    """A TruthState message of a Pose (imports atlas_msgs lazily: tests and bench only)."""
    from atlas_msgs.msg import TruthState

    from atlas_io.msgutil import header

    m = TruthState(header=header(t_ns))
    m.r_bi_i_m, m.v_bi_i_mps, m.q_ib = pose.r_BI_I, pose.v_BI_I, pose.q_IB
    m.omega_bi_b_radps, m.r_bl_l_m, m.v_bl_l_mps, m.q_lb = pose.omega_BI_B, pose.r_BL_L, pose.v_BL_L, pose.q_LB
    m.altitude_m = pose.altitude_m
    return m
