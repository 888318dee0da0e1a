/* Counter3: a TEST FIXTURE, not a seaair model.
 *
 * The smallest useful FMI 3.0 co-simulation FMU, self-contained (nothing from fmus/common), so that the
 * orchestrator's FMI 3.0 path runs against a real binary:
 *   dy/dt = hold ? 0 : u,   y(t0) = y0,   steps = number of fmi3DoStep calls.
 * The input is held constant over a communication step, so y is the exact integral of what the master
 * fed in. FMU state get/set/free are supported (canGetAndSetFMUState="true"); serialization is not.
 * Every function of the FMI 3.0 API is exported (importers such as fmpy load them all); the ones the
 * model has no use for log why and return fmi3Error.
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

/* Must equal the instantiationToken in counter3.xml (CMake checks this at configure time). */
#define INSTANTIATION_TOKEN "{3b0d6f52-9a1e-4c77-8e25-c0a1f3d9b764}"

/* Value references, as in counter3.xml. */
enum { VR_TIME = 0, VR_U = 1, VR_Y = 2, VR_Y0 = 3, VR_STEPS = 4, VR_HOLD = 5 };

typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_STEP = 1 << 2,
    MODE_TERMINATED = 1 << 3,
    MODE_ERROR = 1 << 4,
} Mode;

/* Everything a run changes: what an FMU state holds. */
typedef struct {
    Mode mode;
    double time, u, y, y0;
    int32_t steps;
    bool hold;
} Values;

typedef struct {
    Values v;
    char *name;
    bool logging_on;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Instance;

/* ---- helpers --------------------------------------------------------------------------------------- */

static fmi3Status fail(Instance *c, const char *fn, const char *fmt, ...) {
    char buf[512];
    int n;
    va_list ap;
    if (c == NULL || c->log == NULL) return fmi3Error;
    n = snprintf(buf, sizeof buf, "%s: ", fn);
    va_start(ap, fmt);
    vsnprintf(buf + n, sizeof buf - (size_t)n, fmt, ap);
    va_end(ap);
    c->log(c->env, fmi3Error, "logStatusError", buf);
    return fmi3Error;
}

static bool allowed(Instance *c, const char *fn, unsigned modes) {
    if (c == NULL) return false;
    if (c->v.mode & modes) return true;
    fail(c, fn, "not allowed in the current state (%d)", (int)c->v.mode);
    return false;
}

static void set_defaults(Values *v) {
    memset(v, 0, sizeof *v);
    v->mode = MODE_INSTANTIATED;
}

/* Scalars only: one value per value reference. */
static bool sizes_ok(Instance *c, const char *fn, size_t nvr, size_t nValues) {
    if (nvr == nValues) return true;
    fail(c, fn, "%zu value references but %zu values (all variables are scalars)", nvr, nValues);
    return false;
}

/* ---- inquiry, instantiation ------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *c = instance;
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi3Error;
    c->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance tmp = {0}, *c;
    const char *why = NULL;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* the model never returns early, so allowing it changes nothing */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    tmp.env = instanceEnvironment;
    tmp.log = logMessage;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0)
        why = "instantiationToken does not match";
    else if (eventModeUsed)
        why = "event mode is not supported (hasEventMode is false)";
    else if (nRequiredIntermediateVariables > 0)
        why = "intermediate variables are not supported";
    if (why != NULL) {
        fail(&tmp, "fmi3InstantiateCoSimulation", "%s", why);
        return NULL;
    }
    if (instanceName == NULL) instanceName = "Counter3";
    c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->name = malloc(strlen(instanceName) + 1);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    c->env = instanceEnvironment;
    c->log = logMessage;
    c->logging_on = loggingOn;
    set_defaults(&c->v);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    Instance tmp = {0};
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    tmp.env = instanceEnvironment;
    tmp.log = logMessage;
    fail(&tmp, "fmi3InstantiateModelExchange", "only co-simulation is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    Instance tmp = {0};
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    tmp.env = instanceEnvironment;
    tmp.log = logMessage;
    fail(&tmp, "fmi3InstantiateScheduledExecution", "only co-simulation is supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = instance;
    if (c == NULL) return;
    free(c->name);
    free(c);
}

/* ---- initialization, termination, reset ------------------------------------------------------------ */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *c = instance;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!allowed(c, "fmi3EnterInitializationMode", MODE_INSTANTIATED)) return fmi3Error;
    c->v.time = startTime;
    c->v.mode = MODE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *c = instance;
    if (!allowed(c, "fmi3ExitInitializationMode", MODE_INIT)) return fmi3Error;
    c->v.y = c->v.y0;
    c->v.steps = 0;
    c->v.mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *c = instance;
    if (!allowed(c, "fmi3Terminate", MODE_STEP | MODE_ERROR)) return fmi3Error;
    c->v.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *c = instance;
    if (c == NULL) return fmi3Error;
    set_defaults(&c->v);
    return fmi3OK;
}

/* ---- get and set: Float64, Int32, Boolean ---------------------------------------------------------- */

#define READABLE (MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetFloat64", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        switch (valueReferences[i]) {
        case VR_TIME: values[i] = c->v.time; break;
        case VR_U: values[i] = c->v.u; break;
        /* in initialization mode y is the initial unknown computed from y0 */
        case VR_Y: values[i] = c->v.mode == MODE_INIT ? c->v.y0 : c->v.y; break;
        case VR_Y0: values[i] = c->v.y0; break;
        default: return fail(c, "fmi3GetFloat64", "no Float64 variable has value reference %u", valueReferences[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetFloat64", MODE_INSTANTIATED | MODE_INIT | MODE_STEP)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        switch (valueReferences[i]) {
        case VR_U: c->v.u = values[i]; break;
        case VR_Y0:
            if (c->v.mode == MODE_STEP) return fail(c, "fmi3SetFloat64", "y0 is fixed after initialization");
            c->v.y0 = values[i];
            break;
        default: return fail(c, "fmi3SetFloat64", "value reference %u is not settable", valueReferences[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetInt32", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_STEPS)
            return fail(c, "fmi3GetInt32", "no Int32 variable has value reference %u", valueReferences[i]);
        values[i] = c->v.steps;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    (void)valueReferences;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return fail(instance, "fmi3SetInt32", "steps is an output; there is nothing to set");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetBoolean", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_HOLD)
            return fail(c, "fmi3GetBoolean", "no Boolean variable has value reference %u", valueReferences[i]);
        values[i] = c->v.hold;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetBoolean", MODE_INSTANTIATED | MODE_INIT | MODE_STEP)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_HOLD)
            return fail(c, "fmi3SetBoolean", "no Boolean variable has value reference %u", valueReferences[i]);
        c->v.hold = values[i];
    }
    return fmi3OK;
}

/* Types the model has no variables of: an empty request succeeds, anything else is an error. */
#define NO_VARIABLES(fn, T, QUAL)                                                                           \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                  QUAL T values[], size_t nValues) {                                                        \
        (void)valueReferences;                                                                              \
        (void)values;                                                                                       \
        (void)nValues;                                                                                      \
        if (nValueReferences == 0) return fmi3OK;                                                           \
        return fail(instance, #fn, "the model has no variables of this type");                             \
    }
#define GET_SET_NONE(T) NO_VARIABLES(fmi3Get##T, fmi3##T, ) NO_VARIABLES(fmi3Set##T, fmi3##T, const)

GET_SET_NONE(Float32)
GET_SET_NONE(Int8)
GET_SET_NONE(UInt8)
GET_SET_NONE(Int16)
GET_SET_NONE(UInt16)
GET_SET_NONE(UInt32)
GET_SET_NONE(Int64)
GET_SET_NONE(UInt64)
GET_SET_NONE(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nValueReferences == 0 ? fmi3OK : fail(instance, "fmi3GetBinary", "the model has no Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nValueReferences == 0 ? fmi3OK : fail(instance, "fmi3SetBinary", "the model has no Binary variables");
}

/* ---- stepping -------------------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *c = instance;
    double h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi3DoStep", MODE_STEP)) return fmi3Error;
    if (!(h >= 0.0)) return fail(c, "fmi3DoStep", "negative communication step size %g", h);
    if (!c->v.hold) c->v.y += c->v.u * h; /* exact: u is constant over the step */
    c->v.steps++;
    c->v.time = currentCommunicationPoint + h;
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = c->v.time;
    return fmi3OK;
}

/* ---- FMU state ------------------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *c = instance;
    if (c == NULL || FMUState == NULL) return fmi3Error;
    if (*FMUState == NULL) { /* a non-NULL state is overwritten in place, as the standard allows */
        *FMUState = malloc(sizeof(Values));
        if (*FMUState == NULL) return fail(c, "fmi3GetFMUState", "out of memory");
    }
    memcpy(*FMUState, &c->v, sizeof(Values));
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *c = instance;
    if (c == NULL) return fmi3Error;
    if (FMUState == NULL) return fail(c, "fmi3SetFMUState", "no FMU state given");
    memcpy(&c->v, FMUState, sizeof(Values));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState == NULL) return fmi3OK;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

/* ---- everything else: not supported by this model -------------------------------------------------- */

/* Unsupported functions take parameters they never read; listing a (void) cast for each would drown
 * the file, so the warning is off for this section only. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"

#define UNSUPPORTED(fn, why, ...) \
    fmi3Status fn(fmi3Instance instance, __VA_ARGS__) { return fail(instance, #fn, "%s", why); }
#define UNSUPPORTED0(fn, why) \
    fmi3Status fn(fmi3Instance instance) { return fail(instance, #fn, "%s", why); }

#define NO_SERIAL "canSerializeFMUState is false"
#define NO_DERIVATIVES "providesDirectionalDerivatives and providesAdjointDerivatives are false"
#define NO_CLOCKS "the model has no clocks"
#define NO_EVENTS "hasEventMode is false"
#define NO_ME "only co-simulation is supported"

UNSUPPORTED(fmi3SerializedFMUStateSize, NO_SERIAL, fmi3FMUState FMUState, size_t *size)
UNSUPPORTED(fmi3SerializeFMUState, NO_SERIAL, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
UNSUPPORTED(fmi3DeserializeFMUState, NO_SERIAL, const fmi3Byte serializedState[], size_t size,
            fmi3FMUState *FMUState)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "dependencies are in the model description",
            fmi3ValueReference valueReference, size_t *nDependencies)
UNSUPPORTED(fmi3GetVariableDependencies, "dependencies are in the model description", fmi3ValueReference dependent,
            size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
            size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies)
UNSUPPORTED(fmi3GetDirectionalDerivative, NO_DERIVATIVES, const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
            fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED(fmi3GetAdjointDerivative, NO_DERIVATIVES, const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
            fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED0(fmi3EnterConfigurationMode, "the model has no structural parameters")
UNSUPPORTED0(fmi3ExitConfigurationMode, "the model has no structural parameters")
UNSUPPORTED(fmi3GetClock, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            fmi3Clock values[])
UNSUPPORTED(fmi3SetClock, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3Clock values[])
UNSUPPORTED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            fmi3Float64 shifts[])
UNSUPPORTED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            fmi3UInt64 counters[], fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3Float64 intervals[])
UNSUPPORTED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3Float64 shifts[])
UNSUPPORTED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference valueReferences[], size_t nValueReferences,
            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
UNSUPPORTED0(fmi3EvaluateDiscreteStates, NO_CLOCKS)
UNSUPPORTED(fmi3ActivateModelPartition, NO_CLOCKS, fmi3ValueReference clockReference, fmi3Float64 activationTime)
UNSUPPORTED0(fmi3EnterEventMode, NO_EVENTS)
UNSUPPORTED0(fmi3EnterStepMode, NO_EVENTS)
UNSUPPORTED(fmi3UpdateDiscreteStates, NO_EVENTS, fmi3Boolean *discreteStatesNeedUpdate,
            fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
            fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
            fmi3Float64 *nextEventTime)
UNSUPPORTED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0", const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
UNSUPPORTED0(fmi3EnterContinuousTimeMode, NO_ME)
UNSUPPORTED(fmi3CompletedIntegratorStep, NO_ME, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
            fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
UNSUPPORTED(fmi3SetTime, NO_ME, fmi3Float64 time)
UNSUPPORTED(fmi3SetContinuousStates, NO_ME, const fmi3Float64 continuousStates[], size_t nContinuousStates)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, NO_ME, fmi3Float64 derivatives[], size_t nContinuousStates)
UNSUPPORTED(fmi3GetEventIndicators, NO_ME, fmi3Float64 eventIndicators[], size_t nEventIndicators)
UNSUPPORTED(fmi3GetContinuousStates, NO_ME, fmi3Float64 continuousStates[], size_t nContinuousStates)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, NO_ME, fmi3Float64 nominals[], size_t nContinuousStates)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, NO_ME, size_t *nEventIndicators)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, NO_ME, size_t *nContinuousStates)

#pragma GCC diagnostic pop
