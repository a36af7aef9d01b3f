/* energyopt's FMU core (docs/fmu.md), shared by the FMI 2.0 and 3.0 layers (fmi2.c, fmi3.c). Around the
 * closed-loop step's kernels (energyopt's sim/lanes.py writes them, the same arithmetic as `energyopt simulate`):
 * the drive's CSP interpolation of the setpoints (motion/setpoints.py's, two bus cycles behind for cubic, one for
 * linear), the step's reference channels, the outputs. No Python at run time. The model's constants come before
 * this text (source.py). */

#include <stdio.h>
#include <stdlib.h>
#include <stdarg.h>
#include <stdbool.h>

#ifdef _WIN32
#define FMI_EXPORT __declspec(dllexport)
#else
#define FMI_EXPORT __attribute__((visibility("default")))
#endif

/* the variables' kinds K_* are source.py's (before this text, with the tables that use them) */
enum { PHASE_INSTANTIATED, PHASE_INITIALISING, PHASE_STEPPING, PHASE_TERMINATED, PHASE_ERROR };
/* everything a rewind restores (fmi2GetFMUstate, serialisation): plain numbers, no pointers */
typedef struct {
  long magic;
  int phase;
  double x[N_AXES * NSTATE], xb[N_BUSES * NBSTATE], pm[NPM], pb[NPB];
  double setpoint[N_AXES], enable[N_AXES];
  double stream[N_AXES][8], first[N_AXES];     /* the stream's last eight setpoints (index j at j & 7), its first */
  long newest;                                /* the newest setpoint's index in the stream (-1: none yet) */
  long cycle, bus_cycles;                     /* controller cycles and bus cycles done */
  double start_time, time;
  double y[NY];
  double step_net[N_AXES], step_grid[N_BUSES], step_chopper[N_BUSES];    /* the energies a step ago */
  double power[N_AXES], supply_power[N_BUSES], chopper_power[N_BUSES], supply_current[N_BUSES];
  double command[N_AXES];
  double faulted[N_AXES];
} Core;

#define MAGIC 0x656f666d75L   /* "eofmu" */

static void defaults(Core* c) {
  memset(c, 0, sizeof *c);
  c->magic = MAGIC;
  c->phase = PHASE_INSTANTIATED;
  memcpy(c->x, X0, sizeof c->x);
  memcpy(c->xb, XB0, sizeof c->xb);
  memcpy(c->pm, PM0, sizeof c->pm);
  memcpy(c->pb, PB0, sizeof c->pb);
  for (int i = 0; i < N_AXES; ++i) { c->setpoint[i] = SETPOINT0[i]; c->enable[i] = 1.0; c->command[i] = SETPOINT0[i]; }
  c->newest = -1;
  c->start_time = START_TIME;
}

/* the stream's setpoint j of axis i (before its first: the first) */
static double stream_at(const Core* c, int i, long j) {
  if (j <= 0) return c->first[i];
  return c->stream[i][j & 7];
}

/* the drive's interpolated position, velocity, acceleration of axis i at controller cycle m (Stream.sample) */
static void interpolate(const Core* c, int i, long m, double* pos, double* vel, double* acc) {
  const double t = (double)m * H;
  if (c->newest < 0 || t < c->start_time - 1e-12) { *pos = c->setpoint[i]; *vel = 0.0; *acc = 0.0; return; }
  const double T = BUS;
  double s = ((t - c->start_time) - LATENCY) / T;
  const double last = (double)c->newest;
  if (s < 0.0) s = 0.0;
  if (s > last) s = last;
  if (c->newest == 0) { *pos = c->first[i]; *vel = 0.0; *acc = 0.0; return; }
  long k = (long)floor(s);
  if (k > c->newest - 1) k = c->newest - 1;
  const double u = s - (double)k;
  const double p0 = stream_at(c, i, k), p1 = stream_at(c, i, k + 1);
#if CUBIC
  const double m0 = k == 0 ? p1 - p0 : 0.5 * (p1 - stream_at(c, i, k - 1));
  const double m1 = k + 1 >= c->newest ? p1 - p0 : 0.5 * (stream_at(c, i, k + 2) - p0);
  const double u2 = u * u, u3 = u * u * u;
  *pos = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1;
  *vel = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1) / T;
  *acc = ((12 * u - 6) * p0 + (6 * u - 4) * m0 + (-12 * u + 6) * p1 + (6 * u - 2) * m1) / (T * T);
#else
  *pos = p0 + u * (p1 - p0);
  *vel = (p1 - p0) / T;
  *acc = 0.0;
#endif
}

/* the step's reference channels of controller cycle m: r[i + N * channel] */
static void reference(const Core* c, long m, double* r) {
  const double t = (double)m * H;
  for (int i = 0; i < N_AXES; ++i) {
    interpolate(c, i, m, &r[i], &r[i + N_AXES], &r[i + 2 * N_AXES]);
    r[i + 3 * N_AXES] = t >= c->start_time ? 1.0 : 0.0;
    r[i + 4 * N_AXES] = c->enable[i];
  }
}

/* one simulation step: the mechanics, then SUBSTEPS controller cycles (closed_loop.StepBuilder.build) */
static void step_once(Core* c) {
  const double h = H;
  const double* margs[3] = {c->x, c->pm, &h};
  MECHANICS_DECLARATIONS
  double* mres[N_MECHANICS] = {MECHANICS_RESULTS};
  energyopt_lanes_mechanics(margs, mres);
  for (int s = 0; s < SUBSTEPS; ++s) {
    const double sd = (double)s;
    double r[N_AXES * NREF], xn[N_AXES * NSTATE], xbn[N_BUSES * NBSTATE];
    reference(c, c->cycle, r);
    const double* cargs[7 + N_MECHANICS + 1] = {c->x, c->xb, r, c->pm, c->pb, MEMBERSHIP, &h, MECHANICS_RESULTS, &sd};
    double* cres[3] = {xn, xbn, c->y};
    energyopt_lanes_cycle(cargs, cres);
    memcpy(c->x, xn, sizeof xn);
    memcpy(c->xb, xbn, sizeof xbn);
    c->cycle += 1;
  }
}

static double net_energy(const Core* c, int i) {
  return c->x[i + N_AXES * S_E_CONSUMED] - c->x[i + N_AXES * S_E_RECOVERED];
}

static double grid_energy(const Core* c, int b) {
  return c->xb[b + N_BUSES * BS_E_IMPORT] - c->xb[b + N_BUSES * BS_E_EXPORT];
}

/* the outputs after a step (result.py's rows): means over that step, the supply current at its end */
static void outputs(Core* c, int stepped) {
  double load[N_BUSES], voltage[N_BUSES];
  for (int i = 0; i < N_AXES; ++i) {
    const double net = net_energy(c, i);
    if (stepped) c->power[i] = (net - c->step_net[i]) / STEP;
    c->step_net[i] = net;
    double v, a;
    interpolate(c, i, c->cycle, &c->command[i], &v, &a);
  }
  for (int b = 0; b < N_BUSES; ++b) {
    const double grid = grid_energy(c, b), chopper = c->xb[b + N_BUSES * BS_E_CHOPPER];
    if (stepped) {
      c->supply_power[b] = (grid - c->step_grid[b]) / STEP;
      c->chopper_power[b] = (chopper - c->step_chopper[b]) / STEP;
    }
    c->step_grid[b] = grid;
    c->step_chopper[b] = chopper;
    voltage[b] = c->xb[b + N_BUSES * BS_VOLTAGE];
    load[b] = c->chopper_power[b] + c->pb[PB_STANDBY + NBP * b];
    for (int i = 0; i < N_AXES; ++i) load[b] += MEMBERSHIP[b + N_BUSES * i] * c->power[i];
  }
  const double* sargs[3] = {voltage, load, c->pb};
  double* sres[1] = {c->supply_current};
  energyopt_supply_current(sargs, sres);
}

static double real_value(const Core* c, int kind, int index) {
  switch (kind) {
    case K_SETPOINT: return c->setpoint[index];
    case K_X: return c->x[index];
    case K_XB: return c->xb[index];
    case K_TORQUE: return c->phase == PHASE_STEPPING && c->cycle > 0 ? c->y[index]
                          : c->x[index + N_AXES * S_I] * c->pm[P_TORQUE_CONSTANT + NP * index];
    case K_POWER: return c->power[index];
    case K_FOLLOWING: {
      const int i = index;
      if (c->x[i + N_AXES * S_DRIVE_STATE] == 3.0) return 0.0;
      return c->command[i] - c->x[i + N_AXES * S_Q];
    }
    case K_SUPPLY_CURRENT: return c->supply_current[index];
    case K_SUPPLY_POWER: return c->supply_power[index];
    case K_CHOPPER_POWER: return c->chopper_power[index];
    case K_GRID_ENERGY: return grid_energy(c, index);
    case K_START_TIME: return c->start_time;
    case K_PM: return c->pm[index];
    case K_PB: return c->pb[index];
  }
  return NAN;
}

/* record the setpoints of bus cycle `index` (the stream begins at start_time) */
static void take_setpoints(Core* c, long index) {
  const long j = index - (long)floor(c->start_time / BUS + 0.5);
  if (j < 0) return;
  for (int i = 0; i < N_AXES; ++i) {
    if (j == 0) c->first[i] = c->setpoint[i];
    c->stream[i][j & 7] = c->setpoint[i];
  }
  c->newest = j;
}

/* one communication step of `size` [s] from `now`: 0 done, 1 done with a new fault (message), 3 refused or failed
 * (message) */
static int core_step(Core* c, double now, double size, char* message, size_t length) {
  if (c->phase != PHASE_STEPPING) { snprintf(message, length, "doStep outside the stepping phase"); return 3; }
  const double cycles = size / BUS;
  const long whole = (long)floor(cycles + 0.5);
  if (!(size > 0.0) || whole < 1 || fabs(cycles - (double)whole) > 1e-9 * (double)whole) {
    snprintf(message, length, "the communication step is %g s; allowed: a whole number of bus cycles of %g s", size, BUS);
    return 3;
  }
  if (fabs(now - c->time) > 1e-9 * (1.0 + fabs(now))) {
    snprintf(message, length, "the communication point is %.9g s, the FMU is at %.9g s", now, c->time);
    return 3;
  }
  int status = 0;
  for (long k = 0; k < whole; ++k) {
    take_setpoints(c, c->bus_cycles);
    for (int s = 0; s < STEPS_PER_BUS; ++s) {
      step_once(c);
      outputs(c, 1);
    }
    c->bus_cycles += 1;
  }
  c->time = (double)c->bus_cycles * BUS;
  message[0] = 0;
  for (int i = 0; i < N_AXES; ++i) {
    const double code = c->x[i + N_AXES * S_FAULT_CODE];
    if (code > 0.0 && c->faulted[i] == 0.0) {
      c->faulted[i] = code;
      snprintf(message, length, "axis %s: fault %d (%s) at %.4f s", AXIS_NAMES[i], (int)code,
               FAULT_NAMES[(int)code < 9 ? (int)code : 0], c->time);
      status = 1;
    }
  }
  for (int j = 0; j < N_AXES * NSTATE; ++j) if (!isfinite(c->x[j])) {
    c->phase = PHASE_ERROR;
    snprintf(message, length, "the step's state is not finite at %.6f s", c->time);
    return 3;
  }
  return status;
}

/* initialisation ends: 0, or 3 with a message (a start time that is not a whole number of bus cycles) */
static int core_exit_initialisation(Core* c, char* message, size_t length) {
  if (c->phase != PHASE_INITIALISING) { snprintf(message, length, "exit initialisation outside it"); return 3; }
  const double k = c->start_time / BUS;
  if (!(c->start_time >= 0.0) || fabs(k - floor(k + 0.5)) > 1e-9) {
    snprintf(message, length, "start_time_s is %g s; allowed: a whole number of bus cycles of %g s, >= 0",
             c->start_time, BUS);
    return 3;
  }
  for (int b = 0; b < N_BUSES; ++b) {        /* a capacitance set: the step's reciprocal and the supply's gain */
    const double C = c->pb[PB_CAPACITANCE + NBP * b], C0 = PB0[PB_CAPACITANCE + NBP * b];
    if (!(C > 0.0)) {
      snprintf(message, length, "%s.capacitance_f is %g F; allowed: > 0", LINK_NAMES[b], C);
      return 3;
    }
    c->pb[PB_INVERSE_CAPACITANCE + NBP * b] = C == C0 ? PB0[PB_INVERSE_CAPACITANCE + NBP * b] : 1.0 / C;
    c->pb[PB_VOLTAGE_GAIN + NBP * b] = PB0[PB_VOLTAGE_GAIN + NBP * b] * (C / C0);
  }
  c->phase = PHASE_STEPPING;
  outputs(c, 0);
  return 0;
}

/* set the Real with the per-type index `vr`: 0, or 3 with a message */
static int core_set_real(Core* c, unsigned int vr, double value, char* message, size_t length) {
  if (vr >= N_REALS) { snprintf(message, length, "no Real with value reference %u", vr); return 3; }
  const int kind = REAL_KIND[vr], index = REAL_INDEX[vr];
  if (!isfinite(value)) { snprintf(message, length, "%s is %g; allowed: a finite number", REAL_NAMES[vr], value); return 3; }
  if (kind == K_SETPOINT) { c->setpoint[index] = value; return 0; }
  if (kind != K_START_TIME && kind != K_PM && kind != K_PB) {
    snprintf(message, length, "%s is an output; allowed: inputs and parameters", REAL_NAMES[vr]);
    return 3;
  }
  if (c->phase != PHASE_INSTANTIATED && c->phase != PHASE_INITIALISING) {
    snprintf(message, length, "%s is fixed after initialisation", REAL_NAMES[vr]);
    return 3;
  }
  if (kind == K_START_TIME) c->start_time = value;
  else if (kind == K_PM) c->pm[index] = value;
  else c->pb[index] = value;
  return 0;
}

/* the FMU state (a copy of the core: numbers only) for FMI's get/set/serialise calls of both layers: 0 done,
 * 3 refused (message) */
static int core_get_state(const Core* c, void** state) {
  Core* copy = *state ? (Core*)*state : (Core*)malloc(sizeof(Core));
  if (!copy) return 3;
  *copy = *c;
  *state = copy;
  return 0;
}

static int core_set_state(Core* c, const void* state) {
  if (!state || ((const Core*)state)->magic != MAGIC) return 3;
  *c = *(const Core*)state;
  return 0;
}

static void core_free_state(void** state) {
  if (state && *state) { free(*state); *state = NULL; }
}

/* a serialised state: this FMU's GUID, then the core */
#define SERIALISED_SIZE (sizeof(Core) + sizeof(GUID))

static int core_serialise(const void* state, unsigned char* bytes, size_t size) {
  if (!state || size < SERIALISED_SIZE) return 3;
  memcpy(bytes, GUID, sizeof(GUID));
  memcpy(bytes + sizeof(GUID), state, sizeof(Core));
  return 0;
}

static int core_deserialise(const unsigned char* bytes, size_t size, void** state, char* message, size_t length) {
  if (size != SERIALISED_SIZE || memcmp(bytes, GUID, sizeof(GUID)) != 0) {
    snprintf(message, length, "the serialised state is not one of this FMU's");
    return 3;
  }
  Core* copy = *state ? (Core*)*state : (Core*)malloc(sizeof(Core));      /* a previous state is re-used */
  if (!copy) return 3;
  memcpy(copy, bytes + sizeof(GUID), sizeof(Core));
  if (copy->magic != MAGIC) {
    if (!*state) free(copy);
    snprintf(message, length, "the serialised state is damaged");
    return 3;
  }
  *state = copy;
  return 0;
}
