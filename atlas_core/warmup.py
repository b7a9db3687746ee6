"""Warm-up hook of atlas_core (atlas_sim.warmup): the Python entries of the shared kernels, and the
inline frame rotations (``moon_turn``, ``I_to_M``, ...) called alone, as the tests call them."""

from __future__ import annotations

import numpy as np


def run() -> None:
    """Call every public kernel entry of frames, gravity and massprops once."""
    from atlas_core import frames, gravity, massprops

    q = frames.quat_from_rotvec([0.1, -0.2, 0.3])
    p = frames.quat_from_rotvec([1e-14, 0.0, 0.0])
    frames.rotvec_from_quat(frames.qnormalize(frames.qmul(q, frames.qconj(p))))
    frames.dcm_to_quat(frames.dcm(q))
    frames.rotate(q, [1.0, 2.0, 3.0])
    frames.C_IM(10.0)
    c, s = frames.moon_turn(10.0, frames.OMEGA_MOON_RADPS)
    frames.M_to_I(c, s, *frames.I_to_M(c, s, 1.0, 2.0, 3.0))
    frames.M_to_L(np.eye(3), 1.0, 2.0, 3.0)
    frames.state_I_to_M(c, s, frames.OMEGA_MOON_RADPS, np.ones(3), np.ones(3))
    frames.Site(0.0, 0.0, 0.0).C_IL(1.0)
    rows = np.tile(q, (3, 1))
    frames.rotvec_rows(frames.qmul_rows(rows, frames.qconj_rows(rows)))
    gravity.low_degree_I([1.8e6, 1e3, 1e4], 5.0)
    massprops.parallel_axis(np.eye(3), 2.0, [1.0, 0.0, 0.0])
    massprops.inv3_to(np.eye(3), np.zeros((3, 3)))
