/* The project's FMI 2.0 co-simulation framework: what a model provides.
 *
 * A model is one flat, pointer-free data struct (parameters, inputs, outputs,
 * continuous states, modes) described by a variable table, plus optional
 * private memory (solver workspaces) that can be rebuilt from the data struct.
 * The framework implements every fmi2* entry point once for all FMUs: the
 * call-sequence state machine, typed get/set with range checks, logging,
 * FMU-state copy/serialization and the modelDescription.xml generator.
 * Because the data struct is flat, an FMU state is a memcpy of it.
 */
#ifndef FMU_H
#define FMU_H

#include <stddef.h>
#include <stdarg.h>

/* modelDescription.xml's author of every FMU of the project */
#define FMU_AUTHOR "FS ABS toolchain"
#define FMU_STRLEN 1024 /* capacity of every String variable, including NUL */

typedef enum { FMU_REAL, FMU_INTEGER, FMU_BOOLEAN, FMU_STRING } FmuType;
typedef enum { CAUS_PARAMETER, CAUS_CALCULATED_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL } FmuCausality;
typedef enum { VAR_CONSTANT, VAR_FIXED, VAR_TUNABLE, VAR_DISCRETE, VAR_CONTINUOUS } FmuVariability;

/* Sentinels for "no bound" in FmuVar.min/max. */
#define FMU_NO_MIN (-1e300)
#define FMU_NO_MAX (1e300)

/* One row of a model's variable table. Value reference = row index.
 * Storage in the data struct, by type: double, int, int (0/1), char[FMU_STRLEN]. */
typedef struct {
    const char *name;
    FmuType type;
    FmuCausality causality;
    FmuVariability variability;
    size_t offset;            /* offsetof(ModelData, field) */
    double start;             /* start value (Real/Integer/Boolean); outputs: ignored */
    double min, max;          /* FMU_NO_MIN / FMU_NO_MAX when unbounded */
    double nominal;           /* 0 = not given */
    const char *unit;         /* NULL or a name from the framework's unit table */
    const char *display_unit; /* NULL or a display unit of that unit */
    const char *description;
    const char *start_string; /* String start value */
} FmuVar;

/* Variable-table rows, one argument order for every model and parameter list
 * (the X-macro lists abs_params.h, hyd_params.h, veh_params.h use it too):
 * name, storage offset, then of start, min, max, nominal, unit, display_unit,
 * description the ones the row has, in that order. */
#define FMU_PAR_REAL(name, off, start, lo, hi, unit, dunit, desc)                                   \
    {                                                                                               \
        name, FMU_REAL, CAUS_PARAMETER, VAR_FIXED, off, start, lo, hi, 0.0, unit, dunit, desc, NULL \
    }
#define FMU_PAR_INT(name, off, start, lo, hi, desc)                                                   \
    {                                                                                                 \
        name, FMU_INTEGER, CAUS_PARAMETER, VAR_FIXED, off, start, lo, hi, 0.0, NULL, NULL, desc, NULL \
    }
#define FMU_PAR_BOOL(name, off, start, tunable, desc)                                                              \
    {                                                                                                              \
        name, FMU_BOOLEAN, CAUS_PARAMETER, (tunable) ? VAR_TUNABLE : VAR_FIXED, off, start, 0, 1, 0.0, NULL, NULL, \
            desc, NULL                                                                                             \
    }
#define FMU_PAR_STRING(name, off, start, desc)                                                                      \
    {                                                                                                               \
        name, FMU_STRING, CAUS_PARAMETER, VAR_FIXED, off, 0.0, FMU_NO_MIN, FMU_NO_MAX, 0.0, NULL, NULL, desc, start \
    }
#define FMU_IN_REAL(name, off, start, lo, hi, nominal, unit, dunit, desc)                                \
    {                                                                                                    \
        name, FMU_REAL, CAUS_INPUT, VAR_CONTINUOUS, off, start, lo, hi, nominal, unit, dunit, desc, NULL \
    }
/* variability: VAR_CONTINUOUS (changes between communication points) or VAR_DISCRETE */
#define FMU_OUT_REAL(name, off, variability, lo, hi, nominal, unit, dunit, desc)                     \
    {                                                                                                \
        name, FMU_REAL, CAUS_OUTPUT, variability, off, 0.0, lo, hi, nominal, unit, dunit, desc, NULL \
    }
#define FMU_OUT_INT(name, off, lo, hi, desc)                                                        \
    {                                                                                               \
        name, FMU_INTEGER, CAUS_OUTPUT, VAR_DISCRETE, off, 0.0, lo, hi, 0.0, NULL, NULL, desc, NULL \
    }
#define FMU_OUT_BOOL(name, off, desc)                                                             \
    {                                                                                             \
        name, FMU_BOOLEAN, CAUS_OUTPUT, VAR_DISCRETE, off, 0.0, 0, 1, 0.0, NULL, NULL, desc, NULL \
    }

typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } FmuStatus;

/* Log categories (bit flags), matching LogCategories in modelDescription.xml. */
enum { LOG_STATUS_ERROR = 1, LOG_EVENTS = 2, LOG_SOLVER = 4, LOG_STATUS_WARNING = 8 };

typedef struct FmuInstance FmuInstance;

/* Everything model code may use of an instance. */
struct FmuInstanceView {
    void *data;       /* the model's flat data struct */
    void *priv;       /* model-private memory (not part of FMU state) */
    double time;      /* current communication time */
    double tolerance; /* relative tolerance from fmi2SetupExperiment */
    int tolerance_defined;
    double start_time, stop_time;
    int stop_time_defined;
    const char *resource_dir; /* local path of resources/ with trailing '/', or "" */
    const char *instance_name;
};

typedef struct {
    const char *identifier; /* modelIdentifier */
    const char *guid;       /* NULL (recommended): derived from the variable table, so
                               the binary and modelDescription.xml can never disagree */
    const char *description;
    const char *author;
    const char *version;
    const FmuVar *vars;
    size_t nvars;
    size_t data_size;
    int can_handle_variable_step;    /* canHandleVariableCommunicationStepSize */
    double default_step;             /* DefaultExperiment stepSize; 0 = none */
    double default_stop;             /* DefaultExperiment stopTime; 0 = none */
    double default_tolerance;        /* DefaultExperiment tolerance; 0 = none */
    const char *const *source_files; /* NULL-terminated, for <SourceFiles>; NULL = none */

    /* All hooks optional (NULL). Return FmuStatus; log the reason with fmu_log. */
    FmuStatus (*instantiate)(FmuInstance *inst); /* allocate priv */
    void (*free_priv)(FmuInstance *inst);        /* release priv */
    FmuStatus (*exit_init)(FmuInstance *inst);   /* validate, load files, set up, compute outputs */
    FmuStatus (*do_step)(FmuInstance *inst, double t, double h);
    FmuStatus (*terminate)(FmuInstance *inst);
    void (*reset)(FmuInstance *inst);               /* before data is reset to start values */
    void (*state_saved)(FmuInstance *inst);         /* after the data was copied into an FMU state */
    FmuStatus (*state_restored)(FmuInstance *inst); /* after data was restored from an FMU state */
    /* Initialization mode: outputs must already reflect the parameters and
     * inputs (importers such as libcosim read them before ExitInitialization).
     * Called before a getter in that mode whenever a value was set since the
     * last call; must be repeatable without leaking. */
    FmuStatus (*init_outputs)(FmuInstance *inst);
    /* <InitialUnknowns> dependencies: NULL-terminated lines "output input input ...",
     * the inputs an output's value after initialization is computed from. Every
     * initial unknown also depends on every parameter; NULL: on parameters only. */
    const char *const *init_dependencies;
    /* What the model logs under logEvents and logSolver, for <LogCategories>; NULL: generic text. */
    const char *log_events_description;
    const char *log_solver_description;
} FmuModel;

/* The one model an FMU binary contains; defined by the model's model.c. */
extern const FmuModel fmu_model;

/* Accessors for model code. */
const struct FmuInstanceView *fmu_view(const FmuInstance *inst);
void *fmu_data(const FmuInstance *inst);
void *fmu_priv(const FmuInstance *inst);
void fmu_set_priv(FmuInstance *inst, void *priv);
double fmu_time(const FmuInstance *inst);
/* Memory through the importer's allocator. */
void *fmu_calloc(FmuInstance *inst, size_t n, size_t size);
void fmu_free(FmuInstance *inst, void *p);

/* Log through the importer's logger. Status FMU_ERROR/FMU_WARNING are always
 * reported; other messages only when `category` is enabled by fmi2SetDebugLogging. */
#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
void fmu_log(FmuInstance *inst, FmuStatus status, int category, const char *fmt, ...);

/* Range/NaN check of a Real value against its table row; logs a message that
 * names the variable and its allowed range. Models call it for derived checks. */
FmuStatus fmu_check_real(FmuInstance *inst, const FmuVar *v, double value);

/* The GUID of fmu_model (given, or derived from the variable table) into buf[39+]. */
void fmu_guid(char buf[40]);

/* Writes modelDescription.xml for fmu_model to `path`; 0 on success. */
int fmu_write_model_description(const char *path);

#endif
