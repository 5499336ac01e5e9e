/* Two FMUs in one C host process, as a co-simulation tool holds them: load both
 * (dlopen RTLD_LOCAL), run each for a few steps, free both, unload both, exit.
 *
 *   two_fmu_host DIR1 IDENTIFIER1 GUID1 DIR2 IDENTIFIER2 GUID2
 *
 * Exit code 0 only if every call returned fmi2OK/fmi2Warning. With pythonfmu 0.7 left
 * to start and finalise Python itself, this host crashed at unload in 9 of 10 runs
 * (seen here); the tests run it with our helper. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger(void *env, const char *name, int status, const char *category,
                   const char *message, ...)
{
    if (status > 1) fprintf(stderr, "[%s %d] %s\n", name, status, message);
}

typedef fmi2Component (*instantiate_t)(const char *, int, const char *, const char *,
                                       const fmi2CallbackFunctions *, int, int);
typedef int (*call_t)(fmi2Component);
typedef int (*setup_t)(fmi2Component, int, double, double, int, double);
typedef int (*step_t)(fmi2Component, double, double, int);
typedef void (*free_t)(fmi2Component);

static int run(const char *dir, const char *id, const char *guid, void **lib_out)
{
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 3; }
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = ((instantiate_t)dlsym(lib, "fmi2Instantiate"))(id, 1, guid, uri,
                                                                      &callbacks, 0, 1);
    if (!c) return 4;
    int bad = ((setup_t)dlsym(lib, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0) > 1;
    bad |= ((call_t)dlsym(lib, "fmi2EnterInitializationMode"))(c) > 1;
    bad |= ((call_t)dlsym(lib, "fmi2ExitInitializationMode"))(c) > 1;
    for (int k = 0; k < 5; k++)
        bad |= ((step_t)dlsym(lib, "fmi2DoStep"))(c, k * 86400.0, 86400.0, 1) > 1;
    bad |= ((call_t)dlsym(lib, "fmi2Terminate"))(c) > 1;
    ((free_t)dlsym(lib, "fmi2FreeInstance"))(c);
    *lib_out = lib;
    return bad ? 5 : 0;
}

int main(int argc, char **argv)
{
    if (argc != 7) {
        fprintf(stderr, "usage: %s DIR1 ID1 GUID1 DIR2 ID2 GUID2\n", argv[0]);
        return 2;
    }
    void *first, *second;
    int rc = run(argv[1], argv[2], argv[3], &first);
    if (!rc) rc = run(argv[4], argv[5], argv[6], &second);
    if (rc) return rc;
    dlclose(first);
    dlclose(second);
    return 0;
}
