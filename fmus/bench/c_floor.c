/* c_floor: the floor of the co-simulation benchmarks (bench/c_floor.py, used by bench/cosim_step.py and
 * bench/scaling.py): the FMI calls of a Jacobi communication step in a plain C loop, nothing else.
 *
 * Per step: every component's fmi2DoStep(t, h), then one fmi2GetReal per source component (its connected
 * outputs, straight into the shared value buffer), then per target component the values copied into its
 * input buffer and one fmi2SetReal. No unit conversion, no factor or offset, no finiteness check, no
 * decimation; a status worse than fmi2Warning stops the loop (as the raw ctypes floor raises). The FMUs are
 * instantiated and initialized by the caller; only their handles and function pointers come here.
 * Built into the build tree only (<build>/bench/libseaair_c_floor.so), never installed. */
#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"

#define CF_VERSION 1

typedef struct {
    fmi2Component component;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    /* the connected outputs: one fmi2GetReal into values + src_offset */
    const fmi2ValueReference *src_vrs;
    int64_t src_n;
    int64_t src_offset;
    /* the connected inputs: dst_buf[j] = values[dst_idx[j]], then one fmi2SetReal */
    const fmi2ValueReference *dst_vrs;
    int64_t dst_n;
    double *dst_buf;
    const int64_t *dst_idx;
} cf_component;

int cf_version(void);
int64_t cf_run(const cf_component *comps, int32_t ncomp, double *values, double t0, double h, int64_t tick,
               int64_t n);

int cf_version(void) { return CF_VERSION; }

static int exchange(const cf_component *comps, int32_t ncomp, double *values) {
    for (int32_t i = 0; i < ncomp; i++) {
        const cf_component *c = &comps[i];
        if (c->src_n && c->get_real(c->component, c->src_vrs, (size_t)c->src_n, values + c->src_offset) > fmi2Warning)
            return 0;
    }
    for (int32_t i = 0; i < ncomp; i++) {
        const cf_component *c = &comps[i];
        if (!c->dst_n) continue;
        for (int64_t j = 0; j < c->dst_n; j++) c->dst_buf[j] = values[c->dst_idx[j]];
        if (c->set_real(c->component, c->dst_vrs, (size_t)c->dst_n, c->dst_buf) > fmi2Warning) return 0;
    }
    return 1;
}

/* n steps from communication point t0 + tick * h; returns the steps completed (n unless a call failed). */
int64_t cf_run(const cf_component *comps, int32_t ncomp, double *values, double t0, double h, int64_t tick,
               int64_t n) {
    for (int64_t k = 0; k < n; k++) {
        const double t = t0 + (double)(tick + k) * h; /* the master's t_k = t0 + k * h (no contraction) */
        for (int32_t i = 0; i < ncomp; i++)
            if (comps[i].do_step(comps[i].component, t, h, fmi2True) > fmi2Warning) return k;
        if (!exchange(comps, ncomp, values)) return k;
    }
    return n;
}
