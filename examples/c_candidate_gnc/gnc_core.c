/* The candidate's flight software core (see gnc_core.h).
 *
 * The same laws as examples/candidate_gnc (the Python candidate):
 * - navigation: q_IB propagated with the gyro increments and pulled to the star tracker at its
 *   measurement epoch (gain 1 on the first fix, then 0.5); velocity in L integrated from the
 *   accelerometer increments plus gravity, pulled to the Doppler least-squares solution (gain
 *   0.5); height integrated from that velocity, pulled to the laser altimeter (gain 0.3; the
 *   radar altimeter, gain 0.1, when the laser is invalid); horizontal position dead-reckoned
 *   from the initial state;
 * - guidance: v_z,ref = -min(4, 0.8 + 0.02 h_feet); v_h,ref = -0.08 r_h (at most 2 m/s), zero
 *   below 12 m (terminal);
 * - control: a = g + K (v_ref - v), tilt at most 12 deg; throttle of the post-staging engines for
 *   the vertical part; rate-limited (3 deg/s) PD attitude loop to that thrust axis, roll held north;
 * - command: RCS on-times from the pure couples found in the thruster geometry. */
#include "gnc_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

/* ------------------------------------------------------------------ small linear algebra */
static void qmul(const double p[4], const double q[4], double out[4])
{
  double r[4] = {
    p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
    p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
    p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
    p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]};
  memcpy(out, r, sizeof(r));
}

static void qconj(const double q[4], double out[4])
{
  out[0] = q[0];
  out[1] = -q[1];
  out[2] = -q[2];
  out[3] = -q[3];
}

static void qnorm(double q[4])
{
  double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (int k = 0; k < 4; ++k) {
    q[k] /= n;
  }
}

/* C_XY of q_XY (v_X = C_XY v_Y), of the normalised q. */
static void dcm(const double q_in[4], double C[3][3])
{
  double q[4] = {q_in[0], q_in[1], q_in[2], q_in[3]};
  qnorm(q);
  double w = q[0], x = q[1], y = q[2], z = q[3];
  C[0][0] = 1 - 2 * (y * y + z * z);
  C[0][1] = 2 * (x * y - w * z);
  C[0][2] = 2 * (x * z + w * y);
  C[1][0] = 2 * (x * y + w * z);
  C[1][1] = 1 - 2 * (x * x + z * z);
  C[1][2] = 2 * (y * z - w * x);
  C[2][0] = 2 * (x * z - w * y);
  C[2][1] = 2 * (y * z + w * x);
  C[2][2] = 1 - 2 * (x * x + y * y);
}

static void quat_of_dcm(const double C[3][3], double q[4])
{
  double tr = C[0][0] + C[1][1] + C[2][2];
  if (tr > 0) {
    double s = 2.0 * sqrt(tr + 1.0);
    q[0] = 0.25 * s;
    q[1] = (C[2][1] - C[1][2]) / s;
    q[2] = (C[0][2] - C[2][0]) / s;
    q[3] = (C[1][0] - C[0][1]) / s;
  } else {
    int i = 0;
    if (C[1][1] > C[i][i]) {
      i = 1;
    }
    if (C[2][2] > C[i][i]) {
      i = 2;
    }
    int j = (i + 1) % 3, k = (i + 2) % 3;
    double s = 2.0 * sqrt(1.0 + C[i][i] - C[j][j] - C[k][k]);
    q[0] = (C[k][j] - C[j][k]) / s;
    q[1 + i] = 0.25 * s;
    q[1 + j] = (C[j][i] + C[i][j]) / s;
    q[1 + k] = (C[k][i] + C[i][k]) / s;
  }
  qnorm(q);
  if (q[0] < 0) {
    for (int k = 0; k < 4; ++k) {
      q[k] = -q[k];
    }
  }
}

static void quat_of_rotvec(const double phi[3], double q[4])
{
  double a = sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]);
  if (a < 1e-12) {
    q[0] = 1.0;
    q[1] = 0.5 * phi[0];
    q[2] = 0.5 * phi[1];
    q[3] = 0.5 * phi[2];
    return;
  }
  double s = sin(0.5 * a) / a;
  q[0] = cos(0.5 * a);
  q[1] = s * phi[0];
  q[2] = s * phi[1];
  q[3] = s * phi[2];
}

static void rotvec_of_quat(const double q_in[4], double phi[3])
{
  double sg = q_in[0] >= 0 ? 1.0 : -1.0;
  double w = sg * q_in[0], v[3] = {sg * q_in[1], sg * q_in[2], sg * q_in[3]};
  double s = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  double f = s < 1e-12 ? 2.0 : 2.0 * atan2(s, w) / s;
  for (int k = 0; k < 3; ++k) {
    phi[k] = f * v[k];
  }
}

static void mat_vec(const double A[3][3], const double x[3], double y[3])
{
  double r[3];
  for (int i = 0; i < 3; ++i) {
    r[i] = A[i][0] * x[0] + A[i][1] * x[1] + A[i][2] * x[2];
  }
  memcpy(y, r, sizeof(r));
}

static void mat_mul(const double A[3][3], const double B[3][3], double C[3][3])
{
  double r[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      r[i][j] = A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j];
    }
  }
  memcpy(C, r, sizeof(r));
}

static void transpose(const double A[3][3], double T[3][3])
{
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      T[j][i] = A[i][j];
    }
  }
}

static void cross(const double a[3], const double b[3], double c[3])
{
  double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  memcpy(c, r, sizeof(r));
}

static double norm3(const double a[3])
{
  return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}

/* Solve the 3x3 system A x = b (Cramer); returns 0 when singular. */
static int solve3(const double A[3][3], const double b[3], double x[3])
{
  double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
               A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
               A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  if (fabs(det) < 1e-12) {
    return 0;
  }
  for (int c = 0; c < 3; ++c) {
    double M[3][3];
    memcpy(M, A, sizeof(M));
    for (int r = 0; r < 3; ++r) {
      M[r][c] = b[r];
    }
    x[c] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
            M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) / det;
  }
  return 1;
}

/* ------------------------------------------------------------------ frames */
/* Site east-north-up frame L to inertial I at sim time t (I = M at t = 0, M turns about +z_I). */
static void C_IL(const cand_config *cfg, double t_s, double C[3][3])
{
  double la = cfg->lat_deg * PI / 180.0, lo = cfg->lon_deg * PI / 180.0;
  double C_ML[3][3] = {
    {-sin(lo), -sin(la) * cos(lo), cos(la) * cos(lo)},
    {cos(lo), -sin(la) * sin(lo), cos(la) * sin(lo)},
    {0.0, cos(la), sin(la)}};
  double th = cfg->omega_moon_radps * t_s;
  double C_IM[3][3] = {{cos(th), -sin(th), 0.0}, {sin(th), cos(th), 0.0}, {0.0, 0.0, 1.0}};
  mat_mul(C_IM, C_ML, C);
}

static void C_LB(const cand_core *c, double t_s, double C[3][3])
{
  double CIL[3][3], CLI[3][3], CIB[3][3];
  C_IL(&c->cfg, t_s, CIL);
  transpose(CIL, CLI);
  dcm(c->q_IB, CIB);
  mat_mul(CLI, CIB, C);
}

/* ------------------------------------------------------------------ RCS couples */
static int find_couples(cand_core *c, char *err, int err_len)
{
  const double tol = 1e-9;
  const cand_config *g = &c->cfg;
  memset(c->couples, 0, sizeof(c->couples));
  for (int i = 0; i < CAND_N_RCS; ++i) {
    for (int j = i + 1; j < CAND_N_RCS; ++j) {
      int opposite = 1;
      for (int k = 0; k < 3; ++k) {
        opposite &= fabs(g->rcs_d_B[i][k] + g->rcs_d_B[j][k]) <= tol;
      }
      if (!opposite) {
        continue;
      }
      double ti[3], tj[3], tau[3];
      cross(g->rcs_r_B_m[i], g->rcs_d_B[i], ti);
      cross(g->rcs_r_B_m[j], g->rcs_d_B[j], tj);
      for (int k = 0; k < 3; ++k) {
        tau[k] = ti[k] + tj[k];
      }
      int axis = 0;
      for (int k = 1; k < 3; ++k) {
        if (fabs(tau[k]) > fabs(tau[axis])) {
          axis = k;
        }
      }
      double big = fabs(tau[axis]), other = 0.0;
      for (int k = 0; k < 3; ++k) {
        if (k != axis && fabs(tau[k]) > other) {
          other = fabs(tau[k]);
        }
      }
      if (big < tol || other > tol * (big > 1.0 ? big : 1.0)) {
        continue;
      }
      cand_couple *cp = &c->couples[axis][tau[axis] > 0 ? 0 : 1];
      cp->idx[cp->n++] = i;
      cp->idx[cp->n++] = j;
      cp->arm_m += big;
    }
  }
  for (int a = 0; a < 3; ++a) {
    for (int s = 0; s < 2; ++s) {
      if (c->couples[a][s].n == 0) {
        snprintf(err, (size_t)err_len, "the RCS layout has no pure couple about %c%c_B", s ? '-' : '+', "xyz"[a]);
        return -1;
      }
    }
  }
  return 0;
}

/* ------------------------------------------------------------------ the core */
int cand_init(cand_core *c, const cand_config *cfg, char *err, int err_len)
{
  memset(c, 0, sizeof(*c));
  c->cfg = *cfg;
  if (find_couples(c, err, err_len) != 0) {
    return -1;
  }
  memcpy(c->r_L, cfg->r0_L_m, sizeof(c->r_L));
  memcpy(c->v_L, cfg->v0_L_mps, sizeof(c->v_L));
  c->h = cfg->r0_L_m[2];
  double CIL[3][3], qIL[4];
  C_IL(cfg, 0.0, CIL);
  quat_of_dcm(CIL, qIL);
  qmul(qIL, cfg->q0_LB, c->q_IB);
  c->mass = cfg->mass_kg;
  c->hist_t[0] = 0;
  memcpy(c->hist_q[0], c->q_IB, sizeof(c->q_IB));
  c->hist_n = 1;
  c->hist_head = 1;
  c->throttle = cfg->throttle_min;
  c->mode = 3;
  return 0;
}

static void hist_push(cand_core *c, int64_t t_ns)
{
  c->hist_t[c->hist_head] = t_ns;
  memcpy(c->hist_q[c->hist_head], c->q_IB, sizeof(c->q_IB));
  c->hist_head = (c->hist_head + 1) % CAND_HIST;
  if (c->hist_n < CAND_HIST) {
    ++c->hist_n;
  }
}

static void on_imu(cand_core *c, const cand_imu *m)
{
  double dt = m->dt_s;
  if (!m->valid || dt <= 0.0) {
    return;
  }
  double t_s = (double)m->t_ns * 1e-9;
  double half[3] = {0.5 * m->dtheta_B[0], 0.5 * m->dtheta_B[1], 0.5 * m->dtheta_B[2]};
  double qh[4], Ch[3][3], CLB[3][3], Cmid[3][3], dq[4];
  quat_of_rotvec(half, qh);
  dcm(qh, Ch);
  C_LB(c, t_s - 0.5 * dt, CLB);
  mat_mul(CLB, Ch, Cmid);
  quat_of_rotvec(m->dtheta_B, dq);
  qmul(c->q_IB, dq, c->q_IB);
  qnorm(c->q_IB);
  double v_old[3], dv_L[3];
  for (int k = 0; k < 3; ++k) {
    c->omega_B[k] = m->dtheta_B[k] / dt;
    v_old[k] = c->v_L[k];
  }
  mat_vec(Cmid, m->dv_B, dv_L);
  for (int k = 0; k < 3; ++k) {
    c->v_L[k] += dv_L[k] + (k == 2 ? -c->cfg.g_moon_mps2 * dt : 0.0);
  }
  for (int k = 0; k < 3; ++k) {
    double step = 0.5 * (v_old[k] + c->v_L[k]) * dt;
    c->r_L[k] += step;
    if (k == 2) {
      c->h += step;
    }
  }
  hist_push(c, (int64_t)llround(t_s * 1e9));
}

static void on_star(cand_core *c, const cand_star *m)
{
  if (!m->valid) {
    return;
  }
  const double *q_then = c->q_IB;
  for (int k = 0; k < c->hist_n; ++k) {   /* the newest entry at the epoch */
    int slot = (c->hist_head - 1 - k + CAND_HIST) % CAND_HIST;
    if (c->hist_t[slot] == m->t_ns) {
      q_then = c->hist_q[slot];
      break;
    }
  }
  double qc[4], dq[4], phi[3], corr[4];
  qconj(q_then, qc);
  qmul(m->q_IB, qc, dq);
  double gain = c->star_seen ? 0.5 : 1.0;
  c->star_seen = true;
  rotvec_of_quat(dq, phi);
  for (int k = 0; k < 3; ++k) {
    phi[k] *= gain;
  }
  quat_of_rotvec(phi, corr);
  qmul(corr, c->q_IB, c->q_IB);
  for (int k = 0; k < c->hist_n; ++k) {
    int slot = (c->hist_head - 1 - k + CAND_HIST) % CAND_HIST;
    qmul(corr, c->hist_q[slot], c->hist_q[slot]);
  }
}

static void on_doppler(cand_core *c, const cand_doppler *m, double t_s)
{
  if (!m->valid) {
    return;
  }
  double AtA[3][3] = {{0}}, Atb[3] = {0};
  int used = 0;
  for (int b = 0; b < m->n; ++b) {
    if (!m->ok[b]) {
      continue;
    }
    ++used;
    for (int i = 0; i < 3; ++i) {
      Atb[i] += m->dir_B[b][i] * m->v_beam[b];
      for (int j = 0; j < 3; ++j) {
        AtA[i][j] += m->dir_B[b][i] * m->dir_B[b][j];
      }
    }
  }
  double v_B[3], v_meas[3], CLB[3][3];
  if (used < 3 || !solve3(AtA, Atb, v_B)) {
    return;
  }
  C_LB(c, t_s, CLB);
  mat_vec(CLB, v_B, v_meas);
  for (int k = 0; k < 3; ++k) {
    c->v_L[k] += 0.5 * (v_meas[k] - c->v_L[k]);
  }
}

static bool on_altimeter(cand_core *c, const cand_alt *m, double t_s, double gain)
{
  if (!m->valid) {
    return false;
  }
  double CLB[3][3], b_L[3];
  C_LB(c, t_s, CLB);
  mat_vec(CLB, m->boresight_B, b_L);
  if (b_L[2] > -0.7) {          /* looking too far off the vertical */
    return false;
  }
  c->h += gain * (m->range_m * -b_L[2] - c->h);
  return true;
}

static double clamp(double x, double lo, double hi)
{
  return x < lo ? lo : (x > hi ? hi : x);
}

static void laws(cand_core *c, double t_s, double dt)
{
  const cand_config *g = &c->cfg;
  double h_feet = c->h - g->standing_height_m;
  double vz_ref = -fmin(4.0, 0.8 + 0.02 * fmax(h_feet, 0.0));
  double vh_ref[2] = {0.0, 0.0};
  if (h_feet > 12.0) {
    vh_ref[0] = -0.08 * c->r_L[0];
    vh_ref[1] = -0.08 * c->r_L[1];
    double n = hypot(vh_ref[0], vh_ref[1]);
    if (n > 2.0) {
      vh_ref[0] *= 2.0 / n;
      vh_ref[1] *= 2.0 / n;
    }
    c->mode = 3;
  } else {
    c->mode = 4;
  }
  c->v_ref[0] = vh_ref[0];
  c->v_ref[1] = vh_ref[1];
  c->v_ref[2] = vz_ref;
  double a_h[2] = {0.4 * (vh_ref[0] - c->v_L[0]), 0.4 * (vh_ref[1] - c->v_L[1])};
  double a_z = fmax(g->g_moon_mps2 + 1.0 * (vz_ref - c->v_L[2]), 0.3);
  double tilt_max = 12.0 * PI / 180.0;
  double n_h = hypot(a_h[0], a_h[1]);
  if (n_h > a_z * tan(tilt_max)) {
    a_h[0] *= a_z * tan(tilt_max) / n_h;
    a_h[1] *= a_z * tan(tilt_max) / n_h;
  }
  double a_L[3] = {a_h[0], a_h[1], a_z}, u_L[3];
  double na = norm3(a_L);
  for (int k = 0; k < 3; ++k) {
    u_L[k] = a_L[k] / na;
  }
  double CLB[3][3];
  C_LB(c, t_s, CLB);
  double x_L2 = CLB[2][0];             /* z_L component of x_B */
  double f_total = c->mass * a_z / fmax(x_L2, 0.8);
  int n_on = 0;
  for (int e = 0; e < CAND_N_ENGINES; ++e) {
    n_on += g->engines_on[e];
  }
  c->throttle = clamp(f_total / (n_on * g->thrust_max_N), g->throttle_min, g->throttle_max);
  /* attitude reference: x_B along the demand, y_B towards north */
  double north[3] = {0.0, 1.0, 0.0}, y_r[3], z_r[3];
  double dn = north[0] * u_L[0] + north[1] * u_L[1] + north[2] * u_L[2];
  for (int k = 0; k < 3; ++k) {
    y_r[k] = north[k] - dn * u_L[k];
  }
  double ny = norm3(y_r);
  for (int k = 0; k < 3; ++k) {
    y_r[k] /= ny;
  }
  cross(u_L, y_r, z_r);
  double Cref[3][3] = {{u_L[0], y_r[0], z_r[0]}, {u_L[1], y_r[1], z_r[1]}, {u_L[2], y_r[2], z_r[2]}};
  double q_LB[4], q_ref[4], q_c[4], q_err[4], theta_B[3];
  quat_of_dcm(CLB, q_LB);
  quat_of_dcm(Cref, q_ref);
  qconj(q_LB, q_c);
  qmul(q_c, q_ref, q_err);
  rotvec_of_quat(q_err, theta_B);          /* rotation body -> reference, in B */
  double w_lim = 3.0 * PI / 180.0;
  for (int k = 0; k < 3; ++k) {
    double w_ref = clamp(0.45 * theta_B[k], -w_lim, w_lim);
    c->torque_B[k] = g->inertia_B_kgm2[k] * 1.1 * (w_ref - c->omega_B[k]);
  }
  c->thrust_N = c->throttle * g->thrust_max_N * n_on;
  c->mass -= c->thrust_N / (g->isp_s * g->g0_mps2) * dt;
}

void cand_step(cand_core *c, int64_t t_ns, const cand_inbox *in)
{
  double t_s = (double)t_ns * 1e-9;
  double dt = c->have_prev ? t_s - c->t_prev : 0.0;
  c->t_prev = t_s;
  c->have_prev = true;
  for (int k = 0; k < in->n_imu; ++k) {
    on_imu(c, &in->imu[k]);
  }
  for (int k = 0; k < in->n_star; ++k) {
    on_star(c, &in->star[k]);
  }
  for (int k = 0; k < in->n_doppler; ++k) {
    on_doppler(c, &in->doppler[k], t_s);
  }
  bool laser = false;
  for (int k = 0; k < in->n_laser; ++k) {
    laser = on_altimeter(c, &in->laser[k], t_s, 0.3) || laser;
  }
  if (!laser) {
    for (int k = 0; k < in->n_radar; ++k) {
      on_altimeter(c, &in->radar[k], t_s, 0.1);
    }
  }
  laws(c, t_s, dt);
}

void cand_me_command(const cand_core *c, bool on[CAND_N_ENGINES], double throttle[CAND_N_ENGINES])
{
  for (int e = 0; e < CAND_N_ENGINES; ++e) {
    on[e] = c->cfg.engines_on[e];
    throttle[e] = on[e] ? c->throttle : c->cfg.throttle_min;
  }
}

void cand_rcs_command(const cand_core *c, double on_time_s[CAND_N_RCS])
{
  double cycle = c->cfg.cycle_s;
  memset(on_time_s, 0, CAND_N_RCS * sizeof(double));
  for (int a = 0; a < 3; ++a) {
    double tau = c->torque_B[a];
    if (tau == 0.0) {
      continue;
    }
    const cand_couple *cp = &c->couples[a][tau > 0 ? 0 : 1];
    double t_on = fmin(fabs(tau) / cp->arm_m / c->cfg.rcs_thrust_N * cycle, cycle);
    for (int k = 0; k < cp->n; ++k) {
      on_time_s[cp->idx[k]] += t_on;
    }
  }
  for (int i = 0; i < CAND_N_RCS; ++i) {
    on_time_s[i] = fmin(on_time_s[i], cycle);
  }
}

void cand_telemetry_at(const cand_core *c, int64_t t_ns, cand_telemetry *out)
{
  double t_s = (double)t_ns * 1e-9, CLB[3][3], CIL[3][3];
  memset(out, 0, sizeof(*out));
  C_LB(c, t_s, CLB);
  quat_of_dcm(CLB, out->q_LB);
  memcpy(out->q_IB, c->q_IB, sizeof(out->q_IB));
  out->r_L[0] = c->r_L[0];
  out->r_L[1] = c->r_L[1];
  out->r_L[2] = c->h;
  memcpy(out->v_L, c->v_L, sizeof(out->v_L));
  C_IL(&c->cfg, t_s, CIL);
  double r_site[3] = {out->r_L[0], out->r_L[1], c->cfg.radius_moon_m + c->cfg.site_height_m + out->r_L[2]};
  double w[3] = {0.0, 0.0, c->cfg.omega_moon_radps}, wxr[3];
  mat_vec(CIL, r_site, out->r_I);
  mat_vec(CIL, c->v_L, out->v_I);
  cross(w, out->r_I, wxr);
  for (int k = 0; k < 3; ++k) {
    out->v_I[k] += wxr[k];
  }
  out->mass_kg = c->mass;
  memcpy(out->v_ref_L, c->v_ref, sizeof(out->v_ref_L));
  out->thrust_B[0] = c->thrust_N;
  memcpy(out->torque_B, c->torque_B, sizeof(out->torque_B));
  out->mode = c->mode;
  out->mode_name = c->mode == 4 ? "terminal" : "approach";
  for (int e = 0; e < CAND_N_ENGINES; ++e) {
    out->engines_active += c->cfg.engines_on[e];
  }
}
