/* AllTypes3: a TEST FIXTURE, not a seaair model.
 *
 * An FMI 3.0 co-simulation FMU with a variable of every type the standard exchanges, so that the
 * orchestrator's type handling runs against a real binary (like the Reference FMU Feedthrough):
 *   <type>_out = <type>_in for Float64, Float32, Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64,
 *   Boolean, Enumeration (Mode: off = 1, on = 2, auto = 3), String and Binary;
 *   matrix_out = matrix_in (Float64, 2 x 3, fixed dimensions) and ids_out = ids_in (UInt64, n_ids
 *   elements, a dimension given by the structural parameter n_ids = 3, which this model cannot change);
 *   steps counts fmi3DoStep calls.
 * Outputs are direct feedthrough: a get after a set returns the new value, no step needed.
 * Termination request: the fmi3DoStep that reaches t >= terminate_at (default 9) sets terminateSimulation
 * (and returns fmi3Discard instead of fmi3OK when terminate_with_discard is true); any later fmi3DoStep
 * is an error, since the importer was asked to stop.
 * FMU state get/set/free are supported (the state is one flat struct: strings and binaries live in fixed
 * buffers of STR_MAX / BIN_MAX bytes, longer values are refused); serialization is not.
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

/* Must equal the instantiationToken in alltypes3.xml (CMake checks this at configure time). */
#define INSTANTIATION_TOKEN "{6f1c9a2e-4b7d-4e3a-9c58-2d0e7b1a4f93}"

#define STR_MAX 255
#define BIN_MAX 256
#define MATRIX_N 6 /* 2 x 3 */
#define IDS_N 3    /* n_ids */

/* Value references, as in alltypes3.xml: inputs 10.., their outputs 20 higher. */
enum {
    VR_TIME = 0,
    VR_TERMINATE_AT = 1,
    VR_N_IDS = 2,
    VR_TERMINATE_WITH_DISCARD = 3,
    VR_F64 = 10,
    VR_F32 = 11,
    VR_I8 = 12,
    VR_U8 = 13,
    VR_I16 = 14,
    VR_U16 = 15,
    VR_I32 = 16,
    VR_U32 = 17,
    VR_I64 = 18,
    VR_U64 = 19,
    VR_BOOL = 20,
    VR_ENUM = 21,
    VR_STR = 22,
    VR_BIN = 23,
    VR_MATRIX = 24,
    VR_IDS = 25,
    OUT = 20, /* output vr = input vr + OUT */
    VR_STEPS = 50,
};

typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_STEP = 1 << 2,
    MODE_TERMINATED = 1 << 3,
    MODE_ERROR = 1 << 4,
} Mode;

/* Everything a run changes: what an FMU state holds (flat, so a state is a memcpy). */
typedef struct {
    Mode mode;
    double time, terminate_at;
    bool terminate_with_discard, stop_requested;
    double f64;
    float f32;
    int8_t i8;
    uint8_t u8;
    int16_t i16;
    uint16_t u16;
    int32_t i32;
    uint32_t u32;
    int64_t i64;
    uint64_t u64;
    bool b;
    int64_t e;
    char str[STR_MAX + 1];
    uint8_t bin[BIN_MAX];
    size_t bin_size;
    double matrix[MATRIX_N];
    uint64_t ids[IDS_N];
    int32_t steps;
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

/* The start values of alltypes3.xml. */
static void set_defaults(Values *v) {
    memset(v, 0, sizeof *v);
    v->mode = MODE_INSTANTIATED;
    v->terminate_at = 9.0;
    v->e = 1;
    for (int i = 0; i < MATRIX_N; i++) v->matrix[i] = i + 1;
    for (int i = 0; i < IDS_N; i++) v->ids[i] = (uint64_t)(i + 1);
}

#define READABLE (MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)
#define INPUT_SETTABLE (MODE_INSTANTIATED | MODE_INIT | MODE_STEP)
#define PARAMETER_SETTABLE (MODE_INSTANTIATED | MODE_INIT)

/* How many values a variable holds (arrays flatten row-major, as FMI 3.0 specifies); 0: no such vr. */
static size_t count_of(fmi3ValueReference vr) {
    if (vr == VR_MATRIX || vr == VR_MATRIX + OUT) return MATRIX_N;
    if (vr == VR_IDS || vr == VR_IDS + OUT) return IDS_N;
    return 1;
}

/* nValues must be the sum of the variables' sizes. */
static bool sizes_ok(Instance *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, size_t nValues) {
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) total += count_of(vr[i]);
    if (total == nValues) return true;
    fail(c, fn, "%zu value references hold %zu values, but nValues is %zu", nvr, total, nValues);
    return false;
}

/* ---- scalar-only types: Float32, Int8, UInt8, Int16, UInt16, UInt32 -------------------------------- */

#define SCALAR_GET_SET(T, VR, FIELD)                                                                           \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3##T values[], \
                          size_t nValues) {                                                                    \
        Instance *c = instance;                                                                                \
        if (!allowed(c, "fmi3Get" #T, READABLE)) return fmi3Error;                                             \
        if (!sizes_ok(c, "fmi3Get" #T, vr, nvr, nValues)) return fmi3Error;                                    \
        for (size_t i = 0; i < nvr; i++) {                                                                     \
            if (vr[i] != (VR) && vr[i] != (VR) + OUT)                                                          \
                return fail(c, "fmi3Get" #T, "no " #T " variable has value reference %u", vr[i]);             \
            values[i] = c->v.FIELD;                                                                            \
        }                                                                                                      \
        return fmi3OK;                                                                                         \
    }                                                                                                          \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                    \
                          const fmi3##T values[], size_t nValues) {                                            \
        Instance *c = instance;                                                                                \
        if (!allowed(c, "fmi3Set" #T, INPUT_SETTABLE)) return fmi3Error;                                       \
        if (!sizes_ok(c, "fmi3Set" #T, vr, nvr, nValues)) return fmi3Error;                                    \
        for (size_t i = 0; i < nvr; i++) {                                                                     \
            if (vr[i] != (VR)) return fail(c, "fmi3Set" #T, "value reference %u is not settable", vr[i]);     \
            c->v.FIELD = values[i];                                                                            \
        }                                                                                                      \
        return fmi3OK;                                                                                         \
    }

SCALAR_GET_SET(Float32, VR_F32, f32)
SCALAR_GET_SET(Int8, VR_I8, i8)
SCALAR_GET_SET(UInt8, VR_U8, u8)
SCALAR_GET_SET(Int16, VR_I16, i16)
SCALAR_GET_SET(UInt16, VR_U16, u16)
SCALAR_GET_SET(UInt32, VR_U32, u32)

/* ---- Float64: time, terminate_at, f64, matrix ------------------------------------------------------ */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    Instance *c = instance;
    size_t k = 0;
    if (!allowed(c, "fmi3GetFloat64", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetFloat64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_TIME: values[k++] = c->v.time; break;
        case VR_TERMINATE_AT: values[k++] = c->v.terminate_at; break;
        case VR_F64:
        case VR_F64 + OUT: values[k++] = c->v.f64; break;
        case VR_MATRIX:
        case VR_MATRIX + OUT:
            for (int j = 0; j < MATRIX_N; j++) values[k++] = c->v.matrix[j];
            break;
        default: return fail(c, "fmi3GetFloat64", "no Float64 variable has value reference %u", vr[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *c = instance;
    size_t k = 0;
    if (!allowed(c, "fmi3SetFloat64", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetFloat64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_TERMINATE_AT:
            if (c->v.mode == MODE_STEP) return fail(c, "fmi3SetFloat64", "terminate_at is fixed after initialization");
            c->v.terminate_at = values[k++];
            break;
        case VR_F64: c->v.f64 = values[k++]; break;
        case VR_MATRIX:
            for (int j = 0; j < MATRIX_N; j++) c->v.matrix[j] = values[k++];
            break;
        default: return fail(c, "fmi3SetFloat64", "value reference %u is not settable", vr[i]);
        }
    }
    return fmi3OK;
}

/* ---- Int32: i32, steps ----------------------------------------------------------------------------- */

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetInt32", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetInt32", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_I32:
        case VR_I32 + OUT: values[i] = c->v.i32; break;
        case VR_STEPS: values[i] = c->v.steps; break;
        default: return fail(c, "fmi3GetInt32", "no Int32 variable has value reference %u", vr[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetInt32", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetInt32", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_I32) return fail(c, "fmi3SetInt32", "value reference %u is not settable", vr[i]);
        c->v.i32 = values[i];
    }
    return fmi3OK;
}

/* ---- Int64: i64 and the enumeration (FMI 3.0 reads and writes Enumerations as Int64) --------------- */

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetInt64", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetInt64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_I64:
        case VR_I64 + OUT: values[i] = c->v.i64; break;
        case VR_ENUM:
        case VR_ENUM + OUT: values[i] = c->v.e; break;
        default: return fail(c, "fmi3GetInt64", "no Int64 or Enumeration variable has value reference %u", vr[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 values[],
                        size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetInt64", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetInt64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_I64: c->v.i64 = values[i]; break;
        case VR_ENUM:
            if (values[i] < 1 || values[i] > 3)
                return fail(c, "fmi3SetInt64", "enum_in: %lld is not an item of Mode (1, 2, 3)", (long long)values[i]);
            c->v.e = values[i];
            break;
        default: return fail(c, "fmi3SetInt64", "value reference %u is not settable", vr[i]);
        }
    }
    return fmi3OK;
}

/* ---- UInt64: u64, ids (an array), n_ids (the structural parameter) --------------------------------- */

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 values[],
                         size_t nValues) {
    Instance *c = instance;
    size_t k = 0;
    if (!allowed(c, "fmi3GetUInt64", READABLE | MODE_INSTANTIATED)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetUInt64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_N_IDS: values[k++] = IDS_N; break;
        case VR_U64:
        case VR_U64 + OUT: values[k++] = c->v.u64; break;
        case VR_IDS:
        case VR_IDS + OUT:
            for (int j = 0; j < IDS_N; j++) values[k++] = c->v.ids[j];
            break;
        default: return fail(c, "fmi3GetUInt64", "no UInt64 variable has value reference %u", vr[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3UInt64 values[], size_t nValues) {
    Instance *c = instance;
    size_t k = 0;
    if (!allowed(c, "fmi3SetUInt64", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetUInt64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_U64: c->v.u64 = values[k++]; break;
        case VR_IDS:
            for (int j = 0; j < IDS_N; j++) c->v.ids[j] = values[k++];
            break;
        case VR_N_IDS:
            return fail(c, "fmi3SetUInt64", "n_ids is a structural parameter, fixed at %d (no configuration mode)",
                        IDS_N);
        default: return fail(c, "fmi3SetUInt64", "value reference %u is not settable", vr[i]);
        }
    }
    return fmi3OK;
}

/* ---- Boolean: b, terminate_with_discard ------------------------------------------------------------ */

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetBoolean", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetBoolean", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_BOOL:
        case VR_BOOL + OUT: values[i] = c->v.b; break;
        case VR_TERMINATE_WITH_DISCARD: values[i] = c->v.terminate_with_discard; break;
        default: return fail(c, "fmi3GetBoolean", "no Boolean variable has value reference %u", vr[i]);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetBoolean", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetBoolean", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_BOOL: c->v.b = values[i]; break;
        case VR_TERMINATE_WITH_DISCARD:
            if (c->v.mode == MODE_STEP)
                return fail(c, "fmi3SetBoolean", "terminate_with_discard is fixed after initialization");
            c->v.terminate_with_discard = values[i];
            break;
        default: return fail(c, "fmi3SetBoolean", "value reference %u is not settable", vr[i]);
        }
    }
    return fmi3OK;
}

/* ---- String and Binary ----------------------------------------------------------------------------- */

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetString", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetString", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_STR && vr[i] != VR_STR + OUT)
            return fail(c, "fmi3GetString", "no String variable has value reference %u", vr[i]);
        values[i] = c->v.str; /* valid until the next call that changes it, as the standard allows */
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetString", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetString", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_STR) return fail(c, "fmi3SetString", "value reference %u is not settable", vr[i]);
        if (values[i] == NULL) return fail(c, "fmi3SetString", "str_in: NULL string");
        if (strlen(values[i]) > STR_MAX)
            return fail(c, "fmi3SetString", "str_in: %zu bytes, more than %d", strlen(values[i]), STR_MAX);
        strcpy(c->v.str, values[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3GetBinary", READABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3GetBinary", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BIN && vr[i] != VR_BIN + OUT)
            return fail(c, "fmi3GetBinary", "no Binary variable has value reference %u", vr[i]);
        valueSizes[i] = c->v.bin_size;
        values[i] = c->v.bin;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    Instance *c = instance;
    if (!allowed(c, "fmi3SetBinary", INPUT_SETTABLE)) return fmi3Error;
    if (!sizes_ok(c, "fmi3SetBinary", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BIN) return fail(c, "fmi3SetBinary", "value reference %u is not settable", vr[i]);
        if (valueSizes[i] > BIN_MAX)
            return fail(c, "fmi3SetBinary", "bin_in: %zu bytes, more than %d", valueSizes[i], BIN_MAX);
        if (valueSizes[i] > 0 && values[i] == NULL) return fail(c, "fmi3SetBinary", "bin_in: NULL data");
        if (valueSizes[i] > 0) memcpy(c->v.bin, values[i], valueSizes[i]);
        c->v.bin_size = valueSizes[i];
    }
    return fmi3OK;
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
    (void)earlyReturnAllowed; /* the model never returns early */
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
    if (instanceName == NULL) instanceName = "AllTypes3";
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
    c->v.steps = 0;
    c->v.stop_requested = false;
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

/* ---- stepping -------------------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *c = instance;
    double h = communicationStepSize, t_end;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi3DoStep", MODE_STEP)) return fmi3Error;
    if (c->v.stop_requested)
        return fail(c, "fmi3DoStep", "the FMU asked to terminate at t = %g; the importer must stop", c->v.time);
    if (!(h >= 0.0)) return fail(c, "fmi3DoStep", "negative communication step size %g", h);
    t_end = currentCommunicationPoint + h;
    c->v.steps++;
    c->v.time = t_end;
    *eventHandlingNeeded = false;
    *earlyReturn = false;
    *lastSuccessfulTime = t_end;
    /* the tolerance absorbs t = k*h rounding, so "t reaches it" holds at the intended step */
    c->v.stop_requested = t_end >= c->v.terminate_at - 1e-9;
    *terminateSimulation = c->v.stop_requested;
    if (c->v.stop_requested && c->log != NULL && c->logging_on)
        c->log(c->env, fmi3OK, "logEvents", "terminate_at reached: asking the importer to stop");
    return c->v.stop_requested && c->v.terminate_with_discard ? fmi3Discard : fmi3OK;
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
UNSUPPORTED0(fmi3EnterConfigurationMode, "n_ids is fixed: the model cannot be reconfigured")
UNSUPPORTED0(fmi3ExitConfigurationMode, "n_ids is fixed: the model cannot be reconfigured")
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
