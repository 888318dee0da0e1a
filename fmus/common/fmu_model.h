/* The contract between one model's equations and the shared FMI 2.0 glue.
 *
 * A model is a plain-old-data struct (no pointers, so an FMU state is a byte copy) plus a table that
 * describes every variable of it. The glue implements the FMI API, the state machine, get/set by value
 * reference, FMU-state copy and serialization from that table; the model description generator writes
 * modelDescription.xml from the same table, so the C code and the XML can never disagree.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <float.h>
#include <math.h>
#include <stddef.h>

typedef enum { VT_REAL, VT_INTEGER, VT_BOOLEAN } VarType;
typedef enum { CAUS_PARAMETER, CAUS_INPUT, CAUS_OUTPUT } Causality;

typedef struct {
    const char *name;        /* FMI structured name, e.g. "probe[1].x" */
    VarType type;
    Causality causality;
    size_t offset;           /* offsetof(model struct, field): double for Real, int otherwise */
    double start;            /* parameters and inputs; ignored for outputs */
    double min, max;         /* declared in the XML, inclusive; fmi2Set* refuses values outside. -INF / INF: none.
                              * Inputs get finite bounds where a larger value would overflow an output. */
    const char *unit;        /* a name from fmu_units.h, NULL for dimensionless or non-Real */
    const char *description;
    /* Parameters: the least value the equations accept, checked on leaving initialization. An inclusive
     * min (0 for a length) cannot say "strictly positive", and a master may set a parameter more than once
     * before it is used, so this is checked only then. NO_LEAST: min is enough; POSITIVE: > 0 and not
     * subnormal (a divisor without a physical floor); else a physical floor (a time constant the
     * integrator resolves, a length below which the model is meaningless and its gradients overflow). */
    double least;
} VarInfo;

#define NO_LEAST (-INFINITY)
#define POSITIVE DBL_MIN

/* Communication steps fmi2DoStep accepts: FMU_MIN_STEP <= h <= FMU_MAX_STEP and t + h > t. A model's step()
 * may rely on it (a substep count h / max_dt fits an int). */
#define FMU_MIN_STEP DBL_MIN  /* s: a subnormal step means nothing and only slows every product with it */
#define FMU_MAX_STEP 1e6      /* s, 11.6 days: 2e7 substeps of 0.05 s at most, a few seconds of CPU */

/* Message buffer the equations write a reason into when they refuse something. */
typedef struct {
    char text[256];
} ModelMsg;

typedef struct {
    const char *name;          /* modelName and modelIdentifier */
    const char *description;
    const char *guid;
    size_t size;               /* sizeof the model struct */
    const VarInfo *vars;
    size_t nvars;
    double default_stop_time;
    double default_step_size;
    /* Parameters consistent with each other? 0 = yes, else writes msg. Called on leaving initialization,
     * after the glue checked each parameter against its least; it sees finite values within [min, max] but
     * may see values below least (all problems are reported together), so it only compares. */
    int (*check)(const void *m, ModelMsg *msg);
    /* Internal states from parameters at the start time. */
    void (*init)(void *m, double t0);
    /* Advance internal states over [t, t+h] with inputs held (h as above); 0 = ok, else writes msg. The
     * glue then checks every output for finiteness and, on failure, restores the state from before. */
    int (*step)(void *m, double t, double h, ModelMsg *msg);
    /* Outputs at time t from states and inputs (pure: same call, same result). */
    void (*outputs)(void *m, double t);
    /* Optional (NULL: none): told after fmi2Set* wrote an input, by the offset of its field in the model
     * struct (as VarInfo.offset), so that outputs() can evaluate what depends on it once, when asked, rather
     * than everything at every step (the Eddy's probes beyond n_probes). */
    void (*input_set)(void *m, size_t offset);
} ModelInfo;

extern const ModelInfo MODEL;

#define F(type, field) offsetof(type, field)
#define INF INFINITY  /* an absent min or max */

#endif
