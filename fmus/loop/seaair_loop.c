/* seaair_loop: see seaair_loop.h. The order of every FMI call and every floating-point operation is the
 * one of Master.step in orchestrator/master.py (Jacobi: step all, tick, read all sources, write all
 * targets; Gauss-Seidel: per component step, read its sources, write the targets it feeds; then tick). */
#include "seaair_loop.h"

#include <math.h>
#include <string.h>

#include "fmi2Functions.h"

#define DO_STEP(c) ((fmi2DoStepTYPE *)(c)->do_step)
#define GET_REAL(c) ((fmi2GetRealTYPE *)(c)->get_real)
#define SET_REAL(c) ((fmi2SetRealTYPE *)(c)->set_real)
#define GET_INTEGER(c) ((fmi2GetIntegerTYPE *)(c)->get_integer)
#define GET_BOOLEAN(c) ((fmi2GetBooleanTYPE *)(c)->get_boolean)

int sa_version(void) { return SA_LOOP_VERSION; }

static int fail(sa_loop *L, int32_t comp, int32_t call, int32_t status, int code) {
    L->fail_comp = comp;
    L->fail_call = call;
    L->fail_status = status;
    return code;
}

/* Master._read_sources for one component: one fmi2GetReal, the finiteness check, the copy. */
static int read_sources(sa_loop *L, int32_t i) {
    sa_component *c = &L->comps[i];
    if (c->src_n == 0) return SA_DONE;
    fmi2Status s = GET_REAL(c)((fmi2Component)c->component, c->src_vrs, (size_t)c->src_n, c->src_buf);
    if (s > fmi2Warning) return fail(L, i, SA_CALL_GETREAL, (int32_t)s, SA_FMU_ERROR);
    for (int64_t j = 0; j < c->src_n; j++) {
        if (!isfinite(c->src_buf[j])) {
            L->fail_element = (int32_t)j;
            return fail(L, i, SA_CALL_GETREAL, 0, SA_NONFINITE);
        }
    }
    memcpy(L->src_values + c->src_offset, c->src_buf, (size_t)c->src_n * sizeof(double));
    return SA_DONE;
}

/* Master._write_targets for one component: y = x * f, then y += o (two roundings, as numpy does), one set. */
static int write_targets(sa_loop *L, int32_t i) {
    sa_component *c = &L->comps[i];
    if (c->dst_n == 0) return SA_DONE;
    const double *src = L->src_values;
    for (int64_t j = 0; j < c->dst_n; j++) {
        volatile double y = src[c->dst_idx[j]] * c->dst_f[j];
        c->dst_buf[j] = y + c->dst_o[j];
    }
    fmi2Status s = SET_REAL(c)((fmi2Component)c->component, c->dst_vrs, (size_t)c->dst_n, c->dst_buf);
    if (s > fmi2Warning) return fail(L, i, SA_CALL_SETREAL, (int32_t)s, SA_FMU_ERROR);
    return SA_DONE;
}

/* one fmi2DoStep when the component's decimation is due; *asked set on fmi2Discard */
static int do_step(sa_loop *L, int32_t i, double t, int *asked) {
    sa_component *c = &L->comps[i];
    int64_t d = c->decimation;
    if (L->tick % d != 0) return SA_DONE;
    if (L->marker) *L->marker = i + 1;
    volatile double hd = (double)d * L->step_size;
    fmi2Status s = DO_STEP(c)((fmi2Component)c->component, t, hd, fmi2True);
    if (s == fmi2Discard) {
        L->asked[i] = 1;
        *asked = 1;
    } else if (s > fmi2Discard) {
        L->fail_time = t;
        return fail(L, i, SA_CALL_DOSTEP, (int32_t)s, SA_FMU_ERROR);
    }
    return SA_DONE;
}

static int sample(sa_loop *L, double *row) {
    for (int32_t k = 0; k < L->nsamples; k++) {
        sa_sample *sm = &L->samples[k];
        sa_component *c = &L->comps[sm->comp];
        fmi2Component fc = (fmi2Component)c->component;
        fmi2Status s;
        int32_t call = SA_CALL_GETREAL;
        if (sm->kind == SA_REAL) {
            s = GET_REAL(c)(fc, sm->vrs, (size_t)sm->n, row + sm->col);
        } else {
            if (sm->kind == SA_INTEGER) {
                call = SA_CALL_GETINTEGER;
                s = GET_INTEGER(c)(fc, sm->vrs, (size_t)sm->n, sm->ibuf);
            } else {
                call = SA_CALL_GETBOOLEAN;
                s = GET_BOOLEAN(c)(fc, sm->vrs, (size_t)sm->n, sm->ibuf);
            }
            for (int32_t j = 0; j < sm->n; j++)
                row[sm->col + j] = sm->kind == SA_BOOLEAN ? (double)(sm->ibuf[j] != 0) : (double)sm->ibuf[j];
        }
        if (s > fmi2Warning) return fail(L, sm->comp, call, (int32_t)s, SA_FMU_ERROR);
    }
    return SA_DONE;
}

static int stop_holds(const sa_loop *L, const double *row) {
    for (int32_t k = 0; k < L->nstops; k++) {
        const sa_stop *st = &L->stops[k];
        if (st->kind == SA_STOP_DIFFERS) {
            if (row[st->a] != st->value) return 1;
        } else {
            double dx = row[st->a] - row[st->c], dy = row[st->b] - row[st->d];
            double d2 = dx * dx + dy * dy;
            if (st->kind == SA_STOP_WITHIN ? d2 <= st->value : d2 > st->value) return 1;
        }
    }
    return 0;
}

int sa_step(sa_loop *L, int64_t n, double *out, int64_t out_rows, int64_t every) {
    const int32_t nc = L->ncomp;
    int rc;
    L->steps_done = 0;
    L->rows_done = 0;
    memset(L->asked, 0, (size_t)nc);
    if (every < 1) every = 1;
    for (int64_t k = 0; k < n; k++) {
        volatile double th = (double)L->tick * L->step_size;
        double t = L->start_time + th;
        int asked = 0;
        if (!L->gauss_seidel) {
            for (int32_t i = 0; i < nc; i++)
                if ((rc = do_step(L, i, t, &asked)) != SA_DONE) return rc;
            L->tick++;
            for (int32_t i = 0; i < nc; i++)
                if ((rc = read_sources(L, i)) != SA_DONE) return rc;
            for (int32_t i = 0; i < nc; i++)
                if ((rc = write_targets(L, i)) != SA_DONE) return rc;
        } else {
            for (int32_t i = 0; i < nc; i++) {
                sa_component *c = &L->comps[i];
                if (L->tick % c->decimation != 0) continue;
                if ((rc = do_step(L, i, t, &asked)) != SA_DONE) return rc;
                if ((rc = read_sources(L, i)) != SA_DONE) return rc;
                for (int64_t f = 0; f < c->n_feeds; f++)
                    if ((rc = write_targets(L, c->feeds[f])) != SA_DONE) return rc;
            }
            L->tick++;
        }
        if (L->marker) *L->marker = 0;
        L->steps_done = k + 1;
        if (out && L->tick % every == 0 && L->rows_done < out_rows) {
            double *row = out + L->rows_done * L->ncols;
            if ((rc = sample(L, row)) != SA_DONE) return rc;
            L->rows_done++;
            if (asked) return SA_TERMINATED;
            if (stop_holds(L, row)) return SA_STOPPED;
        }
        if (asked) return SA_TERMINATED;
    }
    return SA_DONE;
}
