# SEN -> GNC: star-tracker attitude, measured at stamp - latency (header.stamp is the measurement epoch).
std_msgs/Header header
bool valid
float64[4] q_ib_meas         # measured attitude body -> inertial, scalar-first [-]
float64 sigma_cross_rad      # 1-sigma noise across the boresight [rad]
float64 sigma_about_rad      # 1-sigma noise about the boresight [rad]
float64[3] boresight_b       # boresight unit vector, in B [-]
