# SEN -> GNC: range along the altimeter boresight to the terrain.
std_msgs/Header header
uint8 RADAR=0
uint8 LASER=1
uint8 kind
bool valid
float64 range_m              # measured slant range [m]
float64 sigma_m              # 1-sigma noise [m]
float64[3] boresight_b       # boresight unit vector, in B [-]
