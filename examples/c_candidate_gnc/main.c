/* c_candidate_gnc: a GNC node in C11 on rcl, the way flight software would take part in an atlas run.
 *
 * It plays the "gnc" role (ATLAS_MODULE) by the lockstep protocol of atlas_msgs/LOCKSTEP.md:
 *   1. create the publishers of the role's outputs, Done, Register and Event, and the
 *      subscriptions of the role's inputs and of Step (topics from the vehicle data file);
 *   2. wait until the publishers have the subscribers ATLAS_EXPECT_SUBSCRIBERS names and every
 *      subscription a publisher, then publish Register (with the RIHS01 type hashes of the
 *      atlas_msgs C type support) every 0.2 s until the first Step;
 *   3. queue every Step of its own; run the oldest once the due input counts have arrived,
 *      delivering exactly the messages beyond the previous step's counts;
 *   4. publish exactly one message on each due output, stamped with the step's sim time, then
 *      Done with the cumulative published counts;
 *   5. on a shutdown Step (even with Steps still queued): wait until the publishers' samples are
 *      acknowledged, and exit.
 * Its vehicle knowledge comes only from the vehicle data file (ATLAS_VEHICLE_DATA, docs/ICD.md);
 * the laws are in gnc_core.c. No Python code runs in this process (libpython is linked only
 * because the wheels' librcl needs its symbols).
 *
 * Build variant -DMISBEHAVE=extra: at step 40 (or the first step after it with the engine
 * command due) the node publishes a second /atlas/gnc/me_cmd message, a protocol breach the
 * master must catch. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <rcl/error_handling.h>
#include <rcl/rcl.h>
#include <rcutils/allocator.h>
#include <rosidl_runtime_c/primitives_sequence_functions.h>
#include <rosidl_runtime_c/string_functions.h>
#include <rosidl_runtime_c/type_hash.h>

#include <atlas_msgs/msg/altimeter.h>
#include <atlas_msgs/msg/crater_bearings.h>
#include <atlas_msgs/msg/done.h>
#include <atlas_msgs/msg/doppler_radar.h>
#include <atlas_msgs/msg/event.h>
#include <atlas_msgs/msg/gnc_telemetry.h>
#include <atlas_msgs/msg/hda_target.h>
#include <atlas_msgs/msg/imu_measurement.h>
#include <atlas_msgs/msg/lcns_measurement.h>
#include <atlas_msgs/msg/main_engine_command.h>
#include <atlas_msgs/msg/propellant_gauging.h>
#include <atlas_msgs/msg/rcs_command.h>
#include <atlas_msgs/msg/register.h>
#include <atlas_msgs/msg/star_tracker.h>
#include <atlas_msgs/msg/step.h>
#include <atlas_msgs/msg/visual_odometry.h>

#include "gnc_core.h"
#include "json.h"
#include "vehicle_data.h"

#define PROTOCOL "atlas-lockstep/1"
#define T_STEP "/atlas/lockstep/step"
#define T_DONE "/atlas/lockstep/done"
#define T_REGISTER "/atlas/lockstep/register"
#define T_EVENTS "/atlas/events"
#define T_ME "/atlas/gnc/me_cmd"
#define T_RCS "/atlas/gnc/rcs_cmd"
#define T_TEL "/atlas/gnc/telemetry"
#define RING 1024
#define MAX_PENDING 256

#ifndef MISBEHAVE_EXTRA
#define MISBEHAVE_EXTRA 0
#endif

static volatile sig_atomic_t g_stop = 0;

static void on_signal(int sig)
{
  (void)sig;
  g_stop = 1;
}

static void die(const char *what)
{
  fprintf(stderr, "c_candidate_gnc: %s\n", what);
  exit(1);
}

static void check(rcl_ret_t ret, const char *what)
{
  if (ret != RCL_RET_OK) {
    fprintf(stderr, "c_candidate_gnc: %s failed: %s\n", what, rcl_get_error_string().str);
    exit(1);
  }
}

/* At exit: a failing fini or an unacknowledged sample is not worth more than the exit itself. */
static void ignore(rcl_ret_t ret)
{
  (void)ret;
}

static int64_t wall_ns(void)
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int64_t stamp_ns(const builtin_interfaces__msg__Time *t)
{
  return (int64_t)t->sec * 1000000000LL + (int64_t)t->nanosec;
}

static void set_stamp(std_msgs__msg__Header *h, int64_t t_ns)
{
  h->stamp.sec = (int32_t)(t_ns / 1000000000LL);
  h->stamp.nanosec = (uint32_t)(t_ns % 1000000000LL);
}

/* ------------------------------------------------------------------ message kinds */
/* Every input the gnc role can have: its type support, create/destroy, and how the core uses it. */
typedef enum { USE_IMU, USE_STAR, USE_DOPPLER, USE_LASER, USE_RADAR, USE_NONE } use_t;

#define KIND(T) \
  static void *create_##T(void) { return atlas_msgs__msg__##T##__create(); } \
  static void destroy_##T(void *m) { atlas_msgs__msg__##T##__destroy((atlas_msgs__msg__##T *)m); } \
  static const rosidl_message_type_support_t *ts_##T(void) { return ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, T); }
KIND(ImuMeasurement)
KIND(StarTracker)
KIND(CraterBearings)
KIND(VisualOdometry)
KIND(HdaTarget)
KIND(Altimeter)
KIND(DopplerRadar)
KIND(LcnsMeasurement)
KIND(PropellantGauging)

typedef struct {
  const char *topic, *type;
  const rosidl_message_type_support_t *(*ts)(void);
  void *(*create)(void);
  void (*destroy)(void *);
  use_t use;
} kind_t;

#define K(topic, T, use) {topic, "atlas_msgs/msg/" #T, ts_##T, create_##T, destroy_##T, use}
static const kind_t KINDS[] = {
  K("/atlas/sen/imu", ImuMeasurement, USE_IMU),
  K("/atlas/sen/star_tracker", StarTracker, USE_STAR),
  K("/atlas/sen/craters", CraterBearings, USE_NONE),
  K("/atlas/sen/vo", VisualOdometry, USE_NONE),
  K("/atlas/sen/hda", HdaTarget, USE_NONE),
  K("/atlas/sen/radar_altimeter", Altimeter, USE_RADAR),
  K("/atlas/sen/laser_altimeter", Altimeter, USE_LASER),
  K("/atlas/sen/doppler", DopplerRadar, USE_DOPPLER),
  K("/atlas/sen/lcns", LcnsMeasurement, USE_NONE),
  K("/atlas/act/gauging", PropellantGauging, USE_NONE),
};
#define N_KINDS (sizeof(KINDS) / sizeof(KINDS[0]))

typedef union {
  cand_imu imu;
  cand_star star;
  cand_doppler doppler;
  cand_alt alt;
} record_t;

typedef struct {
  const kind_t *kind;
  rcl_subscription_t sub;
  void *msg;                 /* reused for every take */
  uint64_t received, delivered;
  record_t ring[RING];       /* received, not yet delivered (oldest at head) */
  int head, count;
} input_t;

typedef struct {
  const char *topic;
  rcl_publisher_t pub;
  const rosidl_message_type_support_t *ts;
  const char *type;
  uint64_t published;
} output_t;

typedef struct {
  int64_t t_ns;
  uint64_t index;
  unsigned due;              /* bit k: outputs[k] is due */
  int n_need;
  int need_input[VD_MAX_TOPICS];
  uint64_t need_count[VD_MAX_TOPICS];
} pending_t;

typedef struct {
  const char *module;
  rcl_context_t ctx;
  rcl_node_t node;
  vehicle_data vd;
  cand_core core;
  input_t *inputs;
  int n_inputs;
  output_t outputs[8];       /* the role's outputs, then /atlas/events, Done, Register */
  int n_out;                 /* outputs published in steps, /atlas/events included */
  output_t done, reg;
  rcl_subscription_t sub_step;
  atlas_msgs__msg__Step *step_msg;
  json_value *expect;
  pending_t pending[MAX_PENDING];
  int p_head, p_count;
  int stepped, exit_now;
  atlas_msgs__msg__Register *reg_msg;
  atlas_msgs__msg__Done *done_msg;
  atlas_msgs__msg__MainEngineCommand *me_msg;
  atlas_msgs__msg__RcsCommand *rcs_msg;
  atlas_msgs__msg__GncTelemetry *tel_msg;
  int misbehaved;
} node_t;

static rmw_qos_profile_t lockstep_qos(void)
{
  rmw_qos_profile_t q = rmw_qos_profile_default;
  q.history = RMW_QOS_POLICY_HISTORY_KEEP_LAST;
  q.depth = 1000;
  q.reliability = RMW_QOS_POLICY_RELIABILITY_RELIABLE;
  q.durability = RMW_QOS_POLICY_DURABILITY_VOLATILE;
  return q;
}

/* The RIHS01 type hash of a type support, as the string Register carries ("RIHS01_<64 hex>"). */
static char *type_hash_string(const rosidl_message_type_support_t *ts)
{
  char *out = NULL;
  const rosidl_type_hash_t *h = ts->get_type_hash_func(ts);
  if (rosidl_stringify_type_hash(h, rcutils_get_default_allocator(), &out) != RCUTILS_RET_OK) {
    die("rosidl_stringify_type_hash failed");
  }
  return out;
}

static void make_publisher(node_t *n, output_t *o, const char *topic, const char *type,
                           const rosidl_message_type_support_t *ts)
{
  rcl_publisher_options_t po = rcl_publisher_get_default_options();
  po.qos = lockstep_qos();
  o->pub = rcl_get_zero_initialized_publisher();
  o->topic = topic;
  o->type = type;
  o->ts = ts;
  o->published = 0;
  check(rcl_publisher_init(&o->pub, &n->node, ts, topic, &po), topic);
}

static void make_subscription(node_t *n, rcl_subscription_t *s, const char *topic,
                              const rosidl_message_type_support_t *ts)
{
  rcl_subscription_options_t so = rcl_subscription_get_default_options();
  so.qos = lockstep_qos();
  *s = rcl_get_zero_initialized_subscription();
  check(rcl_subscription_init(s, &n->node, ts, topic, &so), topic);
}

static void str_seq(rosidl_runtime_c__String__Sequence *seq, const char **items, size_t n)
{
  if (!rosidl_runtime_c__String__Sequence__init(seq, n)) {
    die("out of memory");
  }
  for (size_t k = 0; k < n; ++k) {
    rosidl_runtime_c__String__assign(&seq->data[k], items[k]);
  }
}

static void build_register(node_t *n)
{
  const char *pt[8], *py[8], *ph[8], *st[VD_MAX_TOPICS], *sy[VD_MAX_TOPICS], *sh[VD_MAX_TOPICS];
  size_t np = 0;
  for (int k = 0; k < n->n_out; ++k) {
    if (strcmp(n->outputs[k].topic, T_EVENTS) == 0) {
      continue;   /* /atlas/events is not part of a role's topics */
    }
    pt[np] = n->outputs[k].topic;
    py[np] = n->outputs[k].type;
    ph[np] = type_hash_string(n->outputs[k].ts);
    ++np;
  }
  for (int k = 0; k < n->n_inputs; ++k) {
    st[k] = n->inputs[k].kind->topic;
    sy[k] = n->inputs[k].kind->type;
    sh[k] = type_hash_string(n->inputs[k].kind->ts());
  }
  atlas_msgs__msg__Register *r = n->reg_msg = atlas_msgs__msg__Register__create();
  rosidl_runtime_c__String__assign(&r->module, n->module);
  rosidl_runtime_c__String__assign(&r->protocol, PROTOCOL);
  r->pid = (int32_t)getpid();
  str_seq(&r->pub_topics, pt, np);
  str_seq(&r->pub_types, py, np);
  str_seq(&r->pub_type_hashes, ph, np);
  str_seq(&r->sub_topics, st, (size_t)n->n_inputs);
  str_seq(&r->sub_types, sy, (size_t)n->n_inputs);
  str_seq(&r->sub_type_hashes, sh, (size_t)n->n_inputs);
  rcutils_allocator_t a = rcutils_get_default_allocator();
  for (size_t k = 0; k < np; ++k) {
    a.deallocate((void *)ph[k], a.state);
  }
  for (int k = 0; k < n->n_inputs; ++k) {
    a.deallocate((void *)sh[k], a.state);
  }
}

static int output_index(const node_t *n, const char *topic)
{
  for (int k = 0; k < n->n_out; ++k) {
    if (strcmp(n->outputs[k].topic, topic) == 0) {
      return k;
    }
  }
  return -1;
}

static int input_index(const node_t *n, const char *topic)
{
  for (int k = 0; k < n->n_inputs; ++k) {
    if (strcmp(n->inputs[k].kind->topic, topic) == 0) {
      return k;
    }
  }
  return -1;
}

static void setup(node_t *n)
{
  const char *path = getenv("ATLAS_VEHICLE_DATA");
  char err[400];
  n->module = getenv("ATLAS_MODULE") ? getenv("ATLAS_MODULE") : "gnc";
  if (!path) {
    die("ATLAS_VEHICLE_DATA is not set (the path of the run's vehicle data file, docs/ICD.md)");
  }
  if (vehicle_data_load(path, n->module, &n->vd, err, sizeof(err)) != 0 ||
      cand_init(&n->core, &n->vd.cfg, err, sizeof(err)) != 0) {
    die(err);
  }
  const char *expect = getenv("ATLAS_EXPECT_SUBSCRIBERS");
  n->expect = json_parse(expect ? expect : "{}", err, sizeof(err));
  if (!n->expect || n->expect->type != JSON_OBJECT) {
    die("ATLAS_EXPECT_SUBSCRIBERS is not a JSON object");
  }

  rcl_allocator_t alloc = rcl_get_default_allocator();
  rcl_init_options_t io = rcl_get_zero_initialized_init_options();
  check(rcl_init_options_init(&io, alloc), "rcl_init_options_init");
  n->ctx = rcl_get_zero_initialized_context();
  check(rcl_init(0, NULL, &io, &n->ctx), "rcl_init");   /* ROS_DOMAIN_ID from the environment */
  check(rcl_init_options_fini(&io), "rcl_init_options_fini");
  n->node = rcl_get_zero_initialized_node();
  rcl_node_options_t no = rcl_node_get_default_options();
  char name[64];
  snprintf(name, sizeof(name), "c_candidate_%s", n->module);
  check(rcl_node_init(&n->node, name, "", &n->ctx, &no), "rcl_node_init");

  /* outputs of the role (the GNC's three), then /atlas/events */
  n->n_out = 0;
  for (int k = 0; k < n->vd.n_outputs; ++k) {
    const char *t = n->vd.outputs[k];
    output_t *o = &n->outputs[n->n_out++];
    if (!strcmp(t, T_ME)) {
      make_publisher(n, o, T_ME, "atlas_msgs/msg/MainEngineCommand", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, MainEngineCommand));
    } else if (!strcmp(t, T_RCS)) {
      make_publisher(n, o, T_RCS, "atlas_msgs/msg/RcsCommand", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, RcsCommand));
    } else if (!strcmp(t, T_TEL)) {
      make_publisher(n, o, T_TEL, "atlas_msgs/msg/GncTelemetry", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, GncTelemetry));
    } else {
      snprintf(err, sizeof(err), "output %s of module %s is not one this node produces", t, n->module);
      die(err);
    }
  }
  make_publisher(n, &n->outputs[n->n_out++], T_EVENTS, "atlas_msgs/msg/Event", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, Event));
  make_publisher(n, &n->done, T_DONE, "atlas_msgs/msg/Done", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, Done));
  make_publisher(n, &n->reg, T_REGISTER, "atlas_msgs/msg/Register", ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, Register));

  /* inputs of the role, as the vehicle data lists them */
  n->inputs = calloc((size_t)n->vd.n_inputs, sizeof(input_t));
  if (!n->inputs) {
    die("out of memory");
  }
  for (int k = 0; k < n->vd.n_inputs; ++k) {
    const kind_t *kind = NULL;
    for (size_t j = 0; j < N_KINDS; ++j) {
      if (!strcmp(KINDS[j].topic, n->vd.inputs[k])) {
        kind = &KINDS[j];
      }
    }
    if (!kind) {
      snprintf(err, sizeof(err), "input %s of module %s is not one this node knows", n->vd.inputs[k], n->module);
      die(err);
    }
    input_t *in = &n->inputs[n->n_inputs++];
    in->kind = kind;
    in->msg = kind->create();
    make_subscription(n, &in->sub, kind->topic, kind->ts());
  }
  make_subscription(n, &n->sub_step, T_STEP, ROSIDL_GET_MSG_TYPE_SUPPORT(atlas_msgs, msg, Step));
  n->step_msg = atlas_msgs__msg__Step__create();

  build_register(n);
  n->me_msg = atlas_msgs__msg__MainEngineCommand__create();
  n->rcs_msg = atlas_msgs__msg__RcsCommand__create();
  n->tel_msg = atlas_msgs__msg__GncTelemetry__create();
  n->done_msg = atlas_msgs__msg__Done__create();
  /* Done lists every topic published in steps, sorted, with cumulative counts */
  const char *names[8];
  int order[8];
  for (int k = 0; k < n->n_out; ++k) {
    order[k] = k;
  }
  for (int a = 0; a < n->n_out; ++a) {
    for (int b = a + 1; b < n->n_out; ++b) {
      if (strcmp(n->outputs[order[b]].topic, n->outputs[order[a]].topic) < 0) {
        int t = order[a];
        order[a] = order[b];
        order[b] = t;
      }
    }
  }
  for (int k = 0; k < n->n_out; ++k) {
    names[k] = n->outputs[order[k]].topic;
  }
  str_seq(&n->done_msg->output_topics, names, (size_t)n->n_out);
  if (!rosidl_runtime_c__uint64__Sequence__init(&n->done_msg->published_counts, (size_t)n->n_out)) {
    die("out of memory");
  }
  rosidl_runtime_c__String__assign(&n->done_msg->module, n->module);
}

/* ------------------------------------------------------------------ matching and registering */
static int matched(node_t *n)
{
  output_t *pubs[10];
  int np = 0;
  for (int k = 0; k < n->n_out; ++k) {
    pubs[np++] = &n->outputs[k];
  }
  pubs[np++] = &n->done;
  for (int k = 0; k < np; ++k) {
    const json_value *want = json_get(n->expect, pubs[k]->topic);
    size_t count = 0;
    if (want && want->type == JSON_NUMBER) {
      check(rcl_publisher_get_subscription_count(&pubs[k]->pub, &count), "rcl_publisher_get_subscription_count");
      if ((double)count < want->number) {
        return 0;
      }
    }
  }
  for (int k = 0; k <= n->n_inputs; ++k) {
    size_t count = 0;
    rcl_subscription_t *s = k < n->n_inputs ? &n->inputs[k].sub : &n->sub_step;
    check(rcl_subscription_get_publisher_count(s, &count), "rcl_subscription_get_publisher_count");
    if (count < 1) {
      return 0;
    }
  }
  return 1;
}

/* ------------------------------------------------------------------ inputs */
static void to_record(const kind_t *kind, const void *m, record_t *r)
{
  switch (kind->use) {
    case USE_IMU: {
      const atlas_msgs__msg__ImuMeasurement *x = m;
      r->imu.t_ns = stamp_ns(&x->header.stamp);
      r->imu.valid = x->valid;
      r->imu.dt_s = x->dt_s;
      memcpy(r->imu.dtheta_B, x->dtheta_b_rad, sizeof(r->imu.dtheta_B));
      memcpy(r->imu.dv_B, x->dv_b_mps, sizeof(r->imu.dv_B));
      break;
    }
    case USE_STAR: {
      const atlas_msgs__msg__StarTracker *x = m;
      r->star.t_ns = stamp_ns(&x->header.stamp);
      r->star.valid = x->valid;
      memcpy(r->star.q_IB, x->q_ib_meas, sizeof(r->star.q_IB));
      break;
    }
    case USE_DOPPLER: {
      const atlas_msgs__msg__DopplerRadar *x = m;
      size_t nb = x->v_beam_mps.size;
      r->doppler.valid = x->valid && nb <= CAND_MAX_BEAMS && x->beam_valid.size == nb && x->beam_dir_b.size == 3 * nb;
      r->doppler.n = r->doppler.valid ? (int)nb : 0;
      for (int b = 0; b < r->doppler.n; ++b) {
        r->doppler.v_beam[b] = x->v_beam_mps.data[b];
        r->doppler.ok[b] = x->beam_valid.data[b];
        for (int k = 0; k < 3; ++k) {
          r->doppler.dir_B[b][k] = x->beam_dir_b.data[3 * b + k];
        }
      }
      break;
    }
    case USE_LASER:
    case USE_RADAR: {
      const atlas_msgs__msg__Altimeter *x = m;
      r->alt.valid = x->valid;
      r->alt.range_m = x->range_m;
      memcpy(r->alt.boresight_B, x->boresight_b, sizeof(r->alt.boresight_B));
      break;
    }
    case USE_NONE:
      break;
  }
}

static void take_inputs(node_t *n)
{
  rmw_message_info_t info;
  for (int k = 0; k < n->n_inputs; ++k) {
    input_t *in = &n->inputs[k];
    for (;;) {
      rcl_ret_t ret = rcl_take(&in->sub, in->msg, &info, NULL);
      if (ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED) {
        break;
      }
      check(ret, "rcl_take");
      ++in->received;
      if (in->kind->use == USE_NONE) {
        continue;          /* counted, not used by these laws */
      }
      if (in->count == RING) {
        die("input ring full: the master is far ahead of this node");
      }
      to_record(in->kind, in->msg, &in->ring[(in->head + in->count) % RING]);
      ++in->count;
    }
  }
}

/* ------------------------------------------------------------------ steps */
static void queue_step(node_t *n, const atlas_msgs__msg__Step *s)
{
  for (size_t i = 0; i < s->items.size; ++i) {
    const atlas_msgs__msg__StepItem *it = &s->items.data[i];
    if (strcmp(it->module.data, n->module) != 0) {
      continue;
    }
    if (n->p_count == MAX_PENDING) {
      die("step queue full");
    }
    pending_t *p = &n->pending[(n->p_head + n->p_count) % MAX_PENDING];
    memset(p, 0, sizeof(*p));
    p->t_ns = s->t_ns;
    p->index = s->index;
    for (size_t k = 0; k < it->due_outputs.size; ++k) {
      int o = output_index(n, it->due_outputs.data[k].data);
      if (o < 0) {
        char err[200];
        snprintf(err, sizeof(err), "step %llu asks for output %s, not one of this node's",
                 (unsigned long long)s->index, it->due_outputs.data[k].data);
        die(err);
      }
      p->due |= 1u << o;
    }
    for (size_t k = 0; k < it->input_topics.size && k < it->input_counts.size; ++k) {
      int in = input_index(n, it->input_topics.data[k].data);
      if (in < 0) {
        char err[200];
        snprintf(err, sizeof(err), "step %llu counts input %s, not one this node subscribes to",
                 (unsigned long long)s->index, it->input_topics.data[k].data);
        die(err);
      }
      p->need_input[p->n_need] = in;
      p->need_count[p->n_need++] = it->input_counts.data[k];
    }
    ++n->p_count;
  }
}

static void take_steps(node_t *n)
{
  rmw_message_info_t info;
  for (;;) {
    rcl_ret_t ret = rcl_take(&n->sub_step, n->step_msg, &info, NULL);
    if (ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED) {
      return;
    }
    check(ret, "rcl_take step");
    n->stepped = 1;
    if (n->step_msg->shutdown) {
      n->exit_now = 1;       /* jumps ahead of any queued Step; no Done */
      return;
    }
    queue_step(n, n->step_msg);
  }
}

static void publish(node_t *n, int o, const void *msg)
{
  check(rcl_publish(&n->outputs[o].pub, msg, NULL), n->outputs[o].topic);
  ++n->outputs[o].published;
}

static void publish_output(node_t *n, int o, int64_t t_ns)
{
  const char *t = n->outputs[o].topic;
  cand_core *c = &n->core;
  if (!strcmp(t, T_ME)) {
    set_stamp(&n->me_msg->header, t_ns);
    cand_me_command(c, n->me_msg->on, n->me_msg->throttle);
    publish(n, o, n->me_msg);
  } else if (!strcmp(t, T_RCS)) {
    set_stamp(&n->rcs_msg->header, t_ns);
    n->rcs_msg->cycle_s = c->cfg.cycle_s;
    cand_rcs_command(c, n->rcs_msg->on_time_s);
    publish(n, o, n->rcs_msg);
  } else if (!strcmp(t, T_TEL)) {
    cand_telemetry tel;
    atlas_msgs__msg__GncTelemetry *m = n->tel_msg;
    cand_telemetry_at(c, t_ns, &tel);
    set_stamp(&m->header, t_ns);
    m->mode = (uint8_t)tel.mode;
    rosidl_runtime_c__String__assign(&m->mode_name, tel.mode_name);
    m->engines_active = (uint8_t)tel.engines_active;
    memcpy(m->r_bl_l_est_m, tel.r_L, sizeof(tel.r_L));
    memcpy(m->v_bl_l_est_mps, tel.v_L, sizeof(tel.v_L));
    memcpy(m->q_lb_est, tel.q_LB, sizeof(tel.q_LB));
    memcpy(m->q_ib_est, tel.q_IB, sizeof(tel.q_IB));
    memcpy(m->r_bi_i_est_m, tel.r_I, sizeof(tel.r_I));
    memcpy(m->v_bi_i_est_mps, tel.v_I, sizeof(tel.v_I));
    m->mass_est_kg = tel.mass_kg;
    memcpy(m->v_ref_l_mps, tel.v_ref_L, sizeof(tel.v_ref_L));
    memcpy(m->thrust_ff_b_n, tel.thrust_B, sizeof(tel.thrust_B));
    memcpy(m->torque_ff_b_nm, tel.torque_B, sizeof(tel.torque_B));
    publish(n, o, m);      /* r_target_l_m stays zero: the target is the site */
  }
}

static void run_step(node_t *n, const pending_t *p)
{
  int64_t t0 = wall_ns();
  static cand_imu imu[RING];
  static cand_star star[RING];
  static cand_doppler dop[RING];
  static cand_alt laser[RING], radar[RING];
  cand_inbox box = {imu, 0, star, 0, dop, 0, laser, 0, radar, 0};
  for (int k = 0; k < p->n_need; ++k) {
    input_t *in = &n->inputs[p->need_input[k]];
    uint64_t due = p->need_count[k] > in->delivered ? p->need_count[k] - in->delivered : 0;
    for (uint64_t j = 0; j < due; ++j) {
      if (in->kind->use != USE_NONE) {
        record_t *r = &in->ring[in->head];
        in->head = (in->head + 1) % RING;
        --in->count;
        switch (in->kind->use) {
          case USE_IMU: imu[box.n_imu++] = r->imu; break;
          case USE_STAR: star[box.n_star++] = r->star; break;
          case USE_DOPPLER: dop[box.n_doppler++] = r->doppler; break;
          case USE_LASER: laser[box.n_laser++] = r->alt; break;
          case USE_RADAR: radar[box.n_radar++] = r->alt; break;
          case USE_NONE: break;
        }
      }
    }
    if (p->need_count[k] > in->delivered) {
      in->delivered = p->need_count[k];
    }
  }
  cand_step(&n->core, p->t_ns, &box);
  for (int o = 0; o < n->n_out; ++o) {
    if (p->due & (1u << o)) {
      publish_output(n, o, p->t_ns);
    }
  }
#if MISBEHAVE_EXTRA
  int me = output_index(n, T_ME);
  if (!n->misbehaved && p->index >= 40 && me >= 0 && (p->due & (1u << me))) {
    publish_output(n, me, p->t_ns);   /* the breach: one message beyond the due one */
    n->misbehaved = 1;
    fprintf(stderr, "c_candidate_gnc: MISBEHAVE=extra: a second %s at step %llu\n", T_ME,
            (unsigned long long)p->index);
  }
#endif
  atlas_msgs__msg__Done *d = n->done_msg;
  set_stamp(&d->header, p->t_ns);
  d->index = p->index;
  d->t_ns = p->t_ns;
  for (size_t k = 0; k < d->output_topics.size; ++k) {
    d->published_counts.data[k] = n->outputs[output_index(n, d->output_topics.data[k].data)].published;
  }
  d->compute_ns = wall_ns() - t0;
  check(rcl_publish(&n->done.pub, d, NULL), T_DONE);
}

static void try_steps(node_t *n)
{
  while (n->p_count > 0 && !n->exit_now) {
    pending_t *p = &n->pending[n->p_head];
    for (int k = 0; k < p->n_need; ++k) {
      if (n->inputs[p->need_input[k]].received < p->need_count[k]) {
        return;             /* wait for the due inputs */
      }
    }
    run_step(n, p);
    n->p_head = (n->p_head + 1) % MAX_PENDING;
    --n->p_count;
  }
}

/* ------------------------------------------------------------------ main */
int main(void)
{
  static node_t n;
  struct sigaction sa;
  memset(&sa, 0, sizeof(sa));
  sa.sa_handler = on_signal;
  sigaction(SIGTERM, &sa, NULL);
  sigaction(SIGINT, &sa, NULL);
  setvbuf(stdout, NULL, _IOLBF, 0);
  setup(&n);
  fprintf(stderr, "c_candidate_gnc: module %s, %d inputs, %d outputs%s\n", n.module, n.n_inputs, n.n_out - 1,
          MISBEHAVE_EXTRA ? " (MISBEHAVE=extra build)" : "");

  rcl_wait_set_t ws = rcl_get_zero_initialized_wait_set();
  check(rcl_wait_set_init(&ws, (size_t)n.n_inputs + 1, 0, 0, 0, 0, 0, &n.ctx, rcl_get_default_allocator()),
        "rcl_wait_set_init");
  int64_t last_reg = 0;
  while (!g_stop && !n.exit_now) {
    check(rcl_wait_set_clear(&ws), "rcl_wait_set_clear");
    for (int k = 0; k < n.n_inputs; ++k) {
      check(rcl_wait_set_add_subscription(&ws, &n.inputs[k].sub, NULL), "rcl_wait_set_add_subscription");
    }
    check(rcl_wait_set_add_subscription(&ws, &n.sub_step, NULL), "rcl_wait_set_add_subscription");
    rcl_ret_t ret = rcl_wait(&ws, n.stepped ? 200000000LL : 20000000LL);
    if (ret != RCL_RET_OK && ret != RCL_RET_TIMEOUT) {
      if (g_stop) {
        break;
      }
      check(ret, "rcl_wait");
    }
    take_inputs(&n);
    take_steps(&n);
    try_steps(&n);
    if (!n.stepped && wall_ns() - last_reg >= 200000000LL && matched(&n)) {
      check(rcl_publish(&n.reg.pub, n.reg_msg, NULL), T_REGISTER);
      last_reg = wall_ns();
    }
  }
  /* the last outputs must reach the recorder before this process goes */
  for (int k = 0; k < n.n_out; ++k) {
    ignore(rcl_publisher_wait_for_all_acked(&n.outputs[k].pub, 2000000000LL));
  }
  ignore(rcl_publisher_wait_for_all_acked(&n.done.pub, 2000000000LL));
  rcl_reset_error();
  check(rcl_wait_set_fini(&ws), "rcl_wait_set_fini");
  for (int k = 0; k < n.n_inputs; ++k) {
    ignore(rcl_subscription_fini(&n.inputs[k].sub, &n.node));
    n.inputs[k].kind->destroy(n.inputs[k].msg);
  }
  ignore(rcl_subscription_fini(&n.sub_step, &n.node));
  for (int k = 0; k < n.n_out; ++k) {
    ignore(rcl_publisher_fini(&n.outputs[k].pub, &n.node));
  }
  ignore(rcl_publisher_fini(&n.done.pub, &n.node));
  ignore(rcl_publisher_fini(&n.reg.pub, &n.node));
  atlas_msgs__msg__Step__destroy(n.step_msg);
  atlas_msgs__msg__Register__destroy(n.reg_msg);
  atlas_msgs__msg__Done__destroy(n.done_msg);
  atlas_msgs__msg__MainEngineCommand__destroy(n.me_msg);
  atlas_msgs__msg__RcsCommand__destroy(n.rcs_msg);
  atlas_msgs__msg__GncTelemetry__destroy(n.tel_msg);
  json_free(n.expect);
  ignore(rcl_node_fini(&n.node));
  ignore(rcl_shutdown(&n.ctx));
  ignore(rcl_context_fini(&n.ctx));
  rcl_reset_error();
  return 0;
}
