/* FMI 2.0 co-simulation entry points shared by every FMU of the project:
 * instance life cycle, call-sequence checks, logging and typed get/set. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_internal.h"

#define READABLE (PHASE_INIT_MODE | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)

static const char *const log_category_names[] = { "logStatusError", "logEvents", "logSolver", "logStatusWarning" };

/* ---- accessors for model code ---------------------------------------- */

const struct FmuInstanceView *fmu_view(const FmuInstance *inst) { return &inst->view; }
void *fmu_data(const FmuInstance *inst) { return inst->data; }
void *fmu_priv(const FmuInstance *inst) { return inst->view.priv; }
void fmu_set_priv(FmuInstance *inst, void *priv) { inst->view.priv = priv; }
double fmu_time(const FmuInstance *inst) { return inst->view.time; }

void *fmu_calloc(FmuInstance *inst, size_t n, size_t size) { return inst->cb.allocateMemory(n, size); }

void fmu_free(FmuInstance *inst, void *p)
{
    if (p) inst->cb.freeMemory(p);
}

/* ---- logging ------------------------------------------------------------ */

static const char *category_of(int category, FmuStatus status)
{
    if (status >= FMU_ERROR) return "logStatusError";
    if (status == FMU_WARNING) return "logStatusWarning";
    if (category & LOG_EVENTS) return "logEvents";
    if (category & LOG_SOLVER) return "logSolver";
    return "logStatusError";
}

void fmu_log(FmuInstance *inst, FmuStatus status, int category, const char *fmt, ...)
{
    char msg[2048], esc[4096];
    va_list ap;
    size_t i, j = 0;
    if (!inst || !inst->cb.logger) return;
    /* Errors, discards and warnings are status reports, always sent; the rest is debug output. */
    if (status == FMU_OK && !(inst->logging_on && (inst->log_mask & (unsigned)category))) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* Importers treat the message as a printf format; escape '%' so it prints literally. */
    for (i = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, (fmi2Status)status, category_of(category, status), esc);
}

static const char *phase_name(FmuPhase s)
{
    switch (s) {
    case PHASE_INSTANTIATED: return "instantiated";
    case PHASE_INIT_MODE: return "initialization mode";
    case PHASE_STEP_COMPLETE: return "step complete";
    case PHASE_STEP_FAILED: return "step failed";
    case PHASE_TERMINATED: return "terminated";
    case PHASE_ERROR: return "error";
    case PHASE_FATAL: return "fatal";
    }
    return "unknown";
}

int fmu_allowed(FmuInstance *inst, const char *fn, unsigned mask)
{
    if (!inst) return 0;
    if (inst->phase & mask) return 1;
    fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: illegal call sequence: not allowed in state '%s'", fn,
            phase_name(inst->phase));
    return 0;
}

fmi2Status fmu_fail(FmuInstance *inst)
{
    if (inst && inst->phase != PHASE_FATAL) inst->phase = PHASE_ERROR;
    return fmi2Error;
}

/* An error status moves the instance to the error state, as FMI 2.0 requires. */
static fmi2Status finish(FmuInstance *inst, FmuStatus s)
{
    if (s == FMU_ERROR) inst->phase = PHASE_ERROR;
    if (s == FMU_FATAL) inst->phase = PHASE_FATAL;
    return (fmi2Status)s;
}

/* ---- start values and strings ----------------------------------------- */

void fmu_apply_start_values(const FmuModel *m, void *data)
{
    size_t i;
    memset(data, 0, m->data_size);
    for (i = 0; i < m->nvars; i++) {
        const FmuVar *v = &m->vars[i];
        char *p = (char *)data + v->offset;
        switch (v->type) {
        case FMU_REAL: *(double *)p = v->start; break;
        case FMU_INTEGER:
        case FMU_BOOLEAN: *(int *)p = (int)v->start; break;
        case FMU_STRING:
            if (v->start_string) {
                strncpy(p, v->start_string, FMU_STRLEN - 1);
                p[FMU_STRLEN - 1] = '\0';
            }
            break;
        }
    }
}

static char *dup_string(FmuInstance *inst, const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = fmu_calloc(inst, n, 1);
    if (d) memcpy(d, s, n);
    return d;
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file:///a/b%20c/ -> /a/b c/ (always with a trailing slash); anything else -> "".
 * Percent-decoding comes first, so file:///C%3A/x works on Windows like file:///C:/x. */
static char *resources_path(FmuInstance *inst, const char *uri)
{
    const char *p;
    char *out;
    size_t n, j = 0;
    if (!uri || strncmp(uri, "file:", 5) != 0) return dup_string(inst, "");
    p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0)
        p += 11;
    else if (strncmp(p, "///", 3) == 0)
        p += 2;
    else if (strncmp(p, "//", 2) == 0)
        p += 1; /* file://C:/x, seen in the wild: an authority that is a drive */
    n = strlen(p);
    out = fmu_calloc(inst, n + 2, 1);
    if (!out) return NULL;
    while (*p) {
        if (p[0] == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            out[j++] = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 3;
        } else {
            out[j++] = *p++;
        }
    }
    out[j] = '\0';
#ifdef _WIN32
    if (out[0] == '/' && out[1] && out[2] == ':') memmove(out, out + 1, j--); /* /C:/x -> C:/x */
#endif
    if (j > 0 && out[j - 1] != '/' && out[j - 1] != '\\') out[j++] = '/';
    out[j] = '\0';
    return out;
}

/* ---- life cycle ---------------------------------------------------------- */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    FmuInstance *inst = c;
    size_t i, k;
    if (!fmu_allowed(inst, "fmi2SetDebugLogging", PHASE_USABLE)) return fmu_fail(inst);
    if (nCategories > 0 && !categories) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2SetDebugLogging: categories is NULL");
        return fmu_fail(inst);
    }
    inst->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        inst->log_mask = loggingOn ? ~0u : 0u;
        return fmi2OK;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; k < sizeof log_category_names / sizeof *log_category_names; k++) {
            if (categories[i] && strcmp(categories[i], log_category_names[k]) == 0) {
                unsigned bit = k == 0   ? LOG_STATUS_ERROR
                               : k == 1 ? LOG_EVENTS
                               : k == 2 ? LOG_SOLVER
                                        : LOG_STATUS_WARNING;
                if (loggingOn)
                    inst->log_mask |= bit;
                else
                    inst->log_mask &= ~bit;
                found = 1;
            }
        }
        if (!found) {
            fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                    "fmi2SetDebugLogging: unknown log category '%s' (allowed: logStatusError, logStatusWarning, "
                    "logEvents, logSolver)",
                    categories[i] ? categories[i] : "(null)");
            return fmu_fail(inst);
        }
    }
    return fmi2OK;
}

/* Releases an instance; the model's free_priv only once its instantiate hook has run. */
static void free_instance(FmuInstance *inst, int model_instantiated)
{
    if (model_instantiated && inst->model->free_priv) inst->model->free_priv(inst);
    fmu_free(inst, inst->name);
    fmu_free(inst, inst->resources);
    fmu_free(inst, inst->data);
    fmu_free(inst, inst);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const FmuModel *m = &fmu_model;
    FmuInstance tmp, *inst;
    char guid[40];
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    /* A stack instance lets errors be logged before anything is allocated. */
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        fmu_log(&tmp, FMU_ERROR, LOG_STATUS_ERROR, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fmu_log(&tmp, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2Instantiate: %s supports co-simulation only (fmuType must be fmi2CoSimulation)", m->identifier);
        return NULL;
    }
    fmu_guid(guid);
    if (!fmuGUID || strcmp(fmuGUID, guid) != 0) {
        fmu_log(&tmp, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2Instantiate: GUID '%s' does not match %s's GUID '%s' (binary and modelDescription.xml from "
                "different builds?)",
                fmuGUID ? fmuGUID : "(null)", m->identifier, guid);
        return NULL;
    }
    inst = functions->allocateMemory(1, sizeof *inst);
    if (!inst) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->model = m;
    inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_mask = loggingOn ? ~0u : 0u;
    inst->name = dup_string(inst, instanceName);
    inst->resources = resources_path(inst, fmuResourceLocation);
    inst->data = fmu_calloc(inst, 1, m->data_size);
    if (!inst->name || !inst->resources || !inst->data) {
        free_instance(inst, 0);
        return NULL;
    }
    inst->view.data = inst->data;
    inst->view.resource_dir = inst->resources;
    inst->view.instance_name = inst->name;
    fmu_apply_start_values(m, inst->data);
    inst->phase = PHASE_INSTANTIATED;
    if (m->instantiate && m->instantiate(inst) > FMU_WARNING) {
        free_instance(inst, 1);
        return NULL;
    }
    return inst;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    FmuInstance *inst = c;
    if (inst) free_instance(inst, 1);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FmuInstance *inst = c;
    if (!fmu_allowed(inst, "fmi2SetupExperiment", PHASE_INSTANTIATED)) return fmu_fail(inst);
    if (toleranceDefined && !(tolerance > 0 && tolerance < 1)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2SetupExperiment: tolerance %g must be in (0, 1)", tolerance);
        return fmu_fail(inst);
    }
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2SetupExperiment: startTime %g must be finite and stopTime %g not before it", startTime, stopTime);
        return fmu_fail(inst);
    }
    inst->view.tolerance_defined = toleranceDefined ? 1 : 0;
    inst->view.tolerance = toleranceDefined ? tolerance : inst->model->default_tolerance;
    inst->view.start_time = startTime;
    inst->view.time = startTime;
    inst->last_successful_time = startTime;
    inst->view.stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->view.stop_time = stopTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    FmuInstance *inst = c;
    if (!fmu_allowed(inst, "fmi2EnterInitializationMode", PHASE_INSTANTIATED)) return fmu_fail(inst);
    inst->phase = PHASE_INIT_MODE;
    inst->init_outputs_stale = 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    FmuInstance *inst = c;
    FmuStatus s = FMU_OK;
    if (!fmu_allowed(inst, "fmi2ExitInitializationMode", PHASE_INIT_MODE)) return fmu_fail(inst);
    if (inst->model->exit_init) s = inst->model->exit_init(inst);
    if (s <= FMU_WARNING)
        inst->phase = PHASE_STEP_COMPLETE;
    else if (s == FMU_DISCARD)
        s = FMU_ERROR; /* discard has no meaning here */
    return finish(inst, s);
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    FmuInstance *inst = c;
    FmuStatus s = FMU_OK;
    if (!fmu_allowed(inst, "fmi2Terminate", PHASE_STEP_COMPLETE | PHASE_STEP_FAILED)) return fmu_fail(inst);
    if (inst->model->terminate) s = inst->model->terminate(inst);
    if (s <= FMU_WARNING) inst->phase = PHASE_TERMINATED;
    return finish(inst, s);
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    FmuInstance *inst = c;
    const FmuModel *m;
    if (!fmu_allowed(inst, "fmi2Reset", PHASE_USABLE)) return fmu_fail(inst);
    m = inst->model;
    /* Back to the state right after fmi2Instantiate: private memory rebuilt from scratch. */
    if (m->reset) m->reset(inst);
    if (m->free_priv) m->free_priv(inst);
    inst->view.priv = NULL;
    fmu_apply_start_values(m, inst->data);
    inst->view.time = inst->view.start_time = inst->view.stop_time = 0;
    inst->view.tolerance = 0;
    inst->view.tolerance_defined = inst->view.stop_time_defined = 0;
    inst->last_successful_time = 0;
    inst->phase = PHASE_INSTANTIATED;
    if (m->instantiate && m->instantiate(inst) > FMU_WARNING) return finish(inst, FMU_ERROR);
    return fmi2OK;
}

/* ---- get / set ------------------------------------------------------------ */

static const char *type_name(FmuType t)
{
    return t == FMU_REAL ? "Real" : t == FMU_INTEGER ? "Integer" : t == FMU_BOOLEAN ? "Boolean" : "String";
}

static const FmuVar *lookup(FmuInstance *inst, const char *fn, fmi2ValueReference vr, FmuType type)
{
    const FmuModel *m = inst->model;
    if (vr >= m->nvars || m->vars[vr].type != type) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: unknown value reference %u for a %s variable", fn, (unsigned)vr,
                type_name(type));
        return NULL;
    }
    return &m->vars[vr];
}

static int check_args(FmuInstance *inst, const char *fn, const void *vr, size_t nvr, const void *value)
{
    if (nvr > 0 && (!vr || !value)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: vr or value is NULL with nvr = %lu", fn, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* Which variables may be set now (FMI 2.0 section 4.2.4 and the CS state table). */
static int settable(FmuInstance *inst, const char *fn, const FmuVar *v)
{
    int ok;
    if (v->causality == CAUS_INPUT)
        ok = 1;
    else if (v->causality == CAUS_PARAMETER)
        ok = v->variability == VAR_TUNABLE || (inst->phase & (PHASE_INSTANTIATED | PHASE_INIT_MODE));
    else
        ok = 0;
    if (!ok) {
        const char *why = v->causality == CAUS_PARAMETER ? "a fixed parameter can only be set before "
                                                           "fmi2ExitInitializationMode"
                                                         : "only inputs and parameters can be set";
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: variable '%s' cannot be set now: %s", fn, v->name, why);
    }
    return ok;
}

static void format_bound(char *buf, size_t n, double x)
{
    if (x <= FMU_NO_MIN)
        snprintf(buf, n, "-inf");
    else if (x >= FMU_NO_MAX)
        snprintf(buf, n, "inf");
    else
        snprintf(buf, n, "%.10g", x);
}

FmuStatus fmu_check_real(FmuInstance *inst, const FmuVar *v, double x)
{
    char lo[32], hi[32];
    if (isfinite(x) && x >= v->min && x <= v->max) return FMU_OK;
    format_bound(lo, sizeof lo, v->min);
    format_bound(hi, sizeof hi, v->max);
    fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
            "variable '%s' = %.10g is not allowed: must be a finite number in [%s, %s]%s%s", v->name, x, lo, hi,
            v->unit ? " " : "", v->unit ? v->unit : "");
    return FMU_ERROR;
}

#define SET_ACCESS (PHASE_INSTANTIATED | PHASE_INIT_MODE | PHASE_STEP_COMPLETE)

/* Getters in initialization mode see outputs computed from what was set so far. */
static int refresh_init_outputs(FmuInstance *inst)
{
    if (inst->phase != PHASE_INIT_MODE || !inst->init_outputs_stale || !inst->model->init_outputs) return 1;
    if (inst->model->init_outputs(inst) > FMU_WARNING) return 0;
    inst->init_outputs_stale = 0;
    return 1;
}

/* The storage of a variable in the data struct (FmuVar: double, int, int 0/1, char[FMU_STRLEN]). */
static char *storage(FmuInstance *inst, const FmuVar *v) { return (char *)inst->data + v->offset; }

/* One getter for the four types: `value` is the caller's array of the type's fmi2 element.
 * Inline, so that each fmi2Get* compiles to its own loop without the type switch. */
static inline fmi2Status get_values(FmuInstance *inst, const char *fn, FmuType type, const fmi2ValueReference vr[],
                                    size_t nvr, void *value)
{
    size_t i;
    if (!fmu_allowed(inst, fn, READABLE) || !check_args(inst, fn, vr, nvr, value)) return fmu_fail(inst);
    if (!refresh_init_outputs(inst)) return fmu_fail(inst);
    for (i = 0; i < nvr; i++) {
        const FmuVar *v = lookup(inst, fn, vr[i], type);
        const char *p;
        if (!v) return fmu_fail(inst);
        p = storage(inst, v);
        switch (type) {
        case FMU_REAL: ((fmi2Real *)value)[i] = *(const double *)p; break;
        case FMU_INTEGER: ((fmi2Integer *)value)[i] = *(const int *)p; break;
        case FMU_BOOLEAN: ((fmi2Boolean *)value)[i] = *(const int *)p ? fmi2True : fmi2False; break;
        case FMU_STRING: ((fmi2String *)value)[i] = p; break;
        }
    }
    return fmi2OK;
}

/* Is element i of a setter's `value` array allowed for v? Logs why not. */
static int value_allowed(FmuInstance *inst, const FmuVar *v, const void *value, size_t i)
{
    char lo[32], hi[32];
    switch (v->type) {
    case FMU_REAL: return fmu_check_real(inst, v, ((const fmi2Real *)value)[i]) == FMU_OK;
    case FMU_INTEGER: {
        fmi2Integer x = ((const fmi2Integer *)value)[i];
        if (x >= v->min && x <= v->max) return 1;
        format_bound(lo, sizeof lo, v->min);
        format_bound(hi, sizeof hi, v->max);
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "variable '%s' = %d is not allowed: must be an integer in [%s, %s]",
                v->name, (int)x, lo, hi);
        return 0;
    }
    case FMU_BOOLEAN: return 1;
    case FMU_STRING: {
        fmi2String x = ((const fmi2String *)value)[i];
        if (x && strlen(x) < FMU_STRLEN) return 1;
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "variable '%s': value must be a string of at most %d characters",
                v->name, FMU_STRLEN - 1);
        return 0;
    }
    }
    return 0;
}

/* One setter for the four types. Everything is checked first so that a rejected call changes nothing. */
static inline fmi2Status set_values(FmuInstance *inst, const char *fn, FmuType type, const fmi2ValueReference vr[],
                                    size_t nvr, const void *value)
{
    size_t i;
    if (!fmu_allowed(inst, fn, SET_ACCESS) || !check_args(inst, fn, vr, nvr, value)) return fmu_fail(inst);
    inst->init_outputs_stale = 1;
    for (i = 0; i < nvr; i++) {
        const FmuVar *v = lookup(inst, fn, vr[i], type);
        if (!v || !settable(inst, fn, v) || !value_allowed(inst, v, value, i)) return fmu_fail(inst);
    }
    for (i = 0; i < nvr; i++) {
        char *p = storage(inst, &inst->model->vars[vr[i]]);
        switch (type) {
        case FMU_REAL: *(double *)p = ((const fmi2Real *)value)[i]; break;
        case FMU_INTEGER: *(int *)p = ((const fmi2Integer *)value)[i]; break;
        case FMU_BOOLEAN: *(int *)p = ((const fmi2Boolean *)value)[i] ? 1 : 0; break;
        case FMU_STRING: strcpy(p, ((const fmi2String *)value)[i]); break;
        }
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return get_values(c, "fmi2GetReal", FMU_REAL, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_values(c, "fmi2GetInteger", FMU_INTEGER, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_values(c, "fmi2GetBoolean", FMU_BOOLEAN, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return get_values(c, "fmi2GetString", FMU_STRING, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return set_values(c, "fmi2SetReal", FMU_REAL, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    return set_values(c, "fmi2SetInteger", FMU_INTEGER, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    return set_values(c, "fmi2SetBoolean", FMU_BOOLEAN, vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    return set_values(c, "fmi2SetString", FMU_STRING, vr, nvr, value);
}

/* ---- stepping ------------------------------------------------------------- */

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    FmuInstance *inst = c;
    FmuStatus s = FMU_OK;
    double now;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fmu_allowed(inst, "fmi2DoStep", PHASE_STEP_COMPLETE)) return fmu_fail(inst);
    now = inst->view.time;
    if (!(h > 0) || !isfinite(h) || !isfinite(t)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DoStep: communicationStepSize %g must be a finite positive number (at t = %g)", h, t);
        return fmu_fail(inst);
    }
    /* Masters accumulate time in floating point; accept what rounding explains. */
    if (fabs(t - now) > 1e-9 * (1.0 + fabs(now)) + 1e-6 * fmin(h, 1e-3)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DoStep: currentCommunicationPoint %.17g does not match the FMU's time %.17g", t, now);
        return fmu_fail(inst);
    }
    if (inst->model->do_step) s = inst->model->do_step(inst, t, h);
    if (s <= FMU_WARNING) {
        inst->view.time = t + h;
        inst->last_successful_time = inst->view.time;
    } else if (s == FMU_DISCARD) {
        inst->phase = PHASE_STEP_FAILED;
    }
    return finish(inst, s);
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    FmuInstance *inst = c;
    if (!inst) return fmu_fail(inst);
    fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2CancelStep: illegal call sequence: steps are synchronous");
    return fmu_fail(inst);
}

static fmi2Status get_status_common(FmuInstance *inst, const char *fn, fmi2StatusKind s)
{
    if (!fmu_allowed(inst, fn, PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED)) return fmu_fail(inst);
    (void)s;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    FmuInstance *inst = c;
    if (get_status_common(inst, "fmi2GetStatus", s) != fmi2OK) return fmu_fail(inst);
    if (s != fmi2DoStepStatus || !value) return fmi2Discard;
    *value = fmi2OK; /* steps are synchronous: never pending */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    FmuInstance *inst = c;
    if (get_status_common(inst, "fmi2GetRealStatus", s) != fmi2OK) return fmu_fail(inst);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = inst->last_successful_time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    FmuInstance *inst = c;
    (void)value;
    if (get_status_common(inst, "fmi2GetIntegerStatus", s) != fmi2OK) return fmu_fail(inst);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    FmuInstance *inst = c;
    if (get_status_common(inst, "fmi2GetBooleanStatus", s) != fmi2OK) return fmu_fail(inst);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    FmuInstance *inst = c;
    (void)value;
    if (get_status_common(inst, "fmi2GetStringStatus", s) != fmi2OK) return fmu_fail(inst);
    return fmi2Discard;
}

/* ---- capabilities the FMUs do not declare --------------------------------- */

static fmi2Status unsupported(fmi2Component c, const char *fn, const char *flag)
{
    FmuInstance *inst = c;
    if (!inst) return fmu_fail(inst);
    fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "%s: not supported (%s is false in modelDescription.xml)", fn, flag);
    return fmu_fail(inst);
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder > 0");
}
