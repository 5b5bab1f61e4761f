/* The part of the SUNDIALS API the plant uses, written once for 6.x (Debian 12
 * ships 6.4.1) and 7.x. Differences covered: SUNContext_Create takes
 * SUN_COMM_NULL (7.x) or NULL (6.x); 7.x dropped realtype/booleantype and
 * CVodeSetErrHandlerFn (errors go through the context's handler stack and the
 * SUNLogger instead). */
#ifndef SUNDIALS_COMPAT_H
#define SUNDIALS_COMPAT_H

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_types.h>
#include <sundials/sundials_version.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#ifndef SUNDIALS_VERSION_MAJOR
#error "SUNDIALS_VERSION_MAJOR undefined: SUNDIALS >= 6 is required"
#endif
#if SUNDIALS_VERSION_MAJOR < 6
#error "SUNDIALS >= 6 is required (SUNContext API)"
#endif

#if SUNDIALS_VERSION_MAJOR >= 7
#include <sundials/sundials_errors.h>
#include <sundials/sundials_logger.h>
#define COMPAT_COMM_NULL SUN_COMM_NULL
#else
#define COMPAT_COMM_NULL NULL
#endif

/* One error-message callback signature for both versions. */
typedef void (*CompatErrFn)(int code, const char *function, const char *msg, void *data);
typedef struct {
    CompatErrFn fn;
    void *data;
} CompatErrHandler;

#if SUNDIALS_VERSION_MAJOR >= 7
static inline void compat_err_adapter(int line, const char *func, const char *file, const char *msg, SUNErrCode code,
                                      void *user, SUNContext ctx)
{
    CompatErrHandler *h = (CompatErrHandler *)user;
    (void)line;
    (void)file;
    (void)ctx;
    if (h && h->fn) h->fn((int)code, func, msg, h->data);
}
/* Replaces the default stderr reporting by h (an FMU must not write to stderr). */
static inline int compat_install_err_handler(SUNContext ctx, void *cvode_mem, CompatErrHandler *h)
{
    SUNLogger logger = NULL;
    (void)cvode_mem;
    if (SUNContext_GetLogger(ctx, &logger) == 0 && logger) {
        SUNLogger_SetErrorFilename(logger, "");
        SUNLogger_SetWarningFilename(logger, "");
    }
    SUNContext_ClearErrHandlers(ctx);
    return SUNContext_PushErrHandler(ctx, compat_err_adapter, h) == SUN_SUCCESS ? 0 : -1;
}
#else
static inline void compat_err_adapter(int code, const char *module, const char *function, char *msg, void *user)
{
    CompatErrHandler *h = (CompatErrHandler *)user;
    (void)module;
    if (h && h->fn) h->fn(code, function, msg, h->data);
}
static inline int compat_install_err_handler(SUNContext ctx, void *cvode_mem, CompatErrHandler *h)
{
    (void)ctx;
    return CVodeSetErrHandlerFn(cvode_mem, compat_err_adapter, h) == CV_SUCCESS ? 0 : -1;
}
#endif

static inline int compat_context_create(SUNContext *ctx)
{
    return SUNContext_Create(COMPAT_COMM_NULL, ctx) == 0 ? 0 : -1;
}

#endif
