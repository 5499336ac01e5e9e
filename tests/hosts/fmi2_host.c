/* A minimal FMI 2.0 co-simulation host in C, for the tests: dlopen an unpacked FMU's
 * binary (RTLD_LOCAL, as C hosts do), run it with fixed inputs and print its outputs.
 *
 *   fmi2_host DIR IDENTIFIER GUID STEPS STEP_SIZE "vr=value,..." "vr,vr,..."
 *
 * prints "time,out1,out2,..." per communication point with %.17g, logs FMU messages to
 * stderr, and exits 0 only if every call returned fmi2OK (or fmi2Warning). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef int fmi2Status;
typedef int fmi2Boolean;
typedef unsigned int fmi2ValueReference;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, const char *, fmi2Status, const char *,
                   const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

static void logger(fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                   const char *category, const char *message, ...)
{
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %d %s] ", name, status, category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(name) name##_t name = (name##_t)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 3; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > 1) { \
    fprintf(stderr, "%s returned %d\n", #call, s_); return 4; } } while (0)

typedef fmi2Component (*fmi2Instantiate_t)(const char *, int, const char *, const char *,
                                           const fmi2CallbackFunctions *, fmi2Boolean,
                                           fmi2Boolean);
typedef fmi2Status (*fmi2SetupExperiment_t)(fmi2Component, fmi2Boolean, double, double,
                                            fmi2Boolean, double);
typedef fmi2Status (*fmi2EnterInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2ExitInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                    const double *);
typedef fmi2Status (*fmi2GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                    double *);
typedef fmi2Status (*fmi2DoStep_t)(fmi2Component, double, double, fmi2Boolean);
typedef fmi2Status (*fmi2Terminate_t)(fmi2Component);
typedef void (*fmi2FreeInstance_t)(fmi2Component);

static size_t parse(const char *text, fmi2ValueReference *vr, double *value, size_t max)
{
    size_t n = 0;
    char *copy = strdup(text), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok && n < max; tok = strtok_r(NULL, ",", &save)) {
        vr[n] = (fmi2ValueReference)strtoul(tok, NULL, 10);
        char *eq = strchr(tok, '=');
        if (value) value[n] = eq ? strtod(eq + 1, NULL) : 0.0;
        n++;
    }
    free(copy);
    return n;
}

int main(int argc, char **argv)
{
    if (argc != 8) {
        fprintf(stderr, "usage: %s DIR IDENTIFIER GUID STEPS STEP \"vr=v,...\" \"vr,...\"\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 3; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", 1 /* fmi2CoSimulation */, argv[3], uri,
                                      &callbacks, 0, 1);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 4; }
    int steps = atoi(argv[4]);
    double h = strtod(argv[5], NULL), t = 0.0;
    fmi2ValueReference in_vr[256], out_vr[256];
    double in_value[256], out_value[256];
    size_t n_in = parse(argv[6], in_vr, in_value, 256), n_out = parse(argv[7], out_vr, NULL, 256);

    CHECK(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    if (n_in) CHECK(fmi2SetReal(c, in_vr, n_in, in_value));
    CHECK(fmi2ExitInitializationMode(c));
    for (int k = 0; k <= steps; k++) {
        CHECK(fmi2GetReal(c, out_vr, n_out, out_value));
        printf("%.17g", t);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        printf("\n");
        if (k == steps) break;
        if (n_in) CHECK(fmi2SetReal(c, in_vr, n_in, in_value));
        CHECK(fmi2DoStep(c, t, h, 1));
        t = (k + 1) * h;
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);
    return 0;
}
