/* Writes a model's modelDescription.xml from its variable table (fmu_model.h), at build time.
 * Usage: gen_model_description OUT.xml SOURCE_FILE... (the files listed under <SourceFiles>) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "fmu_units.h"

static void put_escaped(FILE *f, const char *s) {
    for (; *s; s++) {
        switch (*s) {
        case '&': fputs("&amp;", f); break;
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*s, f);
        }
    }
}

/* Shortest decimal text that reads back as the same double. */
static void put_double(FILE *f, double x) {
    char buf[40];
    for (int prec = 1; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*g", prec, x);
        if (strtod(buf, NULL) == x) break;
    }
    fputs(buf, f);
}

static const UnitInfo *find_unit(const char *name) {
    for (size_t i = 0; i < N_UNITS; i++)
        if (strcmp(UNITS[i].name, name) == 0) return &UNITS[i];
    return NULL;
}

static int unit_used(const char *name) {
    for (size_t i = 0; i < MODEL.nvars; i++)
        if (MODEL.vars[i].unit && strcmp(MODEL.vars[i].unit, name) == 0) return 1;
    return 0;
}

static void put_base_unit(FILE *f, const UnitInfo *u) {
    fputs("      <BaseUnit", f);
    const struct { const char *name; int exp; } exps[] = {{"kg", u->kg}, {"m", u->m}, {"s", u->s}, {"K", u->K}, {"rad", u->rad}};
    for (size_t i = 0; i < sizeof exps / sizeof exps[0]; i++)
        if (exps[i].exp) fprintf(f, " %s=\"%d\"", exps[i].name, exps[i].exp);
    if (u->factor != 1.0) { fputs(" factor=\"", f); put_double(f, u->factor); fputc('"', f); }
    if (u->offset != 0.0) { fputs(" offset=\"", f); put_double(f, u->offset); fputc('"', f); }
    fputs("/>\n", f);
}

static void put_variable(FILE *f, size_t vr, const VarInfo *v) {
    static const char *causality[] = {"parameter", "input", "output"};
    const char *variability = v->causality == CAUS_PARAMETER ? "fixed" : v->type == VT_REAL ? "continuous" : "discrete";
    fprintf(f, "    <ScalarVariable name=\"%s\" valueReference=\"%zu\" causality=\"%s\" variability=\"%s\"", v->name, vr,
            causality[v->causality], variability);
    if (v->causality == CAUS_PARAMETER) fputs(" initial=\"exact\"", f);
    fputs(" description=\"", f);
    put_escaped(f, v->description);
    fputs("\">\n", f);
    int has_start = v->causality != CAUS_OUTPUT;
    switch (v->type) {
    case VT_REAL:
        fputs("      <Real", f);
        if (v->unit) fprintf(f, " unit=\"%s\"", v->unit);
        if (isfinite(v->min)) { fputs(" min=\"", f); put_double(f, v->min); fputc('"', f); }
        if (isfinite(v->max)) { fputs(" max=\"", f); put_double(f, v->max); fputc('"', f); }
        if (has_start) { fputs(" start=\"", f); put_double(f, v->start); fputc('"', f); }
        fputs("/>\n", f);
        break;
    case VT_INTEGER:
        fputs("      <Integer", f);
        if (isfinite(v->min)) fprintf(f, " min=\"%d\"", (int)v->min);
        if (isfinite(v->max)) fprintf(f, " max=\"%d\"", (int)v->max);
        if (has_start) fprintf(f, " start=\"%d\"", (int)v->start);
        fputs("/>\n", f);
        break;
    case VT_BOOLEAN:
        fputs("      <Boolean", f);
        if (has_start) fprintf(f, " start=\"%s\"", v->start != 0.0 ? "true" : "false");
        fputs("/>\n", f);
        break;
    }
    fputs("    </ScalarVariable>\n", f);
}

static void put_outputs(FILE *f, const char *element) {
    fprintf(f, "    <%s>\n", element);
    for (size_t i = 0; i < MODEL.nvars; i++)
        if (MODEL.vars[i].causality == CAUS_OUTPUT) fprintf(f, "      <Unknown index=\"%zu\"/>\n", i + 1);
    fprintf(f, "    </%s>\n", element);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s OUT.xml SOURCE_FILE...\n", argv[0]);
        return 2;
    }
    for (size_t i = 0; i < MODEL.nvars; i++) {
        const VarInfo *v = &MODEL.vars[i];
        if (v->unit && !find_unit(v->unit)) {
            fprintf(stderr, "%s: variable %s has unknown unit %s\n", MODEL.name, v->name, v->unit);
            return 1;
        }
        /* A start value the FMU itself would refuse, or a least outside the declared range, is a table
         * error: fail the build rather than every initialization. */
        if (v->causality == CAUS_OUTPUT) continue;
        double lo = v->causality == CAUS_PARAMETER ? fmax(v->min, v->least) : v->min;
        if (!(v->least <= v->max) || !(v->start >= lo && v->start <= v->max)) {
            fprintf(stderr, "%s: variable %s: start %g is not in [%g, %g] (declared [%g, %g], least %g)\n", MODEL.name,
                    v->name, v->start, lo, v->max, v->min, v->max, v->least);
            return 1;
        }
    }
    FILE *f = fopen(argv[1], "w");
    if (!f) {
        perror(argv[1]);
        return 1;
    }
    fputs("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n", f);
    fprintf(f, "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"%s\" guid=\"%s\" description=\"", MODEL.name, MODEL.guid);
    put_escaped(f, MODEL.description);
    fputs("\" generationTool=\"seaair fmus\" variableNamingConvention=\"structured\" numberOfEventIndicators=\"0\">\n", f);
    fprintf(f, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\""
               " canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\">\n", MODEL.name);
    fputs("    <SourceFiles>\n", f);
    for (int i = 2; i < argc; i++) fprintf(f, "      <File name=\"%s\"/>\n", argv[i]);
    fputs("    </SourceFiles>\n  </CoSimulation>\n", f);
    fputs("  <UnitDefinitions>\n", f);
    for (size_t i = 0; i < N_UNITS; i++) {
        if (!unit_used(UNITS[i].name)) continue;
        fprintf(f, "    <Unit name=\"%s\">\n", UNITS[i].name);
        put_base_unit(f, &UNITS[i]);
        fputs("    </Unit>\n", f);
    }
    fputs("  </UnitDefinitions>\n", f);
    fputs("  <LogCategories>\n"
          "    <Category name=\"logStatusError\" description=\"Errors: rejected values, invalid parameters, failed steps\"/>\n"
          "  </LogCategories>\n", f);
    fputs("  <DefaultExperiment startTime=\"0\" stopTime=\"", f);
    put_double(f, MODEL.default_stop_time);
    fputs("\" stepSize=\"", f);
    put_double(f, MODEL.default_step_size);
    fputs("\"/>\n  <ModelVariables>\n", f);
    for (size_t i = 0; i < MODEL.nvars; i++) put_variable(f, i, &MODEL.vars[i]);
    fputs("  </ModelVariables>\n  <ModelStructure>\n", f);
    put_outputs(f, "Outputs");
    put_outputs(f, "InitialUnknowns");
    fputs("  </ModelStructure>\n</fmiModelDescription>\n", f);
    return fclose(f) == 0 ? 0 : 1;
}
