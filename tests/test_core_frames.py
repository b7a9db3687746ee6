"""The inertial -> Moon-fixed rotation kernels of atlas_core.frames against independent numpy truth."""

import math

import numpy as np
import pytest

from atlas_core import frames
from atlas_core.frames import OMEGA_MOON_RADPS, I_to_M, M_to_I, M_to_L, moon_turn, q_MI_to, state_I_to_M


def _C_MI_numpy(t_s):
    """C_MI(t) written from its definition: M turns about +z_I at omega, I = M at t = 0."""
    th = OMEGA_MOON_RADPS * t_s
    return np.array([[math.cos(th), math.sin(th), 0.0], [-math.sin(th), math.cos(th), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("t_s", [0.0, 977.625, 6.0e5])
def test_I_to_M_and_back_is_the_rotation_with_the_moon(t_s):
    # GIVEN a vector in I and a sim time (t up to ~1.6 rad of Moon rotation)
    v_I = np.array([1.7e6, -2.3e5, 4.1e5])
    # THEN I_to_M is C_MI v, M_to_I its inverse, and C_IM_to its matrix
    c, s = moon_turn(t_s, OMEGA_MOON_RADPS)
    v_M = np.array(I_to_M(c, s, *v_I))
    np.testing.assert_allclose(v_M, _C_MI_numpy(t_s) @ v_I, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(M_to_I(c, s, *v_M)), v_I, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(frames.C_IM(t_s), _C_MI_numpy(t_s).T)


def test_state_I_to_M_gives_the_moon_relative_velocity():
    # GIVEN a state in I WHEN mapped to M
    t_s = 412.5
    r_I, v_I = np.array([1.75e6, 1.2e5, -3.0e5]), np.array([-120.0, 1650.0, 40.0])
    out = np.array(state_I_to_M(*moon_turn(t_s, OMEGA_MOON_RADPS), OMEGA_MOON_RADPS, r_I, v_I))
    # THEN, then turned into L, it agrees with the site conversion of atlas_core.frames.Site
    # (v_M = C_MI v_I - omega x r_M; r_L = C_LM (r_M - r_LM_M))
    site = frames.Site(-12.5, 33.0, 150.0)
    r_L, v_L = site.inertial_to_site(t_s, r_I, v_I)
    C_LM = np.ascontiguousarray(site.C_ML.T)
    np.testing.assert_allclose(M_to_L(C_LM, *(out[0:3] - site.r_LM_M_m)), r_L, rtol=0, atol=1e-6)
    np.testing.assert_allclose(M_to_L(C_LM, *out[3:6]), v_L, rtol=0, atol=1e-9)


def test_q_MI_is_the_quaternion_of_C_MI():
    t_s = 3.0e5
    q = q_MI_to(t_s, OMEGA_MOON_RADPS, np.empty(4))
    np.testing.assert_allclose(frames.dcm(q), _C_MI_numpy(t_s), rtol=0, atol=1e-15)
