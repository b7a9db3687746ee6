/* The candidate's flight software core: navigation, guidance, control and command for the
 * terminal descent. Pure C11 and libm: no ROS, no I/O, no clock; time is an argument.
 *
 * Conventions (docs/ICD.md): quaternions scalar first [w, x, y, z], q_AB rotates vectors from
 * B into A; frames I (Moon-centred inertial), L (site east-north-up), B (body, +x_B the
 * main-engine thrust). Units SI. */
#ifndef C_CANDIDATE_GNC_CORE_H
#define C_CANDIDATE_GNC_CORE_H

#include <stdbool.h>
#include <stdint.h>

#define CAND_N_ENGINES 3   /* MainEngineCommand has 3 engines */
#define CAND_N_RCS 24      /* RcsCommand has 24 thrusters */
#define CAND_MAX_BEAMS 8
#define CAND_HIST 64

/* What the core knows of the vehicle and the Moon: all of it from the vehicle data file. */
typedef struct {
  double lat_deg, lon_deg, site_height_m;
  double omega_moon_radps, radius_moon_m, g_moon_mps2, g0_mps2;
  double standing_height_m;          /* body origin above the terrain when standing */
  double mass_kg;                    /* at t = 0 */
  double inertia_B_kgm2[3];          /* diagonal, about the CoM at t = 0 */
  double thrust_max_N, isp_s, throttle_min, throttle_max;
  bool engines_on[CAND_N_ENGINES];   /* the post-staging set */
  double rcs_thrust_N;
  double rcs_r_B_m[CAND_N_RCS][3], rcs_d_B[CAND_N_RCS][3];
  double cycle_s;                    /* RCS command cycle: the period of the rcs_cmd link */
  double r0_L_m[3], v0_L_mps[3], q0_LB[4];
} cand_config;

/* One pure couple per body axis and sign: the thrusters that fire together, and the torque
 * per newton of each thruster on that axis [N m / N]. */
typedef struct {
  int idx[CAND_N_RCS];
  int n;
  double arm_m;
} cand_couple;

/* Measurements as the core uses them (converted from the atlas_msgs C types by the node). */
typedef struct { int64_t t_ns; bool valid; double dt_s, dtheta_B[3], dv_B[3]; } cand_imu;
typedef struct { int64_t t_ns; bool valid; double q_IB[4]; } cand_star;
typedef struct { bool valid; int n; double v_beam[CAND_MAX_BEAMS]; bool ok[CAND_MAX_BEAMS];
                 double dir_B[CAND_MAX_BEAMS][3]; } cand_doppler;
typedef struct { bool valid; double range_m, boresight_B[3]; } cand_alt;

/* The measurements due at one step, oldest first per kind. */
typedef struct {
  const cand_imu *imu; int n_imu;
  const cand_star *star; int n_star;
  const cand_doppler *doppler; int n_doppler;
  const cand_alt *laser; int n_laser;
  const cand_alt *radar; int n_radar;
} cand_inbox;

typedef struct {
  cand_config cfg;
  cand_couple couples[3][2];          /* [axis][0: +, 1: -] */
  double r_L[3], v_L[3], h, q_IB[4], omega_B[3], mass;
  int64_t hist_t[CAND_HIST];
  double hist_q[CAND_HIST][4];
  int hist_n, hist_head;
  bool star_seen, have_prev;
  double t_prev, throttle, thrust_N, torque_B[3], v_ref[3];
  int mode;                           /* 3 approach, 4 terminal (GncTelemetry.mode) */
} cand_core;

typedef struct {
  double r_L[3], v_L[3], q_LB[4], q_IB[4], r_I[3], v_I[3], mass_kg, v_ref_L[3];
  double thrust_B[3], torque_B[3];
  int mode, engines_active;
  const char *mode_name;
} cand_telemetry;

/* Set up from cfg; returns 0, or -1 with a message in err when the RCS has no pure couple
 * on some axis. */
int cand_init(cand_core *c, const cand_config *cfg, char *err, int err_len);
void cand_step(cand_core *c, int64_t t_ns, const cand_inbox *in);
void cand_me_command(const cand_core *c, bool on[CAND_N_ENGINES], double throttle[CAND_N_ENGINES]);
void cand_rcs_command(const cand_core *c, double on_time_s[CAND_N_RCS]);
void cand_telemetry_at(const cand_core *c, int64_t t_ns, cand_telemetry *out);

#endif
