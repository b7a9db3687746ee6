/* Reading the atlas vehicle data file; see vehicle_data.h. */
#include "vehicle_data.h"

#include <stdio.h>
#include <string.h>

#include "json.h"

typedef struct {
  const json_value *root;
  char *err;
  int err_len;
  int failed;
} reader;

static const json_value *need(reader *r, const char *path, json_type type)
{
  const json_value *v = json_path(r->root, path);
  if (!r->failed && (!v || v->type != type)) {
    snprintf(r->err, (size_t)r->err_len, "vehicle data: %s is missing or not a%s", path,
             type == JSON_NUMBER ? " number" : type == JSON_ARRAY ? "n array" : type == JSON_STRING ? " string" : "n object");
    r->failed = 1;
  }
  return (v && v->type == type) ? v : NULL;
}

static double num(reader *r, const char *path)
{
  const json_value *v = need(r, path, JSON_NUMBER);
  return v ? v->number : 0.0;
}

/* An array of n numbers at path (or inside arr when path is NULL). */
static void vec(reader *r, const char *path, const json_value *arr, double *out, size_t n)
{
  const json_value *v = arr ? arr : need(r, path, JSON_ARRAY);
  if (!v) {
    return;
  }
  if (v->n != n) {
    if (!r->failed) {
      snprintf(r->err, (size_t)r->err_len, "vehicle data: %s has %zu entries, expected %zu", path ? path : "an entry",
               v->n, n);
      r->failed = 1;
    }
    return;
  }
  for (size_t k = 0; k < n; ++k) {
    const json_value *x = json_at(v, k);
    if (!x || x->type != JSON_NUMBER) {
      if (!r->failed) {
        snprintf(r->err, (size_t)r->err_len, "vehicle data: %s holds a non-number", path ? path : "an entry");
        r->failed = 1;
      }
      return;
    }
    out[k] = x->number;
  }
}

static void matrix_rows(reader *r, const char *path, double (*out)[3], size_t n)
{
  const json_value *v = need(r, path, JSON_ARRAY);
  if (!v) {
    return;
  }
  if (v->n != n) {
    if (!r->failed) {
      snprintf(r->err, (size_t)r->err_len, "vehicle data: %s has %zu rows, this node handles %zu", path, v->n, n);
      r->failed = 1;
    }
    return;
  }
  for (size_t k = 0; k < n; ++k) {
    vec(r, path, json_at(v, k), out[k], 3);
  }
}

static void topics(reader *r, const char *path, char (*out)[96], int *n)
{
  const json_value *v = need(r, path, JSON_ARRAY);
  *n = 0;
  for (size_t k = 0; v && k < v->n && *n < VD_MAX_TOPICS; ++k) {
    const json_value *t = json_get(json_at(v, k), "topic");
    if (t && t->type == JSON_STRING) {
      snprintf(out[(*n)++], 96, "%s", t->string);
    }
  }
}

int vehicle_data_load(const char *path, const char *module, vehicle_data *out, char *err, int err_len)
{
  memset(out, 0, sizeof(*out));
  json_value *root = json_parse_file(path, err, (size_t)err_len);
  if (!root) {
    return -1;
  }
  reader r = {root, err, err_len, 0};
  const json_value *fmt = need(&r, "format", JSON_STRING);
  if (fmt && strcmp(fmt->string, "atlas-icd/1") != 0) {
    snprintf(err, (size_t)err_len, "vehicle data: format %s, this node reads atlas-icd/1", fmt->string);
    json_free(root);
    return -1;
  }
  cand_config *c = &out->cfg;
  c->lat_deg = num(&r, "site.lat_deg");
  c->lon_deg = num(&r, "site.lon_deg");
  c->site_height_m = num(&r, "site.height_m");
  c->omega_moon_radps = num(&r, "moon.omega_radps");
  c->radius_moon_m = num(&r, "moon.radius_mean_m");
  c->g_moon_mps2 = num(&r, "moon.g_surface_mps2");
  c->g0_mps2 = num(&r, "moon.g0_mps2");
  c->standing_height_m = num(&r, "vehicle.standing_height_m");
  c->mass_kg = num(&r, "vehicle.initial.mass_kg");
  double J[3][3] = {{0}};
  matrix_rows(&r, "vehicle.initial.inertia_com_B_kgm2", J, 3);
  for (int k = 0; k < 3; ++k) {
    c->inertia_B_kgm2[k] = J[k][k];
  }
  c->thrust_max_N = num(&r, "main_engines.thrust_max_N");
  c->isp_s = num(&r, "main_engines.isp_s");
  c->throttle_min = num(&r, "main_engines.throttle_min");
  c->throttle_max = num(&r, "main_engines.throttle_max");
  if (!r.failed && num(&r, "main_engines.count") != CAND_N_ENGINES) {
    snprintf(err, (size_t)err_len, "vehicle data: %g main engines, MainEngineCommand carries %d",
             num(&r, "main_engines.count"), CAND_N_ENGINES);
    r.failed = 1;
  }
  const json_value *after = need(&r, "main_engines.staging.after_S2", JSON_ARRAY);
  for (size_t k = 0; after && k < after->n; ++k) {
    const json_value *e = json_at(after, k);
    if (e && e->type == JSON_NUMBER && e->number >= 0 && e->number < CAND_N_ENGINES) {
      c->engines_on[(int)e->number] = true;
    }
  }
  c->rcs_thrust_N = num(&r, "rcs.thrust_N");
  matrix_rows(&r, "rcs.positions_B_m", c->rcs_r_B_m, CAND_N_RCS);
  matrix_rows(&r, "rcs.directions_B", c->rcs_d_B, CAND_N_RCS);
  vec(&r, "initial_state.r_BL_L_m", NULL, c->r0_L_m, 3);
  vec(&r, "initial_state.v_BL_L_mps", NULL, c->v0_L_mps, 3);
  vec(&r, "initial_state.q_LB", NULL, c->q0_LB, 4);
  const json_value *iface = json_get(need(&r, "interface", JSON_OBJECT), module);
  if (!r.failed && !iface) {
    snprintf(err, (size_t)err_len, "vehicle data: interface has no module %s", module);
    r.failed = 1;
  }
  if (!r.failed) {
    char key[160];
    snprintf(key, sizeof(key), "interface.%s.inputs", module);
    topics(&r, key, out->inputs, &out->n_inputs);
    snprintf(key, sizeof(key), "interface.%s.outputs", module);
    topics(&r, key, out->outputs, &out->n_outputs);
    c->cycle_s = 0.25;
    const json_value *outs = json_get(iface, "outputs");
    for (size_t k = 0; outs && k < outs->n; ++k) {
      const json_value *t = json_get(json_at(outs, k), "topic"), *p = json_get(json_at(outs, k), "period_s");
      if (t && t->type == JSON_STRING && !strcmp(t->string, "/atlas/gnc/rcs_cmd") && p && p->type == JSON_NUMBER) {
        c->cycle_s = p->number;
      }
    }
  }
  json_free(root);
  return r.failed ? -1 : 0;
}
