/* A scripted FMI 2.0 co-simulation host for the status tests: dlopen an unpacked FMU's
 * binary (RTLD_LOCAL, as C hosts do), instantiate it with loggingOn = false, and run the
 * commands of the script, one per argument:
 *
 *   setup:T  enter  exit  step:T:H  term  reset  free
 *   setr:VR:VALUE  seti:VR:VALUE  getr:VR  (VALUE may be nan, inf, 1e300)
 *   save  restore  (fmi2GetFMUstate / fmi2SetFMUstate of the saved state)
 *   blob   (serialise the current state, keep the bytes)
 *   load  loadcut  loadflip  loadjunk  (deserialise the kept bytes: whole, truncated to
 *          half, one byte flipped, or 64 bytes of junk; then fmi2SetFMUstate if accepted)
 *   terminated  lasttime  cancel  derivatives
 *
 *   script_host DIR IDENTIFIER GUID COMMAND...
 *
 * prints "COMMAND STATUS [value]" per command (STATUS: OK Warning Discard Error Fatal, or
 * NULL for a failed fmi2Instantiate), the FMU's log on stderr as "[STATUS] message", and
 * exits 0 when the script ran to its end (whatever the statuses), 5 if instantiation
 * failed. */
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
F(fmi2Status, fmi2SetupExperiment, (fmi2Component, int, double, double, int, double))
F(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))
F(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))
F(fmi2Status, fmi2Terminate, (fmi2Component))
F(fmi2Status, fmi2Reset, (fmi2Component))
F(void, fmi2FreeInstance, (fmi2Component))
F(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference *, size_t, const double *))
F(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference *, size_t, double *))
F(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference *, size_t, const int *))
F(fmi2Status, fmi2DoStep, (fmi2Component, double, double, int))
F(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))
F(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))
F(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))
F(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))
F(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, char *, size_t))
F(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const char *, size_t, fmi2FMUstate *))
F(fmi2Status, fmi2GetBooleanStatus, (fmi2Component, int, int *))
F(fmi2Status, fmi2GetRealStatus, (fmi2Component, int, double *))
F(fmi2Status, fmi2CancelStep, (fmi2Component))
F(fmi2Status, fmi2SetRealInputDerivatives, (fmi2Component, const fmi2ValueReference *, size_t,
                                            const int *, const double *))

#define LOAD(fn) if (!(fn = (fn##_t)dlsym(lib, #fn))) { fprintf(stderr, "missing %s\n", #fn); return 3; }

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: %s DIR IDENTIFIER GUID COMMAND...\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 3; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2Terminate) LOAD(fmi2Reset) LOAD(fmi2FreeInstance)
    LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2SetInteger) LOAD(fmi2DoStep)
    LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
    LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
    LOAD(fmi2GetBooleanStatus) LOAD(fmi2GetRealStatus) LOAD(fmi2CancelStep)
    LOAD(fmi2SetRealInputDerivatives)

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", 1, argv[3], uri, &callbacks, 0, 0 /* loggingOn */);
    if (!c) {
        printf("instantiate NULL\n");
        return 5;
    }
    printf("instantiate OK\n");
    fmi2FMUstate saved = NULL;
    char *bytes = NULL;
    size_t size = 0;
    for (int i = 4; i < argc; i++) {
        char cmd[256];
        snprintf(cmd, sizeof cmd, "%s", argv[i]);
        char *a = strchr(cmd, ':'), *b = NULL;
        if (a) { *a++ = 0; b = strchr(a, ':'); if (b) *b++ = 0; }
        fmi2Status s = -1;
        char extra[64] = "";
        if (!strcmp(cmd, "setup")) s = fmi2SetupExperiment(c, 0, 0, strtod(a, NULL), 0, 0);
        else if (!strcmp(cmd, "enter")) s = fmi2EnterInitializationMode(c);
        else if (!strcmp(cmd, "exit")) s = fmi2ExitInitializationMode(c);
        else if (!strcmp(cmd, "step")) s = fmi2DoStep(c, strtod(a, NULL), strtod(b, NULL), 1);
        else if (!strcmp(cmd, "term")) s = fmi2Terminate(c);
        else if (!strcmp(cmd, "reset")) s = fmi2Reset(c);
        else if (!strcmp(cmd, "setr") || !strcmp(cmd, "seti") || !strcmp(cmd, "getr")) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(a, NULL, 10);
            double v = b ? strtod(b, NULL) : 0.0;
            int iv = b ? atoi(b) : 0;
            if (cmd[0] == 'g') {
                s = fmi2GetReal(c, &vr, 1, &v);
                snprintf(extra, sizeof extra, " %.17g", v);
            } else if (cmd[3] == 'r') {
                s = fmi2SetReal(c, &vr, 1, &v);
            } else {
                s = fmi2SetInteger(c, &vr, 1, &iv);
            }
        } else if (!strcmp(cmd, "save")) {
            if (saved) fmi2FreeFMUstate(c, &saved);
            s = fmi2GetFMUstate(c, &saved);
        } else if (!strcmp(cmd, "restore")) s = fmi2SetFMUstate(c, saved);
        else if (!strcmp(cmd, "blob")) {
            fmi2FMUstate st = NULL;
            s = fmi2GetFMUstate(c, &st);
            if (s <= 1) s = fmi2SerializedFMUstateSize(c, st, &size);
            if (s <= 1) { free(bytes); bytes = malloc(size); s = fmi2SerializeFMUstate(c, st, bytes, size); }
            fmi2FreeFMUstate(c, &st);
            snprintf(extra, sizeof extra, " %zu", size);
        } else if (!strncmp(cmd, "load", 4)) {
            char junk[64];
            const char *data = bytes;
            size_t n = size;
            if (!strcmp(cmd, "loadcut")) n = size / 2;
            if (!strcmp(cmd, "loadflip")) bytes[size / 2] ^= 0x10;
            if (!strcmp(cmd, "loadjunk")) { memset(junk, 'x', sizeof junk); data = junk; n = sizeof junk; }
            fmi2FMUstate st = NULL;
            s = fmi2DeSerializeFMUstate(c, data, n, &st);
            if (!strcmp(cmd, "loadflip")) bytes[size / 2] ^= 0x10;
            if (s <= 1) {
                fmi2Status r = fmi2SetFMUstate(c, st);
                if (r > s) s = r;
                fmi2FreeFMUstate(c, &st);
            }
        } else if (!strcmp(cmd, "terminated")) {
            int t = -1;
            s = fmi2GetBooleanStatus(c, 3 /* fmi2Terminated */, &t);
            snprintf(extra, sizeof extra, " %d", t);
        } else if (!strcmp(cmd, "lasttime")) {
            double t = -1;
            s = fmi2GetRealStatus(c, 2 /* fmi2LastSuccessfulTime */, &t);
            snprintf(extra, sizeof extra, " %.17g", t);
        } else if (!strcmp(cmd, "cancel")) s = fmi2CancelStep(c);
        else if (!strcmp(cmd, "derivatives")) {
            fmi2ValueReference vr = 0;
            int order = 1;
            double v = 0;
            s = fmi2SetRealInputDerivatives(c, &vr, 1, &order, &v);
        } else if (!strcmp(cmd, "free")) {
            if (saved) fmi2FreeFMUstate(c, &saved);
            fmi2FreeInstance(c);
            printf("free OK\n");
            fflush(stdout);
            c = NULL;
            break;
        } else {
            fprintf(stderr, "unknown command %s\n", cmd);
            return 2;
        }
        printf("%s %s%s\n", argv[i], name(s), extra);
        fflush(stdout);
    }
    if (c) {
        if (saved) fmi2FreeFMUstate(c, &saved);
        fmi2FreeInstance(c);
    }
    free(bytes);
    return 0;
}
