# SEN -> GNC: hazard detection and avoidance, a safe landing site chosen by the lidar chain.
std_msgs/Header header
bool valid
uint8 divert_index           # 1: first divert (500 m), 2: second (150 m) [-]
float64[3] r_target_l_m      # safe site, in L (relative to the nominal landing site) [m]
float64 trigger_altitude_m   # altitude at which the scan was taken [m]
