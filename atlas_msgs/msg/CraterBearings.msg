# SEN -> GNC: crater-based absolute navigation. n matched craters; line-of-sight unit vectors
# in the camera frame C and the matched catalogue positions in the Moon-fixed frame M.
# (Fixed-size fields come before the sequences: every CDR reader agrees on that layout.)
std_msgs/Header header
bool valid
uint32 n                     # number of matched craters [-]
float64[4] q_bc              # camera mount, camera -> body, scalar-first [-]
float64[3] r_cb_b_m          # camera position relative to the body origin, in B [m]
float64 gsd_m                # ground sample distance of the image [m/px]
float64[] los_c              # 3n: unit line-of-sight vectors camera -> crater, in C [-]
float64[] r_crater_m_m       # 3n: catalogue crater centre positions, in M [m]
float64[] sigma_rad          # n: 1-sigma bearing noise per crater [rad]
bool[] false_match           # n: truth flag for analysis only (GNC must not use it)
