/* A C host that calls the fmi2 functions of an unpacked FMU with bad arguments, for
 * test_instantiate_args.py. It loads the binary with dlopen(RTLD_LOCAL), as C hosts do.
 *
 *   args_host instantiate DIR IDENTIFIER GUID OTHER_DIR VARIANT...
 *       one fmi2Instantiate per VARIANT (see instantiate() for the list; OTHER_DIR is
 *       another unpacked FMU, whose resources "otherres" passes), printing
 *       "VARIANT NULL" or "VARIANT INSTANCE" (an instance is freed at once)
 *   args_host calls DIR IDENTIFIER GUID CASE...
 *       two instances, initialised and stepped once, then each CASE on the first (see
 *       call()), printing "CASE STATUS" (OK Warning Discard Error Fatal; "done" for a
 *       void function); then both are freed and "freed:getreal" and "freed:free" call
 *       the freed one
 *
 * The FMU's log goes to stderr as "[STATUS] message". Exits 0 when every line was
 * printed (whatever the statuses), 2 on a usage error, 3 if the binary does not load,
 * 5 if "calls" could not make its instance. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef int fmi2Status;
typedef unsigned int fmi2ValueReference;
typedef struct {
    void (*logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

static const char *NAMES[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
static const char *name(fmi2Status s) { return s >= 0 && s < 6 ? NAMES[s] : "?"; }

static void logger(void *env, const char *instance, fmi2Status status, const char *category,
                   const char *message, ...)
{
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] ", name(status));
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define F(ret, fn, args) typedef ret(*fn##_t) args; static fn##_t fn;
F(fmi2Component, fmi2Instantiate, (const char *, int, const char *, const char *,
                                   const fmi2CallbackFunctions *, int, int))
F(void, fmi2FreeInstance, (fmi2Component))
F(fmi2Status, fmi2SetDebugLogging, (fmi2Component, int, size_t, const char *const[]))
F(fmi2Status, fmi2SetupExperiment, (fmi2Component, int, double, double, int, double))
F(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))
F(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))
F(fmi2Status, fmi2Terminate, (fmi2Component))
F(fmi2Status, fmi2Reset, (fmi2Component))
F(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference *, size_t, double *))
F(fmi2Status, fmi2GetInteger, (fmi2Component, const fmi2ValueReference *, size_t, int *))
F(fmi2Status, fmi2GetBoolean, (fmi2Component, const fmi2ValueReference *, size_t, int *))
F(fmi2Status, fmi2GetString, (fmi2Component, const fmi2ValueReference *, size_t, const char **))
F(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference *, size_t, const double *))
F(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference *, size_t, const int *))
F(fmi2Status, fmi2SetBoolean, (fmi2Component, const fmi2ValueReference *, size_t, const int *))
F(fmi2Status, fmi2SetString, (fmi2Component, const fmi2ValueReference *, size_t,
                              const char *const *))
F(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))
F(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))
F(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))
F(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))
F(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, char *, size_t))
F(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const char *, size_t, fmi2FMUstate *))
F(fmi2Status, fmi2GetDirectionalDerivative, (fmi2Component, const fmi2ValueReference *, size_t,
                                             const fmi2ValueReference *, size_t,
                                             const double *, double *))
F(fmi2Status, fmi2SetRealInputDerivatives, (fmi2Component, const fmi2ValueReference *, size_t,
                                            const int *, const double *))
F(fmi2Status, fmi2GetRealOutputDerivatives, (fmi2Component, const fmi2ValueReference *,
                                             size_t, const int *, double *))
F(fmi2Status, fmi2DoStep, (fmi2Component, double, double, int))
F(fmi2Status, fmi2CancelStep, (fmi2Component))
F(fmi2Status, fmi2GetStatus, (fmi2Component, int, int *))
F(fmi2Status, fmi2GetRealStatus, (fmi2Component, int, double *))
F(fmi2Status, fmi2GetIntegerStatus, (fmi2Component, int, int *))
F(fmi2Status, fmi2GetBooleanStatus, (fmi2Component, int, int *))
F(fmi2Status, fmi2GetStringStatus, (fmi2Component, int, const char **))

#define LOAD(fn) if (!(fn = (fn##_t)dlsym(lib, #fn))) { fprintf(stderr, "missing %s\n", #fn); return 3; }

static int load(const char *dir, const char *identifier)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, identifier);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 3; }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetDebugLogging)
    LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2Terminate) LOAD(fmi2Reset) LOAD(fmi2GetReal) LOAD(fmi2GetInteger)
    LOAD(fmi2GetBoolean) LOAD(fmi2GetString) LOAD(fmi2SetReal) LOAD(fmi2SetInteger)
    LOAD(fmi2SetBoolean) LOAD(fmi2SetString) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate)
    LOAD(fmi2FreeFMUstate) LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate)
    LOAD(fmi2DeSerializeFMUstate) LOAD(fmi2GetDirectionalDerivative)
    LOAD(fmi2SetRealInputDerivatives) LOAD(fmi2GetRealOutputDerivatives) LOAD(fmi2DoStep)
    LOAD(fmi2CancelStep) LOAD(fmi2GetStatus) LOAD(fmi2GetRealStatus) LOAD(fmi2GetIntegerStatus)
    LOAD(fmi2GetBooleanStatus) LOAD(fmi2GetStringStatus)
    return 0;
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* One fmi2Instantiate with the arguments of `variant`; 1 if it gave an instance, 0 for
 * NULL, -1 for an unknown variant. */
static int instantiate(const char *variant, const char *dir, const char *guid,
                       const char *other)
{
    char uri[4400];
    const char *instance = "host", *id = guid, *location = uri;
    const fmi2CallbackFunctions *cb = &callbacks;
    fmi2CallbackFunctions no_logger = {NULL, calloc, free, NULL, NULL};
    int type = 1; /* fmi2CoSimulation */
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    if (!strcmp(variant, "good")) {}
    else if (!strcmp(variant, "oneslash")) snprintf(uri, sizeof uri, "file:%s/resources", dir);
    else if (!strcmp(variant, "localhost")) snprintf(uri, sizeof uri, "file://localhost%s/resources", dir);
    else if (!strcmp(variant, "encoded")) snprintf(uri, sizeof uri, "file://%s/resource%%73", dir);
    else if (!strcmp(variant, "slash")) snprintf(uri, sizeof uri, "file://%s/resources/", dir);
    else if (!strcmp(variant, "missing")) snprintf(uri, sizeof uri, "file://%s/no-such-folder", dir);
    else if (!strcmp(variant, "notdir")) snprintf(uri, sizeof uri, "file://%s/modelDescription.xml", dir);
    else if (!strcmp(variant, "http")) snprintf(uri, sizeof uri, "http://localhost%s/resources", dir);
    else if (!strcmp(variant, "remote")) snprintf(uri, sizeof uri, "file://elsewhere%s/resources", dir);
    else if (!strcmp(variant, "noscheme")) snprintf(uri, sizeof uri, "%s/resources", dir);
    else if (!strcmp(variant, "badescape")) snprintf(uri, sizeof uri, "file://%s/resources%%zz", dir);
    else if (!strcmp(variant, "empty")) location = "";
    else if (!strcmp(variant, "nulluri")) location = NULL;
    else if (!strcmp(variant, "nullname")) instance = NULL;
    else if (!strcmp(variant, "emptyname")) instance = "";
    else if (!strcmp(variant, "nullguid")) id = NULL;
    else if (!strcmp(variant, "wrongguid")) id = "{00000000-0000-0000-0000-000000000000}";
    else if (!strcmp(variant, "nullcallbacks")) cb = NULL;
    else if (!strcmp(variant, "nulllogger")) cb = &no_logger;
    else if (!strcmp(variant, "modelexchange")) type = 0;
    else if (!strcmp(variant, "otherres")) snprintf(uri, sizeof uri, "file://%s/resources", other);
    else return -1;
    fmi2Component c = fmi2Instantiate(instance, type, id, location, cb, 0, 0);
    if (c)
        fmi2FreeInstance(c);
    return c != NULL;
}

static fmi2Component c, c2; /* the instance, and a second live one */
static fmi2FMUstate freed, theirs; /* a state already freed; a state of c2 */
static char junk[4096];  /* not an FMU's object: a component or a state never issued */

/* Run one CASE on the instance; its status, or -2 for a void call, -1 if unknown. */
static fmi2Status call(const char *cmd)
{
    fmi2ValueReference vr = 0;
    double real = 0;
    int integer = 0, order = 1;
    size_t size = 0;
    char bytes[64];
    const char *string = NULL, *null_string[1] = {NULL};
    fmi2FMUstate state = NULL, stale = freed, garbage = junk;
    fmi2Component gone = junk;
    /* no component, or not one of ours */
    if (!strcmp(cmd, "null:free")) { fmi2FreeInstance(NULL); return -2; }
    if (!strcmp(cmd, "junk:free")) { fmi2FreeInstance(gone); return -2; }
    if (!strcmp(cmd, "null:setup")) return fmi2SetupExperiment(NULL, 0, 0, 0, 0, 0);
    if (!strcmp(cmd, "null:enter")) return fmi2EnterInitializationMode(NULL);
    if (!strcmp(cmd, "null:getreal")) return fmi2GetReal(NULL, &vr, 1, &real);
    if (!strcmp(cmd, "null:setreal")) return fmi2SetReal(NULL, &vr, 1, &real);
    if (!strcmp(cmd, "null:step")) return fmi2DoStep(NULL, 0, 1, 1);
    if (!strcmp(cmd, "null:getstate")) return fmi2GetFMUstate(NULL, &state);
    if (!strcmp(cmd, "null:status")) return fmi2GetStatus(NULL, 0, &integer);
    if (!strcmp(cmd, "null:exit")) return fmi2ExitInitializationMode(NULL);
    if (!strcmp(cmd, "null:terminate")) return fmi2Terminate(NULL);
    if (!strcmp(cmd, "null:reset")) return fmi2Reset(NULL);
    if (!strcmp(cmd, "null:debug")) return fmi2SetDebugLogging(NULL, 0, 0, NULL);
    if (!strcmp(cmd, "null:getinteger")) return fmi2GetInteger(NULL, &vr, 1, &integer);
    if (!strcmp(cmd, "null:setinteger")) return fmi2SetInteger(NULL, &vr, 1, &integer);
    if (!strcmp(cmd, "null:getboolean")) return fmi2GetBoolean(NULL, &vr, 1, &integer);
    if (!strcmp(cmd, "null:setboolean")) return fmi2SetBoolean(NULL, &vr, 1, &integer);
    if (!strcmp(cmd, "null:getstring")) return fmi2GetString(NULL, &vr, 1, &string);
    if (!strcmp(cmd, "null:setstring")) return fmi2SetString(NULL, &vr, 1, &string);
    if (!strcmp(cmd, "null:setstate")) return fmi2SetFMUstate(NULL, junk);
    if (!strcmp(cmd, "null:freestate")) return fmi2FreeFMUstate(NULL, &garbage);
    if (!strcmp(cmd, "null:statesize")) return fmi2SerializedFMUstateSize(NULL, junk, &size);
    if (!strcmp(cmd, "null:serialize")) return fmi2SerializeFMUstate(NULL, junk, bytes, sizeof bytes);
    if (!strcmp(cmd, "null:deserialize")) return fmi2DeSerializeFMUstate(NULL, bytes, sizeof bytes, &state);
    if (!strcmp(cmd, "null:directional")) return fmi2GetDirectionalDerivative(NULL, &vr, 1, &vr, 1, &real, &real);
    if (!strcmp(cmd, "null:inputderivatives")) return fmi2SetRealInputDerivatives(NULL, &vr, 1, &order, &real);
    if (!strcmp(cmd, "null:outputderivatives")) return fmi2GetRealOutputDerivatives(NULL, &vr, 1, &order, &real);
    if (!strcmp(cmd, "null:cancel")) return fmi2CancelStep(NULL);
    if (!strcmp(cmd, "null:realstatus")) return fmi2GetRealStatus(NULL, 2, &real);
    if (!strcmp(cmd, "null:integerstatus")) return fmi2GetIntegerStatus(NULL, 0, &integer);
    if (!strcmp(cmd, "null:booleanstatus")) return fmi2GetBooleanStatus(NULL, 3, &integer);
    if (!strcmp(cmd, "null:stringstatus")) return fmi2GetStringStatus(NULL, 0, &string);
    if (!strcmp(cmd, "junk:step")) return fmi2DoStep(gone, 0, 1, 1);
    if (!strcmp(cmd, "junk:getreal")) return fmi2GetReal(gone, &vr, 1, &real);
    /* null arrays and strings */
    if (!strcmp(cmd, "debug:nullarray")) return fmi2SetDebugLogging(c, 1, 1, NULL);
    if (!strcmp(cmd, "debug:nullstring")) return fmi2SetDebugLogging(c, 1, 1, null_string);
    if (!strcmp(cmd, "debug:none")) return fmi2SetDebugLogging(c, 0, 0, NULL);
    if (!strcmp(cmd, "getreal:nullvr")) return fmi2GetReal(c, NULL, 1, &real);
    if (!strcmp(cmd, "getreal:nullvalue")) return fmi2GetReal(c, &vr, 1, NULL);
    if (!strcmp(cmd, "getreal:none")) return fmi2GetReal(c, NULL, 0, NULL);
    if (!strcmp(cmd, "setreal:nullvr")) return fmi2SetReal(c, NULL, 1, &real);
    if (!strcmp(cmd, "setreal:nullvalue")) return fmi2SetReal(c, &vr, 1, NULL);
    if (!strcmp(cmd, "getinteger:nullvr")) return fmi2GetInteger(c, NULL, 1, &integer);
    if (!strcmp(cmd, "getinteger:nullvalue")) return fmi2GetInteger(c, &vr, 1, NULL);
    if (!strcmp(cmd, "setinteger:nullvr")) return fmi2SetInteger(c, NULL, 1, &integer);
    if (!strcmp(cmd, "setinteger:nullvalue")) return fmi2SetInteger(c, &vr, 1, NULL);
    if (!strcmp(cmd, "getboolean:nullvr")) return fmi2GetBoolean(c, NULL, 1, &integer);
    if (!strcmp(cmd, "getboolean:nullvalue")) return fmi2GetBoolean(c, &vr, 1, NULL);
    if (!strcmp(cmd, "setboolean:nullvr")) return fmi2SetBoolean(c, NULL, 1, &integer);
    if (!strcmp(cmd, "setboolean:nullvalue")) return fmi2SetBoolean(c, &vr, 1, NULL);
    if (!strcmp(cmd, "getstring:nullvr")) return fmi2GetString(c, NULL, 1, &string);
    if (!strcmp(cmd, "getstring:nullvalue")) return fmi2GetString(c, &vr, 1, NULL);
    if (!strcmp(cmd, "setstring:nullvr")) return fmi2SetString(c, NULL, 1, null_string);
    if (!strcmp(cmd, "setstring:nullvalue")) return fmi2SetString(c, &vr, 1, NULL);
    if (!strcmp(cmd, "setstring:nullstring")) return fmi2SetString(c, &vr, 1, null_string);
    if (!strcmp(cmd, "status:null")) return fmi2GetStatus(c, 0, NULL);
    if (!strcmp(cmd, "realstatus:null")) return fmi2GetRealStatus(c, 2, NULL);
    if (!strcmp(cmd, "integerstatus:null")) return fmi2GetIntegerStatus(c, 0, NULL);
    if (!strcmp(cmd, "booleanstatus:null")) return fmi2GetBooleanStatus(c, 3, NULL);
    if (!strcmp(cmd, "stringstatus:null")) return fmi2GetStringStatus(c, 0, NULL);
    if (!strcmp(cmd, "directional:null")) return fmi2GetDirectionalDerivative(c, NULL, 1, NULL, 1, NULL, NULL);
    if (!strcmp(cmd, "inputderivatives:null")) return fmi2SetRealInputDerivatives(c, NULL, 1, NULL, NULL);
    if (!strcmp(cmd, "outputderivatives:null")) return fmi2GetRealOutputDerivatives(c, NULL, 1, &order, NULL);
    /* states: null pointers, one already freed, one never issued, one of another instance */
    if (!strcmp(cmd, "getstate:null")) return fmi2GetFMUstate(c, NULL);
    if (!strcmp(cmd, "getstate:freed")) return fmi2GetFMUstate(c, &stale);
    if (!strcmp(cmd, "getstate:junk")) return fmi2GetFMUstate(c, &garbage);
    if (!strcmp(cmd, "setstate:null")) return fmi2SetFMUstate(c, NULL);
    if (!strcmp(cmd, "setstate:freed")) return fmi2SetFMUstate(c, freed);
    if (!strcmp(cmd, "setstate:junk")) return fmi2SetFMUstate(c, junk);
    if (!strcmp(cmd, "setstate:theirs")) return fmi2SetFMUstate(c, theirs);
    if (!strcmp(cmd, "freestate:null")) return fmi2FreeFMUstate(c, NULL);
    if (!strcmp(cmd, "freestate:nullstate")) return fmi2FreeFMUstate(c, &state);
    if (!strcmp(cmd, "freestate:freed")) return fmi2FreeFMUstate(c, &stale);
    if (!strcmp(cmd, "freestate:junk")) return fmi2FreeFMUstate(c, &garbage);
    if (!strcmp(cmd, "freestate:theirs")) { state = theirs; return fmi2FreeFMUstate(c, &state); }
    if (!strcmp(cmd, "statesize:null")) return fmi2SerializedFMUstateSize(c, NULL, &size);
    if (!strcmp(cmd, "statesize:nullsize")) {
        fmi2Status s = fmi2GetFMUstate(c, &state);
        if (s <= 1) s = fmi2SerializedFMUstateSize(c, state, NULL);
        fmi2FreeFMUstate(c, &state);
        return s;
    }
    if (!strcmp(cmd, "statesize:freed")) return fmi2SerializedFMUstateSize(c, freed, &size);
    if (!strcmp(cmd, "statesize:junk")) return fmi2SerializedFMUstateSize(c, junk, &size);
    if (!strcmp(cmd, "serialize:null")) return fmi2SerializeFMUstate(c, NULL, bytes, sizeof bytes);
    if (!strcmp(cmd, "serialize:nullbytes")) {
        fmi2Status s = fmi2GetFMUstate(c, &state);
        if (s <= 1) s = fmi2SerializeFMUstate(c, state, NULL, 1 << 20);
        fmi2FreeFMUstate(c, &state);
        return s;
    }
    if (!strcmp(cmd, "serialize:freed")) return fmi2SerializeFMUstate(c, freed, bytes, sizeof bytes);
    if (!strcmp(cmd, "serialize:junk")) return fmi2SerializeFMUstate(c, junk, bytes, sizeof bytes);
    if (!strcmp(cmd, "deserialize:null")) return fmi2DeSerializeFMUstate(c, bytes, sizeof bytes, NULL);
    if (!strcmp(cmd, "deserialize:nullbytes")) return fmi2DeSerializeFMUstate(c, NULL, 64, &state);
    /* the instance goes on after all of the above */
    if (!strcmp(cmd, "roundtrip")) {
        fmi2Status s = fmi2GetFMUstate(c, &state), r;
        if (s <= 1 && (r = fmi2GetFMUstate(c, &state)) > s) s = r; /* reuses it */
        if (s <= 1 && (r = fmi2SetFMUstate(c, state)) > s) s = r;
        if (s <= 1 && (r = fmi2SerializedFMUstateSize(c, state, &size)) > s) s = r;
        char *blob = s <= 1 ? malloc(size) : NULL;
        if (blob && (r = fmi2SerializeFMUstate(c, state, blob, size)) > s) s = r;
        if ((r = fmi2FreeFMUstate(c, &state)) > s) s = r;
        if (blob && s <= 1 && (r = fmi2DeSerializeFMUstate(c, blob, size, &state)) > s) s = r;
        if (s <= 1 && (r = fmi2SetFMUstate(c, state)) > s) s = r;
        if ((r = fmi2FreeFMUstate(c, &state)) > s) s = r;
        free(blob);
        return s;
    }
    if (!strcmp(cmd, "step")) {
        double t = -1;
        fmi2Status s = fmi2GetRealStatus(c, 2 /* fmi2LastSuccessfulTime */, &t);
        return s <= 1 ? fmi2DoStep(c, t, 86400.0, 1) : s;
    }
    return -1;
}

static int calls(const char *dir, const char *guid, int n, char **cases)
{
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    c = fmi2Instantiate("host", 1, guid, uri, &callbacks, 0, 0);
    c2 = fmi2Instantiate("other", 1, guid, uri, &callbacks, 0, 0);
    if (!c || !c2) {
        printf("instantiate NULL\n");
        return 5;
    }
    fmi2Component both[2] = {c, c2};
    for (int i = 0; i < 2; i++) {
        int bad = fmi2SetupExperiment(both[i], 0, 0, 0, 0, 0) > 1;
        bad |= fmi2EnterInitializationMode(both[i]) > 1;
        bad |= fmi2ExitInitializationMode(both[i]) > 1;
        bad |= fmi2DoStep(both[i], 0, 86400.0, 1) > 1;
        if (bad) {
            printf("initialise failed\n");
            return 5;
        }
    }
    if (fmi2GetFMUstate(c, &freed) > 1 || fmi2GetFMUstate(c2, &theirs) > 1) {
        printf("state failed\n");
        return 5;
    }
    fmi2FMUstate copy = freed;
    fmi2FreeFMUstate(c, &copy);
    printf("instantiate OK\n");
    fflush(stdout);
    for (int i = 0; i < n; i++) {
        fmi2Status s = call(cases[i]);
        if (s == -1) { fprintf(stderr, "unknown case %s\n", cases[i]); return 2; }
        printf("%s %s\n", cases[i], s == -2 ? "done" : name(s));
        fflush(stdout);
    }
    fmi2FreeFMUstate(c2, &theirs);
    fmi2FreeInstance(c2);
    fmi2FreeInstance(c);
    /* freed components: the layer must not read them */
    double real = 0;
    fmi2ValueReference vr = 0;
    printf("freed:getreal %s\n", name(fmi2GetReal(c, &vr, 1, &real)));
    fmi2FreeInstance(c);
    printf("freed:free done\n");
    return 0;
}

int main(int argc, char **argv)
{
    int instantiating = argc >= 6 && !strcmp(argv[1], "instantiate");
    if (!instantiating && !(argc >= 5 && !strcmp(argv[1], "calls"))) {
        fprintf(stderr, "usage: %s instantiate DIR IDENTIFIER GUID OTHER_DIR VARIANT...\n"
                        "       %s calls DIR IDENTIFIER GUID CASE...\n", argv[0], argv[0]);
        return 2;
    }
    int rc = load(argv[2], argv[3]);
    if (rc)
        return rc;
    if (!instantiating)
        return calls(argv[2], argv[4], argc - 5, argv + 5);
    for (int i = 6; i < argc; i++) {
        int got = instantiate(argv[i], argv[2], argv[4], argv[5]);
        if (got < 0) { fprintf(stderr, "unknown variant %s\n", argv[i]); return 2; }
        printf("%s %s\n", argv[i], got ? "INSTANCE" : "NULL");
        fflush(stdout);
    }
    return 0;
}
