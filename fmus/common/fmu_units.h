/* SI unit definitions used in the model descriptions (FMI 2.0 <UnitDefinitions>).
 * Each unit is given by its SI base-unit exponents, factor and offset, so that a master can convert
 * between them: value_SI = factor * value + offset. Temperature differences use K; absolute
 * temperatures use degC. */
#ifndef FMU_UNITS_H
#define FMU_UNITS_H

typedef struct {
    const char *name;
    int kg, m, s, K, rad;
    double factor, offset;
} UnitInfo;

static const UnitInfo UNITS[] = {
    {"m", 0, 1, 0, 0, 0, 1.0, 0.0},
    {"s", 0, 0, 1, 0, 0, 1.0, 0.0},
    {"m/s", 0, 1, -1, 0, 0, 1.0, 0.0},
    {"m/s2", 0, 1, -2, 0, 0, 1.0, 0.0},
    {"rad", 0, 0, 0, 0, 1, 1.0, 0.0},
    {"rad/s", 0, 0, -1, 0, 1, 1.0, 0.0},
    {"degC", 0, 0, 0, 1, 0, 1.0, 273.15},
    {"K", 0, 0, 0, 1, 0, 1.0, 0.0},
    {"K/m", 0, -1, 0, 1, 0, 1.0, 0.0},
    {"kg", 1, 0, 0, 0, 0, 1.0, 0.0},
    {"kg/m", 1, -1, 0, 0, 0, 1.0, 0.0},            /* W/(m/s)^3: cubic drag coefficients */
    {"W", 1, 2, -3, 0, 0, 1.0, 0.0},
    {"W.m/s", 1, 3, -4, 0, 0, 1.0, 0.0},           /* induced-power coefficient: P = c2 / V */
    {"Wh", 1, 2, -2, 0, 0, 3600.0, 0.0},
    {"1/s", 0, 0, -1, 0, 0, 1.0, 0.0},
    {"1", 0, 0, 0, 0, 0, 1.0, 0.0},
};
#define N_UNITS (sizeof(UNITS) / sizeof(UNITS[0]))

#endif
