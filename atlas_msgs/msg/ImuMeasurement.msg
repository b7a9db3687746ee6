# SEN -> GNC: measured IMU increments over (stamp - dt_s, stamp].
std_msgs/Header header
bool valid
float64 dt_s                 # interval length [s]
float64[3] dtheta_b_rad      # measured angle increment, in B [rad]
float64[3] dv_b_mps          # measured velocity increment (specific force), in B [m/s]
