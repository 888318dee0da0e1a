/* FMI 2.0 co-simulation API for any model described by fmu_model.h.
 *
 * Instance lifecycle and state machine, get/set by value reference (the index in the model's variable
 * table), FMU state get/set/free/serialize/deserialize, fmi2Reset and logging. No global state: every
 * instance owns its model struct, so many instances live in one process.
 *
 * Values are guarded here, once for every model, from its variable table: fmi2Set* refuses non-finite
 * values and values outside the declared [min, max]; leaving initialization checks each parameter against
 * its least (then the model's own consistency check); fmi2DoStep refuses step sizes outside
 * [FMU_MIN_STEP, FMU_MAX_STEP] or too small to advance the time; and outputs are checked for finiteness
 * wherever they are computed, so no call returns fmi2OK with a NaN or an infinity to read. A refused
 * computation leaves the instance (in the error state) as it was before it, for diagnosis.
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
    unsigned char *backup;  /* MODEL.size bytes: the model before a computation that may be refused */
    size_t *real_outputs;   /* offsets of the Real outputs, checked after every step: no walk of the table */
    size_t n_real_outputs;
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

static void report_v(Instance *c, const char *fmt, va_list ap) {
    char buf[400];
    vsnprintf(buf, sizeof buf, fmt, ap);
    log_msg(c, fmi2Error, "logStatusError", "%s", buf);
}

/* Log one error without ending the call: for a check that reports every problem it finds. */
static void report(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    report_v(c, fmt, ap);
    va_end(ap);
}

static fmi2Status fail(Instance *c, const char *fmt, ...) {
    if (!c) return fmi2Error;
    va_list ap;
    va_start(ap, fmt);
    report_v(c, fmt, ap);
    va_end(ap);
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
static double value_at(Instance *c, size_t i) { return MODEL.vars[i].type == VT_REAL ? *real_at(c, i) : *int_at(c, i); }
/* " m" after a number in a message, or nothing. */
static const char *unit_of(const VarInfo *v, char buf[24]) {
    snprintf(buf, 24, "%s%s", v->unit ? " " : "", v->unit ? v->unit : "");
    return buf;
}

/* Each parameter against its least (and, defensively, its declared range), then the model's consistency
 * check. With `log`, every problem is reported, each naming the variable, its value and what is accepted;
 * returns the number of problems. */
static int check_parameters(Instance *c, int log) {
    int problems = 0;
    for (size_t i = 0; i < MODEL.nvars; i++) {
        const VarInfo *v = &MODEL.vars[i];
        if (v->causality != CAUS_PARAMETER || v->type == VT_BOOLEAN) continue;
        double x = value_at(c, i), lo = fmax(v->min, v->least);
        if (x >= lo && x <= v->max) continue;  /* false for NaN as well */
        problems++;
        if (!log) continue;
        char u[24];
        unit_of(v, u);
        if (v->least == POSITIVE && x >= v->min && x <= v->max)
            report(c, "invalid parameter: %s = %g%s must be strictly positive and not subnormal (it divides): "
                      "accepted range [%g, %g]%s", v->name, x, u, lo, v->max, u);
        else
            report(c, "invalid parameter: %s = %g%s is outside the accepted range [%g, %g]%s", v->name, x, u, lo,
                   v->max, u);
    }
    ModelMsg msg = {{0}};
    if (MODEL.check(c->model, &msg) != 0) {
        problems++;
        if (log) report(c, "invalid parameters: %s", msg.text);
    }
    return problems;
}

/* The first Real output that is NaN or infinite, or NULL; *count: how many are. */
static const VarInfo *non_finite_output(Instance *c, size_t *count) {
    /* Fast path, every step: the compact offsets rather than a walk of the whole table. */
    size_t k = 0;
    while (k < c->n_real_outputs && isfinite(*(const double *)(c->model + c->real_outputs[k]))) k++;
    *count = 0;
    if (k == c->n_real_outputs) return NULL;
    const VarInfo *first = NULL;
    for (size_t i = 0; i < MODEL.nvars; i++) {
        const VarInfo *v = &MODEL.vars[i];
        if (v->causality != CAUS_OUTPUT || v->type != VT_REAL || isfinite(*real_at(c, i))) continue;
        if (!first) first = v;
        ++*count;
    }
    return first;
}

static const char *number_text(double x) { return isnan(x) ? "NaN" : x > 0 ? "+inf" : "-inf"; }

/* After `fn` computed the outputs at t (from a step that started at t0; NaN: no step) from the model saved in
 * the backup: 1 if every output is finite, else reports the first that is not, puts the model back as it
 * was and enters the error state. */
static int outputs_finite(Instance *c, const char *fn, double t0, double t) {
    size_t n;
    const VarInfo *v = non_finite_output(c, &n);
    if (!v) return 1;
    double x = *(const double *)(c->model + v->offset);
    memcpy(c->model, c->backup, MODEL.size);
    char when[80], more[48] = "";
    if (isnan(t0))
        snprintf(when, sizeof when, "at t = %g s", t);
    else
        snprintf(when, sizeof when, "from t = %g s to %g s", t0, t);
    if (n > 1) snprintf(more, sizeof more, " (and %zu more outputs)", n - 1);
    fail(c, "%s %s: output %s = %s is not finite%s; refused, the FMU keeps its values from before", fn, when,
         v->name, number_text(x), more);
    return 0;
}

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

/* Outputs for the current values before a get; 0 (and the error state) if they would not be finite. */
static int refresh_outputs(Instance *c, const char *fn) {
    if (c->dyn.dirty && (c->dyn.state & (ST_INIT_MODE | ST_STEP_COMPLETE | ST_TERMINATED))) {
        /* Invalid parameters are refused on leaving initialization; until then keep the outputs
         * as they are rather than hand out values computed from them (NaN, inf). */
        if (c->dyn.state == ST_INIT_MODE && check_parameters(c, 0) != 0) return 1;
        memcpy(c->backup, c->model, MODEL.size);
        if (c->dyn.state == ST_INIT_MODE) MODEL.init(c->model, c->dyn.time);
        MODEL.outputs(c->model, c->dyn.time);
        if (!outputs_finite(c, fn, NAN, c->dyn.time)) return 0;
        c->dyn.dirty = 0;
    }
    return 1;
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
    c->backup = cb->allocateMemory(1, MODEL.size);
    for (size_t i = 0; i < MODEL.nvars; i++)
        c->n_real_outputs += MODEL.vars[i].causality == CAUS_OUTPUT && MODEL.vars[i].type == VT_REAL;
    c->real_outputs = cb->allocateMemory(c->n_real_outputs + 1, sizeof(size_t));
    if (!c->name || !c->model || !c->backup || !c->real_outputs) {
        if (c->name) cb->freeMemory(c->name);
        if (c->model) cb->freeMemory(c->model);
        if (c->backup) cb->freeMemory(c->backup);
        if (c->real_outputs) cb->freeMemory(c->real_outputs);
        cb->freeMemory(c);
        return NULL;
    }
    for (size_t i = 0, k = 0; i < MODEL.nvars; i++)
        if (MODEL.vars[i].causality == CAUS_OUTPUT && MODEL.vars[i].type == VT_REAL) c->real_outputs[k++] = MODEL.vars[i].offset;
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
    free_memory(c->backup);
    free_memory(c->real_outputs);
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
    if (stop_defined && !(t_stop >= t0))  /* NaN too */
        return fail(c, "fmi2SetupExperiment: stop time %g is not a time at or after the start time %g", t_stop, t0);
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
    if (check_parameters(c, 1) != 0) {
        c->dyn.state = ST_ERROR;
        return fmi2Error;
    }
    memcpy(c->backup, c->model, MODEL.size);
    MODEL.init(c->model, c->dyn.time);
    MODEL.outputs(c->model, c->dyn.time);
    if (!outputs_finite(c, "fmi2ExitInitializationMode", NAN, c->dyn.time)) return fmi2Error;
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
        fail(c, "%s: %s = %s is not a finite number", fn, v->name, number_text(value));
        return 0;
    }
    if (value < v->min || value > v->max) {
        char u[24];
        fail(c, "%s: %s = %g%s is outside the declared range [%g, %g]%s", fn, v->name, value, unit_of(v, u), v->min,
             v->max, u);
        return 0;
    }
    return 1;
}

/* After a set wrote variable vr: an input tells the model's input_set hook, if it has one. */
static void input_written(Instance *c, fmi2ValueReference vr) {
    if (MODEL.input_set && MODEL.vars[vr].causality == CAUS_INPUT) MODEL.input_set(c->model, MODEL.vars[vr].offset);
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetReal", GET_STATES) || !refresh_outputs(c, "fmi2GetReal")) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2GetReal", vr[i], VT_REAL)) return fmi2Error;
        value[i] = *real_at(c, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetInteger", GET_STATES) || !refresh_outputs(c, "fmi2GetInteger")) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (!check_vr(c, "fmi2GetInteger", vr[i], VT_INTEGER)) return fmi2Error;
        value[i] = *int_at(c, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetBoolean", GET_STATES) || !refresh_outputs(c, "fmi2GetBoolean")) return fmi2Error;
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
        input_written(c, vr[i]);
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
        input_written(c, vr[i]);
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
        input_written(c, vr[i]);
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
    if (!refresh_outputs(c, "fmi2GetFMUstate")) return fmi2Error;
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

/* A refused communication step size, with the accepted ones. */
static fmi2Status bad_step(Instance *c, double h, const char *why) {
    return fail(c, "fmi2DoStep: communication step size h = %g s %s; accepted: %g s <= h <= %g s with t + h > t", h,
                why, FMU_MIN_STEP, FMU_MAX_STEP);
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *c = comp;
    (void)no_set_prior;
    if (!allowed(c, "fmi2DoStep", ST_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0)) return bad_step(c, h, "must be positive");  /* NaN too */
    if (!(h <= FMU_MAX_STEP)) return bad_step(c, h, "is larger than the maximum");
    if (h < FMU_MIN_STEP) return bad_step(c, h, "is subnormal");
    double tol = 1e-9 * fmax(1.0, fabs(c->dyn.time));
    if (fabs(t - c->dyn.time) > tol)
        return fail(c, "fmi2DoStep: communication point %.17g differs from the FMU time %.17g", t, c->dyn.time);
    if (t + h == t) {  /* the time would not advance: the same step would be taken again and again */
        char why[96];
        snprintf(why, sizeof why, "is too small to advance t = %.17g s (t + h == t)", t);
        return bad_step(c, h, why);
    }
    memcpy(c->backup, c->model, MODEL.size);
    ModelMsg msg = {{0}};
    if (MODEL.step(c->model, t, h, &msg) != 0) {
        memcpy(c->model, c->backup, MODEL.size);
        return fail(c, "fmi2DoStep at t = %g: %s", t, msg.text);
    }
    MODEL.outputs(c->model, t + h);
    if (!outputs_finite(c, "fmi2DoStep", t, t + h)) return fmi2Error;
    c->dyn.time = t + h;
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
