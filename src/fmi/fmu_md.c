/* The GUID and modelDescription.xml, both derived from the variable table so
 * the binary and its description cannot drift apart. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_internal.h"

typedef struct {
    const char *name;
    signed char kg, m, s, rad; /* SI base-unit exponents used here */
    const char *display[3];    /* display unit names */
    double factor[3];          /* display value = factor * SI value + offset (offset 0 here) */
} UnitDef;

#define RAD2DEG 57.29577951308232

static const UnitDef units[] = {
    { "1", 0, 0, 0, 0, { "%" }, { 100.0 } },
    { "m", 0, 1, 0, 0, { "mm", "km" }, { 1e3, 1e-3 } },
    { "m2", 0, 2, 0, 0, { "mm2", "cm2" }, { 1e6, 1e4 } },
    { "m3", 0, 3, 0, 0, { "cm3", "l" }, { 1e6, 1e3 } },
    { "m3/s", 0, 3, -1, 0, { "cm3/s", "l/min" }, { 1e6, 6e4 } },
    { "m3/Pa", -1, 4, 2, 0, { "cm3/bar" }, { 1e11 } },
    { "1/m", 0, -1, 0, 0, { 0 }, { 0 } },
    { "s", 0, 0, 1, 0, { "ms" }, { 1e3 } },
    { "1/s", 0, 0, -1, 0, { 0 }, { 0 } },
    { "Hz", 0, 0, -1, 0, { 0 }, { 0 } },
    { "m/s", 0, 1, -1, 0, { "km/h" }, { 3.6 } },
    { "m/s2", 0, 1, -2, 0, { "g" }, { 1.0 / 9.80665 } },
    { "m/s3", 0, 1, -3, 0, { 0 }, { 0 } },
    { "rad", 0, 0, 0, 1, { "deg" }, { RAD2DEG } },
    { "rad/s", 0, 0, -1, 1, { "deg/s", "rpm" }, { RAD2DEG, 9.549296585513721 } },
    { "rad/s2", 0, 0, -2, 1, { "deg/s2" }, { RAD2DEG } },
    { "kg", 1, 0, 0, 0, { 0 }, { 0 } },
    { "kg.m2", 1, 2, 0, 0, { 0 }, { 0 } },
    { "kg/m3", 1, -3, 0, 0, { 0 }, { 0 } },
    { "N", 1, 1, -2, 0, { "kN" }, { 1e-3 } },
    { "N/m", 1, 0, -2, 0, { "N/mm" }, { 1e-3 } },
    { "N.s/m", 1, 0, -1, 0, { 0 }, { 0 } },
    { "N.m", 1, 2, -2, 0, { 0 }, { 0 } },
    { "N.m/rad", 1, 2, -2, -1, { "N.m/deg" }, { 1.0 / RAD2DEG } },
    { "N/rad", 1, 1, -2, -1, { 0 }, { 0 } },
    { "N.m/Pa", 0, 3, 0, 0, { "N.m/bar" }, { 1e5 } },
    { "Pa", 1, -1, -2, 0, { "bar", "kPa" }, { 1e-5, 1e-3 } },
    { "Pa/s", 1, -1, -3, 0, { "bar/s" }, { 1e-5 } },
    { "Pa/m3", 1, -4, -2, 0, { "bar/cm3" }, { 1e-11 } },
    { "Pa.s", 1, -1, -1, 0, { 0 }, { 0 } },
    { "1/Pa", -1, 1, 2, 0, { "1/bar" }, { 1e5 } },
    { "W", 1, 2, -3, 0, { "kW" }, { 1e-3 } },
};

static const UnitDef *find_unit(const char *name)
{
    size_t i;
    for (i = 0; i < sizeof units / sizeof *units; i++)
        if (strcmp(units[i].name, name) == 0) return &units[i];
    return NULL;
}

uint64_t fmu_fnv1a(uint64_t h, const void *p, size_t n)
{
    const unsigned char *b = p;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= b[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static uint64_t fnv_str(uint64_t h, const char *s) { return fmu_fnv1a(h, s ? s : "", s ? strlen(s) + 1 : 1); }

void fmu_guid(char buf[40])
{
    const FmuModel *m = &fmu_model;
    uint64_t a = FMU_FNV_BASIS, b;
    size_t i;
    memset(buf, 0, 40); /* all 40 bytes defined: FMU states compare them whole */
    if (m->guid) {
        strncpy(buf, m->guid, 39);
        buf[39] = '\0';
        return;
    }
    a = fnv_str(a, m->identifier);
    a = fmu_fnv1a(a, &m->data_size, sizeof m->data_size);
    for (i = 0; i < m->nvars; i++) {
        const FmuVar *v = &m->vars[i];
        int tags[3];
        tags[0] = (int)v->type;
        tags[1] = (int)v->causality;
        tags[2] = (int)v->variability;
        a = fnv_str(a, v->name);
        a = fmu_fnv1a(a, tags, sizeof tags);
        a = fmu_fnv1a(a, &v->offset, sizeof v->offset);
        a = fmu_fnv1a(a, &v->start, sizeof v->start);
        a = fmu_fnv1a(a, &v->min, sizeof v->min);
        a = fmu_fnv1a(a, &v->max, sizeof v->max);
        a = fnv_str(a, v->unit);
        a = fnv_str(a, v->start_string);
    }
    b = fmu_fnv1a(a ^ 0x9e3779b97f4a7c15ULL, &a, sizeof a);
    snprintf(buf, 40, "{%08lx-%04lx-4%03lx-8%03lx-%012llx}", (unsigned long)(a >> 32),
             (unsigned long)((a >> 16) & 0xffff), (unsigned long)(a & 0xfff), (unsigned long)((b >> 48) & 0xfff),
             (unsigned long long)(b & 0xffffffffffffULL));
}

/* Shortest of %.15g..%.17g that reads back exactly, so start values stay readable. */
static void put_real(FILE *f, const char *attr, double x)
{
    char buf[40];
    int prec;
    for (prec = 15; prec < 17; prec++) {
        snprintf(buf, sizeof buf, "%.*g", prec, x);
        if (strtod(buf, NULL) == x) break;
    }
    snprintf(buf, sizeof buf, "%.*g", prec, x);
    fprintf(f, " %s=\"%s\"", attr, buf);
}

static void xml_escaped(FILE *f, const char *s)
{
    for (; s && *s; s++) {
        switch (*s) {
        case '&': fputs("&amp;", f); break;
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*s, f);
        }
    }
}

static void put_category(FILE *f, const char *name, const char *description)
{
    fprintf(f, "    <Category name=\"%s\" description=\"", name);
    xml_escaped(f, description);
    fputs("\"/>\n", f);
}

static const char *causality_name(FmuCausality c)
{
    switch (c) {
    case CAUS_PARAMETER: return "parameter";
    case CAUS_CALCULATED_PARAMETER: return "calculatedParameter";
    case CAUS_INPUT: return "input";
    case CAUS_OUTPUT: return "output";
    case CAUS_LOCAL: return "local";
    }
    return "local";
}

static const char *variability_name(FmuVariability v)
{
    switch (v) {
    case VAR_CONSTANT: return "constant";
    case VAR_FIXED: return "fixed";
    case VAR_TUNABLE: return "tunable";
    case VAR_DISCRETE: return "discrete";
    case VAR_CONTINUOUS: return "continuous";
    }
    return "continuous";
}

/* Outputs, locals and calculated parameters are computed by the FMU: no start value. */
static int has_start(const FmuVar *v)
{
    return v->causality == CAUS_PARAMETER || v->causality == CAUS_INPUT || v->variability == VAR_CONSTANT;
}

/* Does the whitespace-separated `line` hold `word` at token position `first` (1) or after it (0)? */
static int has_token(const char *line, const char *word, int first)
{
    size_t n = strlen(word), k = 0;
    while (*line) {
        size_t len;
        while (*line == ' ') line++;
        len = strcspn(line, " ");
        if (len == 0) break;
        if ((first ? k == 0 : k > 0) && len == n && strncmp(line, word, n) == 0) return 1;
        line += len;
        k++;
    }
    return 0;
}

static long var_index(const char *name, size_t len)
{
    size_t i;
    for (i = 0; i < fmu_model.nvars; i++)
        if (strlen(fmu_model.vars[i].name) == len && strncmp(fmu_model.vars[i].name, name, len) == 0) return (long)i;
    return -1;
}

/* Each init_dependencies line names an output (or calculated parameter), then inputs. */
static int check_init_dependencies(FILE *err)
{
    const char *const *l;
    int bad = 0;
    for (l = fmu_model.init_dependencies; l && *l; l++) {
        const char *p = *l;
        int k = 0;
        while (*p) {
            size_t len;
            long i;
            while (*p == ' ') p++;
            len = strcspn(p, " ");
            if (len == 0) break;
            i = var_index(p, len);
            if (i < 0 || (k == 0 ? fmu_model.vars[i].causality != CAUS_OUTPUT &&
                                       fmu_model.vars[i].causality != CAUS_CALCULATED_PARAMETER
                                 : fmu_model.vars[i].causality != CAUS_INPUT)) {
                fprintf(err, "%s: init_dependencies \"%s\": '%.*s' is not %s\n", fmu_model.identifier, *l, (int)len, p,
                        k == 0 ? "an output or calculated parameter" : "an input");
                bad = 1;
            }
            p += len;
            k++;
        }
    }
    return bad;
}

/* Initial unknown u depends on known j: every parameter, and the inputs its lines list. */
static int init_depends(size_t u, size_t j)
{
    const FmuVar *v = &fmu_model.vars[j];
    const char *const *l;
    if (v->causality == CAUS_PARAMETER) return 1;
    if (v->causality != CAUS_INPUT) return 0;
    for (l = fmu_model.init_dependencies; l && *l; l++)
        if (has_token(*l, fmu_model.vars[u].name, 1) && has_token(*l, v->name, 0)) return 1;
    return 0;
}

static int check_table(FILE *err)
{
    const FmuModel *m = &fmu_model;
    size_t i, j;
    int bad = 0;
    for (i = 0; i < m->nvars; i++) {
        const FmuVar *v = &m->vars[i];
        if (v->unit && !find_unit(v->unit)) {
            fprintf(err, "%s: variable '%s': unit '%s' is not in the framework's unit table (src/fmi/fmu_md.c)\n",
                    m->identifier, v->name, v->unit);
            bad = 1;
        }
        if (v->display_unit) {
            const UnitDef *u = v->unit ? find_unit(v->unit) : NULL;
            int k, found = 0;
            for (k = 0; u && k < 3; k++)
                if (u->display[k] && strcmp(u->display[k], v->display_unit) == 0) found = 1;
            if (!found) {
                fprintf(err, "%s: variable '%s': display unit '%s' is not defined for unit '%s'\n", m->identifier,
                        v->name, v->display_unit, v->unit ? v->unit : "(none)");
                bad = 1;
            }
        }
        if (v->offset + (v->type == FMU_STRING ? FMU_STRLEN
                         : v->type == FMU_REAL ? sizeof(double)
                                               : sizeof(int)) >
            m->data_size) {
            fprintf(err, "%s: variable '%s': offset outside the data struct\n", m->identifier, v->name);
            bad = 1;
        }
        if (has_start(v) && v->type != FMU_STRING && (v->start < v->min || v->start > v->max)) {
            fprintf(err, "%s: variable '%s': start %g outside [%g, %g]\n", m->identifier, v->name, v->start, v->min,
                    v->max);
            bad = 1;
        }
        if (v->type != FMU_REAL && v->variability == VAR_CONTINUOUS) {
            fprintf(err, "%s: variable '%s': only Real variables can be continuous\n", m->identifier, v->name);
            bad = 1;
        }
        for (j = 0; j < i; j++)
            if (strcmp(m->vars[j].name, v->name) == 0) {
                fprintf(err, "%s: variable name '%s' appears twice\n", m->identifier, v->name);
                bad = 1;
            }
    }
    return bad | check_init_dependencies(err);
}

static void write_units(FILE *f)
{
    const FmuModel *m = &fmu_model;
    size_t i, j;
    fputs("  <UnitDefinitions>\n", f);
    for (i = 0; i < sizeof units / sizeof *units; i++) {
        const UnitDef *u = &units[i];
        int used = 0, k;
        for (j = 0; j < m->nvars; j++)
            if (m->vars[j].unit && strcmp(m->vars[j].unit, u->name) == 0) used = 1;
        if (!used) continue;
        fprintf(f, "    <Unit name=\"%s\">\n      <BaseUnit", u->name);
        if (u->kg) fprintf(f, " kg=\"%d\"", u->kg);
        if (u->m) fprintf(f, " m=\"%d\"", u->m);
        if (u->s) fprintf(f, " s=\"%d\"", u->s);
        if (u->rad) fprintf(f, " rad=\"%d\"", u->rad);
        fputs("/>\n", f);
        for (k = 0; k < 3; k++)
            if (u->display[k]) {
                fprintf(f, "      <DisplayUnit name=\"%s\"", u->display[k]);
                put_real(f, "factor", u->factor[k]);
                fputs("/>\n", f);
            }
        fputs("    </Unit>\n", f);
    }
    fputs("  </UnitDefinitions>\n", f);
}

static void write_bound(FILE *f, const char *attr, double x, FmuType t)
{
    if (x <= FMU_NO_MIN || x >= FMU_NO_MAX) return;
    if (t == FMU_INTEGER)
        fprintf(f, " %s=\"%d\"", attr, (int)x);
    else
        put_real(f, attr, x);
}

static void write_variable(FILE *f, const FmuVar *v, size_t vr)
{
    static const char *const tnames[] = { "Real", "Integer", "Boolean", "String" };
    fprintf(f, "    <ScalarVariable name=\"");
    xml_escaped(f, v->name);
    fprintf(f, "\" valueReference=\"%lu\" causality=\"%s\" variability=\"%s\"", (unsigned long)vr,
            causality_name(v->causality), variability_name(v->variability));
    if (v->causality == CAUS_OUTPUT || v->causality == CAUS_LOCAL || v->causality == CAUS_CALCULATED_PARAMETER)
        fputs(" initial=\"calculated\"", f);
    if (v->description) {
        fputs(" description=\"", f);
        xml_escaped(f, v->description);
        fputc('"', f);
    }
    fprintf(f, ">\n      <%s", tnames[v->type]);
    if (v->type == FMU_REAL) {
        if (v->unit) fprintf(f, " unit=\"%s\"", v->unit);
        if (v->display_unit) fprintf(f, " displayUnit=\"%s\"", v->display_unit);
        if (v->nominal > 0) put_real(f, "nominal", v->nominal);
    }
    if (v->type == FMU_REAL || v->type == FMU_INTEGER) {
        write_bound(f, "min", v->min, v->type);
        write_bound(f, "max", v->max, v->type);
    }
    if (has_start(v)) {
        switch (v->type) {
        case FMU_REAL: put_real(f, "start", v->start); break;
        case FMU_INTEGER: fprintf(f, " start=\"%d\"", (int)v->start); break;
        case FMU_BOOLEAN: fprintf(f, " start=\"%s\"", v->start != 0 ? "true" : "false"); break;
        case FMU_STRING:
            fputs(" start=\"", f);
            xml_escaped(f, v->start_string ? v->start_string : "");
            fputc('"', f);
            break;
        }
    }
    fputs("/>\n    </ScalarVariable>\n", f);
}

int fmu_write_model_description(const char *path)
{
    const FmuModel *m = &fmu_model;
    FILE *f;
    size_t i;
    char guid[40];
    if (check_table(stderr)) return 1;
    f = fopen(path, "w");
    if (!f) {
        fprintf(stderr, "cannot write %s\n", path);
        return 1;
    }
    fmu_guid(guid);
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    fprintf(f, "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"%s\" guid=\"%s\" description=\"", m->identifier,
            guid);
    xml_escaped(f, m->description);
    fprintf(f, "\" author=\"");
    xml_escaped(f, m->author);
    fprintf(f,
            "\" version=\"%s\" generationTool=\"fs-abs-fmi (src/fmi/fmu_md.c)\" "
            "variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
            m->version ? m->version : "1.0");
    fprintf(f,
            "  <CoSimulation modelIdentifier=\"%s\" needsExecutionTool=\"false\" "
            "canHandleVariableCommunicationStepSize=\"%s\" canInterpolateInputs=\"false\" "
            "maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" "
            "canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"false\" "
            "canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" providesDirectionalDerivative=\"false\"",
            m->identifier, m->can_handle_variable_step ? "true" : "false");
    if (m->source_files && m->source_files[0]) {
        fputs(">\n    <SourceFiles>\n", f);
        for (i = 0; m->source_files[i]; i++) fprintf(f, "      <File name=\"%s\"/>\n", m->source_files[i]);
        fputs("    </SourceFiles>\n  </CoSimulation>\n", f);
    } else {
        fputs("/>\n", f);
    }
    write_units(f);
    fputs("  <LogCategories>\n"
          "    <Category name=\"logStatusError\" description=\"Errors: bad parameters, illegal call sequences, "
          "solver failures\"/>\n"
          "    <Category name=\"logStatusWarning\" description=\"Warnings\"/>\n",
          f);
    put_category(f, "logEvents", m->log_events_description ? m->log_events_description : "Discrete events");
    put_category(f, "logSolver", m->log_solver_description ? m->log_solver_description : "Solver messages");
    fputs("  </LogCategories>\n", f);
    fputs("  <DefaultExperiment startTime=\"0\"", f);
    if (m->default_stop > 0) put_real(f, "stopTime", m->default_stop);
    if (m->default_tolerance > 0) put_real(f, "tolerance", m->default_tolerance);
    if (m->default_step > 0) put_real(f, "stepSize", m->default_step);
    fputs("/>\n  <ModelVariables>\n", f);
    for (i = 0; i < m->nvars; i++) write_variable(f, &m->vars[i], i);
    /* Outputs are written only by fmi2DoStep (and by init_outputs in initialization
     * mode, which InitialUnknowns covers by listing no dependencies, i.e. all knowns);
     * the getters read stored values and fmi2SetReal stores inputs only. So no output
     * depends on an input at the same instant: an empty list, not the attribute's
     * absence, which FMI 2.0 reads as "depends on every input" (an algebraic loop in
     * OMSimulator across all FMUs). tests/fmu/test_model_structure.py perturbs each input. */
    fputs("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n", f);
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].causality == CAUS_OUTPUT)
            fprintf(f, "      <Unknown index=\"%lu\" dependencies=\"\"/>\n", (unsigned long)i + 1);
    /* Initial unknowns: every parameter (a conservative list) and the inputs the model
     * declares (init_dependencies), so that an importer sees no algebraic loop through
     * an output that initialization does not compute from inputs. */
    fputs("    </Outputs>\n    <InitialUnknowns>\n", f);
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].causality == CAUS_OUTPUT || m->vars[i].causality == CAUS_CALCULATED_PARAMETER) {
            size_t j;
            const char *sep = "";
            fprintf(f, "      <Unknown index=\"%lu\" dependencies=\"", (unsigned long)i + 1);
            for (j = 0; j < m->nvars; j++)
                if (init_depends(i, j)) {
                    fprintf(f, "%s%lu", sep, (unsigned long)j + 1);
                    sep = " ";
                }
            fputs("\"/>\n", f);
        }
    fputs("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n", f);
    if (fclose(f) != 0) return 1;
    return 0;
}
