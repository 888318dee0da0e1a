/* Fixed-step integration inside fmi2DoStep: the communication step is split into equal substeps no
 * longer than max_dt, each advanced with classical RK4. Equal substeps keep a step of length h the
 * same computation whatever the FMU's time, so runs are reproducible. */
#ifndef ODE_H
#define ODE_H

#include <math.h>
#include <stddef.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#ifndef M_E  /* like M_PI, not ISO C99: absent under -std=c99 and from MSVC's math.h */
#define M_E 2.71828182845904523536
#endif

#define ODE_MAX_STATES 16

/* For a model's right-hand side: inlined into rk4_step (four calls a substep) so that the stages' states stay in
 * registers; the same operations, so the same bits. */
#if defined(__GNUC__) || defined(__clang__)
#define ODE_RHS static inline __attribute__((always_inline))
#else
#define ODE_RHS static inline
#endif

typedef void (*OdeRhs)(const void *ctx, double t, const double *x, double *dxdt);

static inline int ode_substeps(double h, double max_dt) {
    int n = (int)ceil(h / max_dt - 1e-9);
    return n < 1 ? 1 : n;
}

static inline void rk4_step(OdeRhs f, const void *ctx, double t, double dt, double *x, size_t n) {
    double k1[ODE_MAX_STATES], k2[ODE_MAX_STATES], k3[ODE_MAX_STATES], k4[ODE_MAX_STATES], tmp[ODE_MAX_STATES];
    f(ctx, t, x, k1);
    for (size_t i = 0; i < n; i++) tmp[i] = x[i] + 0.5 * dt * k1[i];
    f(ctx, t + 0.5 * dt, tmp, k2);
    for (size_t i = 0; i < n; i++) tmp[i] = x[i] + 0.5 * dt * k2[i];
    f(ctx, t + 0.5 * dt, tmp, k3);
    for (size_t i = 0; i < n; i++) tmp[i] = x[i] + dt * k3[i];
    f(ctx, t + dt, tmp, k4);
    for (size_t i = 0; i < n; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* a in [-pi, pi). fmod costs tens of ns and an autopilot wraps a heading error near zero four times a substep:
 * where |a + pi| < 2 pi, fmod(a + pi, 2 pi) is a + pi itself (fmod is exact), so it is skipped, same bits. */
static inline double wrap_pi(double a) {
    a += M_PI;
    if (!(fabs(a) < 2.0 * M_PI)) a = fmod(a, 2.0 * M_PI);
    if (a < 0) a += 2.0 * M_PI;
    return a - M_PI;
}

static inline double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

/* x, or a zero of its sign where |x| < tiny: a state decaying towards zero would otherwise end up
 * subnormal (and stay there: RK4 increments of a tiny value round away), where arithmetic and libm calls
 * on it cost many times more on many CPUs. */
static inline double flush_tiny(double x, double tiny) { return fabs(x) < tiny ? copysign(0.0, x) : x; }

#endif
