# SEN -> GNC: lunar navigation constellation pseudoranges and range-rates.
std_msgs/Header header
bool valid
uint32 n                     # satellites in view [-]
float64[] range_m            # n: pseudorange (includes receiver clock bias) [m]
float64[] range_rate_mps     # n: pseudorange rate (includes clock drift) [m/s]
float64[] r_sat_i_m          # 3n: broadcast satellite positions, in I [m]
float64[] v_sat_i_mps        # 3n: broadcast satellite velocities, in I [m/s]
float64 sigma_range_m        # 1-sigma [m]
float64 sigma_range_rate_mps # 1-sigma [m/s]
