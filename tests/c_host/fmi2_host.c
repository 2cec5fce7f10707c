/*
 * fmi2_host: a minimal FMI 2.0 co-simulation host in plain C (no Python in it).
 *
 * It loads an FMU's binary from the FMU's extracted folder with dlopen, then runs
 *   fmi2Instantiate, fmi2SetupExperiment, fmi2SetReal/fmi2SetInteger (start values),
 *   fmi2EnterInitializationMode, fmi2ExitInitializationMode,
 *   NSTEPS x (fmi2SetReal of the inputs, fmi2DoStep),
 *   fmi2GetReal of the given outputs, fmi2Terminate, fmi2FreeInstance,
 * checks that every call returns fmi2OK and that the outputs are finite and not
 * all zero, and prints the outputs after initialization and after the last step
 * ("init VR VALUE" / "final VR VALUE", %.17g) for the caller to compare.
 *
 * The FMI 2.0 declarations below are written from the FMI 2.0 standard's function
 * signatures; no FMI header is included.
 *
 * Usage:
 *   fmi2_host DIR MODEL_IDENTIFIER GUID STEP NSTEPS [-p VR=VALUE]... [-i VR=VALUE]...
 *             [-u VR=VALUE]... -o VR...
 *     DIR    extracted FMU (DIR/binaries/linux64/MODEL_IDENTIFIER.so, DIR/resources)
 *     -p     Real start value set before initialization (parameters)
 *     -i     Integer start value set before initialization
 *     -u     Real input set before every step
 *     -o     Real outputs to read (all remaining arguments)
 * Exit status: 0 success, 1 usage, 2 loading failed, 3 an FMI call failed,
 *              4 an output is not finite or all outputs are zero.
 *
 * Build: gcc -std=c99 -O1 -Wall -o fmi2_host fmi2_host.c -ldl
 * Run on Linux with libpython preloaded (the FMU's library does not link it):
 *   LD_PRELOAD=/path/to/libpython3.X.so fmi2_host ...
 */
#define _XOPEN_SOURCE 700
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------ FMI 2.0 types */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;

#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String instanceName, fmi2Status,
                                   fmi2String category, fmi2String message, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t nobj, size_t size);
typedef void (*fmi2CallbackFreeMemory)(void *obj);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*fmi2InstantiateTYPE)(fmi2String instanceName, fmi2Type fmuType,
                                             fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                             const fmi2CallbackFunctions *functions,
                                             fmi2Boolean visible, fmi2Boolean loggingOn);
typedef void (*fmi2FreeInstanceTYPE)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperimentTYPE)(fmi2Component, fmi2Boolean toleranceDefined,
                                              fmi2Real tolerance, fmi2Real startTime,
                                              fmi2Boolean stopTimeDefined, fmi2Real stopTime);
typedef fmi2Status (*fmi2ComponentFunctionTYPE)(fmi2Component); /* enter/exit init, terminate */
typedef fmi2Status (*fmi2GetRealTYPE)(fmi2Component, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Real value[]);
typedef fmi2Status (*fmi2SetRealTYPE)(fmi2Component, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Real value[]);
typedef fmi2Status (*fmi2SetIntegerTYPE)(fmi2Component, const fmi2ValueReference vr[], size_t nvr,
                                         const fmi2Integer value[]);
typedef fmi2Status (*fmi2DoStepTYPE)(fmi2Component, fmi2Real currentCommunicationPoint,
                                     fmi2Real communicationStepSize,
                                     fmi2Boolean noSetFMUStatePriorToCurrentPoint);
typedef const char *(*fmi2GetVersionTYPE)(void);

static const char *status_name(fmi2Status s)
{
    static const char *names[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal",
                                  "fmi2Pending"};
    return (s >= fmi2OK && s <= fmi2Pending) ? names[s] : "unknown status";
}

/* The FMU may pass text containing '%' as the message: print it verbatim, never as a format. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[%s] %s %s: %s\n", status_name(status), instance ? instance : "?",
            category ? category : "", message ? message : "");
}

static void *host_alloc(size_t n, size_t size) { return calloc(n, size); }
static void host_free(void *p) { free(p); }

static void *load(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "error: symbol %s not found: %s\n", name, dlerror());
        exit(2);
    }
    return f;
}

#define CHECK(call, what)                                                                   \
    do {                                                                                    \
        fmi2Status st_ = (call);                                                            \
        if (st_ != fmi2OK) {                                                                \
            fprintf(stderr, "error: %s returned %s (%d)\n", (what), status_name(st_), st_); \
            return 3;                                                                       \
        }                                                                                   \
    } while (0)

typedef struct {
    fmi2ValueReference *vr;
    fmi2Real *val;
    size_t n;
} Assignments;

static int parse_assignment(const char *text, Assignments *a)
{
    char *end;
    unsigned long vr = strtoul(text, &end, 10);
    if (end == text || *end != '=')
        return 0;
    const char *num = end + 1;
    double v = strtod(num, &end);
    if (end == num || *end != '\0')
        return 0;
    a->vr[a->n] = (fmi2ValueReference)vr;
    a->val[a->n] = v;
    a->n++;
    return 1;
}

static void print_values(const char *label, const fmi2ValueReference *vr, const fmi2Real *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        printf("%s %u %.17g\n", label, vr[i], v[i]);
}

int main(int argc, char **argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s DIR MODEL_IDENTIFIER GUID STEP NSTEPS [-p VR=VALUE]... "
                        "[-i VR=VALUE]... [-u VR=VALUE]... -o VR...\n", argv[0]);
        return 1;
    }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    double step = strtod(argv[4], NULL);
    long nsteps = strtol(argv[5], NULL, 10);
    if (!(step > 0.0) || nsteps < 1) {
        fprintf(stderr, "error: STEP must be > 0 and NSTEPS >= 1\n");
        return 1;
    }
    size_t cap = (size_t)argc;
    Assignments params = {malloc(cap * sizeof(fmi2ValueReference)), malloc(cap * sizeof(fmi2Real)), 0};
    Assignments inputs = {malloc(cap * sizeof(fmi2ValueReference)), malloc(cap * sizeof(fmi2Real)), 0};
    Assignments ints = {malloc(cap * sizeof(fmi2ValueReference)), malloc(cap * sizeof(fmi2Real)), 0};
    fmi2ValueReference *out_vr = malloc(cap * sizeof(fmi2ValueReference));
    size_t n_out = 0;
    for (int i = 6; i < argc; i++) {
        if ((strcmp(argv[i], "-p") == 0 || strcmp(argv[i], "-u") == 0 || strcmp(argv[i], "-i") == 0) &&
            i + 1 < argc) {
            Assignments *a = argv[i][1] == 'p' ? &params : argv[i][1] == 'i' ? &ints : &inputs;
            if (!parse_assignment(argv[i + 1], a)) {
                fprintf(stderr, "error: bad assignment %s (use VR=VALUE)\n", argv[i + 1]);
                return 1;
            }
            i++;
        } else if (strcmp(argv[i], "-o") == 0) {
            for (i = i + 1; i < argc; i++)
                out_vr[n_out++] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        } else {
            fprintf(stderr, "error: unexpected argument %s\n", argv[i]);
            return 1;
        }
    }
    if (n_out == 0) {
        fprintf(stderr, "error: no outputs given (-o VR...)\n");
        return 1;
    }

    char abs_dir[PATH_MAX], lib_path[PATH_MAX + 256], resources[PATH_MAX + 64];
    if (realpath(dir, abs_dir) == NULL) {
        fprintf(stderr, "error: %s does not exist\n", dir);
        return 2;
    }
    snprintf(lib_path, sizeof lib_path, "%s/binaries/linux64/%s.so", abs_dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", abs_dir);

    void *lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "error: dlopen(%s) failed: %s\n", lib_path, dlerror());
        return 2;
    }
    fmi2GetVersionTYPE getVersion = (fmi2GetVersionTYPE)load(lib, "fmi2GetVersion");
    fmi2InstantiateTYPE instantiate = (fmi2InstantiateTYPE)load(lib, "fmi2Instantiate");
    fmi2FreeInstanceTYPE freeInstance = (fmi2FreeInstanceTYPE)load(lib, "fmi2FreeInstance");
    fmi2SetupExperimentTYPE setupExperiment = (fmi2SetupExperimentTYPE)load(lib, "fmi2SetupExperiment");
    fmi2ComponentFunctionTYPE enterInit = (fmi2ComponentFunctionTYPE)load(lib, "fmi2EnterInitializationMode");
    fmi2ComponentFunctionTYPE exitInit = (fmi2ComponentFunctionTYPE)load(lib, "fmi2ExitInitializationMode");
    fmi2ComponentFunctionTYPE terminate = (fmi2ComponentFunctionTYPE)load(lib, "fmi2Terminate");
    fmi2GetRealTYPE getReal = (fmi2GetRealTYPE)load(lib, "fmi2GetReal");
    fmi2SetRealTYPE setReal = (fmi2SetRealTYPE)load(lib, "fmi2SetReal");
    fmi2SetIntegerTYPE setInteger = (fmi2SetIntegerTYPE)load(lib, "fmi2SetInteger");
    fmi2DoStepTYPE doStep = (fmi2DoStepTYPE)load(lib, "fmi2DoStep");

    if (strcmp(getVersion(), "2.0") != 0) {
        fprintf(stderr, "error: fmi2GetVersion returned %s\n", getVersion());
        return 3;
    }
    fmi2CallbackFunctions callbacks = {logger, host_alloc, host_free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, guid, resources, &callbacks, fmi2False,
                                  fmi2True);
    if (c == NULL) {
        fprintf(stderr, "error: fmi2Instantiate returned NULL\n");
        return 3;
    }
    CHECK(setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    if (params.n)
        CHECK(setReal(c, params.vr, params.n, params.val), "fmi2SetReal (start values)");
    if (ints.n) {
        fmi2Integer *iv = malloc(ints.n * sizeof(fmi2Integer));
        for (size_t i = 0; i < ints.n; i++) {
            if (ints.val[i] != (double)(fmi2Integer)ints.val[i]) {
                fprintf(stderr, "error: -i %u=%g is not an integer\n", ints.vr[i], ints.val[i]);
                return 1;
            }
            iv[i] = (fmi2Integer)ints.val[i];
        }
        CHECK(setInteger(c, ints.vr, ints.n, iv), "fmi2SetInteger (start values)");
        free(iv);
    }
    CHECK(enterInit(c), "fmi2EnterInitializationMode");
    CHECK(exitInit(c), "fmi2ExitInitializationMode");

    fmi2Real *y0 = malloc(n_out * sizeof(fmi2Real)), *y = malloc(n_out * sizeof(fmi2Real));
    CHECK(getReal(c, out_vr, n_out, y0), "fmi2GetReal (after initialization)");
    for (long k = 0; k < nsteps; k++) {
        if (inputs.n)
            CHECK(setReal(c, inputs.vr, inputs.n, inputs.val), "fmi2SetReal (inputs)");
        /* the communication point from the step index: no drift, as a careful host does */
        CHECK(doStep(c, (double)k * step, step, fmi2True), "fmi2DoStep");
    }
    CHECK(getReal(c, out_vr, n_out, y), "fmi2GetReal (after the last step)");
    CHECK(terminate(c), "fmi2Terminate");
    freeInstance(c);
    /* The library is not dlclose'd: pythonfmu keeps the embedded interpreter alive in a
       thread of its own until the process exits. */

    print_values("init", out_vr, y0, n_out);
    print_values("final", out_vr, y, n_out);
    size_t nonzero = 0, changed = 0;
    for (size_t i = 0; i < n_out; i++) {
        if (!isfinite(y[i]) || !isfinite(y0[i])) {
            fprintf(stderr, "error: output %u is not finite (%g, %g)\n", out_vr[i], y0[i], y[i]);
            return 4;
        }
        nonzero += y[i] != 0.0;
        changed += y[i] != y0[i];
    }
    if (nonzero == 0 || changed == 0) {
        fprintf(stderr, "error: trivial outputs: %zu of %zu nonzero, %zu changed over the steps\n",
                nonzero, n_out, changed);
        return 4;
    }
    printf("OK %s: %ld steps of %g s, %zu outputs (%zu nonzero, %zu changed)\n", model, nsteps, step,
           n_out, nonzero, changed);
    fflush(stdout);
    return 0;
}
