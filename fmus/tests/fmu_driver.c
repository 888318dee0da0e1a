/* A minimal FMI 2.0 co-simulation master for memory checks (tests/test_fmu_memory.py runs it under
 * valgrind). It loads one FMU binary with dlopen and goes through the whole API once:
 *   instantiate (calloc/free callbacks) -> set values -> initialize -> steps, reading outputs ->
 *   get / set / serialize / deserialize / free FMU state (checking the replay is identical) ->
 *   garbage deserialization (must fail) -> reset -> set values -> re-initialize -> steps ->
 *   terminate -> free; with a second instance alive alongside, and a refused instantiation.
 *
 * usage: fmu_driver LIB.so GUID STEPS STEP_SIZE [r:VR=VALUE | i:VR=VALUE | b:VR=VALUE | o:VR]...
 *   r/i/b set a Real/Integer/Boolean before initialization; o:VR is a Real read after every step.
 * Exit status 0 when every call behaved, 1 otherwise (with the reason on stderr).
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_ARGS 1024  /* Eddy128 has 770 Real outputs */

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} Api;

typedef struct {
    char kind;  /* 'r', 'i', 'b' */
    fmi2ValueReference vr;
    double value;
} Start;

static Start starts[MAX_ARGS];
static size_t n_starts;
static fmi2ValueReference outs[MAX_ARGS];
static size_t n_outs;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static int check(fmi2Status status, fmi2Status expected, const char *what) {
    if (status == expected) return 1;
    fprintf(stderr, "fmu_driver: %s returned %d, expected %d\n", what, (int)status, (int)expected);
    return 0;
}

#define CHECK(call) \
    do { if (!check((call), fmi2OK, #call)) goto fail; } while (0)

static void *symbol(void *lib, const char *name, int *ok) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmu_driver: %s not exported\n", name);
        *ok = 0;
    }
    return p;
}

static int load(void *lib, Api *api) {
    int ok = 1;
    /* POSIX guarantees a data pointer from dlsym converts to a function pointer; memcpy says so to C. */
#define LOAD(field, name)                        \
    do {                                         \
        void *p = symbol(lib, name, &ok);        \
        memcpy(&api->field, &p, sizeof p);       \
    } while (0)
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(setup_experiment, "fmi2SetupExperiment");
    LOAD(enter_init, "fmi2EnterInitializationMode");
    LOAD(exit_init, "fmi2ExitInitializationMode");
    LOAD(terminate, "fmi2Terminate");
    LOAD(reset, "fmi2Reset");
    LOAD(set_real, "fmi2SetReal");
    LOAD(set_integer, "fmi2SetInteger");
    LOAD(set_boolean, "fmi2SetBoolean");
    LOAD(get_real, "fmi2GetReal");
    LOAD(do_step, "fmi2DoStep");
    LOAD(get_state, "fmi2GetFMUstate");
    LOAD(set_state, "fmi2SetFMUstate");
    LOAD(free_state, "fmi2FreeFMUstate");
    LOAD(serialized_size, "fmi2SerializedFMUstateSize");
    LOAD(serialize, "fmi2SerializeFMUstate");
    LOAD(deserialize, "fmi2DeSerializeFMUstate");
#undef LOAD
    return ok;
}

static int set_starts(const Api *api, fmi2Component c) {
    for (size_t i = 0; i < n_starts; i++) {
        const Start *s = &starts[i];
        fmi2Status st;
        if (s->kind == 'r') {
            fmi2Real v = s->value;
            st = api->set_real(c, &s->vr, 1, &v);
        } else if (s->kind == 'i') {
            fmi2Integer v = (fmi2Integer)s->value;
            st = api->set_integer(c, &s->vr, 1, &v);
        } else {
            fmi2Boolean v = s->value != 0.0;
            st = api->set_boolean(c, &s->vr, 1, &v);
        }
        if (!check(st, fmi2OK, "set start value")) return 0;
    }
    return 1;
}

static int initialize(const Api *api, fmi2Component c) {
    return check(api->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK, "fmi2SetupExperiment") &&
           set_starts(api, c) &&
           check(api->enter_init(c), fmi2OK, "fmi2EnterInitializationMode") &&
           check(api->exit_init(c), fmi2OK, "fmi2ExitInitializationMode");
}

/* n steps of size h from *t; the outputs after the last step land in last[]. */
static int steps(const Api *api, fmi2Component c, double *t, double h, long n, double *last) {
    for (long k = 0; k < n; k++) {
        if (!check(api->do_step(c, *t, h, fmi2True), fmi2OK, "fmi2DoStep")) return 0;
        *t += h;
        if (n_outs && !check(api->get_real(c, outs, n_outs, last), fmi2OK, "fmi2GetReal")) return 0;
    }
    return 1;
}

static int parse_args(int argc, char **argv) {
    for (int i = 5; i < argc; i++) {
        const char *a = argv[i];
        unsigned vr;
        double value;
        if (a[0] == 'o' && sscanf(a, "o:%u", &vr) == 1 && n_outs < MAX_ARGS) {
            outs[n_outs++] = vr;
        } else if (strchr("rib", a[0]) && a[1] == ':' && sscanf(a + 2, "%u=%lf", &vr, &value) == 2 &&
                   n_starts < MAX_ARGS) {
            starts[n_starts++] = (Start){a[0], vr, value};
        } else {
            fprintf(stderr, "fmu_driver: bad argument %s\n", a);
            return 0;
        }
    }
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s LIB.so GUID STEPS STEP_SIZE [r:VR=V | i:VR=V | b:VR=V | o:VR]...\n", argv[0]);
        return 2;
    }
    const char *guid = argv[2];
    long n = strtol(argv[3], NULL, 10);
    double h = strtod(argv[4], NULL);
    if (!parse_args(argc, argv) || n < 4 || !(h > 0)) return 2;

    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_driver: %s\n", dlerror());
        return 1;
    }
    Api api;
    int ok = 0;
    fmi2Component c = NULL, other = NULL;
    fmi2FMUstate saved = NULL, copy = NULL;
    fmi2Byte *bytes = NULL, *junk = NULL;
    double t = 0.0, t_saved, t_other = 0.0;
    double *first = calloc(n_outs + 1, sizeof *first), *again = calloc(n_outs + 1, sizeof *again);
    if (!first || !again || !load(lib, &api)) goto fail;

    const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (api.instantiate("refused", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2False)) {
        fprintf(stderr, "fmu_driver: instantiated with a wrong GUID\n");
        goto fail;
    }
    c = api.instantiate("driver", fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2False);
    other = api.instantiate("other", fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2True);
    if (!c || !other) {
        fprintf(stderr, "fmu_driver: fmi2Instantiate failed\n");
        goto fail;
    }
    if (!initialize(&api, c) || !initialize(&api, other)) goto fail;

    /* first half, save, second half; restore and replay the second half: same outputs */
    if (!steps(&api, c, &t, h, n / 2, first)) goto fail;
    CHECK(api.get_state(c, &saved));
    t_saved = t;
    if (!steps(&api, other, &t_other, h, n / 4, again)) goto fail;  /* the other instance moves on too */
    if (!steps(&api, c, &t, h, n - n / 2, first)) goto fail;
    CHECK(api.set_state(c, saved));
    t = t_saved;
    if (!steps(&api, c, &t, h, n - n / 2, again)) goto fail;
    if (memcmp(first, again, n_outs * sizeof *first) != 0) {
        fprintf(stderr, "fmu_driver: replay after fmi2SetFMUstate differs\n");
        goto fail;
    }

    /* serialize, deserialize (fresh and into an existing state), replay again */
    size_t size = 0;
    CHECK(api.serialized_size(c, saved, &size));
    bytes = malloc(size);
    junk = malloc(size);
    if (!bytes || !junk) goto fail;
    CHECK(api.serialize(c, saved, bytes, size));
    CHECK(api.deserialize(c, bytes, size, &copy));
    CHECK(api.deserialize(c, bytes, size, &saved));  /* re-uses the existing allocation */
    CHECK(api.set_state(c, copy));
    t = t_saved;
    if (!steps(&api, c, &t, h, n - n / 2, again)) goto fail;
    if (memcmp(first, again, n_outs * sizeof *first) != 0) {
        fprintf(stderr, "fmu_driver: replay after fmi2DeSerializeFMUstate differs\n");
        goto fail;
    }
    CHECK(api.set_state(other, copy));  /* a state moves between instances */
    CHECK(api.free_state(c, &copy));
    CHECK(api.free_state(c, &saved));
    if (copy || saved) {
        fprintf(stderr, "fmu_driver: fmi2FreeFMUstate left a dangling state\n");
        goto fail;
    }

    /* garbage: the right size and a wrong one, both refused; then restore from a state (allowed after an error) */
    for (size_t i = 0; i < size; i++) junk[i] = (fmi2Byte)(i * 37u + 11u);
    fmi2FMUstate none = NULL;
    if (!check(api.deserialize(c, junk, size, &none), fmi2Error, "fmi2DeSerializeFMUstate(garbage)") ||
        !check(api.deserialize(c, junk, size / 2, &none), fmi2Error, "fmi2DeSerializeFMUstate(short)") || none)
        goto fail;
    CHECK(api.deserialize(other, bytes, size, &copy));
    CHECK(api.set_state(c, copy));
    CHECK(api.free_state(c, &copy));

    /* reset, re-initialize and run again */
    CHECK(api.reset(c));
    t = 0.0;
    if (!initialize(&api, c) || !steps(&api, c, &t, h, n / 2, again)) goto fail;
    CHECK(api.terminate(c));
    CHECK(api.terminate(other));
    ok = 1;

fail:
    if (c) api.free_instance(c);
    if (other) api.free_instance(other);
    free(bytes);
    free(junk);
    free(first);
    free(again);
    /* no dlclose: the library stays mapped to the end so that valgrind can name its functions in a report */
    (void)lib;
    if (ok) printf("fmu_driver: %ld steps, state round trips and reset all ok\n", n);
    return ok ? 0 : 1;
}
