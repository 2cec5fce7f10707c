/*
 * fmi2_python: the project's own FMI 2.0 implementation on the Python C API, Linux
 * (binaries/linux64/<id>.python.so, loaded by the shim shim/fmi2_shim.c after libpython).
 *
 * It replaces pythonfmu 0.7's export library behind the shim; pythonfmu stays the
 * authoring layer (the slave class, modelDescription.xml) and the fallback entry of a
 * build without a C compiler (docs/speed.md, section 4, and docs/fmi_hardening.md,
 * "Entry library and libpython"). Differences to pythonfmu's library, each the reason
 * this file exists:
 *
 *  1. The interpreter is started once per process (in a thread of its own, which also
 *     finalizes it when the shim's exit handler calls finalizePythonInterpreter), or
 *     joined in a Python host. The slave module is imported once per build and the class
 *     taken from it by name: the slave script is never executed again for the same build
 *     (no findClass, whose per-instantiation references leak, docs/fmi_hardening.md, "Leak").
 *  2. Each calling OS thread gets one Python thread state, made by one PyGILState_Ensure
 *     the first time that thread calls and kept; every later call is one
 *     PyEval_RestoreThread / PyEval_SaveThread pair (pythonfmu creates and destroys a
 *     thread state on every call of a host thread that is not Python).
 *  3. fmi2SetReal / fmi2GetReal of value references the slave flags as plain buffer
 *     entries (fmu_common.exchange) copy between the host's arrays and the slave's
 *     contiguous float64 buffer, indexed by value reference, without the GIL and without
 *     a Python object per value (a memcpy when the references are consecutive). Any
 *     other reference takes the Python path of pythonfmu: lists to get_real/set_real.
 *  4. fmi2DoStep is one Python call; Integer, Boolean and String go through Python.
 *  5. A Python exception is fmi2Fatal, logged, and releases nothing: the instance's
 *     objects are released once, by fmi2FreeInstance.
 *
 * Statuses otherwise as pythonfmu's (docs/fmi_hardening.md, first table): a method that
 * returns is fmi2OK, do_step returning a false value fmi2Discard; the slave's log queue
 * goes to the logger after each call, where the shim makes its worst status the call's.
 *
 * Build (fmu_build/builder.py): gcc -std=c99 -O2 -shared -fPIC -I<INCLUDEPY>
 *        -DENTRY_MODEL='"<id>"' -o <id>.python.so fmi2_python.c -lpthread
 * (no -lpython: the Python symbols are those of the process, made global by the shim).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef ENTRY_MODEL
#error "define ENTRY_MODEL, the model identifier (the slave class name)"
#endif

#include "fmi2_types.h"

/* the flags of fmu_common.exchange: the buffer entry is the variable (set: a plain store) */
#define FAST_SET 1u
#define FAST_GET 2u

/* ------------------------------------------------------------------ the interpreter, once per process */
static pthread_once_t start_once = PTHREAD_ONCE_INIT;
static pthread_mutex_t life_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t life_cond = PTHREAD_COND_INITIALIZER;
static pthread_t life_thread;
static int started_here, ready, finish_requested, finished;

/* Py_InitializeEx and Py_FinalizeEx in one thread of their own: a host may unload or
   exit from any thread (pythonfmu's PyState does the same, for the same reason). */
static void *life(void *arg)
{
    (void)arg;
    Py_InitializeEx(0);
    /* threading takes the thread that first imports it for its main thread, and
       Py_FinalizeEx (threading._shutdown) waits for every other thread it knows. Imported
       first from a host thread (a venv's site imports nothing that imports it), it waited
       at exit for that host thread's state, which lives until the process ends: a C host
       hung in exit (docs/fmi_hardening.md, "Crash at exit", the hang in a venv). So import it here, on the thread that
       finalizes. */
    PyObject *threading = PyImport_ImportModule("threading");
    if (threading == NULL)
        PyErr_Clear();
    Py_XDECREF(threading);
    PyThreadState *main_state = PyEval_SaveThread();
    pthread_mutex_lock(&life_lock);
    ready = 1;
    pthread_cond_broadcast(&life_cond);
    while (!finish_requested)
        pthread_cond_wait(&life_cond, &life_lock);
    pthread_mutex_unlock(&life_lock);
    PyEval_RestoreThread(main_state);
    Py_FinalizeEx();
    return NULL;
}

static void start_interpreter(void)
{
    if (Py_IsInitialized())
        return; /* a Python host: its interpreter */
    if (pthread_create(&life_thread, NULL, life, NULL) != 0)
        return;
    started_here = 1;
    pthread_mutex_lock(&life_lock);
    while (!ready)
        pthread_cond_wait(&life_cond, &life_lock);
    pthread_mutex_unlock(&life_lock);
}

/* Called by the shim's exit handler (every loaded library's, in order): finalize the
   interpreter if this library started it. A no-op in a Python host and the second time. */
EXPORT void finalizePythonInterpreter(void)
{
    pthread_mutex_lock(&life_lock);
    int join = started_here && !finish_requested;
    finish_requested = 1;
    pthread_cond_broadcast(&life_cond);
    pthread_mutex_unlock(&life_lock);
    if (join) {
        pthread_join(life_thread, NULL);
        finished = 1;
    }
}

/* Take the GIL with this thread's Python thread state, made once per OS thread (and kept:
   PyGILState_Ensure without its Release). Returns 0 when the GIL was already held (a host
   that calls with it, such as a ctypes.PyDLL), 1 when gil_leave must release it. */
static int gil_enter(void)
{
    if (PyGILState_Check())
        return 0;
    PyThreadState *ts = PyGILState_GetThisThreadState();
    if (ts != NULL)
        PyEval_RestoreThread(ts);
    else
        (void)PyGILState_Ensure();
    return 1;
}

static void gil_leave(int taken)
{
    if (taken)
        (void)PyEval_SaveThread();
}

/* ------------------------------------------------------------------ one instance */
typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    char *resources;   /* a file system path */
    int visible;
    PyObject *cls, *inst, *log_queue, *strings;
    int exchange;      /* values and flags hold the slave's buffers */
    Py_buffer values, flags;
    double last_time;
    int terminated;
} Inst;

static PyObject *s_setup, *s_enter, *s_exit, *s_terminate, *s_do_step, *s_get_state, *s_set_state, *s_to_bytes,
    *s_from_bytes, *s_get[4], *s_set[4];

static int intern_names(void)
{
    static const char *kinds[4] = {"real", "integer", "boolean", "string"};
    char buf[32];
    s_setup = PyUnicode_InternFromString("setup_experiment");
    s_enter = PyUnicode_InternFromString("enter_initialization_mode");
    s_exit = PyUnicode_InternFromString("exit_initialization_mode");
    s_terminate = PyUnicode_InternFromString("terminate");
    s_do_step = PyUnicode_InternFromString("do_step");
    s_get_state = PyUnicode_InternFromString("_get_fmu_state");
    s_set_state = PyUnicode_InternFromString("_set_fmu_state");
    s_to_bytes = PyUnicode_InternFromString("_fmu_state_to_bytes");
    s_from_bytes = PyUnicode_InternFromString("_fmu_state_from_bytes");
    for (int k = 0; k < 4; k++) {
        snprintf(buf, sizeof buf, "get_%s", kinds[k]);
        s_get[k] = PyUnicode_InternFromString(buf);
        snprintf(buf, sizeof buf, "set_%s", kinds[k]);
        s_set[k] = PyUnicode_InternFromString(buf);
        if (s_get[k] == NULL || s_set[k] == NULL)
            return 0;
    }
    return s_setup && s_enter && s_exit && s_terminate && s_do_step && s_get_state && s_set_state && s_to_bytes &&
           s_from_bytes;
}

static void log_host(Inst *x, fmi2Status status, const char *category, const char *message)
{
    if (x->cb.logger != NULL)
        x->cb.logger(x->cb.componentEnvironment, x->name, status, category, message);
}

/* The slave's log queue (pythonfmu.logmsg.LogMsg items) to the logger, then empty it. */
static void drain_log(Inst *x)
{
    if (x->log_queue == NULL || !PyList_Check(x->log_queue) || PyList_GET_SIZE(x->log_queue) == 0)
        return;
    Py_ssize_t n = PyList_GET_SIZE(x->log_queue);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = PyList_GET_ITEM(x->log_queue, i);
        PyObject *st = PyObject_GetAttrString(m, "status");
        PyObject *cat = PyObject_GetAttrString(m, "category");
        PyObject *msg = PyObject_GetAttrString(m, "msg");
        long status = st ? PyLong_AsLong(st) : fmi2Error;
        const char *c = (cat && PyUnicode_Check(cat)) ? PyUnicode_AsUTF8(cat) : "";
        const char *s = (msg && PyUnicode_Check(msg)) ? PyUnicode_AsUTF8(msg) : "(message is not a string)";
        PyErr_Clear();
        if (status < fmi2OK || status > fmi2Fatal)
            status = fmi2Error;
        log_host(x, (fmi2Status)status, c ? c : "", s ? s : "");
        Py_XDECREF(st), Py_XDECREF(cat), Py_XDECREF(msg);
    }
    PyList_SetSlice(x->log_queue, 0, n, NULL);
    PyErr_Clear();
}

/* A Python exception left a slave method: log it with fmi2Fatal (after the slave's own
   messages) and return fmi2Fatal. Nothing is released here. */
static fmi2Status fatal(Inst *x, const char *what)
{
    drain_log(x);
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyObject *repr = value ? PyObject_Repr(value) : NULL;
    const char *r = repr ? PyUnicode_AsUTF8(repr) : NULL;
    char buf[4096];
    snprintf(buf, sizeof buf, "Fatal py exception encountered: %s\n%s", what, r ? r : "unknown error");
    PyErr_Clear();
    Py_XDECREF(repr), Py_XDECREF(type), Py_XDECREF(value), Py_XDECREF(tb);
    log_host(x, fmi2Fatal, "logStatusFatal", buf);
    return fmi2Fatal;
}

/* End a Python call: a NULL result is fatal; else the log is drained and fmi2OK. */
static fmi2Status done(Inst *x, PyObject *result, const char *what)
{
    if (result == NULL)
        return fatal(x, what);
    Py_DECREF(result);
    drain_log(x);
    return fmi2OK;
}

/* ------------------------------------------------------------------ the slave's exchange buffers */
static void release_exchange(Inst *x)
{
    if (x->exchange) {
        PyBuffer_Release(&x->values);
        PyBuffer_Release(&x->flags);
        x->exchange = 0;
    }
}

/* values: float64, flags: uint8, both C-contiguous and of one length (fmu_common.exchange);
   a slave without _fmi_exchange, or with anything else, takes the Python path only. */
static int take_exchange(Inst *x)
{
    if (!PyObject_HasAttrString(x->inst, "_fmi_exchange"))
        return 1;
    PyObject *pair = PyObject_CallMethod(x->inst, "_fmi_exchange", NULL);
    if (pair == NULL)
        return 0;
    PyObject *v = NULL, *f = NULL;
    if (!PyArg_ParseTuple(pair, "OO", &v, &f)) {
        Py_DECREF(pair);
        return 0;
    }
    int ok = PyObject_GetBuffer(v, &x->values, PyBUF_WRITABLE | PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) == 0;
    if (ok && PyObject_GetBuffer(f, &x->flags, PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) != 0) {
        PyBuffer_Release(&x->values);
        ok = 0;
    }
    Py_DECREF(pair);
    if (!ok)
        return 0;
    x->exchange = 1;
    if (x->values.itemsize != sizeof(double) || strcmp(x->values.format, "d") != 0 || x->flags.itemsize != 1 ||
        (strcmp(x->flags.format, "B") != 0 && strcmp(x->flags.format, "?") != 0) ||
        x->values.len / 8 != x->flags.len) {
        release_exchange(x);
        PyErr_SetString(PyExc_TypeError, "_fmi_exchange must return (float64 values, uint8 flags) of one length");
        return 0;
    }
    return 1;
}

/* 1 when every reference has `flag`; *contiguous says whether they are consecutive. */
static int all_flagged(const Inst *x, const fmi2ValueReference vr[], size_t nvr, unsigned flag, int *contiguous)
{
    if (!x->exchange || nvr == 0)
        return 0;
    const unsigned char *f = (const unsigned char *)x->flags.buf;
    size_t n = (size_t)x->flags.len;
    int cont = 1;
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= n || !(f[r] & flag))
            return 0;
        cont &= (r == vr[0] + i);
    }
    *contiguous = cont;
    return 1;
}

/* ------------------------------------------------------------------ instantiation */
static char *resource_path(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0)
        p += 7;
    else if (strncmp(p, "file:", 5) == 0)
        p += 5;
    if (strncmp(p, "localhost/", 10) == 0)
        p += 9;
    char *out = malloc(strlen(p) + 1), *o = out;
    if (out == NULL)
        return NULL;
    for (; *p; p++) {
        unsigned hex;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &hex) == 1) {
            *o++ = (char)hex;
            p += 2;
        } else
            *o++ = *p;
    }
    *o = '\0';
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/')
        out[--n] = '\0';
    return out;
}

/* The module name in resources/slavemodule.txt (pythonfmu's layout), as a new str. */
static PyObject *slave_module_name(const char *resources)
{
    char path[4096], line[256] = "";
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    FILE *f = fopen(path, "r");
    if (f == NULL || fgets(line, sizeof line, f) == NULL) {
        if (f)
            fclose(f);
        PyErr_Format(PyExc_OSError, "cannot read %s", path);
        return NULL;
    }
    fclose(f);
    line[strcspn(line, "\r\n")] = '\0';
    PyObject *name = PyUnicode_FromString(line);
    if (name != NULL && !PyUnicode_IsIdentifier(name)) {
        Py_DECREF(name);
        PyErr_Format(PyExc_ValueError, "slavemodule.txt names no module: %R", name);
        return NULL;
    }
    return name;
}

/* The slave classes of the process, one per build: Python code, compiled once per process and
   kept in sys.modules under ENTRY_REGISTRY, because every extraction of an FMU loads its own
   copy of this library (whose statics are its own) while builds share the interpreter.
   The key is the build's resources/build_info.json (its input hash covers the build options,
   the slave script and the packages). A build uses sys.modules[name] when that module comes
   from a folder with the same build info (the first build imports it there, as pythonfmu's
   findClass leaves it); any other build of the module (other --stations, or a module that
   another build or entry library put there) loads its own copy from its own folder under a
   name of its own, so that it reads its own build_config.json: with one module for both, the second
   plate ran with the first one's stations and its outputs were wrong (docs/fmi_hardening.md,
   "Entry library and libpython"). Two extractions of one build share one class: the module
   is never executed again for them (no findClass leak). */
#define ENTRY_REGISTRY "_fmi2_python_entry_1"
static const char registry_source[] =
    "import hashlib, importlib, importlib.util, os, sys\n"
    "classes = {}\n"
    "def build_info(folder):\n"
    "    try:\n"
    "        with open(os.path.join(folder, 'build_info.json'), 'rb') as f:\n"
    "            return f.read()\n"
    "    except OSError:\n"
    "        return b''\n"
    "def slave_class(resources, module, cls):\n"
    "    key = (module, build_info(resources))\n"
    "    found = classes.get(key)\n"
    "    if found is not None:\n"
    "        return found\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    mod = sys.modules.get(module) or importlib.import_module(module)\n"
    "    if build_info(os.path.dirname(getattr(mod, '__file__', None) or '')) != key[1]:\n"
    "        name = '%s__%s' % (module, hashlib.sha256(key[1]).hexdigest()[:16])\n"
    "        spec = importlib.util.spec_from_file_location(name, os.path.join(resources, module + '.py'))\n"
    "        mod = importlib.util.module_from_spec(spec)\n"
    "        sys.modules[name] = mod\n"
    "        spec.loader.exec_module(mod)\n"
    "    classes[key] = found = getattr(mod, cls)\n"
    "    return found\n";

/* sys.modules[ENTRY_REGISTRY].slave_class, made on first use; a new reference. */
static PyObject *registry_function(void)
{
    PyObject *modules = PyImport_GetModuleDict(); /* borrowed */
    PyObject *reg = PyDict_GetItemString(modules, ENTRY_REGISTRY); /* borrowed */
    if (reg == NULL) {
        PyObject *code = Py_CompileString(registry_source, "<" ENTRY_REGISTRY ">", Py_file_input);
        if (code == NULL)
            return NULL;
        reg = PyImport_ExecCodeModule(ENTRY_REGISTRY, code); /* new; also in sys.modules */
        Py_DECREF(code);
        if (reg == NULL)
            return NULL;
        Py_DECREF(reg); /* sys.modules keeps it */
    }
    return PyObject_GetAttrString(reg, "slave_class");
}

/* The slave class of the build in `resources`: a new reference, or NULL with a Python error. */
static PyObject *slave_class(const char *resources)
{
    PyObject *name = slave_module_name(resources);
    if (name == NULL)
        return NULL;
    PyObject *fn = registry_function();
    PyObject *cls = fn ? PyObject_CallFunction(fn, "sOs", resources, name, ENTRY_MODEL) : NULL;
    Py_XDECREF(fn);
    Py_DECREF(name);
    return cls;
}

/* Construct the slave (instantiation and fmi2Reset); 0 with a Python error set on failure. */
static int construct(Inst *x)
{
    PyObject *args = PyTuple_New(0);
    PyObject *kwargs = Py_BuildValue("{s:s,s:s,s:O}", "instance_name", x->name, "resources", x->resources,
                                     "visible", x->visible ? Py_True : Py_False);
    if (args == NULL || kwargs == NULL) {
        Py_XDECREF(args), Py_XDECREF(kwargs);
        return 0;
    }
    x->inst = PyObject_Call(x->cls, args, kwargs);
    Py_DECREF(args), Py_DECREF(kwargs);
    if (x->inst == NULL)
        return 0;
    x->log_queue = PyObject_CallMethod(x->inst, "_get_log_queue", NULL);
    return x->log_queue != NULL && take_exchange(x);
}

static void release_slave(Inst *x)
{
    release_exchange(x);
    Py_CLEAR(x->log_queue);
    Py_CLEAR(x->inst);
    Py_CLEAR(x->strings);
}

static void free_record(Inst *x)
{
    free(x->name);
    free(x->resources);
    free(x);
}

static int same_python_version(Inst *x)
{
    char want[16];
    snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    if (strncmp(Py_GetVersion(), want, strlen(want)) == 0)
        return 1;
    char buf[256];
    snprintf(buf, sizeof buf, "the FMU's entry library was built for Python %d.%d; this process runs %.20s",
             PY_MAJOR_VERSION, PY_MINOR_VERSION, Py_GetVersion());
    log_host(x, fmi2Error, "logStatusError", buf);
    return 0;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuType, (void)fmuGUID, (void)loggingOn; /* checked by the shim; it filters the log itself */
    Inst *x = calloc(1, sizeof *x);
    if (x == NULL)
        return NULL;
    if (functions != NULL)
        x->cb = *functions;
    x->name = strdup(instanceName ? instanceName : "");
    x->resources = resource_path(fmuResourceLocation ? fmuResourceLocation : "");
    x->visible = visible != 0;
    x->last_time = Py_NAN; /* until a step, as pythonfmu */
    pthread_once(&start_once, start_interpreter);
    if (x->name == NULL || x->resources == NULL || !Py_IsInitialized() || finish_requested) {
        log_host(x, fmi2Fatal, "logStatusFatal", "cannot start or join the Python interpreter");
        free_record(x);
        return NULL;
    }
    int g = gil_enter();
    int ok = same_python_version(x) && (s_setup != NULL || intern_names());
    if (ok && ((x->cls = slave_class(x->resources)) == NULL || !construct(x))) {
        fatal(x, "[fmi2Instantiate]");
        ok = 0;
    }
    if (ok)
        drain_log(x);
    else {
        release_slave(x);
        Py_CLEAR(x->cls);
    }
    gil_leave(g);
    if (!ok) {
        free_record(x);
        return NULL;
    }
    return x;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Inst *x = (Inst *)c;
    if (x == NULL)
        return;
    if (Py_IsInitialized() && !finished) {
        int g = gil_enter();
        release_slave(x);
        Py_CLEAR(x->cls);
        gil_leave(g);
    }
    free_record(x);
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    release_slave(x);
    x->last_time = Py_NAN;
    x->terminated = 0;
    fmi2Status r = construct(x) ? (drain_log(x), fmi2OK) : fatal(x, "[fmi2Reset]");
    gil_leave(g);
    return r;
}

/* ------------------------------------------------------------------ calls without arguments */
static fmi2Status call0(fmi2Component c, PyObject *method, const char *what)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    fmi2Status r = done(x, PyObject_CallMethodNoArgs(x->inst, method), what);
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    PyObject *stop = stopTimeDefined ? PyFloat_FromDouble(stopTime) : Py_NewRef(Py_None);
    PyObject *tol = toleranceDefined ? PyFloat_FromDouble(tolerance) : Py_NewRef(Py_None);
    PyObject *start = PyFloat_FromDouble(startTime);
    PyObject *res = (stop && tol && start) ? PyObject_CallMethodObjArgs(x->inst, s_setup, start, stop, tol, NULL)
                                           : NULL;
    Py_XDECREF(stop), Py_XDECREF(tol), Py_XDECREF(start);
    fmi2Status r = done(x, res, "[setupExperiment]");
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return call0(c, s_enter, "[enterInitializationMode]"); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return call0(c, s_exit, "[exitInitializationMode]"); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return call0(c, s_terminate, "[terminate]"); }

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Inst *x = (Inst *)c;
    int g = gil_enter();
    PyObject *pt = PyFloat_FromDouble(t), *ph = PyFloat_FromDouble(h);
    PyObject *res = (pt && ph) ? PyObject_CallMethodObjArgs(x->inst, s_do_step, pt, ph, NULL) : NULL;
    Py_XDECREF(pt), Py_XDECREF(ph);
    fmi2Status r;
    if (res == NULL)
        r = fatal(x, "[doStep]");
    else {
        int ok = PyObject_IsTrue(res);
        Py_DECREF(res);
        if (ok < 0)
            r = fatal(x, "[doStep] truth of the result");
        else {
            drain_log(x);
            x->last_time = ok ? t + h : t;
            x->terminated |= !ok;
            r = ok ? fmi2OK : fmi2Discard;
        }
    }
    gil_leave(g);
    return r;
}

/* ------------------------------------------------------------------ values through Python */
enum { K_REAL, K_INTEGER, K_BOOLEAN, K_STRING };

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *l = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; l != NULL && i < nvr; i++) {
        PyObject *v = PyLong_FromUnsignedLong(vr[i]);
        if (v == NULL) {
            Py_CLEAR(l);
            break;
        }
        PyList_SET_ITEM(l, (Py_ssize_t)i, v);
    }
    return l;
}

static PyObject *value_of(int kind, const void *values, size_t i)
{
    switch (kind) {
    case K_REAL: return PyFloat_FromDouble(((const fmi2Real *)values)[i]);
    case K_INTEGER: return PyLong_FromLong(((const fmi2Integer *)values)[i]);
    case K_BOOLEAN: return PyBool_FromLong(((const fmi2Boolean *)values)[i]);
    default: {
        fmi2String s = ((const fmi2String *)values)[i];
        return PyUnicode_DecodeUTF8(s ? s : "", s ? (Py_ssize_t)strlen(s) : 0, "replace");
    }
    }
}

static fmi2Status set_python(Inst *x, int kind, const fmi2ValueReference vr[], size_t nvr, const void *values)
{
    PyObject *vrs = vr_list(vr, nvr), *vals = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; vrs && vals && i < nvr; i++) {
        PyObject *v = value_of(kind, values, i);
        if (v == NULL) {
            Py_CLEAR(vals);
            break;
        }
        PyList_SET_ITEM(vals, (Py_ssize_t)i, v);
    }
    PyObject *res = (vrs && vals) ? PyObject_CallMethodObjArgs(x->inst, s_set[kind], vrs, vals, NULL) : NULL;
    Py_XDECREF(vrs), Py_XDECREF(vals);
    return done(x, res, "[set]");
}

/* Item i of the slave's answer into the host's array; 0 with a Python error on failure. */
static int store(Inst *x, int kind, PyObject *item, void *values, size_t i)
{
    switch (kind) {
    case K_REAL: ((fmi2Real *)values)[i] = PyFloat_AsDouble(item); break;
    case K_INTEGER: {
        long v = PyLong_AsLong(item);
        if (v < INT_MIN || v > INT_MAX) {
            PyErr_SetString(PyExc_OverflowError, "Integer value out of the range of fmi2Integer");
            return 0;
        }
        ((fmi2Integer *)values)[i] = (fmi2Integer)v;
        break;
    }
    case K_BOOLEAN: {
        int b = PyObject_IsTrue(item);
        ((fmi2Boolean *)values)[i] = b > 0;
        if (b < 0)
            return 0;
        break;
    }
    default: {
        PyObject *bytes = PyUnicode_AsUTF8String(item);
        if (bytes == NULL || PyList_Append(x->strings, bytes) != 0) {
            Py_XDECREF(bytes);
            return 0;
        }
        ((fmi2String *)values)[i] = PyBytes_AS_STRING(bytes);
        Py_DECREF(bytes); /* kept by x->strings until the next fmi2GetString */
    }
    }
    return !PyErr_Occurred();
}

static fmi2Status get_python(Inst *x, int kind, const fmi2ValueReference vr[], size_t nvr, void *values)
{
    if (kind == K_STRING) { /* the strings of the previous call may go now (FMI 2.0, section 2.1.7) */
        Py_CLEAR(x->strings);
        if ((x->strings = PyList_New(0)) == NULL)
            return fatal(x, "[getString]");
    }
    PyObject *vrs = vr_list(vr, nvr);
    PyObject *res = vrs ? PyObject_CallMethodObjArgs(x->inst, s_get[kind], vrs, NULL) : NULL;
    Py_XDECREF(vrs);
    if (res == NULL)
        return fatal(x, "[get]");
    PyObject *seq = PySequence_Fast(res, "get_* must return a list");
    Py_DECREF(res);
    if (seq == NULL || (size_t)PySequence_Fast_GET_SIZE(seq) != nvr) {
        if (seq != NULL)
            PyErr_Format(PyExc_RuntimeError, "get_* of %zu values returned %zd", nvr, PySequence_Fast_GET_SIZE(seq));
        Py_XDECREF(seq);
        return fatal(x, "[get]");
    }
    for (size_t i = 0; i < nvr; i++)
        if (!store(x, kind, PySequence_Fast_GET_ITEM(seq, (Py_ssize_t)i), values, i)) {
            Py_DECREF(seq);
            return fatal(x, "[get] conversion");
        }
    Py_DECREF(seq);
    drain_log(x);
    return fmi2OK;
}

static fmi2Status set_values(fmi2Component c, int kind, const fmi2ValueReference vr[], size_t nvr, const void *v)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    fmi2Status r = set_python(x, kind, vr, nvr, v);
    gil_leave(g);
    return r;
}

static fmi2Status get_values(fmi2Component c, int kind, const fmi2ValueReference vr[], size_t nvr, void *v)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    fmi2Status r = get_python(x, kind, vr, nvr, v);
    gil_leave(g);
    return r;
}

/* The fast path: no GIL, no Python object. FMI 2.0 calls on one instance do not overlap,
   and only this instance's Python code (which runs inside its own calls) touches its buffer. */
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Inst *x = (Inst *)c;
    int contiguous;
    if (!all_flagged(x, vr, nvr, FAST_SET, &contiguous))
        return set_values(c, K_REAL, vr, nvr, value);
    double *buf = (double *)x->values.buf;
    if (contiguous)
        memcpy(buf + vr[0], value, nvr * sizeof(double));
    else
        for (size_t i = 0; i < nvr; i++)
            buf[vr[i]] = value[i];
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Inst *x = (Inst *)c;
    int contiguous;
    if (!all_flagged(x, vr, nvr, FAST_GET, &contiguous))
        return get_values(c, K_REAL, vr, nvr, value);
    const double *buf = (const double *)x->values.buf;
    if (contiguous)
        memcpy(value, buf + vr[0], nvr * sizeof(double));
    else
        for (size_t i = 0; i < nvr; i++)
            value[i] = buf[vr[i]];
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_values(c, K_INTEGER, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_values(c, K_BOOLEAN, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    return set_values(c, K_STRING, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_values(c, K_INTEGER, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_values(c, K_BOOLEAN, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return get_values(c, K_STRING, vr, nvr, value);
}

/* ------------------------------------------------------------------ FMU state (the shim keeps the registry) */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    PyObject *st = PyObject_CallMethodNoArgs(x->inst, s_get_state);
    fmi2Status r = st == NULL ? fatal(x, "[_get_fmu_state]") : (drain_log(x), fmi2OK);
    *state = st; /* a new reference, released by fmi2FreeFMUstate */
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    fmi2Status r = done(x, PyObject_CallMethodOneArg(x->inst, s_set_state, (PyObject *)state), "[_set_fmu_state]");
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)c;
    int g = gil_enter();
    Py_XDECREF((PyObject *)*state);
    *state = NULL;
    gil_leave(g);
    return fmi2OK;
}

/* The state's bytes from the slave class, as a new bytes object, or NULL (status in *r). */
static PyObject *state_bytes(Inst *x, fmi2FMUstate state, fmi2Status *r)
{
    PyObject *b = PyObject_CallMethodOneArg(x->cls, s_to_bytes, (PyObject *)state);
    if (b != NULL && !PyBytes_Check(b)) {
        Py_DECREF(b);
        PyErr_SetString(PyExc_TypeError, "_fmu_state_to_bytes must return bytes");
        b = NULL;
    }
    *r = b == NULL ? fatal(x, "[_fmu_state_to_bytes]") : (drain_log(x), fmi2OK);
    return b;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    Inst *x = (Inst *)c;
    fmi2Status r;
    int g = gil_enter();
    PyObject *b = state_bytes(x, state, &r);
    if (b != NULL)
        *size = (size_t)PyBytes_GET_SIZE(b);
    Py_XDECREF(b);
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    Inst *x = (Inst *)c;
    fmi2Status r;
    int g = gil_enter();
    PyObject *b = state_bytes(x, state, &r);
    if (b != NULL && (size_t)PyBytes_GET_SIZE(b) != size) {
        log_host(x, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: size differs from the state's");
        r = fmi2Error;
    } else if (b != NULL)
        memcpy(bytes, PyBytes_AS_STRING(b), size);
    Py_XDECREF(b);
    gil_leave(g);
    return r;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    Inst *x = (Inst *)c;
    int g = gil_enter();
    PyObject *b = PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *st = b ? PyObject_CallMethodOneArg(x->cls, s_from_bytes, b) : NULL;
    Py_XDECREF(b);
    fmi2Status r = st == NULL ? fatal(x, "[_fmu_state_from_bytes]") : (drain_log(x), fmi2OK);
    *state = st;
    gil_leave(g);
    return r;
}

/* ------------------------------------------------------------------ status queries the shim forwards */
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    (void)kind; /* the shim forwards fmi2LastSuccessfulTime only */
    *value = ((Inst *)c)->last_time;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    (void)kind; /* the shim forwards fmi2Terminated only */
    *value = ((Inst *)c)->terminated != 0;
    return fmi2OK;
}
