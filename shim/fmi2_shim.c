/*
 * fmi2_shim: the entry library of the project's FMUs on Linux (binaries/linux64/<id>.so).
 *
 * The FMI calls themselves are implemented on the Python C API by shim/fmi2_python.c,
 * built beside this library as SHIM_INNER (<id>.python.so); that library does not link
 * libpython, so a host that is not Python could not load it without LD_PRELOAD, and it
 * reports a Python exception as fmi2Fatal. This library, built by fmu_build with gcc,
 *
 *  1. loads libpython with RTLD_GLOBAL before the inner library (unless the
 *     process already has the Python C API, as a Python host does): the path in
 *     $PLATE_FMU_LIBPYTHON, else the one recorded at build time (SHIM_LIBPYTHON),
 *     else its soname (SHIM_LIBPYTHON_SONAME) through the loader's search path;
 *  2. loads the inner library SHIM_INNER beside itself (RTLD_LOCAL) and forwards
 *     every fmi2 function to it;
 *  3. gives the slave a status channel: the status of a call is the worse of the
 *     inner status and the worst status the slave logged during the call
 *     (the slave logs its refusals with fmi2Error or fmi2Discard and returns);
 *     it always instantiates the inner library with logging on and filters for the
 *     host itself (messages of status >= fmi2Discard always reach the host);
 *  4. after fmi2Fatal, refuses every further call on that instance but
 *     fmi2FreeInstance;
 *  5. keeps a registry of the FMU states it handed out: a pointer the host never
 *     got (or already freed) is refused with fmi2Error instead of being used;
 *  6. before the state (de)serialization calls, which the inner library makes on the
 *     slave class, makes an empty fmi2SetString on the instance, so that the slave
 *     knows whose call it is (fmu_common.fmi_guard.last_caller).
 *
 * docs/fmi_hardening.md describes the measurements behind this design.
 * Build: gcc -std=c99 -O2 -shared -fPIC -o <id>.so fmi2_shim.c -ldl -lpthread
 *        -DSHIM_INNER='"<id>.python.so"' -DSHIM_LIBPYTHON='"..."' -DSHIM_LIBPYTHON_SONAME='"..."'
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <link.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef SHIM_INNER
#error "define SHIM_INNER, the file name of the inner library (fmi2_python.c) beside this one"
#endif
#ifndef SHIM_LIBPYTHON
#define SHIM_LIBPYTHON ""
#endif
#ifndef SHIM_LIBPYTHON_SONAME
#define SHIM_LIBPYTHON_SONAME ""
#endif

#include "fmi2_types.h"

/* ------------------------------------------------------------------ the inner library (fmi2_python.c) */
#define INNER_FUNCTIONS(X)                                                                                     \
    X(fmi2Component, fmi2Instantiate, (fmi2String, fmi2Type, fmi2String, fmi2String,                         \
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))             \
    X(void, fmi2FreeInstance, (fmi2Component))                                                               \
    X(fmi2Status, fmi2SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real)) \
    X(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))                                             \
    X(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))                                              \
    X(fmi2Status, fmi2Terminate, (fmi2Component))                                                            \
    X(fmi2Status, fmi2Reset, (fmi2Component))                                                               \
    X(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *))             \
    X(fmi2Status, fmi2GetInteger, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Integer *))       \
    X(fmi2Status, fmi2GetBoolean, (fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *))       \
    X(fmi2Status, fmi2GetString, (fmi2Component, const fmi2ValueReference *, size_t, fmi2String *))         \
    X(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *))       \
    X(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *)) \
    X(fmi2Status, fmi2SetBoolean, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2Boolean *)) \
    X(fmi2Status, fmi2SetString, (fmi2Component, const fmi2ValueReference *, size_t, const fmi2String *))   \
    X(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))                                          \
    X(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))                                            \
    X(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))                                         \
    X(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))                       \
    X(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte *, size_t))                  \
    X(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *))        \
    X(fmi2Status, fmi2DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))                              \
    X(fmi2Status, fmi2GetRealStatus, (fmi2Component, fmi2StatusKind, fmi2Real *))                            \
    X(fmi2Status, fmi2GetBooleanStatus, (fmi2Component, fmi2StatusKind, fmi2Boolean *))

#define DECLARE(ret, name, args) static ret(*inner_##name) args;
INNER_FUNCTIONS(DECLARE)

static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static char load_error[PATH_MAX + 2048]; /* empty: loaded */
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;

static int load_libpython(void)
{
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL)
        return 1; /* a Python host: the C API is already global */
    const char *candidates[3] = {getenv("PLATE_FMU_LIBPYTHON"), SHIM_LIBPYTHON, SHIM_LIBPYTHON_SONAME};
    char tried[PATH_MAX + 1024] = "";
    for (int i = 0; i < 3; i++) {
        if (candidates[i] == NULL || candidates[i][0] == '\0')
            continue;
        if (dlopen(candidates[i], RTLD_NOW | RTLD_GLOBAL) != NULL)
            return 1;
        size_t n = strlen(tried);
        snprintf(tried + n, sizeof tried - n, "%s%s (%s)", n ? "; " : "", candidates[i], dlerror());
    }
    snprintf(load_error, sizeof load_error, "cannot load libpython: %s; set PLATE_FMU_LIBPYTHON to the "
             "libpython of a Python with numpy, scipy and pythonfmu", tried[0] ? tried : "no candidate");
    return 0;
}

static void load_inner(void)
{
    if (!load_libpython())
        return;
    Dl_info info;
    char path[PATH_MAX];
    if (dladdr((void *)&load_inner, &info) == 0 || info.dli_fname == NULL) {
        snprintf(load_error, sizeof load_error, "cannot locate the FMU's binary folder");
        return;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir_len, sizeof path - dir_len, "%s", SHIM_INNER);
    /* never dlclose'd: the inner library keeps the interpreter in a thread of its own */
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        snprintf(load_error, sizeof load_error, "cannot load %s: %s", path, dlerror());
        return;
    }
#define RESOLVE(ret, name, args)                                                                  \
    if ((*(void **)&inner_##name = dlsym(lib, #name)) == NULL) {                                \
        snprintf(load_error, sizeof load_error, "%s lacks %s", path, #name);                    \
        return;                                                                                 \
    }
    INNER_FUNCTIONS(RESOLVE)
    /* stay loaded until exit, whatever the host dlclose's: the exit handler below lives here */
    dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
}

/* An interpreter finalized from a library destructor (pythonfmu's) runs after the C++
   static destructors of the extension modules (scipy's _uarray) that Python loaded
   later; those destructors release Python objects without the GIL while the
   interpreter is still alive, and Py_FinalizeEx then corrupts the heap
   (docs/fmi_hardening.md, "Crash at exit"). Exit handlers run in the reverse order
   of their registration, before those destructors when registered after the modules
   were loaded. So a handler is registered again whenever more shared objects are
   loaded than at its last registration (checked on the FMI calls below); the first
   one that runs calls finalizePythonInterpreter of every loaded library that has one
   (the inner library of whichever FMU started the interpreter finalizes it; a no-op in
   the others and in a Python host, whose interpreter is its own). */
static pthread_mutex_t finalize_lock = PTHREAD_MUTEX_INITIALIZER;
static size_t objects_at_registration;

static int count_object(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)info, (void)size;
    ++*(size_t *)data;
    return 0;
}

static int finalize_object(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size, (void)data;
    if (info->dlpi_name == NULL || info->dlpi_name[0] == '\0')
        return 0;
    void *h = dlopen(info->dlpi_name, RTLD_LAZY | RTLD_NOLOAD);
    if (h == NULL)
        return 0;
    void (*fin)(void);
    *(void **)&fin = dlsym(h, "finalizePythonInterpreter");
    if (fin != NULL)
        fin();
    dlclose(h);
    return 0;
}

static void finalize_at_exit(void)
{
    static int done;
    if (done)
        return;
    done = 1;
    dl_iterate_phdr(finalize_object, NULL);
}

static void register_finalizer_if_new_objects(void)
{
    size_t n = 0;
    dl_iterate_phdr(count_object, &n);
    pthread_mutex_lock(&finalize_lock);
    if (n > objects_at_registration) {
        objects_at_registration = n;
        atexit(finalize_at_exit);
    }
    pthread_mutex_unlock(&finalize_lock);
}

/* ------------------------------------------------------------------ one instance */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;    /* the host's callbacks */
    fmi2CallbackFunctions mine;    /* given to the inner library: our logger, this record as environment */
    char *name;
    int host_logging;
    size_t n_categories;
    char **categories;
    fmi2Status worst;              /* worst status logged during the current call */
    int dead;                      /* an fmi2Fatal was returned */
} Shim;

static int category_enabled(const Shim *s, fmi2String category)
{
    if (!s->host_logging)
        return 0;
    if (s->n_categories == 0)
        return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category != NULL && strcmp(s->categories[i], category) == 0)
            return 1;
    return 0;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    if (status > s->worst && status <= fmi2Fatal)
        s->worst = status;
    /* the inner library passes the message as the format string with no arguments; forwarded alike */
    if (s->host.logger != NULL && (status >= fmi2Discard || category_enabled(s, category)))
        s->host.logger(s->host.componentEnvironment, instance, status, category, message);
}

static void shim_log(Shim *s, fmi2Status status, const char *message)
{
    if (s->host.logger != NULL)
        s->host.logger(s->host.componentEnvironment, s->name, status, "logStatusError", message);
}

static fmi2Status finish(Shim *s, fmi2Status st)
{
    fmi2Status r = st > s->worst ? st : s->worst;
    if (r >= fmi2Fatal)
        s->dead = 1;
    return r;
}

/* Enter a forwarded call: NULL when the instance cannot take it (status in *refused). */
static Shim *enter(fmi2Component c, fmi2Status *refused)
{
    Shim *s = (Shim *)c;
    if (s == NULL) {
        *refused = fmi2Error;
        return NULL;
    }
    if (s->dead) {
        shim_log(s, fmi2Fatal, "the instance returned fmi2Fatal before; only fmi2FreeInstance is possible");
        *refused = fmi2Fatal;
        return NULL;
    }
    s->worst = fmi2OK;
    return s;
}

/* ------------------------------------------------------------------ state registry */
typedef struct {
    fmi2FMUstate state;
    Shim *owner;
} Entry;
static Entry *registry;
static size_t n_registry, cap_registry;

static int registry_add(fmi2FMUstate st, Shim *owner)
{
    pthread_mutex_lock(&registry_lock);
    int ok = 1;
    if (n_registry == cap_registry) {
        size_t cap = cap_registry ? 2 * cap_registry : 16;
        Entry *r = realloc(registry, cap * sizeof *r);
        if (r == NULL)
            ok = 0;
        else {
            registry = r;
            cap_registry = cap;
        }
    }
    if (ok)
        registry[n_registry++] = (Entry){st, owner};
    pthread_mutex_unlock(&registry_lock);
    return ok;
}

/* 1 if st was handed out and is still alive; remove it when take != 0 */
static int registry_find(fmi2FMUstate st, int take)
{
    int found = 0;
    pthread_mutex_lock(&registry_lock);
    for (size_t i = 0; i < n_registry; i++) {
        if (registry[i].state == st) {
            found = 1;
            if (take)
                registry[i] = registry[--n_registry];
            break;
        }
    }
    pthread_mutex_unlock(&registry_lock);
    return found;
}

static int known_state(Shim *s, fmi2FMUstate st)
{
    if (st != NULL && registry_find(st, 0))
        return 1;
    shim_log(s, fmi2Error, "the FMU state was not created by this FMU or has been freed");
    return 0;
}

/* ------------------------------------------------------------------ FMI 2.0 functions */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    pthread_once(&load_once, load_inner);
    Shim *s = calloc(1, sizeof *s);
    if (s == NULL)
        return NULL;
    if (functions != NULL)
        s->host = *functions;
    s->name = strdup(instanceName ? instanceName : "");
    s->host_logging = loggingOn != 0;
    if (load_error[0] != '\0') {
        shim_log(s, fmi2Fatal, load_error);
        free(s->name);
        free(s);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation || fmuResourceLocation == NULL || fmuGUID == NULL) {
        shim_log(s, fmi2Error, "fmi2Instantiate: only co-simulation, with a GUID and a resource location");
        free(s->name);
        free(s);
        return NULL;
    }
    s->mine = s->host;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->inner = inner_fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->mine, visible,
                                     fmi2True);
    if (s->inner == NULL) {
        /* s->mine must outlive nothing: the inner library keeps no failed instance */
        free(s->name);
        free(s);
        return NULL;
    }
    register_finalizer_if_new_objects();
    return s;
}

static void free_categories(Shim *s)
{
    for (size_t i = 0; i < s->n_categories; i++)
        free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Shim *s = (Shim *)c;
    if (s == NULL)
        return;
    /* also after fmi2Fatal: the inner library released nothing then (fmi2_python.c, 5.) */
    inner_fmi2FreeInstance(s->inner);
    /* the instance's states stay valid Python objects; drop them from the registry */
    pthread_mutex_lock(&registry_lock);
    for (size_t i = 0; i < n_registry;)
        if (registry[i].owner == s)
            registry[i] = registry[--n_registry];
        else
            i++;
    pthread_mutex_unlock(&registry_lock);
    free_categories(s);
    free(s->name);
    free(s);
    register_finalizer_if_new_objects();
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    free_categories(s);
    s->host_logging = loggingOn != 0;
    if (nCategories > 0 && categories != NULL) {
        s->categories = calloc(nCategories, sizeof(char *));
        if (s->categories == NULL)
            return fmi2Error;
        for (size_t i = 0; i < nCategories; i++)
            s->categories[i] = strdup(categories[i] ? categories[i] : "");
        s->n_categories = nCategories;
    }
    return fmi2OK;
}

#define FORWARD(call)                        \
    fmi2Status refused;                      \
    Shim *s = enter(c, &refused);            \
    if (s == NULL)                           \
        return refused;                      \
    return finish(s, call)

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    FORWARD(inner_fmi2SetupExperiment(s->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(inner_fmi2EnterInitializationMode(s->inner)); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    fmi2Status r = finish(s, inner_fmi2ExitInitializationMode(s->inner));
    register_finalizer_if_new_objects(); /* initialization may import more extension modules */
    return r;
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    fmi2Status r = finish(s, inner_fmi2Terminate(s->inner));
    register_finalizer_if_new_objects();
    return r;
}
EXPORT fmi2Status fmi2Reset(fmi2Component c) { FORWARD(inner_fmi2Reset(s->inner)); }

/* nvr > 0 with a NULL array would make the inner library read through NULL */
#define ARRAYS_OR_REFUSE(vr, nvr, value)                                             \
    if ((nvr) > 0 && ((vr) == NULL || (value) == NULL)) {                            \
        fmi2Status refused;                                                          \
        Shim *s = enter(c, &refused);                                                \
        if (s == NULL)                                                               \
            return refused;                                                          \
        shim_log(s, fmi2Error, "NULL value reference or value array with nvr > 0");  \
        return fmi2Error;                                                            \
    }

#define GETSET(name, T)                                                                          \
    EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) \
    {                                                                                            \
        ARRAYS_OR_REFUSE(vr, nvr, value)                                                         \
        FORWARD(inner_##name(s->inner, vr, nvr, value));                                         \
    }
GETSET(fmi2GetReal, fmi2Real)
GETSET(fmi2GetInteger, fmi2Integer)
GETSET(fmi2GetBoolean, fmi2Boolean)
GETSET(fmi2GetString, fmi2String)
GETSET(fmi2SetReal, const fmi2Real)
GETSET(fmi2SetInteger, const fmi2Integer)
GETSET(fmi2SetBoolean, const fmi2Boolean)
GETSET(fmi2SetString, const fmi2String)

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    FORWARD(inner_fmi2DoStep(s->inner, t, h, noSetFMUStatePriorToCurrentPoint));
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    shim_log(s, fmi2Error, "fmi2CancelStep: not supported (doStep is synchronous)");
    return fmi2Error;
}

/* Tell the slave which instance the next class-level (de)serialization call is for: an
   empty fmi2SetString, which slaves without String variables do not override (an empty
   fmi2SetReal made a slave with its own set_real raise). fmi2OK, or the status of a
   failure, which ends the caller's call. */
static fmi2Status announce(Shim *s)
{
    fmi2ValueReference vr = 0;
    fmi2String v = "";
    fmi2Status r = finish(s, inner_fmi2SetString(s->inner, &vr, 0, &v));
    s->worst = fmi2OK;
    return r;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if (state == NULL) {
        shim_log(s, fmi2Error, "fmi2GetFMUstate: NULL state pointer");
        return fmi2Error;
    }
    fmi2FMUstate st = NULL;
    fmi2Status r = finish(s, inner_fmi2GetFMUstate(s->inner, &st));
    if (r > fmi2Warning) { /* the slave made a state object of a refusal: drop it */
        if (st != NULL && r < fmi2Fatal)
            inner_fmi2FreeFMUstate(s->inner, &st);
        return r;
    }
    if (*state != NULL && registry_find(*state, 1)) /* FMI: the host may pass a state to overwrite */
        inner_fmi2FreeFMUstate(s->inner, state);
    if (!registry_add(st, s)) {
        inner_fmi2FreeFMUstate(s->inner, &st);
        shim_log(s, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    *state = st;
    return r;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if (!known_state(s, state))
        return fmi2Error;
    return finish(s, inner_fmi2SetFMUstate(s->inner, state));
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if (state == NULL || *state == NULL)
        return fmi2OK; /* FMI 2.0: freeing a NULL state does nothing */
    if (!registry_find(*state, 1)) {
        shim_log(s, fmi2Error, "fmi2FreeFMUstate: the FMU state was not created by this FMU or has been freed");
        return fmi2Error;
    }
    fmi2Status r = finish(s, inner_fmi2FreeFMUstate(s->inner, state));
    *state = NULL;
    return r;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if (size == NULL || !known_state(s, state))
        return fmi2Error;
    fmi2Status a = announce(s);
    if (a > fmi2Warning)
        return a;
    return finish(s, inner_fmi2SerializedFMUstateSize(s->inner, state, size));
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if ((bytes == NULL && size > 0) || !known_state(s, state))
        return fmi2Error;
    /* the inner library copies `size` bytes of the state's serialization: it must have that many */
    size_t needed = 0;
    fmi2Status a = announce(s);
    if (a > fmi2Warning)
        return a;
    fmi2Status r = finish(s, inner_fmi2SerializedFMUstateSize(s->inner, state, &needed));
    if (r > fmi2Warning)
        return r;
    if (size != needed) {
        shim_log(s, fmi2Error, "fmi2SerializeFMUstate: size differs from fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    if ((a = announce(s)) > fmi2Warning)
        return a;
    return finish(s, inner_fmi2SerializeFMUstate(s->inner, state, bytes, size));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    if (state == NULL || (serializedState == NULL && size > 0)) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: NULL pointer");
        return fmi2Error;
    }
    static const fmi2Byte empty[1] = {0};
    fmi2FMUstate st = NULL;
    fmi2Status a = announce(s);
    if (a > fmi2Warning)
        return a;
    fmi2Status r = finish(s, inner_fmi2DeSerializeFMUstate(s->inner, serializedState ? serializedState : empty,
                                                           size, &st));
    if (r > fmi2Warning) {
        if (st != NULL && r < fmi2Fatal)
            inner_fmi2FreeFMUstate(s->inner, &st);
        return r;
    }
    if (*state != NULL && registry_find(*state, 1))
        inner_fmi2FreeFMUstate(s->inner, state);
    if (!registry_add(st, s)) {
        inner_fmi2FreeFMUstate(s->inner, &st);
        return fmi2Error;
    }
    *state = st;
    return r;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                               fmi2Real dz[])
{
    (void)u, (void)nu, (void)z, (void)nz, (void)dv, (void)dz;
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    shim_log(s, fmi2Error, "fmi2GetDirectionalDerivative: not supported");
    return fmi2Error;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    shim_log(s, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is false)");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    fmi2Status refused;
    Shim *s = enter(c, &refused);
    if (s == NULL)
        return refused;
    shim_log(s, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

#define STATUS_QUERY(name, T, forward)                                                 \
    EXPORT fmi2Status name(fmi2Component c, const fmi2StatusKind kind, T *value)      \
    {                                                                                  \
        fmi2Status refused;                                                            \
        Shim *s = enter(c, &refused);                                                  \
        if (s == NULL)                                                                 \
            return refused;                                                            \
        if (value == NULL)                                                             \
            return fmi2Error;                                                          \
        forward;                                                                       \
        (void)kind;                                                                    \
        shim_log(s, fmi2Discard, #name ": status kind not supported");                \
        return fmi2Discard;                                                            \
    }
STATUS_QUERY(fmi2GetStatus, fmi2Status, )
STATUS_QUERY(fmi2GetIntegerStatus, fmi2Integer, )
STATUS_QUERY(fmi2GetStringStatus, fmi2String, )
STATUS_QUERY(fmi2GetRealStatus, fmi2Real,
             if (kind == fmi2LastSuccessfulTime) return finish(s, inner_fmi2GetRealStatus(s->inner, kind, value)))
STATUS_QUERY(fmi2GetBooleanStatus, fmi2Boolean,
             if (kind == fmi2Terminated) return finish(s, inner_fmi2GetBooleanStatus(s->inner, kind, value)))
