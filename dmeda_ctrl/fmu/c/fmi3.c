/* dmeda_ctrl FMI 3.0 wrapper (Model Exchange and Co-Simulation) around CasADi-generated code.
 * The interface the modelDescription declares is enabled by DMEDA_HAS_ME / DMEDA_HAS_CS
 * (dmeda_model.h); Co-Simulation integrates with fixed-step RK4 (dmeda_step), splitting a
 * communication step into ceil(h / DMEDA_FIXED_STEP) equal steps with the inputs held.
 * Compiled as one translation unit: dmeda_model.h + dmeda_codegen.c + this file. */
#include "fmi3Functions.h"
#include "dmeda_model.h"
#include "dmeda_codegen.c"
#include "dmeda_core.h"

#define M ((dmeda_instance*)instance)
#define UNSUPPORTED(fname)                                                     \
  do {                                                                         \
    dmeda_logf(M, 3, "%s is not supported by this FMU", fname);                \
    return fmi3Error;                                                          \
  } while (0)

static void dmeda_fmi3_logger(void* env, const char* instance_name, int status,
                              const char* category, const char* message) {
  /* env is the dmeda_instance holding the real callback in front of the user env */
  (void)instance_name;
  {
    void** pair = (void**)env;
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)pair[0];
    if (cb) cb((fmi3InstanceEnvironment)pair[1], (fmi3Status)status, category, message);
  }
}

typedef struct {
  dmeda_instance core; /* must be first */
  void* logpair[2];
} dmeda_fmi3_instance;

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
  (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
  return fmi3OK;
}

static fmi3Instance dmeda_fmi3_new(fmi3String instanceName, fmi3String instantiationToken,
                                   fmi3InstanceEnvironment instanceEnvironment,
                                   fmi3LogMessageCallback logMessage, int enabled,
                                   const char* refusal) {
  dmeda_fmi3_instance* inst;
  if (!enabled) {
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", refusal);
    return NULL;
  }
  if (instantiationToken == NULL || strcmp(instantiationToken, DMEDA_TOKEN) != 0) {
    if (logMessage)
      logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                 "instantiationToken does not match the modelDescription.xml");
    return NULL;
  }
  inst = (dmeda_fmi3_instance*)calloc(1, sizeof(dmeda_fmi3_instance));
  if (inst == NULL) return NULL;
  inst->logpair[0] = (void*)logMessage;
  inst->logpair[1] = instanceEnvironment;
  strncpy(inst->core.name, instanceName ? instanceName : "dmeda", sizeof(inst->core.name) - 1);
  inst->core.env = inst->logpair;
  inst->core.log = dmeda_fmi3_logger;
  memcpy(inst->core.v, DMEDA_START, sizeof(inst->core.v));
  inst->core.dirty = 1;
  return (fmi3Instance)inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
  (void)resourcePath; (void)visible; (void)loggingOn;
  return dmeda_fmi3_new(instanceName, instantiationToken, instanceEnvironment, logMessage,
                        DMEDA_HAS_ME,
                        "this FMU was exported for Co-Simulation only (export with --interface me)");
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
  (void)resourcePath; (void)visible; (void)loggingOn; (void)eventModeUsed;
  (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
  (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
  return dmeda_fmi3_new(instanceName, instantiationToken, instanceEnvironment, logMessage,
                        DMEDA_HAS_CS,
                        "this FMU was exported for Model Exchange only (export with --interface cs)");
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
  (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
  (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
  if (logMessage)
    logMessage(instanceEnvironment, fmi3Error, "logStatusError",
               "this FMU does not support Scheduled Execution");
  return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
  (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
  M->v[0] = startTime;
  M->dirty = 1;
  return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
  M->initialized = 1;
  return dmeda_update(M) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) { dmeda_reset(M); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
  if (nValues != nValueReferences) {
    dmeda_logf(M, 3, "fmi3GetFloat64: nValues must equal nValueReferences (scalars only)");
    return fmi3Error;
  }
  return dmeda_get(M, valueReferences, nValueReferences, values) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
  if (nValues != nValueReferences) {
    dmeda_logf(M, 3, "fmi3SetFloat64: nValues must equal nValueReferences (scalars only)");
    return fmi3Error;
  }
  return dmeda_set(M, valueReferences, nValueReferences, values) ? fmi3Error : fmi3OK;
}

#define NO_VARS_OF_TYPE(NAME, CTYPE, CONST)                                                \
  fmi3Status fmi3##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                        size_t nValueReferences, CONST CTYPE values[], size_t nValues) {   \
    (void)valueReferences; (void)values; (void)nValues;                                    \
    if (nValueReferences == 0) return fmi3OK;                                              \
    UNSUPPORTED("fmi3" #NAME " (this FMU has Float64 variables only)");                   \
  }

NO_VARS_OF_TYPE(GetFloat32, fmi3Float32, )
NO_VARS_OF_TYPE(GetInt8, fmi3Int8, )
NO_VARS_OF_TYPE(GetUInt8, fmi3UInt8, )
NO_VARS_OF_TYPE(GetInt16, fmi3Int16, )
NO_VARS_OF_TYPE(GetUInt16, fmi3UInt16, )
NO_VARS_OF_TYPE(GetInt32, fmi3Int32, )
NO_VARS_OF_TYPE(GetUInt32, fmi3UInt32, )
NO_VARS_OF_TYPE(GetInt64, fmi3Int64, )
NO_VARS_OF_TYPE(GetUInt64, fmi3UInt64, )
NO_VARS_OF_TYPE(GetBoolean, fmi3Boolean, )
NO_VARS_OF_TYPE(GetString, fmi3String, )
NO_VARS_OF_TYPE(SetFloat32, fmi3Float32, const)
NO_VARS_OF_TYPE(SetInt8, fmi3Int8, const)
NO_VARS_OF_TYPE(SetUInt8, fmi3UInt8, const)
NO_VARS_OF_TYPE(SetInt16, fmi3Int16, const)
NO_VARS_OF_TYPE(SetUInt16, fmi3UInt16, const)
NO_VARS_OF_TYPE(SetInt32, fmi3Int32, const)
NO_VARS_OF_TYPE(SetUInt32, fmi3UInt32, const)
NO_VARS_OF_TYPE(SetInt64, fmi3Int64, const)
NO_VARS_OF_TYPE(SetUInt64, fmi3UInt64, const)
NO_VARS_OF_TYPE(SetBoolean, fmi3Boolean, const)
NO_VARS_OF_TYPE(SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
  (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
  if (nValueReferences == 0) return fmi3OK;
  UNSUPPORTED("fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
  (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
  if (nValueReferences == 0) return fmi3OK;
  UNSUPPORTED("fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
  (void)valueReferences; (void)values;
  if (nValueReferences == 0) return fmi3OK;
  UNSUPPORTED("fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
  (void)valueReferences; (void)values;
  if (nValueReferences == 0) return fmi3OK;
  UNSUPPORTED("fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
  (void)valueReference; (void)nDependencies;
  UNSUPPORTED("fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
  (void)dependent; (void)elementIndicesOfDependent; (void)independents;
  (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
  UNSUPPORTED("fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  double* copy;
  if (*FMUState == NULL) {
    copy = (double*)malloc(sizeof(M->v));
    if (copy == NULL) return fmi3Error;
    *FMUState = copy;
  }
  memcpy(*FMUState, M->v, sizeof(M->v));
  return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
  if (FMUState == NULL) return fmi3Error;
  memcpy(M->v, FMUState, sizeof(M->v));
  M->dirty = 1;
  return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  (void)instance;
  if (FMUState) { free(*FMUState); *FMUState = NULL; }
  return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t* size) {
  (void)FMUState;
  *size = sizeof(M->v);
  return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
  if (size != sizeof(M->v) || FMUState == NULL) return fmi3Error;
  memcpy(serializedState, FMUState, size);
  return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState* FMUState) {
  if (size != sizeof(M->v)) return fmi3Error;
  if (*FMUState == NULL) {
    *FMUState = malloc(size);
    if (*FMUState == NULL) return fmi3Error;
  }
  memcpy(*FMUState, serializedState, size);
  return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
  if (nSeed != nKnowns || nSensitivity != nUnknowns) {
    dmeda_logf(M, 3, "fmi3GetDirectionalDerivative: scalar variables only (nSeed = nKnowns, "
               "nSensitivity = nUnknowns)");
    return fmi3Error;
  }
  return dmeda_directional(M, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity) ? fmi3Error
                                                                                        : fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
  (void)sensitivity; (void)nSensitivity;
  UNSUPPORTED("fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
  UNSUPPORTED("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  (void)qualifiers;
  UNSUPPORTED("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  UNSUPPORTED("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  UNSUPPORTED("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals;
  UNSUPPORTED("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  UNSUPPORTED("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  UNSUPPORTED("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  UNSUPPORTED("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
  (void)instance;
  if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
  if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
  if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
  if (nextEventTime) *nextEventTime = 0.0;
  return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminateSimulation) {
  (void)instance; (void)noSetFMUStatePriorToCurrentPoint;
  if (enterEventMode) *enterEventMode = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
  M->v[0] = time;
  M->dirty = 1;
  return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
  if (nContinuousStates != NX) {
    dmeda_logf(M, 3, "fmi3SetContinuousStates: expected %d states, got %d", NX,
               (int)nContinuousStates);
    return fmi3Error;
  }
  memcpy(&M->v[VR_X0], continuousStates, NX * sizeof(double));
  M->dirty = 1;
  return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
  if (nContinuousStates != NX) {
    dmeda_logf(M, 3, "fmi3GetContinuousStateDerivatives: expected %d states", NX);
    return fmi3Error;
  }
  if (dmeda_update(M)) return fmi3Error;
  memcpy(derivatives, &M->v[VR_DX0], NX * sizeof(double));
  return fmi3OK;
}

/* This model has no event indicators: asking for zero of them is valid and returns OK
 * (so fixed-step importers such as FMPy's Euler solver work). */
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
  (void)eventIndicators;
  if (nEventIndicators == 0) return fmi3OK;
  dmeda_logf(M, 3, "fmi3GetEventIndicators: this FMU has 0 event indicators, %d requested",
             (int)nEventIndicators);
  return fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
  if (nContinuousStates != NX) return fmi3Error;
  memcpy(continuousStates, &M->v[VR_X0], NX * sizeof(double));
  return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
  size_t i;
  (void)instance;
  for (i = 0; i < nContinuousStates; ++i) nominals[i] = 1.0;
  return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
  (void)instance;
  *nEventIndicators = 0;
  return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
  (void)instance;
  *nContinuousStates = NX;
  return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
  (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
  UNSUPPORTED("fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
  (void)noSetFMUStatePriorToCurrentPoint;
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
  if (!DMEDA_HAS_CS) UNSUPPORTED("fmi3DoStep (Model Exchange FMU)");
  if (!(communicationStepSize > 0.0)) {
    dmeda_logf(M, 3, "fmi3DoStep: communication step size must be > 0, got %g", communicationStepSize);
    return fmi3Error;
  }
  M->v[0] = currentCommunicationPoint;
  if (dmeda_advance(M, communicationStepSize)) return fmi3Error;
  if (lastSuccessfulTime) *lastSuccessfulTime = M->v[0];
  return dmeda_update(M) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
  (void)clockReference; (void)activationTime;
  UNSUPPORTED("fmi3ActivateModelPartition");
}
