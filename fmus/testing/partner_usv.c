/* PartnerUSV: a TEST FIXTURE, not a seaair model.
 *
 * A kinematic surface vehicle written the way many exporters write an FMI 2.0 co-simulation FMU: one
 * self-contained file, a hand-written modelDescription.xml (partner_usv.xml) and get/set as a switch
 * over value references. It deliberately shares nothing with fmus/common, so that the orchestrator is
 * tested against an FMU it did not shape. It also differs from our USV the way a partner's model would:
 * other variable names, positions in km, no current inputs, no energy outputs, no FMU-state support
 * (canGetAndSetFMUstate="false": a master must use fmi2Reset or re-instantiate).
 *
 * Model (heading from +east counter-clockwise, like ours):
 *   d(heading)/dt = wrap(heading_setpoint - heading) / T_heading
 *   d(speed)/dt   = (clamp(speed_setpoint, 0, SPEED_MAX) - speed) / T_speed
 *   d(east)/dt    = speed cos(heading),  d(north)/dt = speed sin(heading)
 * integrated with explicit Euler sub-steps of at most MAX_SUBSTEP seconds.
 *
 * Fault injection, for the orchestrator's tests (all off by default):
 *   fail_at_time  >= 0: fmi2DoStep from a communication point t >= fail_at_time returns fmi2Error and
 *                       logs why (an FMU that fails mid-run);
 *   crash_at_time >= 0: fmi2DoStep from t >= crash_at_time writes through a NULL pointer (an FMU that
 *                       takes its host process down, for crash isolation);
 *   broken_reset = true: fmi2Reset returns fmi2OK but keeps the vehicle state (the classic exporter bug:
 *                       the lazy "already initialized" flag is not cleared, so re-initialization keeps
 *                       the old position and heading);
 *   discard_at_time >= 0: the fmi2DoStep whose step reaches discard_at_time computes up to it and returns
 *                       fmi2Discard with fmi2Terminated true (an FMU asking to stop, not failing);
 *                       fmi2LastSuccessfulTime is discard_at_time and a later fmi2DoStep is an error;
 *   hang_at_time  >= 0: fmi2DoStep from t >= hang_at_time never returns (an FMU that deadlocks).
 */
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

/* Must equal the guid in partner_usv.xml (CMake checks this at configure time). */
#define MODEL_GUID "{8c4e2d7a-51b3-4f6e-a2d9-3e7b1c05f4a8}"

#define MAX_SUBSTEP 0.01 /* [s] Euler sub-step: small against T_heading, T_speed */
#define SPEED_MAX 5.0    /* [m/s] */
#define M_PER_KM 1000.0

/* Value references, as in partner_usv.xml. */
enum {
    VR_HEADING_SETPOINT = 0,
    VR_SPEED_SETPOINT = 1,
    VR_POS_EAST = 2,
    VR_POS_NORTH = 3,
    VR_HEADING = 4,
    VR_SPEED = 5,
    VR_EAST0 = 6,
    VR_NORTH0 = 7,
    VR_HEADING0 = 8,
    VR_SPEED0 = 9,
    VR_T_HEADING = 10,
    VR_T_SPEED = 11,
    VR_FAIL_AT_TIME = 12,
    VR_CRASH_AT_TIME = 13,
    VR_BROKEN_RESET = 14, /* Boolean */
    VR_DISCARD_AT_TIME = 15,
    VR_HANG_AT_TIME = 16,
};

/* FMI 2.0 co-simulation states, as bits so that a call can name every state it is allowed in. */
typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_STEP = 1 << 2,
    MODE_TERMINATED = 1 << 3,
    MODE_ERROR = 1 << 4,
} Mode;

typedef struct {
    /* parameters (positions in km, as the model description declares them) */
    double east0, north0, heading0, speed0, T_heading, T_speed, fail_at_time, crash_at_time, discard_at_time,
        hang_at_time;
    int broken_reset;
    /* inputs */
    double heading_setpoint, speed_setpoint;
    /* state, in SI units inside */
    double east, north, heading, speed, time;
    int seeded; /* state taken from the parameters (done once, at fmi2ExitInitializationMode) */
    int stopped; /* discard_at_time was reached: the FMU asked to terminate */
} Model;

typedef struct {
    Model m;
    Mode mode;
    char *name;
    int logging_on;
    fmi2CallbackFunctions cb;
} Instance;

/* ---- helpers --------------------------------------------------------------------------------------- */

static void logf_(const Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (c == NULL || !c->cb.logger) return;
    if (status == fmi2OK && !c->logging_on) return; /* errors are always reported */
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger takes a format string: never hand it text that may hold a '%' */
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", buf);
}

static fmi2Status error(Instance *c, const char *fn, const char *what) {
    logf_(c, fmi2Error, "logStatusError", "%s: %s", fn, what);
    return fmi2Error;
}

/* Is fn allowed in the current mode? Logs and answers fmi2Error when not. */
static int allowed(Instance *c, const char *fn, unsigned modes) {
    if (c == NULL) return 0;
    if (c->mode & modes) return 1;
    logf_(c, fmi2Error, "logStatusError", "%s: not allowed in the current state (%d)", fn, (int)c->mode);
    return 0;
}

static void set_defaults(Model *m) {
    memset(m, 0, sizeof *m);
    m->east0 = 0.0;
    m->north0 = 0.0;
    m->heading0 = 0.0;
    m->speed0 = 0.0;
    m->T_heading = 2.0;
    m->T_speed = 5.0;
    m->fail_at_time = -1.0;
    m->crash_at_time = -1.0;
    m->discard_at_time = -1.0;
    m->hang_at_time = -1.0;
    m->broken_reset = 0;
    m->heading_setpoint = 0.0;
    m->speed_setpoint = 1.5;
}

static void seed_state(Model *m) {
    m->east = m->east0 * M_PER_KM;
    m->north = m->north0 * M_PER_KM;
    m->heading = m->heading0;
    m->speed = m->speed0;
    m->seeded = 1;
}

/* Outputs: before initialization is done they follow the parameters (the initial unknowns depend on
 * them), afterwards the state. */
static double output(const Model *m, fmi2ValueReference vr) {
    int from_params = !m->seeded;
    switch (vr) {
    case VR_POS_EAST: return from_params ? m->east0 : m->east / M_PER_KM;
    case VR_POS_NORTH: return from_params ? m->north0 : m->north / M_PER_KM;
    case VR_HEADING: return from_params ? m->heading0 : m->heading;
    default: return from_params ? m->speed0 : m->speed; /* VR_SPEED */
    }
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

static void advance(Model *m, double h) {
    int n = (int)ceil(h / MAX_SUBSTEP);
    double dt = n > 0 ? h / n : 0.0;
    double speed_cmd = clamp(m->speed_setpoint, 0.0, SPEED_MAX);
    for (int i = 0; i < n; i++) {
        double e = m->heading_setpoint - m->heading;
        double de = atan2(sin(e), cos(e)); /* shortest way round */
        double ve = m->speed * cos(m->heading), vn = m->speed * sin(m->heading);
        m->heading += dt * de / m->T_heading;
        m->speed += dt * (speed_cmd - m->speed) / m->T_speed;
        m->east += dt * ve;
        m->north += dt * vn;
    }
}

/* A real segmentation fault, as a buggy FMU produces one. The volatile pointer keeps the compiler from
 * proving it NULL and emitting a trap instruction (SIGILL) instead of the write. */
static void crash(void) {
    int *volatile p = NULL;
    *p = 42;
    raise(SIGSEGV); /* only reached when a handler swallowed the fault */
}

/* Hung in native code for good: signals interrupt pause() but control never returns to the host, so
 * a Python host cannot even run its SIGINT handler (what a deadlocked FMU does to its process). */
static void hang(void) {
    for (;;) pause();
}

/* ---- inquiry, instantiation ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = comp;
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    c->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL; /* FMI 2.0 requires a logger */
    if (instanceName == NULL) instanceName = "PartnerUSV";
    c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->cb = *functions;
    c->logging_on = loggingOn;
    c->name = malloc(strlen(instanceName) + 1);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        logf_(c, fmi2Error, "logStatusError", "fmi2Instantiate: %s",
              fmuType != fmi2CoSimulation ? "only co-simulation is supported" : "GUID does not match");
        free(c->name);
        free(c);
        return NULL;
    }
    set_defaults(&c->m);
    c->mode = MODE_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = comp;
    if (c == NULL) return;
    free(c->name);
    free(c);
}

/* ---- initialization, termination, reset ------------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!allowed(c, "fmi2SetupExperiment", MODE_INSTANTIATED)) return fmi2Error;
    c->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2EnterInitializationMode", MODE_INSTANTIATED)) return fmi2Error;
    c->mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2ExitInitializationMode", MODE_INIT)) return fmi2Error;
    if (!(c->m.T_heading > 0.0) || !(c->m.T_speed > 0.0)) {
        c->mode = MODE_ERROR;
        return error(c, "fmi2ExitInitializationMode", "T_heading and T_speed must be positive");
    }
    if (!c->m.seeded) seed_state(&c->m);
    c->mode = MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2Terminate", MODE_STEP | MODE_ERROR)) return fmi2Error;
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = comp;
    if (!allowed(c, "fmi2Reset", MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR))
        return fmi2Error;
    c->mode = MODE_INSTANTIATED;
    if (c->m.broken_reset) return fmi2OK; /* the injected bug: state, time and `seeded` survive */
    set_defaults(&c->m);
    return fmi2OK;
}

/* ---- get and set ----------------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = comp;
    const Model *m;
    if (!allowed(c, "fmi2GetReal", MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)) return fmi2Error;
    m = &c->m;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_HEADING_SETPOINT: value[i] = m->heading_setpoint; break;
        case VR_SPEED_SETPOINT: value[i] = m->speed_setpoint; break;
        case VR_POS_EAST:
        case VR_POS_NORTH:
        case VR_HEADING:
        case VR_SPEED: value[i] = output(m, vr[i]); break;
        case VR_EAST0: value[i] = m->east0; break;
        case VR_NORTH0: value[i] = m->north0; break;
        case VR_HEADING0: value[i] = m->heading0; break;
        case VR_SPEED0: value[i] = m->speed0; break;
        case VR_T_HEADING: value[i] = m->T_heading; break;
        case VR_T_SPEED: value[i] = m->T_speed; break;
        case VR_FAIL_AT_TIME: value[i] = m->fail_at_time; break;
        case VR_CRASH_AT_TIME: value[i] = m->crash_at_time; break;
        case VR_DISCARD_AT_TIME: value[i] = m->discard_at_time; break;
        case VR_HANG_AT_TIME: value[i] = m->hang_at_time; break;
        default: return error(c, "fmi2GetReal", "unknown value reference");
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = comp;
    Model *m;
    if (!allowed(c, "fmi2SetReal", MODE_INSTANTIATED | MODE_INIT | MODE_STEP)) return fmi2Error;
    m = &c->m;
    for (size_t i = 0; i < nvr; i++) {
        int is_input = vr[i] == VR_HEADING_SETPOINT || vr[i] == VR_SPEED_SETPOINT;
        if (!isfinite(value[i])) return error(c, "fmi2SetReal", "value is not finite");
        if (!is_input && c->mode == MODE_STEP) return error(c, "fmi2SetReal", "parameters are fixed after initialization");
        switch (vr[i]) {
        case VR_HEADING_SETPOINT: m->heading_setpoint = value[i]; break;
        case VR_SPEED_SETPOINT: m->speed_setpoint = value[i]; break;
        case VR_EAST0: m->east0 = value[i]; break;
        case VR_NORTH0: m->north0 = value[i]; break;
        case VR_HEADING0: m->heading0 = value[i]; break;
        case VR_SPEED0: m->speed0 = value[i]; break;
        case VR_T_HEADING: m->T_heading = value[i]; break;
        case VR_T_SPEED: m->T_speed = value[i]; break;
        case VR_FAIL_AT_TIME: m->fail_at_time = value[i]; break;
        case VR_CRASH_AT_TIME: m->crash_at_time = value[i]; break;
        case VR_DISCARD_AT_TIME: m->discard_at_time = value[i]; break;
        case VR_HANG_AT_TIME: m->hang_at_time = value[i]; break;
        default: return error(c, "fmi2SetReal", "unknown or read-only value reference");
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2GetBoolean", MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BROKEN_RESET) return error(c, "fmi2GetBoolean", "unknown value reference");
        value[i] = c->m.broken_reset ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *c = comp;
    if (!allowed(c, "fmi2SetBoolean", MODE_INSTANTIATED | MODE_INIT)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BROKEN_RESET) return error(c, "fmi2SetBoolean", "unknown value reference");
        c->m.broken_reset = value[i] != fmi2False;
    }
    return fmi2OK;
}

/* No Integer or String variables: only an empty request succeeds. */
fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : error(comp, "fmi2GetInteger", "the model has no Integer variables");
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : error(comp, "fmi2SetInteger", "the model has no Integer variables");
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : error(comp, "fmi2GetString", "the model has no String variables");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr == 0 ? fmi2OK : error(comp, "fmi2SetString", "the model has no String variables");
}

/* ---- stepping -------------------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = comp;
    Model *m;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(c, "fmi2DoStep", MODE_STEP)) return fmi2Error;
    m = &c->m;
    if (!(h >= 0.0)) return error(c, "fmi2DoStep", "negative communication step size");
    /* the tolerance absorbs t = k*h rounding, so "t reaches it" holds at the intended step */
    if (m->crash_at_time >= 0.0 && t >= m->crash_at_time - 1e-9) crash();
    if (m->hang_at_time >= 0.0 && t >= m->hang_at_time - 1e-9) hang();
    if (m->fail_at_time >= 0.0 && t >= m->fail_at_time - 1e-9) {
        c->mode = MODE_ERROR;
        logf_(c, fmi2Error, "logStatusError",
              "fmi2DoStep: injected failure: fail_at_time = %g s reached at t = %g s", m->fail_at_time, t);
        return fmi2Error;
    }
    if (m->stopped) return error(c, "fmi2DoStep", "the FMU asked to terminate (discard_at_time reached)");
    if (m->discard_at_time >= 0.0 && t + h >= m->discard_at_time - 1e-9) {
        /* only the part of the step up to discard_at_time is computed, as fmi2Discard means */
        if (m->discard_at_time > t) advance(m, m->discard_at_time - t);
        m->time = m->discard_at_time > t ? m->discard_at_time : t;
        m->stopped = 1;
        logf_(c, fmi2Discard, "logStatusDiscard", "fmi2DoStep: discard_at_time = %g s reached: terminating",
              m->discard_at_time);
        return fmi2Discard;
    }
    advance(m, h);
    m->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    return error(comp, "fmi2CancelStep", "steps never run asynchronously");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return error(comp, "fmi2GetStatus", "steps never run asynchronously");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = comp;
    if (c == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return error(c, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is known");
    *value = c->m.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return error(comp, "fmi2GetIntegerStatus", "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = comp;
    if (c == NULL) return fmi2Error;
    if (s != fmi2Terminated) return error(c, "fmi2GetBooleanStatus", "only fmi2Terminated is known");
    *value = c->m.stopped ? fmi2True : fmi2False; /* true once discard_at_time asked to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return error(comp, "fmi2GetStringStatus", "no string status");
}

/* ---- not supported (canGetAndSetFMUstate, canInterpolateInputs, ... are false) --------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return error(comp, "fmi2GetFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    return error(comp, "fmi2SetFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return error(comp, "fmi2FreeFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    return error(comp, "fmi2SerializedFMUstateSize", "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return error(comp, "fmi2SerializeFMUstate", "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return error(comp, "fmi2DeSerializeFMUstate", "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return error(comp, "fmi2GetDirectionalDerivative", "not supported (providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return error(comp, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return error(comp, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
}
