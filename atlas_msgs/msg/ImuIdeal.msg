# DKE -> SEN: ideal IMU inputs over the interval (stamp - dt_s, stamp], integrated with the state.
std_msgs/Header header
float64 dt_s                 # interval length [s]
float64[3] dtheta_b_rad      # integral of omega_BI_B over the interval, in B [rad]
float64[3] dv_b_mps          # integral of the non-gravitational specific force, in B [m/s]
