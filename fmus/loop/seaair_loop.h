/* seaair_loop: the master's fixed-step loop (orchestrator/master.py, Master.step) in C, for systems of
 * FMI 2.0 co-simulation FMUs joined by real connections only. The Python side (orchestrator/native_loop.py)
 * builds the tables from the master's own prepared ports, so each call does exactly what Master.step does,
 * in the same order, with the same float64 arithmetic (y = x * factor; y += offset; no contraction). */
#ifndef SEAAIR_LOOP_H
#define SEAAIR_LOOP_H

#include <stddef.h>
#include <stdint.h>

#define SA_LOOP_VERSION 2

/* sa_step's results */
#define SA_DONE 0       /* every step taken */
#define SA_TERMINATED 1 /* a component's fmi2DoStep returned fmi2Discard: that step was finished, see asked[] */
#define SA_FMU_ERROR 2  /* a call returned worse than fmi2Discard (doStep) or fmi2Warning (get/set) */
#define SA_NONFINITE 3  /* a source output read back NaN or inf */
#define SA_STOPPED 4    /* a stop rule held on the last sampled row: steps_done steps were taken */

/* which call failed (sa_loop.fail_call) */
#define SA_CALL_DOSTEP 1
#define SA_CALL_GETREAL 2
#define SA_CALL_SETREAL 3
#define SA_CALL_GETINTEGER 4
#define SA_CALL_GETBOOLEAN 5

typedef struct {
    void *component;  /* fmi2Component */
    void *do_step;    /* fmi2DoStepTYPE* */
    void *get_real;   /* fmi2GetRealTYPE* */
    void *set_real;   /* fmi2SetRealTYPE* */
    void *get_integer; /* fmi2GetIntegerTYPE* (sampling) */
    void *get_boolean; /* fmi2GetBooleanTYPE* (sampling) */
    int64_t decimation;
    /* the connection sources of this component: one fmi2GetReal into src_buf, then copied to
       src_values[src_offset ..] */
    const uint32_t *src_vrs;
    int64_t src_n;
    double *src_buf;
    int64_t src_offset;
    /* the connection targets: dst_buf[j] = src_values[dst_idx[j]] * dst_f[j] + dst_o[j], one fmi2SetReal */
    const uint32_t *dst_vrs;
    int64_t dst_n;
    double *dst_buf;
    const int64_t *dst_idx;
    const double *dst_f;
    const double *dst_o;
    /* Gauss-Seidel: the components (indices) whose targets this one feeds, in order */
    const int32_t *feeds;
    int64_t n_feeds;
} sa_component;

/* sample kinds: which FMI call reads them (an Integer or Boolean is stored as the float64 that holds it exactly) */
#define SA_REAL 0
#define SA_INTEGER 1
#define SA_BOOLEAN 2

typedef struct {
    int32_t comp;          /* component index */
    int32_t n;             /* values */
    const uint32_t *vrs;   /* their value references */
    int64_t col;           /* first column in a row of the output */
    int32_t kind;          /* SA_REAL, SA_INTEGER, SA_BOOLEAN */
    int32_t *ibuf;         /* n ints: the buffer of an Integer or Boolean read */
} sa_sample;

/* stop rules, checked on every sampled row: the call returns SA_STOPPED after the first row where one holds */
#define SA_STOP_DIFFERS 1  /* row[a] != value */
#define SA_STOP_WITHIN 2   /* (row[a] - row[c])^2 + (row[b] - row[d])^2 <= value (a squared distance) */
#define SA_STOP_BEYOND 3   /* (row[a] - row[c])^2 + (row[b] - row[d])^2 > value */

typedef struct {
    int32_t kind;
    int32_t a, b, c, d;    /* columns */
    double value;
} sa_stop;

typedef struct {
    int32_t version;       /* SA_LOOP_VERSION */
    int32_t ncomp;
    sa_component *comps;
    int32_t gauss_seidel;  /* 0: Jacobi, 1: Gauss-Seidel */
    int32_t nsamples;
    double start_time;
    double step_size;
    double *src_values;    /* the shared float64 buffer of every source value */
    int32_t *marker;       /* crash marker: 1 + the component in a doStep; 0 at the end of a step; may be NULL */
    sa_sample *samples;
    int64_t ncols;         /* values per sample row */
    int64_t tick;          /* in/out: the master's tick */
    int8_t *asked;         /* out, ncomp flags: the components that returned fmi2Discard from doStep */
    /* out, on SA_FMU_ERROR / SA_NONFINITE */
    int32_t fail_comp;
    int32_t fail_call;
    int32_t fail_status;
    int32_t fail_element;  /* SA_NONFINITE: the element of the component's source read */
    double fail_time;      /* SA_CALL_DOSTEP: the communication point t of the step */
    int64_t steps_done;    /* out: steps completed in the last call */
    int64_t rows_done;     /* out: sample rows written in the last call */
    int32_t nstops;
    const sa_stop *stops;
} sa_loop;

/* Advance n communication steps. With out != NULL, after every step that ends on a tick that is a multiple
 * of `every`, the samples are read into the next row of out (ncols doubles a row, at most out_rows rows) and
 * the stop rules are checked on it. */
int sa_step(sa_loop *L, int64_t n, double *out, int64_t out_rows, int64_t every);

int sa_version(void);

#endif
