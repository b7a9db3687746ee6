# ACT -> DKE: forces over one actuator cycle, as n piecewise-linear segments.
# Segment k spans [t_ns[k], t_ns[k+1]); force, torque and mass flow vary linearly from
# their *_start to their *_end value across it.
std_msgs/Header header
int64[] t_ns                 # n+1 segment boundaries, absolute sim time [ns]
float64[] force_start_b_n    # 3n: total force at each segment start, in B [N]
float64[] force_end_b_n      # 3n
float64[] torque_start_b_nm  # 3n: torque about r_ref_B_m, in B [N m]
float64[] torque_end_b_nm    # 3n
float64[3] r_ref_b_m         # reference point of the torques, in B [m] (body origin)
uint32 n_tanks               # tanks the mass flow is drawn from (4 main + RCS) [-]
float64[] mdot_start_kgps    # n*n_tanks: mass flow drawn from each tank [kg/s]
float64[] mdot_end_kgps      # n*n_tanks
