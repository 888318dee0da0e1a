/* FMI 2.0 co-simulation API for any model described by fmu_model.h.
 *
 * Instance lifecycle and state machine, get/set by value reference (the index in the model's variable
 * table), FMU state get/set/free/serialize/deserialize, fmi2Reset and logging. No global state: every
 * instance owns its model struct, so many instances live in one process.
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_TERMINATED = 1 << 3,
    ST_ERROR = 1 << 4,
} State;

#define ANY_STATE (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_TERMINATED | ST_ERROR)

/* What an FMU state snapshot holds: everything that changes during a run. */
typedef struct {
    State state;
    double time;
    int dirty;       /* outputs must be recomputed before the next get */
} Dynamic;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    Dynamic dyn;
    unsigned char *model;   /* MODEL.size bytes */
} Instance;

typedef struct {
    Dynamic dyn;
    unsigned char model[];  /* MODEL.size bytes */
} Snapshot;

static const char SERIAL_MAGIC[8] = {'S', 'E', 'A', 'A', 'I', 'R', 'S', '1'};

static void log_msg(const Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    if (!c->cb.logger) return;
    if (status == fmi2OK && !c->logging_on) return;
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger treats its message as a format string; pass ours through "%s" */
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", buf);
}

static fmi2Status fail(Instance *c, const char *fmt, ...) {
    if (!c) return fmi2Error;
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    log_msg(c, fmi2Error, "logStatusError", "%s", buf);
    c->dyn.state = ST_ERROR;
    return fmi2Error;
}

static int allowed(Instance *c, const char *fn, int states) {
    if (!c) return 0;
    if (c->dyn.state & states) return 1;
    fail(c, "%s: not allowed in the current state", fn);
    return 0;
}

static double *real_at(Instance *c, size_t i) { return (double *)(c->model + MODEL.vars[i].offset); }
static int *int_at(Instance *c, size_t i) { return (int *)(c->model + MODEL.vars[i].offset); }

static void set_start_values(Instance *c) {
    memset(c->model, 0, MODEL.size);
    for (size_t i = 0; i < MODEL.nvars; i++) {
        const VarInfo *v = &MODEL.vars[i];
        if (v->type == VT_REAL)
            *real_at(c, i) = v->start;
        else
            *int_at(c, i) = (int)v->start;
    }
    c->dyn.time = 0.0;
    c->dyn.dirty = 1;
}

static void refresh_outputs(Instance *c) {
    if (c->dyn.dirty && (c->dyn.state & (ST_INIT_MODE | ST_STEP_COMPLETE | ST_TERMINATED))) {
        if (c->dyn.state == ST_INIT_MODE) {
            /* Invalid parameters are refused on leaving initialization; until then keep the outputs
             * as they are rather than hand out values computed from them (NaN, inf). */
            ModelMsg msg = {{0}};
            if (MODEL.check(c->model, &msg) != 0) return;
            MODEL.init(c->model, c->dyn.time);
        }
        MODEL.outputs(c->model, c->dyn.time);
        c->dyn.dirty = 0;
    }
}

/* ---- inquiry, logging ---------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetDebugLogging", ANY_STATE)) return fmi2Error;
    (void)n;
    (void)cats;
    c->logging_on = on;
    return fmi2OK;
}

/* ---- lifecycle ----------------------------------------------------------------------------------- */

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)location;
    (void)visible;
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    Instance tmp = {.cb = *cb, .name = (char *)(name ? name : "?"), .logging_on = logging_on};
    if (type != fmi2CoSimulation) {
        log_msg(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: only co-simulation is supported");
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL.guid) != 0) {
        log_msg(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: GUID %s does not match %s",
                guid ? guid : "(null)", MODEL.guid);
        return NULL;
    }
    Instance *c = cb->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    *c = tmp;
    c->name = cb->allocateMemory(strlen(tmp.name) + 1, 1);
    c->model = cb->allocateMemory(1, MODEL.size);
    if (!c->name || !c->model) {
        if (c->name) cb->freeMemory(c->name);
        if (c->model) cb->freeMemory(c->model);
        cb->freeMemory(c);
        return NULL;
    }
    strcpy(c->name, tmp.name);
    c->dyn.state = ST_INSTANTIATED;
    set_start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return;
    fmi2CallbackFreeMemory free_memory = c->cb.freeMemory;
    free_memory(c->model);
    free_memory(c->name);
    free_memory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_defined, fmi2Real t_stop) {
    Instance *c = comp;
    (void)tol_defined;
    (void)tol;
    if (!allowed(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(t0)) return fail(c, "fmi2SetupExperiment: start time must be finite");
    if (stop_defined && t_stop < t0) return fail(c, "fmi2SetupExperiment: stop time before start time");
    c->dyn.time = t0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    c->dyn.state = ST_INIT_MODE;
    c->dyn.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2ExitInitializationMode", ST_INIT_MODE)) return fmi2Error;
    ModelMsg msg = {{0}};
    if (MODEL.check(c->model, &msg) != 0) return fail(c, "invalid parameters: %s", msg.text);
    MODEL.init(c->model, c->dyn.time);
    MODEL.outputs(c->model, c->dyn.time);
    c->dyn.dirty = 0;
    c->dyn.state = ST_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2Terminate", ST_STEP_COMPLETE)) return fmi2Error;
    c->dyn.state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2Reset", ANY_STATE)) return fmi2Error;
    c->dyn.state = ST_INSTANTIATED;
    set_start_values(c);
    return fmi2OK;
}

/* ---- get / set ----------------------------------------------------------------------------------- */

#define GET_STATES (ST_INIT_MODE | ST_STEP_COMPLETE | ST_TERMINATED | ST_ERROR)
#define SET_STATES (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE)

static int check_vr(Instance *c, const char *fn, fmi2ValueReference vr, VarType type) {
    if (vr >= MODEL.nvars || MODEL.vars[vr].type != type) {
        fail(c, "%s: unknown value reference %u", fn, vr);
        return 0;
    }
    return 1;
}

/* Whether a value may be written now: parameters are fixed once initialization ends, outputs never. */
static int check_set(Instance *c, const char *fn, fmi2ValueReference vr, double value) {
    const VarInfo *v = &MODEL.vars[vr];
    if (v->causality == CAUS_OUTPUT) {
        fail(c, "%s: %s is an output and cannot be set", fn, v->name);
        return 0;
    }
    if (v->causality == CAUS_PARAMETER && c->dyn.state == ST_STEP_COMPLETE) {
        fail(c, "%s: parameter %s is fixed after initialization", fn, v->name);
        return 0;
    }
    if (!isfinite(value)) {
        fail(c, "%s: %s = %s is not a finite number", fn, v->name, isnan(value) ? "NaN" : value > 0 ? "+inf" : "-inf");
        return 0;
    }
    if (value < v->min || value > v->max) {
        fail(c, "%s: %s = %g is outside [%g, %g]", fn, v->name, value, v->min, v->max);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetReal", GET_STATES)) return fmi2Error;
    refresh_outputs(c);
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2GetReal", vr[i], VT_REAL)) return fmi2Error;
        value[i] = *real_at(c, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetInteger", GET_STATES)) return fmi2Error;
    refresh_outputs(c);
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2GetInteger", vr[i], VT_INTEGER)) return fmi2Error;
        value[i] = *int_at(c, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetBoolean", GET_STATES)) return fmi2Error;
    refresh_outputs(c);
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2GetBoolean", vr[i], VT_BOOLEAN)) return fmi2Error;
        value[i] = *int_at(c, vr[i]) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Instance *c = comp;
    (void)value;
    if (!allowed(c, "fmi2GetString", GET_STATES)) return fmi2Error;
    if (n > 0) return fail(c, "fmi2GetString: unknown value reference %u", vr[0]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetReal", SET_STATES)) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2SetReal", vr[i], VT_REAL) || !check_set(c, "fmi2SetReal", vr[i], value[i]))
            return fmi2Error;
        *real_at(c, vr[i]) = value[i];
    }
    c->dyn.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetInteger", SET_STATES)) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2SetInteger", vr[i], VT_INTEGER) || !check_set(c, "fmi2SetInteger", vr[i], value[i]))
            return fmi2Error;
        *int_at(c, vr[i]) = value[i];
    }
    c->dyn.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetBoolean", SET_STATES)) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2SetBoolean", vr[i], VT_BOOLEAN) || !check_set(c, "fmi2SetBoolean", vr[i], value[i] != 0))
            return fmi2Error;
        *int_at(c, vr[i]) = value[i] ? 1 : 0;
    }
    c->dyn.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Instance *c = comp;
    (void)value;
    if (!allowed(c, "fmi2SetString", SET_STATES)) return fmi2Error;
    if (n > 0) return fail(c, "fmi2SetString: unknown value reference %u", vr[0]);
    return fmi2OK;
}

/* ---- FMU state ----------------------------------------------------------------------------------- */

static size_t snapshot_size(void) { return sizeof(Snapshot) + MODEL.size; }

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetFMUstate", ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_TERMINATED))
        return fmi2Error;
    refresh_outputs(c);
    Snapshot *s = *state;
    if (!s) {
        s = c->cb.allocateMemory(1, snapshot_size());
        if (!s) return fail(c, "fmi2GetFMUstate: out of memory");
    }
    s->dyn = c->dyn;
    memcpy(s->model, c->model, MODEL.size);
    *state = s;
    return fmi2OK;
}

/* Also allowed after an error: FMI 2.0 lets a master restart from a state saved before it (2.1.3). */
fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetFMUstate", ANY_STATE)) return fmi2Error;
    const Snapshot *s = state;
    if (!s) return fail(c, "fmi2SetFMUstate: null state");
    c->dyn = s->dyn;
    memcpy(c->model, s->model, MODEL.size);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = comp;
    if (!c) return fmi2Error;
    if (state && *state) {
        c->cb.freeMemory(*state);
        *state = NULL;
    }
    return fmi2OK;
}

/* Serialized layout: magic, GUID (NUL-padded to 40 bytes), model size, then the snapshot bytes. */
#define GUID_FIELD 40
static size_t serialized_size(void) { return sizeof SERIAL_MAGIC + GUID_FIELD + sizeof(uint64_t) + snapshot_size(); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SerializedFMUstateSize", ANY_STATE)) return fmi2Error;
    (void)state;
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SerializeFMUstate", ANY_STATE)) return fmi2Error;
    if (!state) return fail(c, "fmi2SerializeFMUstate: null state");
    if (size < serialized_size()) return fail(c, "fmi2SerializeFMUstate: buffer too small");
    unsigned char *p = (unsigned char *)bytes;
    char guid[GUID_FIELD] = {0};
    strncpy(guid, MODEL.guid, GUID_FIELD - 1);
    uint64_t model_size = MODEL.size;
    memcpy(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC);
    p += sizeof SERIAL_MAGIC;
    memcpy(p, guid, GUID_FIELD);
    p += GUID_FIELD;
    memcpy(p, &model_size, sizeof model_size);
    p += sizeof model_size;
    memcpy(p, state, snapshot_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    Instance *c = comp;
    if (!allowed(c, "fmi2DeSerializeFMUstate", ANY_STATE)) return fmi2Error;
    if (size != serialized_size()) return fail(c, "fmi2DeSerializeFMUstate: %zu bytes, expected %zu", size, serialized_size());
    const unsigned char *p = (const unsigned char *)bytes;
    char guid[GUID_FIELD] = {0};
    strncpy(guid, MODEL.guid, GUID_FIELD - 1);
    uint64_t model_size;
    memcpy(&model_size, p + sizeof SERIAL_MAGIC + GUID_FIELD, sizeof model_size);
    if (memcmp(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0 || memcmp(p + sizeof SERIAL_MAGIC, guid, GUID_FIELD) != 0 ||
        model_size != MODEL.size)
        return fail(c, "fmi2DeSerializeFMUstate: bytes are not a state of this FMU (%s)", MODEL.guid);
    Snapshot *s = *state;
    if (!s) {
        s = c->cb.allocateMemory(1, snapshot_size());
        if (!s) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(s, p + sizeof SERIAL_MAGIC + GUID_FIELD + sizeof model_size, snapshot_size());
    *state = s;
    return fmi2OK;
}

/* ---- not provided (capability flags false) ------------------------------------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                        fmi2Real dvu[]) {
    (void)vu, (void)nu, (void)vk, (void)nk, (void)dvk, (void)dvu;
    return fail(comp, "fmi2GetDirectionalDerivative: not provided by this FMU");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return fail(comp, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return fail(comp, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    (void)comp;
    return fmi2OK;  /* steps are synchronous: nothing runs to cancel */
}

/* ---- stepping ------------------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *c = comp;
    (void)no_set_prior;
    if (!allowed(c, "fmi2DoStep", ST_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) return fail(c, "fmi2DoStep: step size %g must be positive", h);
    double tol = 1e-9 * fmax(1.0, fabs(c->dyn.time));
    if (fabs(t - c->dyn.time) > tol)
        return fail(c, "fmi2DoStep: communication point %.17g differs from the FMU time %.17g", t, c->dyn.time);
    ModelMsg msg = {{0}};
    if (MODEL.step(c->model, t, h, &msg) != 0) return fail(c, "fmi2DoStep at t = %g: %s", t, msg.text);
    c->dyn.time = t + h;
    MODEL.outputs(c->model, c->dyn.time);
    c->dyn.dirty = 0;
    return fmi2OK;
}

static fmi2Status status_unknown(Instance *c, const char *fn) {
    return fail(c, "%s: no asynchronous step is pending", fn);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return status_unknown(comp, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = comp;
    if (s == fmi2LastSuccessfulTime && allowed(c, "fmi2GetRealStatus", GET_STATES)) {
        *value = c->dyn.time;
        return fmi2OK;
    }
    return status_unknown(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return status_unknown(comp, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    return status_unknown(comp, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return status_unknown(comp, "fmi2GetStringStatus");
}
