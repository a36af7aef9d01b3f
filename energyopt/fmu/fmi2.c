/* energyopt's FMI 2.0 co-simulation layer (docs/fmu.md) over the FMU's core (core.c, before this text). */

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

#define FMI2_EXPORT FMI_EXPORT

typedef struct {
  Core core;
  fmi2CallbackFunctions callbacks;
  char name[128];
  int logging;
} Instance;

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

static Instance* instance(fmi2Component component) {
  Instance* m = (Instance*)component;
  return m && m->core.magic == MAGIC ? m : NULL;
}

#define CHECK(call) Instance* m = instance(c); if (!m) return fmi2Error; \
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
  Instance* m = instance(c);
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
  char message[256];
  if (core_exit_initialisation(&m->core, message, sizeof message)) {
    say(m, fmi2Error, "logStatusError", "%s", message);
    return fmi2Error;
  }
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
  CHECK("fmi2Terminate");
  m->core.phase = PHASE_TERMINATED;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
  Instance* m = instance(c);
  if (!m) return fmi2Error;
  defaults(&m->core);
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real now, fmi2Real size, fmi2Boolean no_prior) {
  CHECK("fmi2DoStep");
  (void)no_prior;
  char message[256];
  const int done = core_step(&m->core, now, size, message, sizeof message);
  if (done == 3) { say(m, fmi2Error, "logStatusError", "%s", message); return fmi2Error; }
  if (done == 1) { say(m, fmi2Warning, "logEvents", "%s", message); return fmi2Warning; }
  return fmi2OK;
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
  char message[256];
  for (size_t k = 0; k < n; ++k)
    if (core_set_real(&m->core, vr[k], value[k], message, sizeof message)) {
      say(m, fmi2Error, "logStatusError", "%s", message);
      return fmi2Error;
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
  return core_get_state(&m->core, state) ? fmi2Error : fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
  Instance* m = instance(c);
  return m && !core_set_state(&m->core, state) ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* state) {
  (void)c;
  core_free_state(state);
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t* size) {
  (void)c; (void)state;
  *size = SERIALISED_SIZE;
  return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
  Instance* m = instance(c);
  return m && !core_serialise(state, (unsigned char*)bytes, size) ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state) {
  Instance* m = instance(c);
  char message[256];
  if (!m) return fmi2Error;
  if (core_deserialise((const unsigned char*)bytes, size, state, message, sizeof message)) {
    say(m, fmi2Error, "logStatusError", "%s", message);
    return fmi2Error;
  }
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
