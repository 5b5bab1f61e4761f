/* The FMI 2.0 co-simulation API of one FMU binary, loaded at run time, shared
 * by the test harnesses in this folder. Builds on Linux (dlopen) and Windows
 * (LoadLibrary; mingw-w64 under wine). Header-only: each harness is one file. */
#ifndef FMI_API_H
#define FMI_API_H

#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE FmiLib;
#else
#include <dlfcn.h>
typedef void *FmiLib;
#endif

typedef struct {
    FmiLib lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2GetStringTYPE *get_string;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
    fmi2CancelStepTYPE *cancel;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *ser_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2GetRealStatusTYPE *get_real_status;
    fmi2SetDebugLoggingTYPE *set_logging;
} FmiApi;

/* Function pointers from data pointers (dlsym) or FARPROC: copied bytewise,
 * the conversion ISO C leaves undefined but both platforms define. */
static int fmi_api_symbol(FmiLib lib, const char *name, void *fn_out, size_t size)
{
#ifdef _WIN32
    FARPROC p = GetProcAddress(lib, name);
#else
    void *p = dlsym(lib, name);
#endif
    if (!p || size != sizeof p) {
        fprintf(stderr, "symbol %s not found\n", name);
        return -1;
    }
    memcpy(fn_out, &p, size);
    return 0;
}

/* Opens the binary and resolves every entry point; 0 on success. */
static int fmi_api_open(const char *path, FmiApi *a)
{
#ifdef _WIN32
    char buf[4096];
    size_t k;
    if (strlen(path) >= sizeof buf) return -1;
    for (k = 0; path[k]; k++) buf[k] = path[k] == '/' ? '\\' : path[k];
    buf[k] = '\0';
    a->lib = LoadLibraryA(buf);
#else
    a->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!a->lib) fprintf(stderr, "%s\n", dlerror());
#endif
    if (!a->lib) return -1;
#define FMI_API_LOAD(field, name) fmi_api_symbol(a->lib, name, &a->field, sizeof a->field)
    return FMI_API_LOAD(instantiate, "fmi2Instantiate") | FMI_API_LOAD(free_instance, "fmi2FreeInstance") |
           FMI_API_LOAD(setup, "fmi2SetupExperiment") | FMI_API_LOAD(enter_init, "fmi2EnterInitializationMode") |
           FMI_API_LOAD(exit_init, "fmi2ExitInitializationMode") | FMI_API_LOAD(terminate, "fmi2Terminate") |
           FMI_API_LOAD(reset, "fmi2Reset") | FMI_API_LOAD(get_real, "fmi2GetReal") |
           FMI_API_LOAD(get_integer, "fmi2GetInteger") | FMI_API_LOAD(get_boolean, "fmi2GetBoolean") |
           FMI_API_LOAD(get_string, "fmi2GetString") | FMI_API_LOAD(set_real, "fmi2SetReal") |
           FMI_API_LOAD(set_integer, "fmi2SetInteger") | FMI_API_LOAD(set_boolean, "fmi2SetBoolean") |
           FMI_API_LOAD(set_string, "fmi2SetString") | FMI_API_LOAD(do_step, "fmi2DoStep") |
           FMI_API_LOAD(cancel, "fmi2CancelStep") | FMI_API_LOAD(get_state, "fmi2GetFMUstate") |
           FMI_API_LOAD(set_state, "fmi2SetFMUstate") | FMI_API_LOAD(free_state, "fmi2FreeFMUstate") |
           FMI_API_LOAD(ser_size, "fmi2SerializedFMUstateSize") | FMI_API_LOAD(serialize, "fmi2SerializeFMUstate") |
           FMI_API_LOAD(deserialize, "fmi2DeSerializeFMUstate") | FMI_API_LOAD(get_real_status, "fmi2GetRealStatus") |
           FMI_API_LOAD(set_logging, "fmi2SetDebugLogging");
#undef FMI_API_LOAD
}

static void fmi_api_close(FmiApi *a)
{
#ifdef _WIN32
    FreeLibrary(a->lib);
#else
    dlclose(a->lib);
#endif
}

#endif
