# SEN -> GNC: multi-beam Doppler radar, velocity relative to the surface along each beam.
std_msgs/Header header
bool valid
float64[] v_beam_mps         # n: velocity along each beam (positive away from the vehicle) [m/s]
bool[] beam_valid            # n
float64[] beam_dir_b         # 3n: beam unit vectors, in B [-]
float64 sigma_mps            # 1-sigma noise per beam [m/s]
