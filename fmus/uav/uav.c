/* UAV: a compound-wing VTOL that flies one round trip from a mother ship, with an energy model.
 *
 * Phases: 0 on deck, 1 vertical take-off (t_vtol seconds, E_vtol Wh), 2 outbound on the fixed course
 * `heading`, 3 inbound straight to the return point (ending with a t_vtol, E_vtol vertical landing),
 * 4 landed, 5 battery empty. `launch` starts the flight; the UAV turns back at `range_out` along its
 * course or as soon as `turn_back` is set.
 * Cruise (phases 2-3):
 *   dV/dt = sat((sat(V_cmd, V_min, V_max) - V) / T_speed, a_max)      speed loop with acceleration limit
 *   P     = c1 V^3 + c2 / V + m V max(dV/dt, 0) / eta                  [W]: parasitic, induced, acceleration
 * Best range is at V* = (c2 / c1)^(1/4): 20 m/s and 2.5 Wh/km with the defaults; `range_left` is the
 * distance the energy left (less the landing still to come) buys at V*.
 */
#include <stdio.h>

#include "fmu_model.h"
#include "model_guid.h"
#include "ode.h"

enum { SX, SY, SV, SD, SE, NSTATE };
enum { ON_DECK, TAKE_OFF, OUTBOUND, INBOUND, LANDED, EMPTY };

typedef struct {
    /* parameters */
    double x0, y0, heading, range_out;
    int return_home;
    double return_x, return_y, V_min, V_max, a_max, T_speed, m, c1, c2, eta, E_vtol, t_vtol, E_bat;
    /* inputs */
    double V_cmd;
    int launch, turn_back;
    /* outputs */
    double x, y, V;
    int phase;
    double distance, energy_used, soc, range_left;
    /* internal */
    double s[NSTATE];
    double course, t_vtol_done;  /* current course; seconds of the vertical manoeuvre under way */
    int landing;
} Uav;

#define XY_MAX 1e9    /* m: positions, as the Eddy's probes */
/* kg/m, W.m/s: far below any aircraft's; above it, range_left = energy / (P(V*) / V*) stays finite. */
#define C_LEAST 1e-6

#define P(name, start, lo, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Uav, name), start, lo, hi, unit, desc, NO_LEAST}
#define PL(name, start, lo, least, hi, unit, desc) {#name, VT_REAL, CAUS_PARAMETER, F(Uav, name), start, lo, hi, unit, desc, least}
#define O(name, unit, desc) {#name, VT_REAL, CAUS_OUTPUT, F(Uav, name), 0, -INF, INF, unit, desc, NO_LEAST}

static const VarInfo VARS[] = {
    P(x0, 0, -XY_MAX, XY_MAX, "m", "Start x: the mother ship"),
    P(y0, 0, -XY_MAX, XY_MAX, "m", "Start y: the mother ship"),
    P(heading, 0, -INF, INF, "rad", "Fixed outbound course, from +x counter-clockwise"),
    PL(range_out, 100e3, 0, POSITIVE, INF, "m", "Along-course distance at which the UAV turns back at the latest"),
    {"return_home", VT_BOOLEAN, CAUS_PARAMETER, F(Uav, return_home), 1, -INF, INF, NULL,
     "Return to the start (x0, y0); false: fly to (return_x, return_y)", NO_LEAST},
    P(return_x, 0, -XY_MAX, XY_MAX, "m", "Return target x when return_home is false"),
    P(return_y, 0, -XY_MAX, XY_MAX, "m", "Return target y when return_home is false"),
    PL(V_min, 12, 0, POSITIVE, 200, "m/s", "Lowest airspeed in wing-borne flight"),
    P(V_max, 28, 0, 200, "m/s", "Highest airspeed"),
    PL(a_max, 1.0, 0, POSITIVE, 100, "m/s2", "Acceleration limit"),
    PL(T_speed, 2.0, 0, POSITIVE, 1000, "s", "Time constant of the speed loop"),
    P(m, 15, 0, 1e4, "kg", "Take-off mass"),
    PL(c1, 0.01125, 0, C_LEAST, INF, "kg/m", "Parasitic power coefficient: P = c1 V^3 + c2 / V"),
    PL(c2, 1800, 0, C_LEAST, INF, "W.m/s", "Induced power coefficient: P = c1 V^3 + c2 / V"),
    PL(eta, 0.7, 0, POSITIVE, 1, "1", "Propulsive efficiency for acceleration energy"),
    P(E_vtol, 20, 0, 1e5, "Wh", "Energy of one vertical take-off or landing"),
    PL(t_vtol, 60, 0, POSITIVE, 3600, "s", "Duration of one vertical take-off or landing"),
    PL(E_bat, 600, 0, POSITIVE, 1e6, "Wh", "Battery capacity"),
    {"V_cmd", VT_REAL, CAUS_INPUT, F(Uav, V_cmd), 20, -INF, INF, "m/s", "Airspeed command, saturated to [V_min, V_max]", NO_LEAST},
    {"launch", VT_BOOLEAN, CAUS_INPUT, F(Uav, launch), 0, -INF, INF, NULL, "Start the flight (take off) while on deck", NO_LEAST},
    {"turn_back", VT_BOOLEAN, CAUS_INPUT, F(Uav, turn_back), 0, -INF, INF, NULL, "Head home now, before range_out", NO_LEAST},
    O(x, "m", "Position x"),
    O(y, "m", "Position y"),
    O(V, "m/s", "Airspeed (0 on deck and in vertical flight)"),
    {"phase", VT_INTEGER, CAUS_OUTPUT, F(Uav, phase), 0, -INF, INF, NULL,
     "0 on deck, 1 take-off, 2 outbound, 3 inbound, 4 landed, 5 battery empty", NO_LEAST},
    O(distance, "m", "Distance flown"),
    O(energy_used, "Wh", "Battery energy used"),
    O(soc, "1", "Battery state of charge, 0..1"),
    O(range_left, "m", "Distance the energy left (less the landing) buys at best-range speed"),
};

/* The glue has checked each parameter's range (the divisors V_min, a_max, T_speed, t_vtol, eta, E_bat and
 * range_out > 0; c1, c2 >= C_LEAST); this is what relates them. */
static int check(const void *mv, ModelMsg *msg) {
    const Uav *m = mv;
    if (m->V_min > m->V_max)
        return snprintf(msg->text, sizeof msg->text, "need V_min <= V_max (V_min = %g, V_max = %g)", m->V_min, m->V_max), 1;
    return 0;
}

static void init(void *mv, double t0) {
    Uav *m = mv;
    (void)t0;
    m->s[SX] = m->x0;
    m->s[SY] = m->y0;
    m->s[SV] = 0.0;
    m->s[SD] = 0.0;
    m->s[SE] = 0.0;
    m->phase = ON_DECK;
    m->course = m->heading;
    m->t_vtol_done = 0.0;
    m->landing = 0;
}

static double best_range_speed(const Uav *m) { return clamp(sqrt(sqrt(m->c2 / m->c1)), m->V_min, m->V_max); }

static double cruise_power(const Uav *m, double V) { return m->c1 * V * V * V + m->c2 / V; }

static void rhs(const void *mv, double t, const double *s, double *ds) {
    const Uav *m = mv;
    (void)t;
    double V = s[SV];
    double a = clamp((clamp(m->V_cmd, m->V_min, m->V_max) - V) / m->T_speed, -m->a_max, m->a_max);
    ds[SX] = V * cos(m->course);
    ds[SY] = V * sin(m->course);
    ds[SV] = a;
    ds[SD] = V;
    ds[SE] = (cruise_power(m, V) + m->m * V * fmax(a, 0.0) / m->eta) / 3600.0;
}

static void target(const Uav *m, double *tx, double *ty) {
    *tx = m->return_home ? m->x0 : m->return_x;
    *ty = m->return_home ? m->y0 : m->return_y;
}

/* Vertical take-off or landing: energy at a constant rate; returns 1 when the manoeuvre is done. */
static int vertical(Uav *m, double dt) {
    double left = m->t_vtol - m->t_vtol_done, used = fmin(dt, left);
    m->s[SE] += m->E_vtol * used / m->t_vtol;
    m->t_vtol_done += used;
    if (m->t_vtol_done < m->t_vtol) return 0;
    m->t_vtol_done = 0.0;
    return 1;
}

static void substep(Uav *m, double t, double dt) {
    switch (m->phase) {
    case ON_DECK:
        if (m->launch) m->phase = TAKE_OFF;
        break;
    case TAKE_OFF:
        if (vertical(m, dt)) {
            m->phase = OUTBOUND;
            m->s[SV] = m->V_min;  /* transition to wing-borne flight */
        }
        break;
    case OUTBOUND: {
        double along = (m->s[SX] - m->x0) * cos(m->heading) + (m->s[SY] - m->y0) * sin(m->heading);
        if (m->turn_back || along >= m->range_out) {
            m->phase = INBOUND;
            break;
        }
        m->course = m->heading;
        rk4_step(rhs, m, t, dt, m->s, NSTATE);
        break;
    }
    case INBOUND: {
        if (m->landing) {
            if (vertical(m, dt)) m->phase = LANDED;
            break;
        }
        double tx, ty;
        target(m, &tx, &ty);
        double dist = hypot(tx - m->s[SX], ty - m->s[SY]);
        if (dist <= m->s[SV] * dt) {  /* arrives within this substep: hover down */
            m->s[SX] = tx;
            m->s[SY] = ty;
            m->s[SD] += dist;
            m->s[SV] = 0.0;
            m->landing = 1;
            break;
        }
        m->course = atan2(ty - m->s[SY], tx - m->s[SX]);
        rk4_step(rhs, m, t, dt, m->s, NSTATE);
        break;
    }
    default:
        break;
    }
    if (m->phase >= TAKE_OFF && m->phase <= INBOUND && m->s[SE] >= m->E_bat) {
        m->s[SE] = m->E_bat;
        m->s[SV] = 0.0;
        m->phase = EMPTY;
    }
}

static int step(void *mv, double t, double h, ModelMsg *msg) {
    Uav *m = mv;
    (void)msg;
    int n = ode_substeps(h, 0.25);
    double dt = h / n;
    for (int k = 0; k < n; k++) substep(m, t + k * dt, dt);
    return 0;
}

static void outputs(void *mv, double t) {
    Uav *m = mv;
    (void)t;
    m->x = m->s[SX];
    m->y = m->s[SY];
    m->V = m->s[SV];
    m->distance = m->s[SD];
    m->energy_used = m->s[SE];
    m->soc = fmax(0.0, 1.0 - m->s[SE] / m->E_bat);
    double landing_due = m->landing ? m->E_vtol * (1.0 - m->t_vtol_done / m->t_vtol) : m->E_vtol;
    double take_off_due = m->phase == ON_DECK ? m->E_vtol : m->phase == TAKE_OFF ? m->E_vtol * (1.0 - m->t_vtol_done / m->t_vtol) : 0.0;
    double Vb = best_range_speed(m), wh_per_m = cruise_power(m, Vb) / Vb / 3600.0;
    double spare = m->E_bat - m->s[SE] - landing_due - take_off_due;
    m->range_left = (m->phase >= LANDED || spare <= 0.0) ? 0.0 : spare / wh_per_m;
}

const ModelInfo MODEL = {
    .name = "UAV",
    .description = "Compound-wing VTOL UAV: one round trip from a mother ship, with an energy model",
    .guid = MODEL_GUID,
    .size = sizeof(Uav),
    .vars = VARS,
    .nvars = sizeof VARS / sizeof VARS[0],
    .default_stop_time = 12000.0,
    .default_step_size = 1.0,
    .check = check,
    .init = init,
    .step = step,
    .outputs = outputs,
};
