# SEN -> GNC: two-point visual odometry between the previous and the current key-frame.
std_msgs/Header header
bool valid
bool tracking_lost           # true when features were lost and a new key-frame was started
int64 t_prev_key_ns          # sim time of the previous key-frame [ns]
float64[3] u_motion_c        # unit direction of the camera translation between key-frames, in C (current key-frame) [-]
float64 sigma_rad            # 1-sigma direction error [rad]
uint32 n_features            # features tracked between the key-frames [-]
float64[4] q_bc              # camera mount, camera -> body [-]
