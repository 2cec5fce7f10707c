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
 * Optionally, before that run, an instance whose initialization must be refused
 * (-b: fmi2ExitInitializationMode must return fmi2Error, then fmi2FreeInstance),
 * and in the run, refused states (-s: after initialization, truncated, random and
 * pickle bytes given to fmi2DeSerializeFMUstate must each return fmi2Error, and a
 * state serialized and restored at once must come back fmi2OK). Several FMUs run
 * one after the other in one process when their arguments are separated by "--".
 *
 * The FMI 2.0 declarations below are written from the FMI 2.0 standard's function
 * signatures; no FMI header is included.
 *
 * Usage:
 *   fmi2_host SECTION [-- SECTION]...
 *   SECTION = DIR MODEL_IDENTIFIER GUID STEP NSTEPS [-p VR=VALUE]... [-i VR=VALUE]...
 *             [-u VR=VALUE]... [-b VR=VALUE] [-s] -o VR...
 *     DIR    extracted FMU (DIR/binaries/linux64/MODEL_IDENTIFIER.so, DIR/resources)
 *     -p     Real start value set before initialization (parameters)
 *     -i     Integer start value set before initialization
 *     -u     Real input set before every step
 *     -b     Real start value that makes the initialization fail (a first instance)
 *     -s     exercise refused states after initialization
 *     -o     Real outputs to read (the remaining arguments of the section)
 * Exit status: 0 success, 1 usage, 2 loading failed, 3 an FMI call failed,
 *              4 an output is not finite or all outputs are zero.
 *
 *              5 a refusal expected with -b or -s did not come as fmi2Error.
 *
 * Build: gcc -std=c99 -O1 -Wall -o fmi2_host fmi2_host.c -ldl -lm
 * The project's FMUs load libpython themselves (docs/fmi_hardening.md): no LD_PRELOAD.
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
typedef fmi2Status (*fmi2GetFMUstateTYPE)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SetFMUstateTYPE)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*fmi2FreeFMUstateTYPE)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SerializedFMUstateSizeTYPE)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*fmi2SerializeFMUstateTYPE)(fmi2Component, fmi2FMUstate, char *, size_t);
typedef fmi2Status (*fmi2DeSerializeFMUstateTYPE)(fmi2Component, const char *, size_t, fmi2FMUstate *);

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
        /* fmi2Warning is a successful call with a message (FMI 2.0.x, section 2.1.3) */   \
        if (st_ != fmi2OK && st_ != fmi2Warning) {                                          \
            fprintf(stderr, "error: %s returned %s (%d)\n", (what), status_name(st_), st_); \
            return 3;                                                                       \
        }                                                                                   \
    } while (0)

/* a refusal must be fmi2Error: not fmi2OK (accepted) and not fmi2Fatal (instance lost) */
#define EXPECT_ERROR(call, what)                                                                    \
    do {                                                                                            \
        fmi2Status st_ = (call);                                                                    \
        if (st_ != fmi2Error) {                                                                     \
            fprintf(stderr, "error: %s returned %s (%d), expected fmi2Error\n", (what), status_name(st_), \
                    st_);                                                                           \
            return 5;                                                                               \
        }                                                                                           \
        printf("refused %s\n", (what));                                                            \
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

/* ------------------------------------------------------------------ one FMU (a section) */
typedef struct {
    const char *dir, *model, *guid;
    double step;
    long nsteps;
    Assignments params, inputs, ints, bad;
    fmi2ValueReference *out_vr;
    size_t n_out;
    int states;
} Section;

typedef struct {
    fmi2GetVersionTYPE getVersion;
    fmi2InstantiateTYPE instantiate;
    fmi2FreeInstanceTYPE freeInstance;
    fmi2SetupExperimentTYPE setupExperiment;
    fmi2ComponentFunctionTYPE enterInit, exitInit, terminate;
    fmi2GetRealTYPE getReal;
    fmi2SetRealTYPE setReal;
    fmi2SetIntegerTYPE setInteger;
    fmi2DoStepTYPE doStep;
    fmi2GetFMUstateTYPE getState;
    fmi2SetFMUstateTYPE setState;
    fmi2FreeFMUstateTYPE freeState;
    fmi2SerializedFMUstateSizeTYPE stateSize;
    fmi2SerializeFMUstateTYPE serialize;
    fmi2DeSerializeFMUstateTYPE deserialize;
    char resources[PATH_MAX + 64];
} Api;

static Assignments new_assignments(size_t cap)
{
    Assignments a = {malloc(cap * sizeof(fmi2ValueReference)), malloc(cap * sizeof(fmi2Real)), 0};
    return a;
}

/* Parse argv[*i..] up to "--" or the end into sec; 0 on a usage error. */
static int parse_section(int argc, char **argv, int *i, Section *sec)
{
    if (*i + 5 > argc)
        return 0;
    size_t cap = (size_t)argc;
    sec->dir = argv[*i];
    sec->model = argv[*i + 1];
    sec->guid = argv[*i + 2];
    sec->step = strtod(argv[*i + 3], NULL);
    sec->nsteps = strtol(argv[*i + 4], NULL, 10);
    if (!(sec->step > 0.0) || sec->nsteps < 1) {
        fprintf(stderr, "error: STEP must be > 0 and NSTEPS >= 1\n");
        return 0;
    }
    sec->params = new_assignments(cap);
    sec->inputs = new_assignments(cap);
    sec->ints = new_assignments(cap);
    sec->bad = new_assignments(cap);
    sec->out_vr = malloc(cap * sizeof(fmi2ValueReference));
    sec->n_out = 0;
    sec->states = 0;
    for (*i += 5; *i < argc && strcmp(argv[*i], "--") != 0; (*i)++) {
        const char *a = argv[*i];
        if ((strcmp(a, "-p") == 0 || strcmp(a, "-u") == 0 || strcmp(a, "-i") == 0 || strcmp(a, "-b") == 0) &&
            *i + 1 < argc) {
            Assignments *t = a[1] == 'p' ? &sec->params : a[1] == 'i' ? &sec->ints : a[1] == 'b' ? &sec->bad
                                                                                                : &sec->inputs;
            if (!parse_assignment(argv[*i + 1], t)) {
                fprintf(stderr, "error: bad assignment %s (use VR=VALUE)\n", argv[*i + 1]);
                return 0;
            }
            (*i)++;
        } else if (strcmp(a, "-s") == 0) {
            sec->states = 1;
        } else if (strcmp(a, "-o") == 0) {
            for (*i += 1; *i < argc && strcmp(argv[*i], "--") != 0; (*i)++)
                sec->out_vr[sec->n_out++] = (fmi2ValueReference)strtoul(argv[*i], NULL, 10);
            break;
        } else {
            fprintf(stderr, "error: unexpected argument %s\n", a);
            return 0;
        }
    }
    if (*i < argc)
        (*i)++; /* skip "--" */
    if (sec->n_out == 0) {
        fprintf(stderr, "error: no outputs given (-o VR...)\n");
        return 0;
    }
    return 1;
}

static int load_api(const Section *sec, Api *api)
{
    char abs_dir[PATH_MAX], lib_path[PATH_MAX + 256];
    if (realpath(sec->dir, abs_dir) == NULL) {
        fprintf(stderr, "error: %s does not exist\n", sec->dir);
        return 0;
    }
    snprintf(lib_path, sizeof lib_path, "%s/binaries/linux64/%s.so", abs_dir, sec->model);
    snprintf(api->resources, sizeof api->resources, "file://%s/resources", abs_dir);
    void *lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "error: dlopen(%s) failed: %s\n", lib_path, dlerror());
        return 0;
    }
    api->getVersion = (fmi2GetVersionTYPE)load(lib, "fmi2GetVersion");
    api->instantiate = (fmi2InstantiateTYPE)load(lib, "fmi2Instantiate");
    api->freeInstance = (fmi2FreeInstanceTYPE)load(lib, "fmi2FreeInstance");
    api->setupExperiment = (fmi2SetupExperimentTYPE)load(lib, "fmi2SetupExperiment");
    api->enterInit = (fmi2ComponentFunctionTYPE)load(lib, "fmi2EnterInitializationMode");
    api->exitInit = (fmi2ComponentFunctionTYPE)load(lib, "fmi2ExitInitializationMode");
    api->terminate = (fmi2ComponentFunctionTYPE)load(lib, "fmi2Terminate");
    api->getReal = (fmi2GetRealTYPE)load(lib, "fmi2GetReal");
    api->setReal = (fmi2SetRealTYPE)load(lib, "fmi2SetReal");
    api->setInteger = (fmi2SetIntegerTYPE)load(lib, "fmi2SetInteger");
    api->doStep = (fmi2DoStepTYPE)load(lib, "fmi2DoStep");
    api->getState = (fmi2GetFMUstateTYPE)load(lib, "fmi2GetFMUstate");
    api->setState = (fmi2SetFMUstateTYPE)load(lib, "fmi2SetFMUstate");
    api->freeState = (fmi2FreeFMUstateTYPE)load(lib, "fmi2FreeFMUstate");
    api->stateSize = (fmi2SerializedFMUstateSizeTYPE)load(lib, "fmi2SerializedFMUstateSize");
    api->serialize = (fmi2SerializeFMUstateTYPE)load(lib, "fmi2SerializeFMUstate");
    api->deserialize = (fmi2DeSerializeFMUstateTYPE)load(lib, "fmi2DeSerializeFMUstate");
    /* The library is not dlclose'd: an embedded interpreter outlives the instances. */
    return 1;
}

static fmi2CallbackFunctions callbacks = {logger, host_alloc, host_free, NULL, NULL};

/* setupExperiment and the start values of a section (and, for -b, the bad ones) */
static int set_start_values(const Api *api, fmi2Component c, const Section *sec, const Assignments *extra)
{
    CHECK(api->setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    if (sec->params.n)
        CHECK(api->setReal(c, sec->params.vr, sec->params.n, sec->params.val), "fmi2SetReal (start values)");
    if (extra != NULL && extra->n)
        CHECK(api->setReal(c, extra->vr, extra->n, extra->val), "fmi2SetReal (bad start values)");
    if (sec->ints.n) {
        fmi2Integer *iv = malloc(sec->ints.n * sizeof(fmi2Integer));
        for (size_t i = 0; i < sec->ints.n; i++) {
            if (sec->ints.val[i] != (double)(fmi2Integer)sec->ints.val[i]) {
                fprintf(stderr, "error: -i %u=%g is not an integer\n", sec->ints.vr[i], sec->ints.val[i]);
                return 1;
            }
            iv[i] = (fmi2Integer)sec->ints.val[i];
        }
        CHECK(api->setInteger(c, sec->ints.vr, sec->ints.n, iv), "fmi2SetInteger (start values)");
        free(iv);
    }
    return 0;
}

/* -b: an instance whose initialization is refused, freed afterwards */
static int refused_initialization(const Api *api, const Section *sec)
{
    fmi2Component c = api->instantiate("c_host_bad", fmi2CoSimulation, sec->guid, api->resources, &callbacks,
                                       fmi2False, fmi2True);
    if (c == NULL) {
        fprintf(stderr, "error: fmi2Instantiate returned NULL\n");
        return 3;
    }
    int rc = set_start_values(api, c, sec, &sec->bad);
    if (rc)
        return rc;
    CHECK(api->enterInit(c), "fmi2EnterInitializationMode");
    EXPECT_ERROR(api->exitInit(c), "fmi2ExitInitializationMode with a bad parameter");
    api->freeInstance(c);
    return 0;
}

/* -s: refused states, then one that round-trips; the instance keeps working */
static int refused_states(const Api *api, fmi2Component c)
{
    fmi2FMUstate st = NULL, back = NULL, junk = NULL;
    size_t n = 0;
    CHECK(api->getState(c, &st), "fmi2GetFMUstate");
    CHECK(api->stateSize(c, st, &n), "fmi2SerializedFMUstateSize");
    char *bytes = malloc(n), *noise = malloc(n);
    CHECK(api->serialize(c, st, bytes, n), "fmi2SerializeFMUstate");
    for (size_t i = 0; i < n; i++)
        noise[i] = (char)(rand() & 0xff);
    /* a pickle that would run "true" in a shell (protocol 2: os.system) */
    static const char pickle[] = "\x80\x02" "cposix\nsystem\nq\x00X\x04\x00\x00\x00trueq\x01\x85q\x02Rq\x03.";
    EXPECT_ERROR(api->deserialize(c, bytes, n / 2, &junk), "fmi2DeSerializeFMUstate (truncated)");
    EXPECT_ERROR(api->deserialize(c, noise, n, &junk), "fmi2DeSerializeFMUstate (random bytes)");
    EXPECT_ERROR(api->deserialize(c, pickle, sizeof pickle - 1, &junk), "fmi2DeSerializeFMUstate (pickle)");
    CHECK(api->deserialize(c, bytes, n, &back), "fmi2DeSerializeFMUstate (its own state)");
    CHECK(api->setState(c, back), "fmi2SetFMUstate (its own state)");
    CHECK(api->freeState(c, &back), "fmi2FreeFMUstate");
    CHECK(api->freeState(c, &st), "fmi2FreeFMUstate");
    free(bytes);
    free(noise);
    return 0;
}

static int run_section(const Section *sec)
{
    Api api;
    if (!load_api(sec, &api))
        return 2;
    if (strcmp(api.getVersion(), "2.0") != 0) {
        fprintf(stderr, "error: fmi2GetVersion returned %s\n", api.getVersion());
        return 3;
    }
    int rc = sec->bad.n ? refused_initialization(&api, sec) : 0;
    if (rc)
        return rc;
    fmi2Component c = api.instantiate("c_host", fmi2CoSimulation, sec->guid, api.resources, &callbacks, fmi2False,
                                      fmi2True);
    if (c == NULL) {
        fprintf(stderr, "error: fmi2Instantiate returned NULL\n");
        return 3;
    }
    if ((rc = set_start_values(&api, c, sec, NULL)) != 0)
        return rc;
    CHECK(api.enterInit(c), "fmi2EnterInitializationMode");
    CHECK(api.exitInit(c), "fmi2ExitInitializationMode");
    size_t n_out = sec->n_out;
    const fmi2ValueReference *out_vr = sec->out_vr;
    fmi2Real *y0 = malloc(n_out * sizeof(fmi2Real)), *y = malloc(n_out * sizeof(fmi2Real));
    CHECK(api.getReal(c, out_vr, n_out, y0), "fmi2GetReal (after initialization)");
    if (sec->states && (rc = refused_states(&api, c)) != 0)
        return rc;
    for (long k = 0; k < sec->nsteps; k++) {
        if (sec->inputs.n)
            CHECK(api.setReal(c, sec->inputs.vr, sec->inputs.n, sec->inputs.val), "fmi2SetReal (inputs)");
        /* the communication point from the step index: no drift, as a careful host does */
        CHECK(api.doStep(c, (double)k * sec->step, sec->step, fmi2True), "fmi2DoStep");
    }
    CHECK(api.getReal(c, out_vr, n_out, y), "fmi2GetReal (after the last step)");
    CHECK(api.terminate(c), "fmi2Terminate");
    api.freeInstance(c);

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
        fprintf(stderr, "error: trivial outputs: %zu of %zu nonzero, %zu changed over the steps\n", nonzero,
                n_out, changed);
        return 4;
    }
    printf("OK %s: %ld steps of %g s, %zu outputs (%zu nonzero, %zu changed)\n", sec->model, sec->nsteps,
           sec->step, n_out, nonzero, changed);
    fflush(stdout);
    free(y0);
    free(y);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s DIR MODEL_IDENTIFIER GUID STEP NSTEPS [-p VR=VALUE]... [-i VR=VALUE]... "
                        "[-u VR=VALUE]... [-b VR=VALUE] [-s] -o VR... [-- SECTION]...\n", argv[0]);
        return 1;
    }
    int i = 1;
    while (i < argc) {
        Section sec;
        if (!parse_section(argc, argv, &i, &sec))
            return 1;
        int rc = run_section(&sec);
        if (rc)
            return rc;
    }
    fflush(stdout);
    return 0;
}
