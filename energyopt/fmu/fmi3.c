/* energyopt's FMI 3.0 co-simulation layer (docs/fmu.md) over the FMU's core (core.c, before this text). Value
 * references are one space: the Float64 variables from 0 (the core's Real numbering), then the Int32, the
 * Booleans, and last the independent variable time. Model exchange and scheduled execution are not provided:
 * their calls exist, as the standard asks, and refuse. */

#include <stdint.h>

/* FMI 3.0's types and the calls' signatures, as the standard's headers define them */
typedef void* fmi3Instance;
typedef void* fmi3InstanceEnvironment;
typedef void* fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char* fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte* fmi3Binary;
typedef bool fmi3Clock;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum { fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent } fmi3DependencyKind;
typedef enum { fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged } fmi3IntervalQualifier;
typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean*, fmi3Float64*);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

#define VR_INTEGERS ((fmi3ValueReference)N_REALS)
#define VR_BOOLEANS ((fmi3ValueReference)(N_REALS + N_INTEGERS))
#define VR_TIME ((fmi3ValueReference)(N_REALS + N_INTEGERS + N_AXES))

typedef struct {
  Core core;
  fmi3InstanceEnvironment environment;
  fmi3LogMessageCallback log;
  char name[128];
  int logging;
} Instance;

static void say(Instance* m, fmi3Status status, const char* category, const char* format, ...) {
  char text[512];
  va_list args;
  if (!m || !m->log) return;
  if (status == fmi3OK && !m->logging) return;
  va_start(args, format);
  vsnprintf(text, sizeof text, format, args);
  va_end(args);
  m->log(m->environment, status, category, text);
}

static Instance* instance(fmi3Instance component) {
  Instance* m = (Instance*)component;
  return m && m->core.magic == MAGIC ? m : NULL;
}

#define CHECK(call) Instance* m = instance(instance_); if (!m) return fmi3Error; \
  if (m->core.phase == PHASE_ERROR) { say(m, fmi3Error, "logStatusError", "%s: the instance is in its error state", call); return fmi3Error; }
#define REFUSE(call) { Instance* m = instance(instance_); say(m, fmi3Error, "logStatusError", "%s is not provided", call); return fmi3Error; }

FMI_EXPORT const char* fmi3GetVersion(void) { return "3.0"; }

FMI_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance_, fmi3Boolean on, size_t n, const fmi3String categories[]) {
  CHECK("fmi3SetDebugLogging");
  (void)n; (void)categories;
  m->logging = on ? 1 : 0;
  return fmi3OK;
}

FMI_EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible, fmi3Boolean logging,
    fmi3Boolean event_mode, fmi3Boolean early_return, const fmi3ValueReference required[], size_t n_required,
    fmi3InstanceEnvironment environment, fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
  (void)resources; (void)visible; (void)event_mode; (void)early_return; (void)required; (void)n_required; (void)update;
  Instance scratch;
  memset(&scratch, 0, sizeof scratch);
  scratch.environment = environment;
  scratch.log = log;
  snprintf(scratch.name, sizeof scratch.name, "%s", name ? name : "energyopt");
  if (!token || strcmp(token, GUID) != 0) {
    say(&scratch, fmi3Error, "logStatusError", "the instantiation token %s is not this FMU's (%s)",
        token ? token : "(none)", GUID);
    return NULL;
  }
  Instance* m = (Instance*)calloc(1, sizeof(Instance));
  if (!m) return NULL;
  *m = scratch;
  m->logging = logging ? 1 : 0;
  defaults(&m->core);
  return m;
}

FMI_EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                                     fmi3Boolean visible, fmi3Boolean logging,
                                                     fmi3InstanceEnvironment environment, fmi3LogMessageCallback log) {
  (void)name; (void)token; (void)resources; (void)visible; (void)logging;
  if (log) log(environment, fmi3Error, "logStatusError", "only co-simulation is provided");
  return NULL;
}

FMI_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible, fmi3Boolean logging,
    fmi3InstanceEnvironment environment, fmi3LogMessageCallback log, fmi3ClockUpdateCallback clock,
    fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock) {
  (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)clock; (void)lock; (void)unlock;
  if (log) log(environment, fmi3Error, "logStatusError", "only co-simulation is provided");
  return NULL;
}

FMI_EXPORT void fmi3FreeInstance(fmi3Instance instance_) {
  Instance* m = instance(instance_);
  if (!m) return;
  m->core.magic = 0;
  free(m);
}

FMI_EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance_, fmi3Boolean tolerance_defined,
                                                  fmi3Float64 tolerance, fmi3Float64 start, fmi3Boolean stop_defined,
                                                  fmi3Float64 stop) {
  CHECK("fmi3EnterInitializationMode");
  (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
  if (m->core.phase != PHASE_INSTANTIATED) return fmi3Error;
  if (start != 0.0) {
    say(m, fmi3Error, "logStatusError", "the start time is %g s; allowed: 0 (the drives start where the study does)", start);
    return fmi3Error;
  }
  m->core.phase = PHASE_INITIALISING;
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance_) {
  CHECK("fmi3ExitInitializationMode");
  char message[256];
  if (core_exit_initialisation(&m->core, message, sizeof message)) {
    say(m, fmi3Error, "logStatusError", "%s", message);
    return fmi3Error;
  }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance instance_) REFUSE("fmi3EnterEventMode")
FMI_EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance instance_) {
  CHECK("fmi3EnterStepMode");
  return m->core.phase == PHASE_STEPPING ? fmi3OK : fmi3Error;
}

FMI_EXPORT fmi3Status fmi3Terminate(fmi3Instance instance_) {
  CHECK("fmi3Terminate");
  m->core.phase = PHASE_TERMINATED;
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3Reset(fmi3Instance instance_) {
  Instance* m = instance(instance_);
  if (!m) return fmi3Error;
  defaults(&m->core);
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3DoStep(fmi3Instance instance_, fmi3Float64 now, fmi3Float64 size, fmi3Boolean no_prior,
                                 fmi3Boolean* event_needed, fmi3Boolean* terminate, fmi3Boolean* early,
                                 fmi3Float64* last_time) {
  CHECK("fmi3DoStep");
  (void)no_prior;
  if (event_needed) *event_needed = false;
  if (terminate) *terminate = false;
  if (early) *early = false;
  char message[256];
  const int done = core_step(&m->core, now, size, message, sizeof message);
  if (last_time) *last_time = m->core.time;
  if (done == 3) { say(m, fmi3Error, "logStatusError", "%s", message); return fmi3Error; }
  if (done == 1) { say(m, fmi3Warning, "logEvents", "%s", message); return fmi3Warning; }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                     fmi3Float64 values[], size_t n_values) {
  CHECK("fmi3GetFloat64");
  if (n_values < n) return fmi3Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] == VR_TIME) { values[k] = m->core.time; continue; }
    if (vr[k] >= N_REALS) { say(m, fmi3Error, "logStatusError", "no Float64 with value reference %u", vr[k]); return fmi3Error; }
    values[k] = real_value(&m->core, REAL_KIND[vr[k]], REAL_INDEX[vr[k]]);
  }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                     const fmi3Float64 values[], size_t n_values) {
  CHECK("fmi3SetFloat64");
  char message[256];
  if (n_values < n) return fmi3Error;
  for (size_t k = 0; k < n; ++k)
    if (vr[k] == VR_TIME || core_set_real(&m->core, vr[k], values[k], message, sizeof message)) {
      if (vr[k] == VR_TIME) snprintf(message, sizeof message, "time is the independent variable");
      say(m, fmi3Error, "logStatusError", "%s", message);
      return fmi3Error;
    }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3GetInt32(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                   fmi3Int32 values[], size_t n_values) {
  CHECK("fmi3GetInt32");
  if (n_values < n) return fmi3Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] < VR_INTEGERS || vr[k] >= VR_BOOLEANS) {
      say(m, fmi3Error, "logStatusError", "no Int32 with value reference %u", vr[k]);
      return fmi3Error;
    }
    values[k] = (fmi3Int32)m->core.x[INTEGER_INDEX[vr[k] - VR_INTEGERS]];
  }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3GetBoolean(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                     fmi3Boolean values[], size_t n_values) {
  CHECK("fmi3GetBoolean");
  if (n_values < n) return fmi3Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] < VR_BOOLEANS || vr[k] >= VR_TIME) {
      say(m, fmi3Error, "logStatusError", "no Boolean with value reference %u", vr[k]);
      return fmi3Error;
    }
    values[k] = m->core.enable[vr[k] - VR_BOOLEANS] > 0.5;
  }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3SetBoolean(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                     const fmi3Boolean values[], size_t n_values) {
  CHECK("fmi3SetBoolean");
  if (n_values < n) return fmi3Error;
  for (size_t k = 0; k < n; ++k) {
    if (vr[k] < VR_BOOLEANS || vr[k] >= VR_TIME) {
      say(m, fmi3Error, "logStatusError", "no Boolean with value reference %u", vr[k]);
      return fmi3Error;
    }
    m->core.enable[vr[k] - VR_BOOLEANS] = values[k] ? 1.0 : 0.0;
  }
  return fmi3OK;
}

/* the types this FMU has no variables of: an empty call succeeds, any other is an error */
#define NONE_OF(type, ctype, direction) \
  FMI_EXPORT fmi3Status fmi3##direction##type(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n, \
                                             ctype values[], size_t n_values) { \
    (void)vr; (void)values; (void)n_values; \
    if (n == 0) return fmi3OK; \
    REFUSE("fmi3" #direction #type " (the FMU has no such variable)") \
  }
NONE_OF(Float32, fmi3Float32, Get) NONE_OF(Float32, const fmi3Float32, Set)
NONE_OF(Int8, fmi3Int8, Get) NONE_OF(Int8, const fmi3Int8, Set)
NONE_OF(UInt8, fmi3UInt8, Get) NONE_OF(UInt8, const fmi3UInt8, Set)
NONE_OF(Int16, fmi3Int16, Get) NONE_OF(Int16, const fmi3Int16, Set)
NONE_OF(UInt16, fmi3UInt16, Get) NONE_OF(UInt16, const fmi3UInt16, Set)
NONE_OF(Int32, const fmi3Int32, Set)
NONE_OF(UInt32, fmi3UInt32, Get) NONE_OF(UInt32, const fmi3UInt32, Set)
NONE_OF(Int64, fmi3Int64, Get) NONE_OF(Int64, const fmi3Int64, Set)
NONE_OF(UInt64, fmi3UInt64, Get) NONE_OF(UInt64, const fmi3UInt64, Set)
NONE_OF(String, fmi3String, Get) NONE_OF(String, const fmi3String, Set)

FMI_EXPORT fmi3Status fmi3GetBinary(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                                    fmi3Binary values[], size_t n_values) {
  (void)vr; (void)sizes; (void)values; (void)n_values;
  if (n == 0) return fmi3OK;
  REFUSE("fmi3GetBinary (the FMU has no such variable)")
}

FMI_EXPORT fmi3Status fmi3SetBinary(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                    const size_t sizes[], const fmi3Binary values[], size_t n_values) {
  (void)vr; (void)sizes; (void)values; (void)n_values;
  if (n == 0) return fmi3OK;
  REFUSE("fmi3SetBinary (the FMU has no such variable)")
}

FMI_EXPORT fmi3Status fmi3GetClock(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n, fmi3Clock values[]) {
  (void)vr; (void)values;
  if (n == 0) return fmi3OK;
  REFUSE("fmi3GetClock (the FMU has no clocks)")
}

FMI_EXPORT fmi3Status fmi3SetClock(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                   const fmi3Clock values[]) {
  (void)vr; (void)values;
  if (n == 0) return fmi3OK;
  REFUSE("fmi3SetClock (the FMU has no clocks)")
}

FMI_EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance_, fmi3ValueReference vr, size_t* n) {
  (void)vr; (void)n;
  REFUSE("fmi3GetNumberOfVariableDependencies")
}

FMI_EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance instance_, fmi3ValueReference dependent,
                                                  size_t element_dependent[], fmi3ValueReference independents[],
                                                  size_t element_independents[], fmi3DependencyKind kinds[],
                                                  size_t n) {
  (void)dependent; (void)element_dependent; (void)independents; (void)element_independents; (void)kinds; (void)n;
  REFUSE("fmi3GetVariableDependencies")
}

FMI_EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance_, fmi3FMUState* state) {
  CHECK("fmi3GetFMUState");
  return core_get_state(&m->core, state) ? fmi3Error : fmi3OK;
}

FMI_EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance_, fmi3FMUState state) {
  Instance* m = instance(instance_);
  return m && !core_set_state(&m->core, state) ? fmi3OK : fmi3Error;
}

FMI_EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance_, fmi3FMUState* state) {
  (void)instance_;
  core_free_state(state);
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance_, fmi3FMUState state, size_t* size) {
  (void)instance_; (void)state;
  *size = SERIALISED_SIZE;
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance_, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
  Instance* m = instance(instance_);
  return m && !core_serialise(state, bytes, size) ? fmi3OK : fmi3Error;
}

FMI_EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance_, const fmi3Byte bytes[], size_t size,
                                              fmi3FMUState* state) {
  Instance* m = instance(instance_);
  char message[256];
  if (!m) return fmi3Error;
  if (core_deserialise(bytes, size, state, message, sizeof message)) {
    say(m, fmi3Error, "logStatusError", "%s", message);
    return fmi3Error;
  }
  return fmi3OK;
}

FMI_EXPORT fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance_, const fmi3ValueReference unknowns[],
                                                   size_t n_unknowns, const fmi3ValueReference knowns[],
                                                   size_t n_knowns, const fmi3Float64 seed[], size_t n_seed,
                                                   fmi3Float64 sensitivity[], size_t n_sensitivity) {
  (void)unknowns; (void)n_unknowns; (void)knowns; (void)n_knowns; (void)seed; (void)n_seed; (void)sensitivity;
  (void)n_sensitivity;
  REFUSE("fmi3GetDirectionalDerivative")
}

FMI_EXPORT fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance_, const fmi3ValueReference unknowns[],
                                               size_t n_unknowns, const fmi3ValueReference knowns[], size_t n_knowns,
                                               const fmi3Float64 seed[], size_t n_seed, fmi3Float64 sensitivity[],
                                               size_t n_sensitivity) {
  (void)unknowns; (void)n_unknowns; (void)knowns; (void)n_knowns; (void)seed; (void)n_seed; (void)sensitivity;
  (void)n_sensitivity;
  REFUSE("fmi3GetAdjointDerivative")
}

FMI_EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance_) REFUSE("fmi3EnterConfigurationMode")
FMI_EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance_) REFUSE("fmi3ExitConfigurationMode")
FMI_EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance_) REFUSE("fmi3EvaluateDiscreteStates")

FMI_EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                             fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
  (void)vr; (void)n; (void)intervals; (void)qualifiers;
  REFUSE("fmi3GetIntervalDecimal")
}

FMI_EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                              fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                              fmi3IntervalQualifier qualifiers[]) {
  (void)vr; (void)n; (void)counters; (void)resolutions; (void)qualifiers;
  REFUSE("fmi3GetIntervalFraction")
}

FMI_EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                          fmi3Float64 shifts[]) {
  (void)vr; (void)n; (void)shifts;
  REFUSE("fmi3GetShiftDecimal")
}

FMI_EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                           fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
  (void)vr; (void)n; (void)counters; (void)resolutions;
  REFUSE("fmi3GetShiftFraction")
}

FMI_EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                             const fmi3Float64 intervals[]) {
  (void)vr; (void)n; (void)intervals;
  REFUSE("fmi3SetIntervalDecimal")
}

FMI_EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                              const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)vr; (void)n; (void)counters; (void)resolutions;
  REFUSE("fmi3SetIntervalFraction")
}

FMI_EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                          const fmi3Float64 shifts[]) {
  (void)vr; (void)n; (void)shifts;
  REFUSE("fmi3SetShiftDecimal")
}

FMI_EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                           const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)vr; (void)n; (void)counters; (void)resolutions;
  REFUSE("fmi3SetShiftFraction")
}

FMI_EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance_, fmi3Boolean* update_needed,
                                               fmi3Boolean* terminate, fmi3Boolean* nominals_changed,
                                               fmi3Boolean* values_changed, fmi3Boolean* next_defined,
                                               fmi3Float64* next_time) {
  (void)update_needed; (void)terminate; (void)nominals_changed; (void)values_changed; (void)next_defined;
  (void)next_time;
  REFUSE("fmi3UpdateDiscreteStates")
}

FMI_EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance_) REFUSE("fmi3EnterContinuousTimeMode")

FMI_EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance_, fmi3Boolean no_prior,
                                                  fmi3Boolean* enter_event, fmi3Boolean* terminate) {
  (void)no_prior; (void)enter_event; (void)terminate;
  REFUSE("fmi3CompletedIntegratorStep")
}

FMI_EXPORT fmi3Status fmi3SetTime(fmi3Instance instance_, fmi3Float64 time) { (void)time; REFUSE("fmi3SetTime") }

FMI_EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance instance_, const fmi3Float64 states[], size_t n) {
  (void)states; (void)n;
  REFUSE("fmi3SetContinuousStates")
}

FMI_EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance_, fmi3Float64 derivatives[], size_t n) {
  (void)derivatives; (void)n;
  REFUSE("fmi3GetContinuousStateDerivatives")
}

FMI_EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance instance_, fmi3Float64 indicators[], size_t n) {
  (void)indicators; (void)n;
  REFUSE("fmi3GetEventIndicators")
}

FMI_EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance instance_, fmi3Float64 states[], size_t n) {
  (void)states; (void)n;
  REFUSE("fmi3GetContinuousStates")
}

FMI_EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance_, fmi3Float64 nominals[], size_t n) {
  (void)nominals; (void)n;
  REFUSE("fmi3GetNominalsOfContinuousStates")
}

FMI_EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance_, size_t* n) {
  (void)n;
  REFUSE("fmi3GetNumberOfEventIndicators")
}

FMI_EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance_, size_t* n) {
  (void)n;
  REFUSE("fmi3GetNumberOfContinuousStates")
}

FMI_EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance_, const fmi3ValueReference vr[], size_t n,
                                               const fmi3Int32 orders[], fmi3Float64 values[], size_t n_values) {
  (void)vr; (void)n; (void)orders; (void)values; (void)n_values;
  REFUSE("fmi3GetOutputDerivatives")
}

FMI_EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance instance_, fmi3ValueReference clock, fmi3Float64 time) {
  (void)clock; (void)time;
  REFUSE("fmi3ActivateModelPartition")
}
