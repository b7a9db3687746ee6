"""Moon and physical constants of atlas (plain numbers: importing them compiles nothing).

atlas_core.frames re-exports them beside the frame conventions and kernels; schemas and
anything that must import quickly (scenario validation, ``--plan``) take them from here.
"""

MU_MOON_M3PS2 = 4902.800066e9  # GM, JPL DE430/440 [m^3/s^2]
R_MOON_MEAN_M = 1737.4e3  # mean radius (IAU) [m]
R_MOON_REF_M = 1738.0e3  # gravity-field reference radius [m]
OMEGA_MOON_RADPS = 2.6617e-6  # synchronous rotation rate [rad/s]
J2_MOON = 2.0322e-4  # unnormalised J2 (from C20 = -9.08843e-5)
C22_MOON = 2.238e-5  # unnormalised C22 (from normalised C22 = 3.46731e-5)
G0_MPS2 = 9.80665  # standard gravity, for Isp [m/s^2]
