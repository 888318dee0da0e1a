/* Eddy: an analytic ocean mesoscale eddy sampled at probes (the vehicles' sensors).
 *
 * Eddy frame: centre (x0 + drift_u t, y0 + drift_v t), rotated by theta; elliptic radius
 *   q = sqrt((x'/a)^2 + (y'/b)^2),  optionally wiggled:  rho = q (1 + wiggle_amp sin(m phi + omega t)).
 * Temperature:
 *   profile 1 (the paper's cone):  T = T_core - (T_core - T_edge) rho          (T_edge on rho = 1)
 *   profile 2 (Gaussian):          T = T_bg + dTdy_bg (y - y0) + dT exp(-rho^2)
 * Currents: geostrophic swirl from a Gaussian SSH, stream function Psi = S exp(-rho^2), u = -dPsi/dy,
 * v = dPsi/dx, so the flow is divergence-free and runs along the isotherms. For a circular eddy of
 * radius L the azimuthal speed is v_max sqrt(2e) (r/L) exp(-r^2/L^2): zero at the centre, peak |v_max| at
 * r = L / sqrt(2). v_max > 0 turns counter-clockwise (cyclonic in the northern hemisphere), v_max < 0
 * clockwise (anticyclonic, as a northern warm-core eddy). An ellipse uses L = sqrt(a b).
 * Sensor noise: Gaussian, drawn from a counter-based generator keyed by (seed, time, probe), so a
 * measurement is a pure function of when and where it is taken: reproducible by seed and unaffected by
 * how often outputs are read or by FMU-state restores.
 * The field is analytic in time, so doStep integrates nothing: outputs are evaluated at the new time.
 *
 * Probes: an FMI 2.0 model description is static, so the build fixes how many probes are declared
 * (EDDY_PROBES: 8 for Eddy.fmu, 128 for Eddy128.fmu, built from eddy128.c), and the fixed parameter
 * n_probes (1 .. EDDY_PROBES, default all) says how many of them follow the FMU's time. Probes 1..n_probes
 * are evaluated at every communication point (a probe whose time and position are unchanged is not
 * evaluated again). A probe beyond n_probes costs nothing per step: it is evaluated when its position is
 * set (fmi2SetReal on probe[i].x or .y, to any value), at the FMU's time then, and its outputs hold that
 * sample until its position is set again; at initialization every probe is evaluated once, at its start
 * position. So a system pays for the probes it connects, and a free probe still reads the true field
 * wherever and whenever it is placed.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"
#include "model_guid.h"
#include "ode.h"

#ifndef EDDY_PROBES
#define EDDY_PROBES 8  /* probes declared (eddy128.c: 128); the variable table below lists 8 or 128 */
#endif
#ifndef EDDY_NAME
#define EDDY_NAME "Eddy"  /* modelName and modelIdentifier: the library's name */
#endif
#define NPROBE EDDY_PROBES
#define STR_(x) #x
#define STR(x) STR_(x)

typedef struct {
    /* parameters */
    double x0, y0, drift_u, drift_v, a, b, theta;
    int profile;
    double T_core, T_edge, dT, T_bg, dTdy_bg, v_max, wiggle_amp;
    int wiggle_mode;
    double wiggle_omega, noise_std;
    int seed;
    int n_probes;  /* probes 1..n_probes follow time; the others are evaluated when their position is set */
    /* inputs */
    double px[NPROBE], py[NPROBE];
    /* outputs */
    double T[NPROBE], T_true[NPROBE], dTdx[NPROBE], dTdy[NPROBE], u[NPROBE], v[NPROBE];
    double centre_x, centre_y;
    /* per probe, the (t, x, y) its outputs were last evaluated at: a probe whose time and position are the
     * same is not evaluated again (the parameters are fixed after initialization; init() clears this) */
    double at_t[NPROBE], at_x[NPROBE], at_y[NPROBE];
    int at_valid[NPROBE];
    /* probes beyond n_probes whose position was set since they were last evaluated (and how many) */
    int pending[NPROBE];
    int n_pending;
} Eddy;

/* Positions (centre, probes) within +-XY_MAX: the squared distances in the eddy frame, divided by the
 * semi-axes (>= A_LEAST), stay far from overflow. */
#define XY_MAX 1e9    /* m: 25 times around the Earth */
#define A_LEAST 1.0   /* m: a smaller eddy is no eddy; tiny a, b overflow (x/a)^2; >= 1 also keeps r2 > 0 in field() */
#define A_MAX 1e7     /* m: the Earth's radius; unbounded, a b (in L = sqrt(a b)) would overflow */

#define P(name, start, lo, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Eddy, name), start, lo, hi, unit, desc, NO_LEAST}
#define PL(name, start, lo, least, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Eddy, name), start, lo, hi, unit, desc, least}
#define PI_(name, start, lo, hi, desc) {#name, VT_INTEGER, CAUS_PARAMETER, F(Eddy, name), start, lo, hi, NULL, desc, NO_LEAST}
#define PROBE_IN(i)                                                                                          \
    {"probe[" #i "].x", VT_REAL, CAUS_INPUT, F(Eddy, px[i - 1]), 0, -XY_MAX, XY_MAX, "m", "Probe " #i " position x", NO_LEAST}, \
    {"probe[" #i "].y", VT_REAL, CAUS_INPUT, F(Eddy, py[i - 1]), 0, -XY_MAX, XY_MAX, "m", "Probe " #i " position y", NO_LEAST}
#define OUT(name, field, unit, desc) {name, VT_REAL, CAUS_OUTPUT, F(Eddy, field), 0, -INF, INF, unit, desc, NO_LEAST}
#define PROBE_OUT(i)                                                                                                  \
    OUT("probe[" #i "].T", T[i - 1], "degC", "Measured temperature at probe " #i " (with sensor noise)"), \
    OUT("probe[" #i "].T_true", T_true[i - 1], "degC", "True temperature at probe " #i), \
    OUT("probe[" #i "].dTdx", dTdx[i - 1], "K/m", "True temperature gradient, x, at probe " #i), \
    OUT("probe[" #i "].dTdy", dTdy[i - 1], "K/m", "True temperature gradient, y, at probe " #i), \
    OUT("probe[" #i "].u", u[i - 1], "m/s", "Surface current, x, at probe " #i), \
    OUT("probe[" #i "].v", v[i - 1], "m/s", "Surface current, y, at probe " #i)

#define PROBE_IN_(i) PROBE_IN(i)
#define PROBE_OUT_(i) PROBE_OUT(i)
/* X(1), X(2), ... X(NPROBE), comma-separated: the table lists the declared probes one by one */
#define EDDY_TENS_(X, t) X(t##0), X(t##1), X(t##2), X(t##3), X(t##4), X(t##5), X(t##6), X(t##7), X(t##8), X(t##9)
#define EDDY_LIST_8_(X) X(1), X(2), X(3), X(4), X(5), X(6), X(7), X(8)
#if NPROBE == 8
#define EDDY_PROBE_LIST(X) EDDY_LIST_8_(X)
#elif NPROBE == 128
#define EDDY_PROBE_LIST(X)                                                                                     \
    EDDY_LIST_8_(X), X(9), EDDY_TENS_(X, 1), EDDY_TENS_(X, 2), EDDY_TENS_(X, 3), EDDY_TENS_(X, 4),             \
        EDDY_TENS_(X, 5), EDDY_TENS_(X, 6), EDDY_TENS_(X, 7), EDDY_TENS_(X, 8), EDDY_TENS_(X, 9),              \
        EDDY_TENS_(X, 10), EDDY_TENS_(X, 11), X(120), X(121), X(122), X(123), X(124), X(125), X(126), X(127), X(128)
#else
#error "EDDY_PROBES must be 8 or 128 (the probe lists of the variable table)"
#endif

static const VarInfo VARS[] = {
    P(x0, 300, -XY_MAX, XY_MAX, "m", "Eddy centre x at t = 0"),
    P(y0, 200, -XY_MAX, XY_MAX, "m", "Eddy centre y at t = 0"),
    P(drift_u, 0, -10, 10, "m/s", "Drift velocity of the centre, x (westward is negative)"),
    P(drift_v, 0, -10, 10, "m/s", "Drift velocity of the centre, y"),
    PL(a, 300, 0, A_LEAST, A_MAX, "m", "Semi-axis along the eddy's own x axis (Gaussian: e-folding radius)"),
    PL(b, 150, 0, A_LEAST, A_MAX, "m", "Semi-axis along the eddy's own y axis (Gaussian: e-folding radius)"),
    P(theta, 0, -INF, INF, "rad", "Orientation of the a axis, from +x counter-clockwise"),
    PI_(profile, 1, 1, 2, "Temperature profile: 1 = linear cone (paper), 2 = Gaussian"),
    P(T_core, 15, -5, 40, "degC", "Core temperature (profile 1)"),
    P(T_edge, 10, -5, 40, "degC", "Temperature on the ellipse rho = 1 (profile 1)"),
    P(dT, 2, -20, 20, "K", "Core temperature anomaly over the background (profile 2); > 0 warm eddy"),
    P(T_bg, 20, -5, 40, "degC", "Background temperature at y = y0 (profile 2)"),
    P(dTdy_bg, 0, -1, 1, "K/m", "Meridional background gradient (profile 2)"),
    P(v_max, 0, -5, 5, "m/s", "Peak swirl speed; > 0 counter-clockwise, < 0 clockwise"),
    P(wiggle_amp, 0, 0, 0.9, "1", "Relative isotherm deformation amplitude"),
    PI_(wiggle_mode, 3, 0, 64, "Azimuthal wavenumber m of the isotherm deformation"),
    P(wiggle_omega, 0, -10, 10, "rad/s", "Angular frequency of the isotherm deformation"),  /* a period under 0.6 s is no eddy's */
    P(noise_std, 0, 0, 100, "K", "Standard deviation of the temperature sensor noise"),
    PI_(seed, 1, 0, 2147483647, "Seed of the sensor noise"),
    EDDY_PROBE_LIST(PROBE_IN_),
    EDDY_PROBE_LIST(PROBE_OUT_),
    OUT("centre_x", centre_x, "m", "Eddy centre x"),
    OUT("centre_y", centre_y, "m", "Eddy centre y"),
    /* last, so that the value references of the 8-probe FMU's other variables are what they were before it */
    PI_(n_probes, NPROBE, 1, NPROBE, "Probes evaluated at every step (1.." STR(NPROBE) "); a probe beyond "
        "them is evaluated only when its position is set, and holds that sample"),
};

/* The glue has checked each parameter's range (a, b >= A_LEAST); this is what relates them. The positivity
 * test stays for its message, which names both semi-axes. */
static int check(const void *mv, ModelMsg *msg) {
    const Eddy *m = mv;
    if (!(m->a > 0) || !(m->b > 0))
        return snprintf(msg->text, sizeof msg->text, "semi-axes must be positive (a = %g, b = %g)", m->a, m->b), 1;
    if (m->profile == 1 && !(m->T_core != m->T_edge))
        return snprintf(msg->text, sizeof msg->text, "profile 1 needs T_core != T_edge"), 1;
    return 0;
}

static void init(void *mv, double t0) {
    Eddy *m = mv;
    (void)t0;
    memset(m->at_valid, 0, sizeof m->at_valid);
    /* every probe beyond n_probes once, at its start position: none holds a value it was never given */
    m->n_pending = 0;
    for (int i = 0; i < NPROBE; i++) {
        m->pending[i] = i >= m->n_probes;
        m->n_pending += m->pending[i];
    }
}

/* A position written: a probe beyond n_probes is evaluated at the next output computation. */
static void input_set(void *mv, size_t offset) {
    Eddy *m = mv;
    size_t i = NPROBE;
    if (offset >= offsetof(Eddy, px) && offset < offsetof(Eddy, px) + sizeof m->px)
        i = (offset - offsetof(Eddy, px)) / sizeof(double);
    else if (offset >= offsetof(Eddy, py) && offset < offsetof(Eddy, py) + sizeof m->py)
        i = (offset - offsetof(Eddy, py)) / sizeof(double);
    if (i < NPROBE && (int)i >= m->n_probes && !m->pending[i]) {
        m->pending[i] = 1;
        m->n_pending++;
    }
}

static int step(void *mv, double t, double h, ModelMsg *msg) {
    (void)mv, (void)t, (void)h, (void)msg;
    return 0;
}

static uint64_t splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

/* What every probe's sample at time t shares, computed once per output evaluation rather than per probe (the
 * same operations in the same order, so the same bits): the frame, the swirl's scale and the time's share of
 * the noise key. */
typedef struct {
    double t, cx, cy, ct, st, S;
    uint64_t key;
} Frame;

static Frame frame_at(const Eddy *m, double t) {
    Frame f;
    f.t = t;
    f.cx = m->x0 + m->drift_u * t;
    f.cy = m->y0 + m->drift_v * t;
    f.ct = cos(m->theta);
    f.st = sin(m->theta);
    double L = sqrt(m->a * m->b);
    f.S = -m->v_max * sqrt(2.0 * M_E) * L / 2.0;
    uint64_t tb;
    t += 0.0;  /* -0.0 and 0.0 are the same instant */
    memcpy(&tb, &t, sizeof tb);
    f.key = splitmix64((uint64_t)(uint32_t)m->seed) ^ splitmix64(tb);
    return f;
}

/* Standard normal draw keyed by (seed, t, probe): Box-Muller on two hashed uniforms. */
static double gauss_at(const Frame *f, int probe) {
    uint64_t k = splitmix64(f->key ^ ((uint64_t)probe << 56));
    uint64_t k2 = splitmix64(k);
    double u1 = ((k >> 11) + 1.0) * 0x1.0p-53;  /* (0, 1] */
    double u2 = (k2 >> 11) * 0x1.0p-53;         /* [0, 1) */
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

typedef struct {
    double T, dTdx, dTdy, u, v;
} Sample;

static Sample field(const Eddy *m, const Frame *f, double x, double y) {
    double t = f->t, ct = f->ct, st = f->st;
    double dx = x - f->cx, dy = y - f->cy;
    double xe = ct * dx + st * dy, ye = -st * dx + ct * dy;
    double q = sqrt((xe / m->a) * (xe / m->a) + (ye / m->b) * (ye / m->b));
    double rho = q, drho_xe = 0.0, drho_ye = 0.0;  /* rho and its gradient in the eddy frame */
    if (q > 0.0) {
        double dq_xe = xe / (m->a * m->a * q), dq_ye = ye / (m->b * m->b * q);
        double w = 1.0, dw_xe = 0.0, dw_ye = 0.0;
        if (m->wiggle_amp != 0.0) {  /* r2 > 0 here: with a, b >= 1, q > 0 needs xe^2 + ye^2 > 0 */
            double r2 = xe * xe + ye * ye, arg = m->wiggle_mode * atan2(ye, xe) + m->wiggle_omega * t;
            double k = m->wiggle_amp * m->wiggle_mode * cos(arg);
            w = 1.0 + m->wiggle_amp * sin(arg);
            dw_xe = k * (-ye / r2);
            dw_ye = k * (xe / r2);
        }
        rho = q * w;
        drho_xe = dq_xe * w + q * dw_xe;
        drho_ye = dq_ye * w + q * dw_ye;
    }
    double drho_x = ct * drho_xe - st * drho_ye, drho_y = st * drho_xe + ct * drho_ye;
    double g = exp(-rho * rho);
    Sample s;
    if (m->profile == 1) {
        double slope = m->T_core - m->T_edge;
        s.T = m->T_core - slope * rho;
        s.dTdx = -slope * drho_x;
        s.dTdy = -slope * drho_y;
    } else {
        s.T = m->T_bg + m->dTdy_bg * (y - m->y0) + m->dT * g;
        s.dTdx = m->dT * g * (-2.0 * rho) * drho_x;
        s.dTdy = m->dT * g * (-2.0 * rho) * drho_y + m->dTdy_bg;
    }
    double dpsi = f->S * g * (-2.0 * rho);  /* dPsi/drho */
    s.u = -dpsi * drho_y;
    s.v = dpsi * drho_x;
    return s;
}

/* bit for bit (-0.0 is not 0.0 to atan2; a NaN position is never the same) */
static int same_bits(double a, double b) { return a == a && memcmp(&a, &b, sizeof a) == 0; }

/* Probe i's outputs at time t, and the (t, x, y) they are for. */
static void evaluate(Eddy *m, int i, const Frame *f) {
    m->at_valid[i] = 1;
    m->at_t[i] = f->t;
    m->at_x[i] = m->px[i];
    m->at_y[i] = m->py[i];
    Sample s = field(m, f, m->px[i], m->py[i]);
    m->T_true[i] = s.T;
    m->T[i] = s.T + (m->noise_std > 0.0 ? m->noise_std * gauss_at(f, i) : 0.0);
    m->dTdx[i] = s.dTdx;
    m->dTdy[i] = s.dTdy;
    m->u[i] = s.u;
    m->v[i] = s.v;
}

static void outputs(void *mv, double t) {
    Eddy *m = mv;
    Frame f = frame_at(m, t);
    m->centre_x = f.cx;
    m->centre_y = f.cy;
    for (int i = 0; i < m->n_probes; i++) {
        /* an input set between steps makes the next read evaluate again: only the probes that moved */
        if (m->at_valid[i] && same_bits(m->at_t[i], t) && same_bits(m->at_x[i], m->px[i]) &&
            same_bits(m->at_y[i], m->py[i]))
            continue;
        evaluate(m, i, &f);
    }
    if (m->n_pending == 0) return;  /* the usual case: nothing beyond n_probes to look at */
    for (int i = m->n_probes; i < NPROBE; i++)
        if (m->pending[i]) {
            m->pending[i] = 0;
            evaluate(m, i, &f);
        }
    m->n_pending = 0;
}

const ModelInfo MODEL = {
    .name = EDDY_NAME,
    .description = "Ocean mesoscale eddy: temperature, gradient and geostrophic current at " STR(NPROBE) " probes",
    .guid = MODEL_GUID,
    .size = sizeof(Eddy),
    .vars = VARS,
    .nvars = sizeof VARS / sizeof VARS[0],
    .default_stop_time = 600.0,
    .default_step_size = 1.0,
    .check = check,
    .init = init,
    .step = step,
    .outputs = outputs,
    .input_set = input_set,
};
