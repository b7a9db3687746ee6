# GNC telemetry: mode, navigation estimate and covariance, guidance reference, control errors.
std_msgs/Header header
uint8 mode                   # phase index: 0 coast, 1 braking, 2 pitch-up, 3 approach, 4 terminal, 5 touchdown/shutdown
string mode_name
uint8 engines_active         # main engines in use [-]
float64[3] r_bl_l_est_m      # estimated position relative to the site, in L [m]
float64[3] v_bl_l_est_mps    # estimated velocity, in L [m/s]
float64[4] q_lb_est          # estimated attitude body -> L [-]
float64[3] r_bi_i_est_m      # estimated inertial position, in I [m]
float64[3] v_bi_i_est_mps    # estimated inertial velocity, in I [m/s]
float64[4] q_ib_est          # estimated attitude body -> I [-]
float64 mass_est_kg          # on-board mass estimate [kg]
float64[] cov_diag           # error-state covariance diagonal [dp(3) m^2, dv(3) (m/s)^2, dtheta(3) rad^2, ...]
float64[] cov                # full error-state covariance, row-major
float64[3] r_ref_l_m         # guidance reference position, in L [m]
float64[3] v_ref_l_mps       # guidance reference velocity, in L [m/s]
float64[4] q_lb_ref          # guidance reference attitude [-]
float64[3] omega_ref_b_radps # guidance reference body rate [rad/s]
float64[3] thrust_ff_b_n     # feed-forward main-engine thrust, in B [N]
float64[3] torque_ff_b_nm    # feed-forward torque, in B [N m]
float64[3] r_target_l_m      # current landing target, in L [m]
float64 t_go_s               # time to go in the current phase [s]
float64[4] control_error     # channel errors: vertical [m/s], roll [rad], lateral y [m], lateral z [m]
uint32[] rejected            # rejected measurements per sensor, cumulative [-]
uint32[] accepted            # accepted measurements per sensor, cumulative [-]
string[] sensor_names        # names of those sensors
uint8 diverts_done           # diverts executed [-]
