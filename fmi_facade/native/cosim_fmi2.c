/*
 * cosim_fmi2: the FMU's binary. A thin FMI 2.0 co-simulation layer between the host and
 * pythonfmu 0.7's binary, which sits next to it as <identifier>_pythonfmu.so.
 *
 * What it adds to pythonfmu:
 *
 *   1. Real statuses. pythonfmu returns fmi2OK unless Python raised, and a Python
 *      exception through its C++ wrapper corrupts the host. Our slave
 *      (fmi_facade/slave.py) never raises: it records the outcome of each call (the
 *      worst status, the first reason, its phase, whether it can go on) in a small
 *      struct that this layer owns and shares with it (struct cosim_outcome, mirrored
 *      with ctypes in fmi_facade/outcome.py). After forwarding a call the layer returns
 *      the worse of pythonfmu's status and the recorded one, and sends the reason to the
 *      host's logger with that status, whatever loggingOn says. fmi2Discard never
 *      implies fmi2Terminated; fmi2Fatal is returned only when the instance is gone.
 *   2. Calls pythonfmu gets wrong: fmi2SetupExperiment in the wrong state, the status
 *      inquiries, a state blob that is not ours (refused at fmi2DeSerializeFMUstate),
 *      a state that cannot be serialised, and bad arguments, which pythonfmu passes on
 *      unchecked and crashes the host with: every null pointer and string, a
 *      component or an FMUstate that is not a live one of ours (both are looked up in a
 *      registry, never dereferenced first), and at fmi2Instantiate a resource location
 *      that is not a local folder holding this FMU's resources, and a GUID other than
 *      the one this binary is compiled with.
 *   3. Python found on the target machine, at fmi2Instantiate. In a Python host (fmpy)
 *      the running interpreter is used. Otherwise the first of, in this order,
 *        a. the interpreter that built the FMU ("build =" in resources/python.txt),
 *        b. the one a user names there ("python =", or cosim retarget),
 *        c. python3, then python3.MINOR, in each directory of the host's PATH
 *           (the default search path of the C library if PATH is unset),
 *      that another local user cannot replace (see replaceable()), is Python 3.MINOR
 *      (the version these headers are from) and imports every module of COSIM_MODULES,
 *      checked in a child process before this one links any libpython. Its libpython
 *      is then loaded RTLD_GLOBAL (hosts open FMUs with RTLD_LOCAL; numpy's extension
 *      modules look their Py* symbols up globally), the interpreter is started with
 *      that executable as its program name (so that a virtual environment's pyvenv.cfg
 *      and site-packages are found), without signal handlers (the host keeps its own),
 *      and it is never finalised: Py_Finalize with scipy loaded corrupted the heap at
 *      host exit, and another FMU may still use it. If none works, fmi2Instantiate
 *      returns NULL after one log line that says what each candidate lacks and how to
 *      fix it.
 *      cosim_python_search() runs the same search for `cosim info`, and starts nothing.
 *   4. fmi2GetReal and fmi2SetReal of the stepping loop without Python: the slave shares
 *      its array of values with this layer, which copies Reals in and out of it in the
 *      step phase (see served()).
 *   5. fmi2DoStep without Python: a slave that offers a kernel (kernels.h) has its step
 *      run here, on the buffers it shares, when the call is one its Python would take
 *      (see native_step()). Anything else (another phase, another step size, a
 *      non-finite input or result) goes to Python, which refuses it or steps itself.
 *
 * The layer links no libpython itself: every Python function it calls is looked up with
 * dlsym once an interpreter is chosen, so that it loads in any host.
 *
 * Compile-time definitions: COSIM_IDENTIFIER (the model identifier), COSIM_GUID (the
 * modelDescription's guid), COSIM_FINGERPRINT (the build's resources/fingerprint.txt),
 * COSIM_MODULES (space-separated module names the FMU's code imports: a candidate
 * interpreter must import them all) and COSIM_HOST_MODULES (those fmi2Instantiate imports
 * in the interpreter it runs on, to refuse one that lacks them in one line; COSIM_MODULES
 * if not defined).
 */
#define _GNU_SOURCE
#include <Python.h>
#include <math.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#if !defined(COSIM_IDENTIFIER) || !defined(COSIM_MODULES) || !defined(COSIM_GUID) || \
    !defined(COSIM_FINGERPRINT)
#error "define COSIM_IDENTIFIER, COSIM_GUID, COSIM_FINGERPRINT and COSIM_MODULES"
#endif
#ifndef COSIM_HOST_MODULES
#define COSIM_HOST_MODULES COSIM_MODULES
#endif

extern char **environ;

/* ----- FMI 2.0 types (fmi2TypesPlatform.h / fmi2FunctionTypes.h) ----------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime,
               fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status,
                                   fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))
#define MINOR_TEXT Py_STRINGIFY(PY_MINOR_VERSION)
#define PY_TEXT "3." MINOR_TEXT

/* ----- the outcome the Python slave records (fmi_facade/outcome.py mirrors it) ---------- */
#define MESSAGE_SIZE 2048
struct cosim_outcome {
    int32_t status;     /* worst fmi2Status recorded during the current call */
    int32_t phase;      /* the slave's phase: fmi_facade.slave.PHASES index */
    int32_t terminated; /* the slave cannot go on (answer to fmi2Terminated) */
    int32_t reserved;
    /* The slave's values by value reference, and what this layer may serve from them
     * without calling into Python (fmi_facade.outcome.SERVE_GET / SERVE_SET), in the step
     * and terminated phases; NULL until the slave offers them. */
    uint64_t n_values;
    double *values;
    const uint8_t *serve;
    /* Python sets up, C steps (kernels.h): the slave's time, and the kernel it asks
     * fmi2DoStep to run with its context (KERNEL_NONE: every step goes to Python). The
     * slave republishes both, with a new generation, whenever it rebuilds them; the
     * kernels' addresses are this layer's, for the slave's own calls. */
    double time;
    int64_t kernel;
    void *context;
    uint64_t generation;
    uint64_t native_steps; /* steps this layer ran without entering Python */
    void *plant_step, *controller_step;
    char message[MESSAGE_SIZE]; /* the first reason recorded during the call */
};
#define SERVE_GET 1u
#define SERVE_SET 2u
#include "kernels.h"

typedef struct {
    int dead;                    /* pythonfmu returned fmi2Fatal: the instance is gone */
    fmi2Component inner;         /* pythonfmu's component */
    fmi2CallbackFunctions cb;    /* the host's callbacks, copied (pythonfmu keeps a pointer) */
    char name[256];
    double start, last_time;     /* start time; end of the last successful step */
    fmi2Status last_step;        /* status of the last fmi2DoStep */
    int logging_on;              /* loggingOn, as fmi2SetDebugLogging last set it */
    uint64_t steps;              /* successful fmi2DoSteps, by Python or by native_step() */
    fmi2FMUstate *states;        /* the live states this instance returned */
    size_t n_states, states_size;
    struct cosim_outcome out;
} Layer;

/* ----- live instances and states ---------------------------------------------------------
 * A host that passes a freed or foreign component or FMUstate breaks the rules, but
 * pythonfmu would dereference it and crash the host; so each pointer is looked up here
 * before anything reads through it. Instances are made and freed under a lock (hosts may
 * do it from several threads); the lookup, made at every call, takes none: the slots
 * live in chunks that are never freed, and each slot is read and written atomically. A
 * served fmi2GetReal took 7 ns without a registry, 9 ns with this one and 20 ns or more
 * with a mutex around the lookup (C host, 2026-12-22). */
#define CHUNK_SLOTS 64
struct chunk {
    Layer *slot[CHUNK_SLOTS];
    struct chunk *next;
};
static struct chunk first_chunk;
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;

static int register_instance(Layer *L)
{
    int rc = -1;
    pthread_mutex_lock(&live_lock);
    for (struct chunk *k = &first_chunk; k && rc; k = k->next) {
        for (int i = 0; i < CHUNK_SLOTS && rc; i++)
            if (!k->slot[i]) {
                __atomic_store_n(&k->slot[i], L, __ATOMIC_RELEASE);
                rc = 0;
            }
        if (rc && !k->next) {
            struct chunk *more = calloc(1, sizeof *more);
            if (!more)
                break;
            __atomic_store_n(&k->next, more, __ATOMIC_RELEASE);
        }
    }
    pthread_mutex_unlock(&live_lock);
    return rc;
}

/* The live instance `c`, taken out of the registry (at fmi2FreeInstance); NULL if none. */
static Layer *take_instance(fmi2Component c)
{
    Layer *found = NULL;
    pthread_mutex_lock(&live_lock);
    for (struct chunk *k = &first_chunk; c && k && !found; k = k->next)
        for (int i = 0; i < CHUNK_SLOTS && !found; i++)
            if (k->slot[i] == (Layer *)c) {
                found = k->slot[i];
                __atomic_store_n(&k->slot[i], NULL, __ATOMIC_RELEASE);
            }
    pthread_mutex_unlock(&live_lock);
    return found;
}

static Layer *live_instance(fmi2Component c)
{
    if (!c)
        return NULL;
    for (struct chunk *k = &first_chunk; k; k = __atomic_load_n(&k->next, __ATOMIC_ACQUIRE))
        for (int i = 0; i < CHUNK_SLOTS; i++)
            if (__atomic_load_n(&k->slot[i], __ATOMIC_ACQUIRE) == (Layer *)c)
                return (Layer *)c;
    return NULL;
}

static int state_index(const Layer *L, fmi2FMUstate state)
{
    for (size_t i = 0; state && i < L->n_states; i++)
        if (L->states[i] == state)
            return (int)i;
    return -1;
}

static int add_state(Layer *L, fmi2FMUstate state)
{
    if (L->n_states == L->states_size) {
        size_t size = L->states_size ? 2 * L->states_size : 8;
        fmi2FMUstate *grown = realloc(L->states, size * sizeof *grown);
        if (!grown)
            return -1;
        L->states = grown;
        L->states_size = size;
    }
    L->states[L->n_states++] = state;
    return 0;
}

static void drop_state(Layer *L, fmi2FMUstate state)
{
    int i = state_index(L, state);
    if (i >= 0)
        L->states[i] = L->states[--L->n_states];
}

/* ----- pythonfmu's binary --------------------------------------------------------------- */
#define INNER(ret, name, args) static ret(*in_##name) args;
INNER(fmi2Component, fmi2Instantiate, (fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))
INNER(void, fmi2FreeInstance, (fmi2Component))
INNER(fmi2Status, fmi2SetDebugLogging, (fmi2Component, fmi2Boolean, size_t, const fmi2String[]))
INNER(fmi2Status, fmi2SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                        fmi2Boolean, fmi2Real))
INNER(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))
INNER(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))
INNER(fmi2Status, fmi2Terminate, (fmi2Component))
INNER(fmi2Status, fmi2Reset, (fmi2Component))
INNER(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]))
INNER(fmi2Status, fmi2GetInteger, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]))
INNER(fmi2Status, fmi2GetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]))
INNER(fmi2Status, fmi2GetString, (fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]))
INNER(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]))
INNER(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]))
INNER(fmi2Status, fmi2SetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]))
INNER(fmi2Status, fmi2SetString, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]))
INNER(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))
INNER(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))
INNER(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))
INNER(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))
INNER(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte[], size_t))
INNER(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *))
INNER(fmi2Status, fmi2DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))

/* ----- the Python functions the layer calls (looked up once an interpreter is chosen) ---- */
#define PYF(name) static __typeof__(name) *p_##name;
PYF(Py_IsInitialized) PYF(PyGILState_Ensure) PYF(PyGILState_Release) PYF(PyImport_ImportModule)
PYF(PyErr_Fetch) PYF(PyErr_Clear) PYF(PyObject_Str) PYF(PyUnicode_AsUTF8) PYF(Py_DecRef)
PYF(PySys_GetObject) PYF(PySys_SetObject) PYF(PyDict_New) PYF(PyDict_SetItem) PYF(PyDict_DelItem)
PYF(PyLong_FromVoidPtr) PYF(PyLong_FromUnsignedLong) PYF(PyThread_get_thread_ident)
PYF(PyDict_GetItemString) PYF(PyType_IsSubtype) PYF(PyConfig_InitPythonConfig)
PYF(PyConfig_SetBytesString) PYF(Py_InitializeFromConfig) PYF(PyConfig_Clear)
PYF(PyEval_SaveThread) PYF(Py_GetVersion)
static PyTypeObject *p_PyDict_Type;

static int python_ready;        /* an interpreter runs and has the packages */
static void *inner_library;     /* pythonfmu's binary, loaded once and never closed */
static char chosen_python[PATH_MAX]; /* for messages */

/* ----- logging ---------------------------------------------------------------------------- */
/* Messages go to the host as a printf format with no arguments ('%' doubled): a Python
 * host's ctypes logger cannot read varargs. */
static void emit(const fmi2CallbackFunctions *cb, const char *instance, fmi2Status status,
                 const char *text)
{
    char escaped[2 * MESSAGE_SIZE + 512];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%')
            escaped[j++] = '%';
        escaped[j++] = text[i] == '\n' ? ' ' : text[i];
    }
    escaped[j] = 0;
    const char *category = status >= fmi2Fatal ? "logStatusFatal"
                         : status == fmi2Error ? "logStatusError"
                         : status == fmi2Discard ? "logStatusDiscard"
                         : status == fmi2Warning ? "logStatusWarning" : "logAll";
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, instance ? instance : COSIM_IDENTIFIER, status,
                   category, escaped);
    else
        fprintf(stderr, "%s: %s\n", instance ? instance : COSIM_IDENTIFIER, text);
}

static void say(Layer *L, fmi2Status status, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static void say(Layer *L, fmi2Status status, const char *format, ...)
{
    char text[MESSAGE_SIZE + 256];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    emit(&L->cb, L->name, status, text);
}

/* ----- finding Python ------------------------------------------------------------------- */
static const char PROBE[] =
    "import sys, sysconfig, importlib\n"
    "sys.path.insert(0, sys.argv[1])\n"
    "v = '%d.%d' % sys.version_info[:2]\n"
    "if v != '" PY_TEXT "':\n"
    "    print('version', v); raise SystemExit\n"
    "miss = []\n"
    "for m in '" COSIM_MODULES "'.split():\n"
    "    try:\n"
    "        importlib.import_module(m)\n"
    "    except Exception:\n"
    "        miss.append(m)\n"
    "if miss:\n"
    "    print('missing', ' '.join(miss)); raise SystemExit\n"
    "lib = sysconfig.get_config_var('INSTSONAME') or ''\n"
    "if not sysconfig.get_config_var('Py_ENABLE_SHARED') or not lib:\n"
    "    print('static'); raise SystemExit\n"
    "print('ok', (sysconfig.get_config_var('LIBDIR') or '') + '/' + lib)\n";

int replaceable(const char *path, char *why, size_t size); /* trusted_path.c */

/* Run `python -c PROBE`; fill `lib` with its libpython and return 1 if it qualifies,
 * otherwise return 0 with the reason in `why`, or -1 if it was not run because another
 * user could have put it there. */
static int probe(const char *python, const char *resources, char *lib, size_t lib_size, char *why, size_t why_size)
{
    struct stat st;
    char unsafe_why[PATH_MAX + 128];
    if (replaceable(python, unsafe_why, sizeof unsafe_why)) {
        snprintf(why, why_size, "%s was not run: %s", python, unsafe_why);
        return -1;
    }
    if (stat(python, &st) != 0 || !S_ISREG(st.st_mode) || access(python, X_OK) != 0) {
        snprintf(why, why_size, "%s does not exist", python);
        return 0;
    }
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) {
        snprintf(why, why_size, "%s: cannot run it (pipe: %s)", python, strerror(errno));
        return 0;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    char *argv[] = {(char *)python, "-c", (char *)PROBE, (char *)resources, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, python, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        snprintf(why, why_size, "%s: cannot run it (%s)", python, strerror(rc));
        return 0;
    }
    char out[PATH_MAX + 64] = "";
    size_t n = 0;
    struct pollfd p = {fds[0], POLLIN, 0};
    time_t deadline = time(NULL) + 120;
    while (n + 1 < sizeof out) {
        int left = (int)(deadline - time(NULL));
        if (left <= 0 || poll(&p, 1, left * 1000) <= 0) {
            kill(pid, SIGKILL);
            break;
        }
        ssize_t got = read(fds[0], out + n, sizeof out - 1 - n);
        if (got < 0 && errno == EINTR)
            continue;
        if (got <= 0)
            break;
        n += (size_t)got;
    }
    out[n] = 0;
    close(fds[0]);
    int wstatus;
    while (waitpid(pid, &wstatus, 0) < 0 && errno == EINTR) {}
    char *nl = strchr(out, '\n');
    if (nl)
        *nl = 0;
    if (strncmp(out, "ok ", 3) == 0) {
        snprintf(lib, lib_size, "%s", out + 3);
        if (replaceable(lib, unsafe_why, sizeof unsafe_why)) {
            snprintf(why, why_size, "%s: its libpython %s was not loaded: %s", python, lib,
                     unsafe_why);
            return -1;
        }
        return 1;
    }
    if (strncmp(out, "version ", 8) == 0)
        snprintf(why, why_size, "%s is Python %s, not " PY_TEXT, python, out + 8);
    else if (strncmp(out, "missing ", 8) == 0)
        snprintf(why, why_size, "%s cannot import %s", python, out + 8);
    else if (strcmp(out, "static") == 0)
        snprintf(why, why_size, "%s has no shared libpython", python);
    else
        snprintf(why, why_size, "%s does not run as Python " PY_TEXT, python);
    return 0;
}

/* The value of `key = value` in resources/python.txt, or "" */
static void config_value(const char *resources, const char *key, char *value, size_t size)
{
    char path[PATH_MAX + 32], line[PATH_MAX + 64];
    value[0] = 0;
    snprintf(path, sizeof path, "%s/python.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    size_t k = strlen(key);
    while (fgets(line, sizeof line, f)) {
        char *s = line;
        while (*s == ' ' || *s == '\t')
            s++;
        if (strncmp(s, key, k) != 0)
            continue;
        s += k;
        while (*s == ' ' || *s == '\t')
            s++;
        if (*s != '=')
            continue;
        s++;
        while (*s == ' ' || *s == '\t')
            s++;
        size_t len = strcspn(s, "\r\n");
        while (len && (s[len - 1] == ' ' || s[len - 1] == '\t'))
            len--;
        snprintf(value, size, "%.*s", (int)len, s);
        break;
    }
    fclose(f);
}

#define LOOK(name) if (!(p_##name = (__typeof__(p_##name))dlsym(handle, #name))) return #name;
static const char *look_up_python(void *handle)
{
    LOOK(Py_IsInitialized) LOOK(PyGILState_Ensure) LOOK(PyGILState_Release)
    LOOK(PyImport_ImportModule) LOOK(PyErr_Fetch) LOOK(PyErr_Clear) LOOK(PyObject_Str)
    LOOK(PyUnicode_AsUTF8) LOOK(Py_DecRef) LOOK(PySys_GetObject) LOOK(PySys_SetObject)
    LOOK(PyDict_New) LOOK(PyDict_SetItem) LOOK(PyDict_DelItem) LOOK(PyLong_FromVoidPtr)
    LOOK(PyLong_FromUnsignedLong) LOOK(PyThread_get_thread_ident) LOOK(PyDict_GetItemString)
    LOOK(PyType_IsSubtype) LOOK(PyConfig_InitPythonConfig) LOOK(PyConfig_SetBytesString)
    LOOK(Py_InitializeFromConfig) LOOK(PyConfig_Clear) LOOK(PyEval_SaveThread)
    LOOK(Py_GetVersion)
    if (!(p_PyDict_Type = (PyTypeObject *)dlsym(handle, "PyDict_Type")))
        return "PyDict_Type";
    return NULL;
}

/* The message of the pending Python exception (cleared), in `text`. */
static void python_error(char *text, size_t size)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    p_PyErr_Fetch(&type, &value, &tb);
    const char *s = NULL;
    PyObject *str = value ? p_PyObject_Str(value) : NULL;
    if (str)
        s = p_PyUnicode_AsUTF8(str);
    snprintf(text, size, "%s", s ? s : "unknown error");
    if (str) p_Py_DecRef(str);
    if (type) p_Py_DecRef(type);
    if (value) p_Py_DecRef(value);
    if (tb) p_Py_DecRef(tb);
    p_PyErr_Clear();
}

/* With the GIL: 0 if every module imports, else -1 and the first failure in `why`. */
static int modules_import(char *why, size_t size)
{
    char names[] = COSIM_HOST_MODULES, *save = NULL;
    for (char *m = strtok_r(names, " ", &save); m; m = strtok_r(NULL, " ", &save)) {
        PyObject *module = p_PyImport_ImportModule(m);
        if (!module) {
            char error[512];
            python_error(error, sizeof error);
            snprintf(why, size, "cannot import %s (%s)", m, error);
            return -1;
        }
        p_Py_DecRef(module);
    }
    return 0;
}

static int start_python(Layer *L, const char *python, const char *lib)
{
    void *handle = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!handle) {
        say(L, fmi2Error, "%s: cannot load the libpython of %s: %s", COSIM_IDENTIFIER, python,
            dlerror());
        return -1;
    }
    const char *missing = look_up_python(handle);
    if (missing) {
        say(L, fmi2Error, "%s: %s has no %s", COSIM_IDENTIFIER, lib, missing);
        return -1;
    }
    if (p_Py_IsInitialized())
        return 0; /* another FMU of ours started it in the meantime */
    /* One BLAS thread unless the host asked otherwise: our products are small and a
     * second thread only costs wake-ups. (The rare exit aborts once blamed on the idle
     * OpenBLAS pool were pythonfmu's, see release_pythonfmu_guard.) Read by OpenBLAS when
     * numpy first loads it. */
    setenv("OPENBLAS_NUM_THREADS", "1", 0);
    setenv("OMP_NUM_THREADS", "1", 0);
    PyConfig config;
    p_PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0; /* the host's Ctrl-C stays the host's */
    config.parse_argv = 0;
    PyStatus status = p_PyConfig_SetBytesString(&config, &config.program_name, python);
    if (status._type == 0) /* PyStatus_Exception is a function: not looked up */
        status = p_Py_InitializeFromConfig(&config);
    p_PyConfig_Clear(&config);
    if (status._type != 0) {
        say(L, fmi2Error, "%s: cannot start Python from %s: %s", COSIM_IDENTIFIER, python,
            status.err_msg ? status.err_msg : "unknown error");
        return -1;
    }
    p_PyEval_SaveThread(); /* pythonfmu takes the GIL on every call */
    return 0;
}

/* ----- the search outside a Python host (point 3 of the header) ------------------------ */
#define MAX_CANDIDATES 16
struct search {
    int n;                                 /* candidates listed, at most MAX_CANDIDATES */
    int chosen;                            /* the first that qualifies, or -1 */
    const char *labels[MAX_CANDIDATES];    /* "build", "python" or "PATH" */
    int verdicts[MAX_CANDIDATES];          /* probe()'s answer: 1, 0 or -1 (not run) */
    char candidates[MAX_CANDIDATES][PATH_MAX], whys[MAX_CANDIDATES][PATH_MAX + 64];
    char libs[MAX_CANDIDATES][PATH_MAX];   /* the libpython of each that qualifies */
    char text[6 * MESSAGE_SIZE];           /* for ensure_python's messages */
};

/* The candidates of point 3 in their order (build =, python =, then python3 and
 * python3.MINOR in each PATH folder), each probed (probe(): nothing is loaded here) up to
 * the first that qualifies, S->chosen (-1 if none); with `every`, the later ones too,
 * whose verdicts do not change the choice. Without it, the verdicts after the chosen one
 * are left unset. The one listing for ensure_python and cosim_python_search. */
static void search_python(const char *resources, struct search *S, int every)
{
    int n = 0;
    config_value(resources, "build", S->candidates[n], PATH_MAX);
    S->labels[n] = "build";
    if (S->candidates[n][0]) n++;
    config_value(resources, "python", S->candidates[n], PATH_MAX);
    S->labels[n] = "python";
    if (S->candidates[n][0]) n++;
    const char *path = getenv("PATH");
    char default_path[1024] = "/usr/bin:/bin";
    if (!path) {
        confstr(_CS_PATH, default_path, sizeof default_path);
        path = default_path;
    }
    char *dirs = strdup(path), *save = NULL;
    const char *names[] = {"python3", "python" PY_TEXT};
    for (int k = 0; k < 2 && dirs; k++) {
        strcpy(dirs, path);
        for (char *d = strtok_r(dirs, ":", &save); d && n < MAX_CANDIDATES;
             d = strtok_r(NULL, ":", &save)) {
            snprintf(S->candidates[n], PATH_MAX, "%s/%s", *d ? d : ".", names[k]);
            if (access(S->candidates[n], X_OK) != 0)
                continue;
            S->labels[n] = "PATH";
            n++;
        }
    }
    free(dirs);
    S->n = n;
    S->chosen = -1;
    for (int i = 0; i < n && (every || S->chosen < 0); i++) {
        S->verdicts[i] = probe(S->candidates[i], resources, S->libs[i], sizeof S->libs[i],
                               S->whys[i], sizeof S->whys[i]);
        if (S->verdicts[i] > 0 && S->chosen < 0)
            S->chosen = i;
    }
}

/* Not an FMI function: the search of point 3 for `cosim info` (cosim/engine/fmu_info.py), which
 * loads this binary with ctypes and calls this with the FMU's extracted resources folder.
 * It runs what fmi2Instantiate runs outside a Python host (search_python) and starts no
 * Python in this process: each candidate is probed in a child process, as there, and one
 * that another user could replace is not run. `text` gets one line per candidate,
 * "label\tpath\tverdict", the verdict being "ok (libpython LIB)" or probe()'s reason
 * without the path; the one fmi2Instantiate would start ends in "\tpicked". Returns its
 * index, -1 if none qualifies (fmi2Instantiate would fail) or none is listed, -2 without
 * memory. A line takes at most 2 * PATH_MAX + 32 bytes; a smaller `text` is cut short.
 *
 * Every candidate is probed, those after the picked one too, where fmi2Instantiate stops
 * at the first that qualifies: they are what the FMU falls back on when that one goes
 * (a build environment moved away, a retarget), which is why one asks; a probe is one
 * child process (about half a second with the packages), and one is only run if the
 * layer itself would run it. */
EXPORT int cosim_python_search(const char *resources, char *text, size_t size)
{
    if (!text || size == 0)
        return -2;
    text[0] = 0;
    struct search *S = resources ? calloc(1, sizeof *S) : NULL;
    if (!S)
        return -2;
    search_python(resources, S, 1);
    size_t used = 0;
    for (int i = 0; i < S->n && used + 1 < size; i++) {
        const char *path = S->candidates[i], *why = S->whys[i];
        size_t k = strlen(path);
        if (strncmp(why, path, k) == 0) { /* probe()'s reasons start with the path */
            why += k;
            why += *why == ':';
            while (*why == ' ')
                why++;
        }
        int w = S->verdicts[i] > 0
            ? snprintf(text + used, size - used, "%s\t%s\tok (libpython %s)%s\n", S->labels[i],
                       path, S->libs[i], i == S->chosen ? "\tpicked" : "")
            : snprintf(text + used, size - used, "%s\t%s\t%s\n", S->labels[i], path, why);
        if (w < 0)
            break;
        used += (size_t)w;
    }
    int chosen = S->chosen;
    free(S);
    return chosen;
}

/* Make sure an interpreter with the packages runs; log one line and return -1 if not. */
static int ensure_python(Layer *L, const char *resources)
{
    if (python_ready)
        return 0;
    void *running = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running && ((int (*)(void))running)()) {
        /* a Python host (fmpy), or another FMU started Python: use that interpreter */
        const char *missing = look_up_python(RTLD_DEFAULT);
        if (missing) {
            say(L, fmi2Error, "%s: the running Python has no %s", COSIM_IDENTIFIER, missing);
            return -1;
        }
        snprintf(chosen_python, sizeof chosen_python, "the running Python %s",
                 p_Py_GetVersion());
    } else {
        struct search *S = calloc(1, sizeof *S);
        if (!S) {
            say(L, fmi2Error, "%s: out of memory", COSIM_IDENTIFIER);
            return -1;
        }
        search_python(resources, S, 0);
        char (*candidates)[PATH_MAX] = S->candidates, (*whys)[PATH_MAX + 64] = S->whys;
        char *text = S->text;
        const size_t text_size = sizeof S->text;
        const char **labels = S->labels;
        const int n = S->n, chosen = S->chosen;
        if (chosen < 0) {
            int used = snprintf(text, text_size, "%s: no Python " PY_TEXT " that imports "
                                COSIM_MODULES " was found (", COSIM_IDENTIFIER);
            if (n == 0)
                used += snprintf(text + used, text_size - used,
                                 "resources/python.txt names none and no python3 is on PATH");
            for (int i = 0; i < n && used < (int)text_size - 1; i++)
                used += snprintf(text + used, text_size - used, "%s%s: %s", i ? "; " : "",
                                 labels[i], whys[i]);
            if (used < (int)text_size - 1)
                snprintf(text + used, text_size - used,
                         "). Fix: install those packages into a Python " PY_TEXT " and run "
                         "'cosim retarget FMU --python /path/to/python3', or write "
                         "'python = /path/to/python3' into resources/python.txt, or put it "
                         "first on PATH");
            emit(&L->cb, L->name, fmi2Error, text);
            free(S);
            return -1;
        }
        /* a candidate another user could have planted is worth a line even when a later
         * one works: a user may not know that their FMU names such a path */
        int used = 0;
        for (int i = 0; i < chosen && used < (int)text_size - 1; i++)
            if (S->verdicts[i] < 0)
                used += snprintf(text + used, text_size - used, "%s%s: %s",
                                 used ? "; " : "", labels[i], whys[i]);
        if (used) {
            size_t line_size = text_size + PATH_MAX + 128;
            char *line = malloc(line_size);
            if (line) {
                snprintf(line, line_size, "%s: running %s, not the candidates another user "
                         "could have put there (%s)", COSIM_IDENTIFIER, candidates[chosen],
                         text);
                emit(&L->cb, L->name, fmi2Warning, line);
                free(line);
            }
        }
        int started = start_python(L, candidates[chosen], S->libs[chosen]);
        snprintf(chosen_python, sizeof chosen_python, "%s", candidates[chosen]);
        free(S);
        if (started != 0)
            return -1;
    }
    PyGILState_STATE gil = p_PyGILState_Ensure();
    char why[1024];
    int rc = modules_import(why, sizeof why);
    p_PyGILState_Release(gil);
    if (rc != 0) {
        say(L, fmi2Error, "%s: %s %s: install " COSIM_MODULES " (scikit-fem for skfem) into "
            "it", COSIM_IDENTIFIER, chosen_python, why);
        return -1;
    }
    python_ready = 1;
    return 0;
}

/* ----- pythonfmu's binary ------------------------------------------------------------- */
/* pythonfmu 0.7 keeps its interpreter guard in a static std::shared_ptr and empties it
 * in a library destructor, finalizePythonInterpreter. At exit the C library runs the C++
 * static destructors (which free the guard) before the library destructors, so that
 * function then decrements a count inside the freed block and, if it reads 1, calls
 * through a vtable read from it: the rare "corrupted double-linked list" aborts and
 * segfaults at host exit, one chance per loaded copy of the FMU's binary. An exit
 * handler registered after pythonfmu's statics runs before their destructors: it empties
 * the pointer while the guard is alive, and both later calls find nothing to release.
 * dlclose of this layer runs it too; pythonfmu makes a new guard if it is loaded again. */
static void (*in_finalizePythonInterpreter)(void);
static void release_pythonfmu_guard(void) { in_finalizePythonInterpreter(); }

static int load_inner(Layer *L)
{
    if (inner_library)
        return 0;
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        say(L, fmi2Error, "%s: cannot find its own binary", COSIM_IDENTIFIER);
        return -1;
    }
    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir = slash ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir, sizeof path - dir, "%s_pythonfmu.so", COSIM_IDENTIFIER);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        say(L, fmi2Error, "%s: cannot load pythonfmu's binary: %s", COSIM_IDENTIFIER, dlerror());
        return -1;
    }
#define BIND(name) if (!(in_##name = (__typeof__(in_##name))dlsym(lib, #name))) { \
        say(L, fmi2Error, "%s: %s has no %s", COSIM_IDENTIFIER, path, #name); return -1; }
    BIND(fmi2Instantiate) BIND(fmi2FreeInstance) BIND(fmi2SetDebugLogging)
    BIND(fmi2SetupExperiment) BIND(fmi2EnterInitializationMode) BIND(fmi2ExitInitializationMode)
    BIND(fmi2Terminate) BIND(fmi2Reset) BIND(fmi2GetReal) BIND(fmi2GetInteger)
    BIND(fmi2GetBoolean) BIND(fmi2GetString) BIND(fmi2SetReal) BIND(fmi2SetInteger)
    BIND(fmi2SetBoolean) BIND(fmi2SetString) BIND(fmi2GetFMUstate) BIND(fmi2SetFMUstate)
    BIND(fmi2FreeFMUstate) BIND(fmi2SerializedFMUstateSize) BIND(fmi2SerializeFMUstate)
    BIND(fmi2DeSerializeFMUstate) BIND(fmi2DoStep)
    in_finalizePythonInterpreter = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");
    if (in_finalizePythonInterpreter && atexit(release_pythonfmu_guard) != 0) {
        say(L, fmi2Error, "%s: cannot register an exit handler", COSIM_IDENTIFIER);
        return -1;
    }
    inner_library = lib; /* never closed: pythonfmu's statics must outlive every instance */
    return 0;
}

/* sys._cosim_fmi2_outcome[thread id] = address of the outcome, for the slave's __init__
 * (at fmi2Instantiate and fmi2Reset, where pythonfmu creates the Python object). */
static void offer_outcome(Layer *L, int offer)
{
    PyGILState_STATE gil = p_PyGILState_Ensure();
    PyObject *table = p_PySys_GetObject("_cosim_fmi2_outcome"); /* borrowed */
    if (!table && offer) {
        table = p_PyDict_New();
        p_PySys_SetObject("_cosim_fmi2_outcome", table);
        p_Py_DecRef(table);
    }
    if (table) {
        PyObject *key = p_PyLong_FromUnsignedLong(p_PyThread_get_thread_ident());
        if (offer) {
            PyObject *address = p_PyLong_FromVoidPtr(&L->out);
            p_PyDict_SetItem(table, key, address);
            p_Py_DecRef(address);
        } else if (p_PyDict_DelItem(table, key) != 0) {
            p_PyErr_Clear(); /* the slave took it */
        }
        p_Py_DecRef(key);
    }
    p_PyGILState_Release(gil);
}

/* ----- forwarding --------------------------------------------------------------------- */
static Layer *layer(fmi2Component c)
{
    Layer *L = live_instance(c);
    return L && !L->dead ? L : NULL;
}

static inline void begin(Layer *L)
{
    L->out.status = fmi2OK;
    L->out.message[0] = 0;
}

/* The worse of pythonfmu's status and the slave's, with the slave's reason logged. */
static fmi2Status finish(Layer *L, fmi2Status status, const char *call)
{
    fmi2Status recorded = (fmi2Status)L->out.status;
    if (L->out.message[0])
        emit(&L->cb, L->name, recorded > fmi2OK ? recorded : fmi2Warning, L->out.message);
    if (recorded > status)
        status = recorded;
    if (status == fmi2Fatal) {
        L->dead = 1;
        say(L, fmi2Fatal, "%s: the instance is gone (a Python exception reached pythonfmu "
            "in %s); free it", COSIM_IDENTIFIER, call);
    }
    return status;
}

#define ENTER(c) Layer *L = layer(c); if (!L) return fmi2Fatal; begin(L)
#define REFUSE(...) do { say(L, fmi2Error, __VA_ARGS__); return fmi2Error; } while (0)
#define NEED(p, call) if (!(p)) REFUSE("%s: a null pointer argument", call)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static int hex_digit(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10
         : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* The local folder a resource location names: a file: URI (file:///p, file://localhost/p
 * or file:/p, %-escapes decoded) or, as pythonfmu also takes it, an absolute path.
 * pythonfmu itself only strips "file://" and decodes %20, and crashed the host on
 * anything else. 0, or -1 with the reason in `why`. */
static int resources_folder(const char *uri, char *out, size_t size, char *why, size_t why_size)
{
    if (!uri || !uri[0]) {
        snprintf(why, why_size, "the resource location is %s: pass the file: URI of the "
                 "unpacked FMU's resources folder", uri ? "empty" : "null");
        return -1;
    }
    const char *s = uri;
    if (strncmp(uri, "file:", 5) == 0) {
        s = uri + 5;
        if (strncmp(s, "//", 2) == 0) {
            s += 2;
            if (strncmp(s, "localhost/", 10) == 0)
                s += 9;
            else if (*s != '/') {
                snprintf(why, why_size, "the resource location '%.200s' names another host: "
                         "only a local folder (file:///path) can be read", uri);
                return -1;
            }
        }
    } else if (uri[0] != '/') {
        snprintf(why, why_size, "the resource location '%.200s' is not a file: URI of a "
                 "local folder", uri);
        return -1;
    }
    if (*s != '/') {
        snprintf(why, why_size, "the resource location '%.200s' is not an absolute path", uri);
        return -1;
    }
    int decode = s != uri;
    size_t j = 0;
    for (size_t i = 0; s[i]; i++) {
        char c = s[i];
        if (decode && c == '%') {
            int high = hex_digit(s[i + 1]), low = high < 0 ? -1 : hex_digit(s[i + 2]);
            if (low < 0 || (high == 0 && low == 0)) {
                snprintf(why, why_size, "the resource location '%.200s' has an invalid "
                         "%%-escape", uri);
                return -1;
            }
            c = (char)(16 * high + low);
            i += 2;
        }
        if (j + 1 >= size) {
            snprintf(why, why_size, "the resource location '%.200s...' is too long", uri);
            return -1;
        }
        out[j++] = c;
    }
    out[j] = 0;
    while (j > 1 && out[j - 1] == '/')
        out[--j] = 0;
    return 0;
}

/* The first line of folder/name, without its line end; 0, or -1 if it cannot be read. */
static int first_line(const char *folder, const char *name, char *line, size_t size)
{
    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/%s", folder, name);
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    int ok = fgets(line, (int)size, f) != NULL;
    fclose(f);
    if (!ok)
        return -1;
    line[strcspn(line, "\r\n")] = 0;
    return 0;
}

/* 0 if `folder` holds the resources this binary was built with (pythonfmu would run
 * whatever model another FMU's resources hold), else -1 with the reason in `why`. */
static int own_resources(const char *folder, char *why, size_t size)
{
    struct stat st;
    char line[256];
    if (stat(folder, &st) != 0) {
        snprintf(why, size, "the resources folder %s cannot be read (%s)", folder,
                 strerror(errno));
        return -1;
    }
    if (!S_ISDIR(st.st_mode)) {
        snprintf(why, size, "the resource location %s is not a folder", folder);
        return -1;
    }
    if (first_line(folder, "slavemodule.txt", line, sizeof line) != 0) {
        snprintf(why, size, "%s is not the resources folder of an FMU (it has no "
                 "slavemodule.txt)", folder);
        return -1;
    }
    if (strcmp(line, COSIM_IDENTIFIER) != 0) {
        int plain = line[0] && strspn(line, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTU"
                                            "VWXYZ0123456789_") == strlen(line);
        snprintf(why, size, "%s holds the resources of %s, not of " COSIM_IDENTIFIER, folder,
                 plain ? line : "another FMU");
        return -1;
    }
    if (first_line(folder, "fingerprint.txt", line, sizeof line) != 0 ||
        strcmp(line, COSIM_FINGERPRINT) != 0) {
        snprintf(why, size, "%s holds the resources of another build of " COSIM_IDENTIFIER
                 " (its fingerprint.txt is not this binary's): unpack the FMU again", folder);
        return -1;
    }
    return 0;
}

/* The URI pythonfmu is given: it only strips "file://" and reads %20 as a space. */
static int pythonfmu_uri(const char *folder, char *uri, size_t size, char *why, size_t why_size)
{
    if (strstr(folder, "%20")) {
        snprintf(why, why_size, "the resources folder %s has '%%20' in its path, which "
                 "pythonfmu 0.7 reads as a space: unpack the FMU elsewhere", folder);
        return -1;
    }
    size_t j = (size_t)snprintf(uri, size, "file://");
    for (size_t i = 0; folder[i] && j + 4 < size; i++) {
        if (folder[i] == ' ') {
            memcpy(uri + j, "%20", 3);
            j += 3;
        } else {
            uri[j++] = folder[i];
        }
    }
    uri[j] = 0;
    return 0;
}

/* What fmi2Instantiate is given, checked before anything reaches pythonfmu; 0, or -1
 * with the reason in `why`. */
static int check_instantiate(fmi2String name, fmi2String guid, fmi2String resource_uri,
                             char *resources, size_t resources_size, char *uri,
                             size_t uri_size, char *why, size_t why_size)
{
    if (!name || !name[strspn(name, " \t\r\n")]) {
        snprintf(why, why_size, "the instance name is %s (FMI 2.0 requires a non-empty "
                 "instanceName)", name ? "blank" : "null");
        return -1;
    }
    if (!guid) {
        snprintf(why, why_size, "the GUID is null (this FMU's is " COSIM_GUID ")");
        return -1;
    }
    if (strcmp(guid, COSIM_GUID) != 0) {
        snprintf(why, why_size, "the GUID '%.80s' is not this FMU's, " COSIM_GUID ": the "
                 "host read the modelDescription.xml of another FMU or another build", guid);
        return -1;
    }
    if (resources_folder(resource_uri, resources, resources_size, why, why_size) != 0 ||
        own_resources(resources, why, why_size) != 0)
        return -1;
    return pythonfmu_uri(resources, uri, uri_size, why, why_size);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                     fmi2String resource_uri,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean logging_on)
{
    Layer probe_layer = {0}, *L = &probe_layer;
    if (functions)
        L->cb = *functions;
    snprintf(L->name, sizeof L->name, "%s", name && name[0] ? name : COSIM_IDENTIFIER);
    if (type != fmi2CoSimulation) {
        say(L, fmi2Error, "%s: fmi2Instantiate: only co-simulation (fmi2CoSimulation) is "
            "provided", COSIM_IDENTIFIER);
        return NULL;
    }
    if (!functions || !functions->logger) {
        say(L, fmi2Error, "%s: fmi2Instantiate: the callback functions with a logger are "
            "required", COSIM_IDENTIFIER);
        return NULL;
    }
    char resources[PATH_MAX], uri[3 * PATH_MAX + 8], why[PATH_MAX + 512];
    if (check_instantiate(name, guid, resource_uri, resources, sizeof resources, uri,
                          sizeof uri, why, sizeof why) != 0) {
        say(L, fmi2Error, "%s: fmi2Instantiate: %s", COSIM_IDENTIFIER, why);
        return NULL;
    }
    if (ensure_python(L, resources) != 0 || load_inner(L) != 0)
        return NULL;
    L = (Layer *)calloc(1, sizeof *L);
    if (!L) {
        say(&probe_layer, fmi2Error, "%s: out of memory", COSIM_IDENTIFIER);
        return NULL;
    }
    *L = probe_layer;
    L->last_time = 0.0;
    L->out.plant_step = (void *)cosim_plant_step;
    L->out.controller_step = (void *)cosim_controller_step;
    begin(L);
    offer_outcome(L, 1);
    L->logging_on = logging_on;
    L->inner = in_fmi2Instantiate(name, type, guid, uri, &L->cb, visible, logging_on);
    offer_outcome(L, 0);
    if (L->out.message[0])
        emit(&L->cb, L->name, L->out.status ? (fmi2Status)L->out.status : fmi2Warning,
             L->out.message);
    int failed = !L->inner || L->out.status >= fmi2Error;
    if (!L->inner)
        say(L, fmi2Error, "%s: pythonfmu could not create the instance (see the message "
            "before)", COSIM_IDENTIFIER);
    else if (!failed && register_instance(L) != 0) {
        say(L, fmi2Error, "%s: out of memory", COSIM_IDENTIFIER);
        failed = 1;
    }
    if (failed) {
        if (L->inner)
            in_fmi2FreeInstance(L->inner);
        free(L);
        return NULL;
    }
    return L;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Layer *L = take_instance(c);
    if (!L)
        return; /* NULL, freed already, or never ours */
    for (size_t i = 0; i < L->n_states; i++) /* FMI 2.0: freed with the instance */
        in_fmi2FreeFMUstate(L->inner, &L->states[i]);
    in_fmi2FreeInstance(L->inner);
    free(L->states);
    free(L);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                      const fmi2String categories[])
{
    ENTER(c);
    if (n && !categories)
        REFUSE("fmi2SetDebugLogging: %zu categories but a null array", n);
    for (size_t i = 0; i < n; i++)
        if (!categories[i])
            REFUSE("fmi2SetDebugLogging: category %zu is a null string", i);
    fmi2Status s = finish(L, in_fmi2SetDebugLogging(L->inner, on, n, categories),
                          "fmi2SetDebugLogging");
    if (s <= fmi2Warning)
        L->logging_on = on;
    return s;
}

static const char *PHASE_NAMES[] = {"instantiated", "initialization", "step", "terminated",
                                    "error"};
static const char *phase_name(Layer *L)
{
    return L->out.phase >= 0 && L->out.phase < 5 ? PHASE_NAMES[L->out.phase] : "unknown";
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined,
                                      fmi2Real tolerance, fmi2Real start,
                                      fmi2Boolean stop_defined, fmi2Real stop)
{
    ENTER(c);
    if (L->out.phase != 0)
        REFUSE("fmi2SetupExperiment is not allowed in the %s state (FMI 2.0 allows it in: "
               "instantiated)", phase_name(L));
    if (!(start == start) || start - start != 0.0)
        REFUSE("fmi2SetupExperiment: start time %g is not finite", start);
    if (stop_defined && !(stop >= start))
        REFUSE("fmi2SetupExperiment: stop time %g is before the start time %g", stop, start);
    fmi2Status s = in_fmi2SetupExperiment(L->inner, tolerance_defined, tolerance, start,
                                          stop_defined, stop);
    L->start = L->last_time = start;
    return finish(L, s, "fmi2SetupExperiment");
}

#define FORWARD0(name) \
    EXPORT fmi2Status name(fmi2Component c) \
    { ENTER(c); return finish(L, in_##name(L->inner), #name); }
FORWARD0(fmi2EnterInitializationMode)
FORWARD0(fmi2ExitInitializationMode)

/* With logging on, which arithmetic stepped this instance: the account a user (or a
 * test) can check that fmi2DoStep ran without Python. */
EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(c);
    fmi2Status s = finish(L, in_fmi2Terminate(L->inner), "fmi2Terminate");
    if (s <= fmi2Warning && L->logging_on) {
        char text[512];
        snprintf(text, sizeof text, "%s: stepping path %s: %llu of %llu steps ran in C "
                 "without entering Python", COSIM_IDENTIFIER,
                 L->out.kernel != KERNEL_NONE ? "C kernel" : "numpy (no kernel for this model)",
                 (unsigned long long)L->out.native_steps, (unsigned long long)L->steps);
        emit(&L->cb, L->name, fmi2OK, text);
    }
    return s;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER(c);
    L->out.values = NULL; /* the old slave's buffer goes with it; the new one offers its own */
    L->out.serve = NULL;
    L->out.kernel = KERNEL_NONE;
    L->out.context = NULL;
    L->out.native_steps = L->steps = 0;
    offer_outcome(L, 1);
    fmi2Status s = in_fmi2Reset(L->inner);
    offer_outcome(L, 0);
    L->last_time = L->start = 0.0;
    L->last_step = fmi2OK;
    return finish(L, s, "fmi2Reset");
}

#define FORWARD_VALUES(name, type) \
    EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type value[]) \
    { \
        ENTER(c); \
        if (n) { NEED(vr, #name); NEED(value, #name); } \
        return finish(L, in_##name(L->inner, vr, n, value), #name); \
    }
/* Reals served from the slave's own buffer (item 4 at the top). In the step phase a get of any Real
 * variable, or a set of a Real input, only copies doubles: the slave reads its inputs
 * from the buffer in fmi2DoStep and writes its outputs there, and the checks its Python
 * _get/_set would make are the per-reference flags. Anything else (another phase, a
 * parameter, an unknown reference) goes to Python, which refuses or serves it. This saves
 * the GIL and pythonfmu's list building: a get of one value from fmpy took 1.4 instead of
 * 3.4 us here (2026-12-17), and the FMU boundary 184k instead of 330k instructions a
 * closed-loop step (benchmarks/instructions.py). */
static int served(const Layer *L, const fmi2ValueReference vr[], size_t n, uint8_t need)
{
    const struct cosim_outcome *o = &L->out;
    if (!o->values || !(o->phase == 2 || (need == SERVE_GET && o->phase == 3)))
        return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= o->n_values || !(o->serve[vr[i]] & need))
            return 0;
    return 1;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              fmi2Real value[])
{
    ENTER(c);
    if (n) { NEED(vr, "fmi2GetReal"); NEED(value, "fmi2GetReal"); }
    if (served(L, vr, n, SERVE_GET)) {
        for (size_t i = 0; i < n; i++)
            value[i] = L->out.values[vr[i]];
        return fmi2OK;
    }
    return finish(L, in_fmi2GetReal(L->inner, vr, n, value), "fmi2GetReal");
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              const fmi2Real value[])
{
    ENTER(c);
    if (n) { NEED(vr, "fmi2SetReal"); NEED(value, "fmi2SetReal"); }
    if (served(L, vr, n, SERVE_SET)) {
        for (size_t i = 0; i < n; i++)
            L->out.values[vr[i]] = value[i];
        return fmi2OK;
    }
    return finish(L, in_fmi2SetReal(L->inner, vr, n, value), "fmi2SetReal");
}

FORWARD_VALUES(fmi2GetInteger, fmi2Integer)
FORWARD_VALUES(fmi2GetBoolean, fmi2Boolean)
FORWARD_VALUES(fmi2GetString, fmi2String)
FORWARD_VALUES(fmi2SetInteger, const fmi2Integer)
FORWARD_VALUES(fmi2SetBoolean, const fmi2Boolean)

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                const fmi2String value[])
{
    ENTER(c);
    if (n) { NEED(vr, "fmi2SetString"); NEED(value, "fmi2SetString"); }
    for (size_t i = 0; i < n; i++)
        if (!value[i])
            REFUSE("fmi2SetString: value %zu (value reference %u) is a null string", i, vr[i]);
    return finish(L, in_fmi2SetString(L->inner, vr, n, value), "fmi2SetString");
}

/* FMUstates are looked up before pythonfmu reads them: it takes any pointer for one of
 * its Python objects, and a state freed already or never returned here crashed the host. */
#define NOT_OURS "is not a live state of this instance (freed already, or not returned by " \
                 "its fmi2GetFMUstate or fmi2DeSerializeFMUstate)"
#define KNOWN(state, call) if (state_index(L, state) < 0) REFUSE("%s: the FMUstate " NOT_OURS, call)

/* `fresh`, a state pythonfmu returned under status s, registered; NULL if it was refused */
static fmi2FMUstate keep_state(Layer *L, fmi2Status *s, fmi2FMUstate fresh, const char *call)
{
    if (fresh && *s < fmi2Error && add_state(L, fresh) != 0) {
        say(L, fmi2Error, "%s: out of memory", call);
        *s = fmi2Error;
    }
    if (fresh && *s >= fmi2Error && *s != fmi2Fatal) {
        in_fmi2FreeFMUstate(L->inner, &fresh);
        fresh = NULL;
    }
    return *s >= fmi2Error ? NULL : fresh;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(c);
    NEED(state, "fmi2GetFMUstate");
    /* FMI 2.0: a non-NULL *state is one of ours, to be replaced */
    if (*state)
        KNOWN(*state, "fmi2GetFMUstate");
    fmi2FMUstate fresh = NULL;
    fmi2Status s = finish(L, in_fmi2GetFMUstate(L->inner, &fresh), "fmi2GetFMUstate");
    fresh = keep_state(L, &s, fresh, "fmi2GetFMUstate");
    if (!fresh)
        return s;
    fmi2FMUstate old = *state;
    if (old) {
        in_fmi2FreeFMUstate(L->inner, &old);
        drop_state(L, *state);
    }
    *state = fresh;
    return s;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ENTER(c);
    NEED(state, "fmi2SetFMUstate");
    KNOWN(state, "fmi2SetFMUstate");
    return finish(L, in_fmi2SetFMUstate(L->inner, state), "fmi2SetFMUstate");
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ENTER(c);
    if (!state || !*state)
        return fmi2OK; /* nothing to free */
    KNOWN(*state, "fmi2FreeFMUstate");
    fmi2FMUstate gone = *state;
    fmi2Status s = in_fmi2FreeFMUstate(L->inner, state);
    drop_state(L, gone);
    *state = NULL;
    return finish(L, s, "fmi2FreeFMUstate");
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ENTER(c);
    NEED(state, "fmi2SerializedFMUstateSize");
    NEED(size, "fmi2SerializedFMUstateSize");
    KNOWN(state, "fmi2SerializedFMUstateSize");
    fmi2Status s = finish(L, in_fmi2SerializedFMUstateSize(L->inner, state, size),
                          "fmi2SerializedFMUstateSize");
    if (s < fmi2Error && *size == 0)
        REFUSE("fmi2SerializedFMUstateSize: the state cannot be serialised (not a state of "
               "this FMU)");
    return s;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                        size_t size)
{
    ENTER(c);
    NEED(state, "fmi2SerializeFMUstate");
    NEED(bytes, "fmi2SerializeFMUstate");
    KNOWN(state, "fmi2SerializeFMUstate");
    size_t needed = 0;
    fmi2Status s = in_fmi2SerializedFMUstateSize(L->inner, state, &needed);
    if (s >= fmi2Error)
        return finish(L, s, "fmi2SerializeFMUstate");
    if (needed == 0)
        REFUSE("fmi2SerializeFMUstate: the state cannot be serialised (not a state of this "
               "FMU)");
    if (size < needed)
        REFUSE("fmi2SerializeFMUstate: the buffer has %zu bytes, the state needs %zu "
               "(fmi2SerializedFMUstateSize)", size, needed);
    return finish(L, in_fmi2SerializeFMUstate(L->inner, state, bytes, needed),
                  "fmi2SerializeFMUstate");
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state)
{
    ENTER(c);
    NEED(state, "fmi2DeSerializeFMUstate");
    if (size && !bytes)
        REFUSE("fmi2DeSerializeFMUstate: %zu bytes at a null pointer", size);
    *state = NULL;
    fmi2Status s = finish(L, in_fmi2DeSerializeFMUstate(L->inner, bytes ? bytes : "", size,
                                                         state), "fmi2DeSerializeFMUstate");
    if (s >= fmi2Error || !*state)
        return s > fmi2Error ? s : fmi2Error;
    /* the slave's decoder cannot log (pythonfmu calls it on the class): it returns
     * {"__refused": reason}, refused here */
    char reason[MESSAGE_SIZE] = "";
    PyGILState_STATE gil = p_PyGILState_Ensure();
    PyObject *object = (PyObject *)*state;
    if (p_PyType_IsSubtype(Py_TYPE(object), p_PyDict_Type)) {
        PyObject *why = p_PyDict_GetItemString(object, "__refused"); /* borrowed */
        if (why) {
            PyObject *text = p_PyObject_Str(why);
            const char *s8 = text ? p_PyUnicode_AsUTF8(text) : NULL;
            snprintf(reason, sizeof reason, "%s", s8 ? s8 : "refused");
            if (text) p_Py_DecRef(text);
            p_PyErr_Clear();
        }
    } else {
        snprintf(reason, sizeof reason, "not a state of this FMU");
    }
    p_PyGILState_Release(gil);
    if (reason[0]) {
        in_fmi2FreeFMUstate(L->inner, state);
        *state = NULL;
        REFUSE("fmi2DeSerializeFMUstate: %s", reason);
    }
    *state = keep_state(L, &s, *state, "fmi2DeSerializeFMUstate");
    return s;
}

/* What `cosim validate` looks for in this binary (cosim.engine.fmus.stepping_path) */
__attribute__((used)) static const char STEPPING_MARK[] = "cosim-stepping: C kernels";

/* The step of item 5 at the top, when the slave's own do_step would take it the same way:
 * the step phase, a positive finite step from the FMU's time (slave.TableSlave.do_step's
 * checks) and a kernel that commits. 0: Python takes the call, the state untouched. */
static int native_step(Layer *L, double t, double h)
{
    struct cosim_outcome *o = &L->out;
    if (o->phase != 2 || !o->context || !(isfinite(h) && h > 0) || !isfinite(t) ||
        !isfinite(t + h) || !(fabs(t - o->time) <= 1e-9 * fmax(1.0, fabs(o->time))))
        return 0;
    int done = o->kernel == KERNEL_PLANT ? cosim_plant_step(o->context, h)
             : o->kernel == KERNEL_CONTROLLER ? cosim_controller_step(o->context, h) : -1;
    if (done != KERNEL_OK)
        return 0;
    o->time = t + h;
    o->native_steps++;
    return 1;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    ENTER(c);
    if (native_step(L, t, h)) {
        L->last_step = fmi2OK;
        L->last_time = t + h;
        L->steps++;
        return fmi2OK;
    }
    fmi2Status s = finish(L, in_fmi2DoStep(L->inner, t, h, no_set_prior), "fmi2DoStep");
    L->last_step = s;
    if (s <= fmi2Warning) {
        L->last_time = t + h;
        L->steps++;
    }
    return s;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER(c);
    REFUSE("fmi2CancelStep: no step runs asynchronously (fmi2DoStep never returns "
           "fmi2Pending)");
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    ENTER(c);
    NEED(value, "fmi2GetStatus");
    if (kind != fmi2DoStepStatus)
        REFUSE("fmi2GetStatus: status kind %d is not an fmi2Status", (int)kind);
    *value = L->last_step;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    ENTER(c);
    NEED(value, "fmi2GetRealStatus");
    if (kind != fmi2LastSuccessfulTime)
        REFUSE("fmi2GetRealStatus: status kind %d is not a Real (only "
               "fmi2LastSuccessfulTime)", (int)kind);
    *value = L->last_time;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind,
                                       fmi2Integer *value)
{
    ENTER(c);
    (void)value;
    REFUSE("fmi2GetIntegerStatus: status kind %d is not an Integer (there is none)", (int)kind);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind,
                                       fmi2Boolean *value)
{
    ENTER(c);
    NEED(value, "fmi2GetBooleanStatus");
    if (kind != fmi2Terminated)
        REFUSE("fmi2GetBooleanStatus: status kind %d is not a Boolean (only fmi2Terminated)",
               (int)kind);
    *value = L->out.terminated ? 1 : 0; /* a discarded step can be retried */
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind,
                                      fmi2String *value)
{
    ENTER(c);
    (void)value;
    REFUSE("fmi2GetStringStatus: status kind %d: no step runs asynchronously", (int)kind);
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                               size_t nu, const fmi2ValueReference z[],
                                               size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    ENTER(c);
    REFUSE("fmi2GetDirectionalDerivative: not provided "
           "(providesDirectionalDerivative = false)");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                              size_t n, const fmi2Integer order[],
                                              const fmi2Real value[])
{
    ENTER(c);
    REFUSE("fmi2SetRealInputDerivatives: not provided (canInterpolateInputs = false)");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                               size_t n, const fmi2Integer order[],
                                               fmi2Real value[])
{
    ENTER(c);
    REFUSE("fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}
