# DKE truth at sim time header.stamp. Frames: I = Moon-centred inertial (axes of the
# Moon-fixed frame M at t = 0), M = Moon-fixed (rotating about +z at 2.6617e-6 rad/s),
# L = landing site east-north-up (origin at the site), B = body (+x_B is the main-engine
# thrust direction, pointing up through the vehicle when it stands on its legs).
# Quaternions are scalar-first [w, x, y, z]; q_XY rotates vectors from Y into X: v_X = q_XY v_Y q_XY*.
std_msgs/Header header
float64[3] r_bi_i_m          # position of the body origin relative to the Moon centre, in I [m]
float64[3] v_bi_i_mps        # inertial velocity, in I [m/s]
float64[4] q_ib              # attitude, body -> inertial [-]
float64[3] omega_bi_b_radps  # body rate relative to I, in B [rad/s]
float64[3] r_bl_l_m          # position relative to the landing site, in L [m]
float64[3] v_bl_l_mps        # velocity relative to the Moon surface, in L [m/s]
float64[4] q_lb              # attitude, body -> landing-site frame [-]
float64 altitude_m           # height of the body origin above the local terrain [m]
float64 mass_kg              # total mass [kg]
float64[3] r_cb_b_m          # centre of mass relative to the body origin, in B [m]
float64[9] inertia_c_b_kgm2  # inertia about the centre of mass, in B, row-major [kg m^2]
float64[] propellant_kg      # propellant per tank: 4 main-engine tanks, then RCS tank(s) [kg]
float64[] slosh_x_b_m        # slosh mass displacement per main-engine tank, 3 per tank, in B [m]
float64[3] specific_force_b_mps2  # non-gravitational acceleration, in B [m/s^2]
