/* USV: a surface vehicle with a first-order Nomoto yaw response, a heading autopilot, a surge lag and a
 * battery drained by hotel load plus cubic propulsion power.
 *
 * Frame: local flat-earth x (east), y (north) in metres; heading psi from +x, counter-clockwise.
 *   r_d   = sat(K_psi * wrap(psi_cmd - psi), r_max)      autopilot: desired yaw rate
 *   T_yaw * dr/dt   = r_d - r                             first-order Nomoto
 *   T_surge * dU/dt = sat(U_cmd, U_min, U_max) - U        surge lag (target 0 once the battery is empty)
 *   dx/dt = U cos psi + u_c,  dy/dt = U sin psi + v_c     (the paper's eqs. 15-16 misprint this)
 *   dE/dt = (P_hotel + c_prop U^3) / 3600                 [Wh/s]
 * With K_psi <= 1/(4 T_yaw) the linear heading loop is critically damped or slower: no overshoot.
 * U and r decay towards zero (after the battery empties; once the heading error rounds to zero): below
 * TINY they are set to exactly zero rather than left to become subnormal, where every step costs more.
 */
#include <stdio.h>

#include "fmu_model.h"
#include "model_guid.h"
#include "ode.h"

enum { SX, SY, SPSI, SR, SU, SE, NSTATE };

#define MAX_DT 0.05     /* s: RK4 substep */
#define T_LEAST MAX_DT  /* s: shorter lags are not resolved by the substep (and below 0.018 s RK4 is unstable) */
#define XY_MAX 1e9      /* m: positions, as the Eddy's probes */
#define ANGLE_MAX 1e9   /* rad: psi_cmd - psi cannot overflow */
/* m/s, rad/s: far below any physical speed or rate, and far above the subnormals (2.2e-308) even cubed
 * (U^3 in the power). Over a 0.05 s substep x, y and psi would move by under 5e-32, below half an ulp of
 * any |value| > 1e-15, so the flush changes no other output but near zero. */
#define TINY 1e-30

typedef struct {
    /* parameters */
    double x0, y0, psi0, U0, U_min, U_max, T_yaw, r_max, K_psi, T_surge, P_hotel, c_prop, E_bat;
    /* inputs */
    double psi_cmd, U_cmd, u_c, v_c;
    /* outputs */
    double x, y, psi, r, U, sog, cog, energy_used, soc;
    /* internal */
    double s[NSTATE];
} Usv;

#define P(name, start, lo, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Usv, name), start, lo, hi, unit, desc, NO_LEAST}
#define PL(name, start, lo, least, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Usv, name), start, lo, hi, unit, desc, least}
#define I(name, start, lo, hi, unit, desc) {#name, VT_REAL, CAUS_INPUT, F(Usv, name), start, lo, hi, unit, desc, NO_LEAST}
#define O(name, unit, desc) {#name, VT_REAL, CAUS_OUTPUT, F(Usv, name), 0, -INF, INF, unit, desc, NO_LEAST}

static const VarInfo VARS[] = {
    P(x0, 0, -XY_MAX, XY_MAX, "m", "Initial x position (east)"),
    P(y0, 0, -XY_MAX, XY_MAX, "m", "Initial y position (north)"),
    P(psi0, 0, -ANGLE_MAX, ANGLE_MAX, "rad", "Initial heading, from +x counter-clockwise"),
    P(U0, 1.5, 0, 20, "m/s", "Initial speed through water"),
    P(U_min, 0.5, 0, 20, "m/s", "Lowest commanded speed through water"),
    P(U_max, 2.5, 0, 20, "m/s", "Highest commanded speed through water"),
    PL(T_yaw, 1.0, 0, T_LEAST, 100, "s", "Nomoto yaw time constant"),
    PL(r_max, 0.17453292519943295, 0, POSITIVE, 10, "rad/s", "Yaw-rate limit (10 deg/s)"),
    PL(K_psi, 0.25, 0, POSITIVE, 100, "1/s", "Heading autopilot gain: desired yaw rate per heading error"),
    PL(T_surge, 5.0, 0, T_LEAST, 1000, "s", "Surge time constant"),
    P(P_hotel, 20.0, 0, 1e5, "W", "Hotel load: sensors, computer, radio"),
    P(c_prop, 24.0, 0, 1e6, "kg/m", "Propulsion power coefficient: P_prop = c_prop U^3"),
    PL(E_bat, 5000.0, 0, POSITIVE, 1e7, "Wh", "Battery capacity"),
    I(psi_cmd, 0, -ANGLE_MAX, ANGLE_MAX, "rad", "Heading set-point for the autopilot"),
    I(U_cmd, 1.5, -INF, INF, "m/s", "Speed command, saturated to [U_min, U_max]"),
    I(u_c, 0, -10, 10, "m/s", "Ocean current, x component"),
    I(v_c, 0, -10, 10, "m/s", "Ocean current, y component"),
    O(x, "m", "Position x (east)"),
    O(y, "m", "Position y (north)"),
    O(psi, "rad", "Heading in (-pi, pi], from +x counter-clockwise"),
    O(r, "rad/s", "Yaw rate"),
    O(U, "m/s", "Speed through water"),
    O(sog, "m/s", "Speed over ground"),
    O(cog, "rad", "Course over ground in (-pi, pi]"),
    O(energy_used, "Wh", "Battery energy used since the start"),
    O(soc, "1", "Battery state of charge, 0..1"),
};

/* The glue has checked each parameter's range (T_yaw, T_surge >= T_LEAST; r_max, K_psi, E_bat > 0); this is
 * what relates them. */
static int check(const void *mv, ModelMsg *msg) {
    const Usv *m = mv;
    if (m->U_min > m->U_max) return snprintf(msg->text, sizeof msg->text, "U_min = %g > U_max = %g", m->U_min, m->U_max), 1;
    if (m->U0 > m->U_max) return snprintf(msg->text, sizeof msg->text, "U0 = %g > U_max = %g", m->U0, m->U_max), 1;
    return 0;
}

static void init(void *mv, double t0) {
    Usv *m = mv;
    (void)t0;
    m->s[SX] = m->x0;
    m->s[SY] = m->y0;
    m->s[SPSI] = m->psi0;
    m->s[SR] = 0.0;
    m->s[SU] = m->U0;
    m->s[SE] = 0.0;
}

ODE_RHS void rhs(const void *mv, double t, const double *s, double *ds) {
    const Usv *m = mv;
    (void)t;
    int empty = s[SE] >= m->E_bat;
    double r_d = clamp(m->K_psi * wrap_pi(m->psi_cmd - s[SPSI]), -m->r_max, m->r_max);
    double U_target = empty ? 0.0 : clamp(m->U_cmd, m->U_min, m->U_max);
    double U = s[SU], psi = s[SPSI];  /* read once: ds may alias s, and one argument lets cos and sin be one sincos */
    double c = cos(psi), sn = sin(psi);
    ds[SX] = U * c + m->u_c;
    ds[SY] = U * sn + m->v_c;
    ds[SPSI] = s[SR];
    ds[SR] = (r_d - s[SR]) / m->T_yaw;
    ds[SU] = (U_target - U) / m->T_surge;
    ds[SE] = empty ? 0.0 : (m->P_hotel + m->c_prop * U * U * U) / 3600.0;
}

static int step(void *mv, double t, double h, ModelMsg *msg) {
    Usv *m = mv;
    (void)msg;
    int n = ode_substeps(h, MAX_DT);
    double dt = h / n;
    for (int k = 0; k < n; k++) {
        rk4_step(rhs, m, t + k * dt, dt, m->s, NSTATE);
        m->s[SR] = flush_tiny(clamp(m->s[SR], -m->r_max, m->r_max), TINY);
        m->s[SU] = flush_tiny(m->s[SU], TINY);
        m->s[SE] = fmin(m->s[SE], m->E_bat);
    }
    return 0;
}

static void outputs(void *mv, double t) {
    Usv *m = mv;
    (void)t;
    m->x = m->s[SX];
    m->y = m->s[SY];
    m->psi = wrap_pi(m->s[SPSI]);
    m->r = m->s[SR];
    m->U = m->s[SU];
    double vx = m->U * cos(m->s[SPSI]) + m->u_c, vy = m->U * sin(m->s[SPSI]) + m->v_c;
    m->sog = hypot(vx, vy);
    m->cog = atan2(vy, vx);
    m->energy_used = m->s[SE];
    m->soc = fmax(0.0, 1.0 - m->s[SE] / m->E_bat);
}

const ModelInfo MODEL = {
    .name = "USV",
    .description = "Unmanned surface vehicle: Nomoto yaw, heading autopilot, surge lag, battery",
    .guid = MODEL_GUID,
    .size = sizeof(Usv),
    .vars = VARS,
    .nvars = sizeof VARS / sizeof VARS[0],
    .default_stop_time = 600.0,
    .default_step_size = 0.1,
    .check = check,
    .init = init,
    .step = step,
    .outputs = outputs,
};
