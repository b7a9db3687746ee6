# GNC -> ACT: RCS on-times for the next actuator cycle.
std_msgs/Header header
float64 cycle_s              # actuator cycle length [s]
float64[24] on_time_s        # commanded on-time per thruster within the cycle [s]
