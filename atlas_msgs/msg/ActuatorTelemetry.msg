# ACT: realised thrust and faults, for analysis and for the GNC.
std_msgs/Header header
float64[3] thrust_me_n       # realised main-engine thrust per engine at the cycle end [N]
bool[3] me_on                # engine state (true from ignition command to end of tail-off)
float64[24] rcs_on_time_s    # realised RCS on-time per thruster in the cycle [s]
float64[3] impulse_b_ns      # total impulse delivered in the cycle, in B [N s]
uint32 fault_count           # cumulative refused commands [-]
string fault                 # last fault in this cycle, empty if none
