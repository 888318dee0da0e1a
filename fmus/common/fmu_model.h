/* The contract between one model's equations and the shared FMI 2.0 glue.
 *
 * A model is a plain-old-data struct (no pointers, so an FMU state is a byte copy) plus a table that
 * describes every variable of it. The glue implements the FMI API, the state machine, get/set by value
 * reference, FMU-state copy and serialization from that table; the model description generator writes
 * modelDescription.xml from the same table, so the C code and the XML can never disagree.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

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
    double min, max;         /* -INFINITY / INFINITY: no bound */
    const char *unit;        /* a name from fmu_units.h, NULL for dimensionless or non-Real */
    const char *description;
} VarInfo;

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
    /* Parameters consistent with each other? 0 = yes, else writes msg. Called on leaving initialization. */
    int (*check)(const void *m, ModelMsg *msg);
    /* Internal states from parameters at the start time. */
    void (*init)(void *m, double t0);
    /* Advance internal states over [t, t+h] with inputs held; 0 = ok, else writes msg. */
    int (*step)(void *m, double t, double h, ModelMsg *msg);
    /* Outputs at time t from states and inputs (pure: same call, same result). */
    void (*outputs)(void *m, double t);
} ModelInfo;

extern const ModelInfo MODEL;

#define F(type, field) offsetof(type, field)
#define INF INFINITY  /* an absent min or max */

#endif
