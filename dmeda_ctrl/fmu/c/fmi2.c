/* dmeda_ctrl FMI 2.0 wrapper (Model Exchange and Co-Simulation) around CasADi-generated code.
 * The interface the modelDescription declares is enabled by DMEDA_HAS_ME / DMEDA_HAS_CS
 * (dmeda_model.h). Co-Simulation: fixed-step RK4 (dmeda_step) inside fmi2DoStep, the
 * communication step split into ceil(h / DMEDA_FIXED_STEP) equal steps, inputs held.
 * Compiled as one translation unit: dmeda_model.h + dmeda_codegen.c + this file. */
#include "fmi2Functions.h"
#include "dmeda_model.h"
#include "dmeda_codegen.c"
#include "dmeda_core.h"

typedef struct {
  dmeda_instance core; /* must be first */
  fmi2CallbackLogger logger;
  fmi2ComponentEnvironment env;
} dmeda_fmi2_instance;

#define M ((dmeda_instance*)c)

static void dmeda_fmi2_logger(void* env, const char* instance_name, int status,
                              const char* category, const char* message) {
  dmeda_fmi2_instance* inst = (dmeda_fmi2_instance*)env;
  if (inst->logger) inst->logger(inst->env, instance_name, (fmi2Status)status, category, "%s", message);
}

#define UNSUPPORTED(fname)                                               \
  do {                                                                   \
    dmeda_logf(M, 3, "%s is not supported by this FMU", fname);          \
    return fmi2Error;                                                    \
  } while (0)

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  (void)c; (void)loggingOn; (void)nCategories; (void)categories;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  dmeda_fmi2_instance* inst;
  fmi2CallbackLogger logger = functions ? functions->logger : NULL;
  fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
  (void)fmuResourceLocation; (void)visible; (void)loggingOn;
  if ((fmuType == fmi2CoSimulation && !DMEDA_HAS_CS) || (fmuType == fmi2ModelExchange && !DMEDA_HAS_ME)) {
    if (logger) logger(env, instanceName, fmi2Error, "logStatusError", "%s",
                       DMEDA_HAS_CS ? "this FMU was exported for Co-Simulation only (export with --interface me)"
                                    : "this FMU was exported for Model Exchange only (export with --interface cs)");
    return NULL;
  }
  if (fmuGUID == NULL || strcmp(fmuGUID, DMEDA_TOKEN) != 0) {
    if (logger) logger(env, instanceName, fmi2Error, "logStatusError", "%s",
                       "GUID does not match the modelDescription.xml");
    return NULL;
  }
  inst = (dmeda_fmi2_instance*)calloc(1, sizeof(dmeda_fmi2_instance));
  if (inst == NULL) return NULL;
  inst->logger = logger;
  inst->env = env;
  strncpy(inst->core.name, instanceName ? instanceName : "dmeda", sizeof(inst->core.name) - 1);
  inst->core.env = inst;
  inst->core.log = dmeda_fmi2_logger;
  memcpy(inst->core.v, DMEDA_START, sizeof(inst->core.v));
  inst->core.dirty = 1;
  return (fmi2Component)inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
  M->v[0] = startTime;
  M->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  M->initialized = 1;
  return dmeda_update(M) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { dmeda_reset(M); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  return dmeda_get(M, vr, nvr, value) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  return dmeda_set(M, vr, nvr, value) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2GetInteger (this FMU has Real variables only)");
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2GetBoolean (this FMU has Real variables only)");
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2GetString (this FMU has Real variables only)");
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2SetInteger (this FMU has Real variables only)");
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2SetBoolean (this FMU has Real variables only)");
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)vr; (void)value;
  if (nvr == 0) return fmi2OK;
  UNSUPPORTED("fmi2SetString (this FMU has Real variables only)");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  if (*FMUstate == NULL) {
    *FMUstate = malloc(sizeof(M->v));
    if (*FMUstate == NULL) return fmi2Error;
  }
  memcpy(*FMUstate, M->v, sizeof(M->v));
  return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  if (FMUstate == NULL) return fmi2Error;
  memcpy(M->v, FMUstate, sizeof(M->v));
  M->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  (void)c;
  if (FMUstate) { free(*FMUstate); *FMUstate = NULL; }
  return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
  (void)FMUstate;
  *size = sizeof(M->v);
  return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
  if (size != sizeof(M->v) || FMUstate == NULL) return fmi2Error;
  memcpy(serializedState, FMUstate, size);
  return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
  if (size != sizeof(M->v)) return fmi2Error;
  if (*FMUstate == NULL) {
    *FMUstate = malloc(size);
    if (*FMUstate == NULL) return fmi2Error;
  }
  memcpy(*FMUstate, serializedState, size);
  return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
  return dmeda_directional(M, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown)
             ? fmi2Error
             : fmi2OK;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  UNSUPPORTED("fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  UNSUPPORTED("fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  (void)noSetFMUStatePriorToCurrentPoint;
  if (!DMEDA_HAS_CS) UNSUPPORTED("fmi2DoStep (Model Exchange FMU)");
  if (!(communicationStepSize > 0.0)) {
    dmeda_logf(M, 3, "fmi2DoStep: communication step size must be > 0, got %g", communicationStepSize);
    return fmi2Error;
  }
  M->v[0] = currentCommunicationPoint;
  if (dmeda_advance(M, communicationStepSize)) return fmi2Error;
  return dmeda_update(M) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED("fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  (void)s; (void)value;
  UNSUPPORTED("fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  if (s == fmi2LastSuccessfulTime) { *value = M->v[0]; return fmi2OK; }
  UNSUPPORTED("fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
  (void)s; (void)value;
  UNSUPPORTED("fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
  if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
  UNSUPPORTED("fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
  (void)s; (void)value;
  UNSUPPORTED("fmi2GetStringStatus");
}

/* ---------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  (void)c;
  if (info) {
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
  }
  return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
  (void)c; (void)noSetFMUStatePriorToCurrentPoint;
  if (enterEventMode) *enterEventMode = fmi2False;
  if (terminateSimulation) *terminateSimulation = fmi2False;
  return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  M->v[0] = time;
  M->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  if (nx != NX) {
    dmeda_logf(M, 3, "fmi2SetContinuousStates: expected %d states, got %d", NX, (int)nx);
    return fmi2Error;
  }
  memcpy(&M->v[VR_X0], x, NX * sizeof(double));
  M->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
  if (nx != NX) {
    dmeda_logf(M, 3, "fmi2GetDerivatives: expected %d states, got %d", NX, (int)nx);
    return fmi2Error;
  }
  if (dmeda_update(M)) return fmi2Error;
  memcpy(derivatives, &M->v[VR_DX0], NX * sizeof(double));
  return fmi2OK;
}

/* No event indicators: asking for zero of them is valid. */
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
  (void)eventIndicators;
  if (ni == 0) return fmi2OK;
  dmeda_logf(M, 3, "fmi2GetEventIndicators: this FMU has 0 event indicators, %d requested", (int)ni);
  return fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  if (nx != NX) return fmi2Error;
  memcpy(x, &M->v[VR_X0], NX * sizeof(double));
  return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
  size_t i;
  (void)c;
  for (i = 0; i < nx; ++i) x_nominal[i] = 1.0;
  return fmi2OK;
}
