/* energyopt's FMI 2.0 co-simulation layer (docs/fmu.md). Around the closed-loop step's kernels (energyopt's
 * sim/lanes.py writes them, the same arithmetic as `energyopt simulate`): the drive's CSP interpolation of the
 * setpoints (motion/setpoints.py's, two bus cycles behind for cubic, one for linear), the step's reference
 * channels, the outputs, the FMI calls. No Python at run time. The model's constants come before this text
 * (source.py). */

#include <stdio.h>
#include <stdlib.h>
#include <stdarg.h>

/* FMI 2.0's types and the co-simulation calls' signatures, as the standard's headers define them */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
  fmi2CallbackLogger logger;
  fmi2CallbackAllocateMemory allocateMemory;
  fmi2CallbackFreeMemory freeMemory;
  fmi2StepFinished stepFinished;
  fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#ifdef _WIN32
#define FMI2_EXPORT __declspec(dllexport)
#else
#define FMI2_EXPORT __attribute__((visibility("default")))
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

typedef struct {
  Core core;
  fmi2CallbackFunctions callbacks;
  char name[128];
  int logging;
} Instance;

#define MAGIC 0x656f666d75L   /* "eofmu" */

static void say(Instance* m, fmi2Status status, const char* category, const char* format, ...) {
  char text[512];
  va_list args;
  if (!m || !m->callbacks.logger) return;
  if (status == fmi2OK && !m->logging) return;
  va_start(args, format);
  vsnprintf(text, sizeof text, format, args);
  va_end(args);
  m->callbacks.logger(m->callbacks.componentEnvironment, m->name, status, category, "%s", text);
}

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

static Instance* instance(fmi2Component component, const char* call) {
  Instance* m = (Instance*)component;
  if (!m || m->core.magic != MAGIC) return NULL;
  (void)call;
  return m;
}

#define CHECK(call) Instance* m = instance(c, call); if (!m) return fmi2Error; \
  if (m->core.phase == PHASE_ERROR) { say(m, fmi2Error, "logStatusError", "%s: the instance is in its error state", call); return fmi2Error; }

FMI2_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
  CHECK("fmi2SetDebugLogging");
  (void)n; (void)categories;
  m->logging = on ? 1 : 0;
  return fmi2OK;
}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                                          const fmi2CallbackFunctions* callbacks, fmi2Boolean visible,
                                          fmi2Boolean logging) {
  (void)location; (void)visible;
  Instance scratch;
  memset(&scratch, 0, sizeof scratch);
  if (callbacks) scratch.callbacks = *callbacks;
  snprintf(scratch.name, sizeof scratch.name, "%s", name ? name : "energyopt");
  if (type != fmi2CoSimulation) { say(&scratch, fmi2Error, "logStatusError", "only co-simulation is provided"); return NULL; }
  if (!guid || strcmp(guid, GUID) != 0) {
    say(&scratch, fmi2Error, "logStatusError", "the GUID %s is not this FMU's (%s)", guid ? guid : "(none)", GUID);
    return NULL;
  }
  Instance* m = (Instance*)calloc(1, sizeof(Instance));
  if (!m) return NULL;
  *m = scratch;
  m->logging = logging ? 1 : 0;
  defaults(&m->core);
  return m;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
  Instance* m = instance(c, "fmi2FreeInstance");
  if (!m) return;
  m->core.magic = 0;
  free(m);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                                           fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
  CHECK("fmi2SetupExperiment");
  (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
  if (m->core.phase != PHASE_INSTANTIATED) return fmi2Error;
  if (start != 0.0) {
    say(m, fmi2Error, "logStatusError", "the start time is %g s; allowed: 0 (the drives start where the study does)", start);
    return fmi2Error;
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  CHECK("fmi2EnterInitializationMode");
  if (m->core.phase != PHASE_INSTANTIATED) return fmi2Error;
  m->core.phase = PHASE_INITIALISING;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  CHECK("fmi2ExitInitializationMode");
  if (m->core.phase != PHASE_INITIALISING) return fmi2Error;
  const double k = m->core.start_time / BUS;
  if (!(m->core.start_time >= 0.0) || fabs(k - floor(k + 0.5)) > 1e-9) {
    say(m, fmi2Error, "logStatusError", "start_time_s is %g s; allowed: a whole number of bus cycles of %g s, >= 0",
        m->core.start_time, BUS);
    return fmi2Error;
  }
  m->core.phase = PHASE_STEPPING;
  outputs(&m->core, 0);
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
  CHECK("fmi2Terminate");
  m->core.phase = PHASE_TERMINATED;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
  Instance* m = instance(c, "fmi2Reset");
  if (!m) return fmi2Error;
  defaults(&m->core);
  return fmi2OK;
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

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real now, fmi2Real size, fmi2Boolean no_prior) {
  CHECK("fmi2DoStep");
  (void)no_prior;
  if (m->core.phase != PHASE_STEPPING) {
    say(m, fmi2Error, "logStatusError", "fmi2DoStep outside the stepping phase");
    return fmi2Error;
  }
  const double cycles = size / BUS;
  const long whole = (long)floor(cycles + 0.5);
  if (!(size > 0.0) || whole < 1 || fabs(cycles - (double)whole) > 1e-9 * (double)whole) {
    say(m, fmi2Error, "logStatusError", "the communication step is %g s; allowed: a whole number of bus cycles "
        "of %g s", size, BUS);
    return fmi2Error;
  }
  if (fabs(now - m->core.time) > 1e-9 * (1.0 + fabs(now))) {
    say(m, fmi2Error, "logStatusError", "the communication point is %.9g s, the FMU is at %.9g s", now, m->core.time);
    return fmi2Error;
  }
  fmi2Status status = fmi2OK;
  for (long k = 0; k < whole; ++k) {
    take_setpoints(&m->core, m->core.bus_cycles);
    for (int s = 0; s < STEPS_PER_BUS; ++s) {
      step_once(&m->core);
      outputs(&m->core, 1);
    }
    m->core.bus_cycles += 1;
  }
  m->core.time = (double)m->core.bus_cycles * BUS;
  for (int i = 0; i < N_AXES; ++i) {
    const double code = m->core.x[i + N_AXES * S_FAULT_CODE];
    if (code > 0.0 && m->core.faulted[i] == 0.0) {
      m->core.faulted[i] = code;
      say(m, fmi2Warning, "logEvents", "axis %s: fault %d (%s) at %.4f s", AXIS_NAMES[i], (int)code,
          FAULT_NAMES[(int)code < 9 ? (int)code : 0], m->core.time);
      status = fmi2Warning;
    }
  }
  for (int j = 0; j < N_AXES * NSTATE; ++j) if (!isfinite(m->core.x[j])) {
    m->core.phase = PHASE_ERROR;
    say(m, fmi2Error, "logStatusError", "the step's state is not finite at %.6f s", m->core.time);
    return fmi2Error;
  }
  return status;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { CHECK("fmi2CancelStep"); return fmi2Error; }

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
  CHECK("fmi2GetReal");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= N_REALS) { say(m, fmi2Error, "logStatusError", "no Real with value reference %u", vr[k]); return fmi2Error; }
    value[k] = real_value(&m->core, REAL_KIND[vr[k]], REAL_INDEX[vr[k]]);
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
  CHECK("fmi2GetInteger");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= N_INTEGERS) { say(m, fmi2Error, "logStatusError", "no Integer with value reference %u", vr[k]); return fmi2Error; }
    value[k] = (fmi2Integer)m->core.x[INTEGER_INDEX[vr[k]]];
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
  CHECK("fmi2GetBoolean");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= N_AXES) { say(m, fmi2Error, "logStatusError", "no Boolean with value reference %u", vr[k]); return fmi2Error; }
    value[k] = m->core.enable[vr[k]] > 0.5 ? fmi2True : fmi2False;
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
  CHECK("fmi2GetString");
  (void)vr; (void)value;
  return n == 0 ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
  CHECK("fmi2SetReal");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= N_REALS) { say(m, fmi2Error, "logStatusError", "no Real with value reference %u", vr[k]); return fmi2Error; }
    const int kind = REAL_KIND[vr[k]], index = REAL_INDEX[vr[k]];
    if (!isfinite(value[k])) {
      say(m, fmi2Error, "logStatusError", "%s is %g; allowed: a finite number", REAL_NAMES[vr[k]], value[k]);
      return fmi2Error;
    }
    if (kind == K_SETPOINT) { m->core.setpoint[index] = value[k]; continue; }
    if (kind != K_START_TIME && kind != K_PM && kind != K_PB) {
      say(m, fmi2Error, "logStatusError", "%s is an output; allowed: inputs and parameters", REAL_NAMES[vr[k]]);
      return fmi2Error;
    }
    if (m->core.phase != PHASE_INSTANTIATED && m->core.phase != PHASE_INITIALISING) {
      say(m, fmi2Error, "logStatusError", "%s is fixed after initialisation", REAL_NAMES[vr[k]]);
      return fmi2Error;
    }
    if (kind == K_START_TIME) m->core.start_time = value[k];
    else if (kind == K_PM) m->core.pm[index] = value[k];
    else m->core.pb[index] = value[k];
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
  CHECK("fmi2SetInteger");
  (void)vr; (void)value;
  if (n) say(m, fmi2Error, "logStatusError", "the Integers are outputs; allowed: inputs and parameters");
  return n == 0 ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
  CHECK("fmi2SetBoolean");
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] >= N_AXES) { say(m, fmi2Error, "logStatusError", "no Boolean with value reference %u", vr[k]); return fmi2Error; }
    m->core.enable[vr[k]] = value[k] ? 1.0 : 0.0;
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
  CHECK("fmi2SetString");
  (void)vr; (void)value;
  return n == 0 ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* state) {
  CHECK("fmi2GetFMUstate");
  Core* copy = *state ? (Core*)*state : (Core*)malloc(sizeof(Core));
  if (!copy) return fmi2Error;
  *copy = m->core;
  *state = copy;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
  Instance* m = instance(c, "fmi2SetFMUstate");
  if (!m || !state || ((Core*)state)->magic != MAGIC) return fmi2Error;
  m->core = *(Core*)state;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
  (void)c;
  if (state && *state) { free(*state); *state = NULL; }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
  (void)c; (void)state;
  *size = sizeof(Core) + sizeof(GUID);
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
  Instance* m = instance(c, "fmi2SerializeFMUstate");
  if (!m || !state || size < sizeof(Core) + sizeof(GUID)) return fmi2Error;
  memcpy(bytes, GUID, sizeof(GUID));
  memcpy(bytes + sizeof(GUID), state, sizeof(Core));
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state) {
  Instance* m = instance(c, "fmi2DeSerializeFMUstate");
  if (!m) return fmi2Error;
  if (size != sizeof(Core) + sizeof(GUID) || memcmp(bytes, GUID, sizeof(GUID)) != 0) {
    say(m, fmi2Error, "logStatusError", "the serialised state is not one of this FMU's");
    return fmi2Error;
  }
  Core* copy = *state ? (Core*)*state : (Core*)malloc(sizeof(Core));      /* a previous state is re-used */
  if (!copy) return fmi2Error;
  memcpy(copy, bytes + sizeof(GUID), sizeof(Core));
  if (copy->magic != MAGIC) { if (!*state) free(copy); return fmi2Error; }
  *state = copy;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                                    fmi2Real dz[]) {
  (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[], const fmi2Real value[]) {
  (void)c; (void)vr; (void)order; (void)value;
  return n == 0 ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[], fmi2Real value[]) {
  (void)c; (void)vr; (void)order; (void)value;
  return n == 0 ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  (void)c; (void)s; *value = fmi2OK; return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  CHECK("fmi2GetRealStatus");
  if (s != fmi2LastSuccessfulTime) return fmi2Discard;
  *value = m->core.time;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
  (void)c; (void)s;
  *value = fmi2False;
  return s == fmi2Terminated ? fmi2OK : fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
  (void)c; (void)s; (void)value; return fmi2Discard;
}
