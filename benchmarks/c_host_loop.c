/* The closed loop of scenario 1's law in a C host, as a co-simulation tool runs it: both
 * FMUs loaded (dlopen RTLD_LOCAL), the plant's region outputs into the controller, its
 * well rates back, constant references and demand, STEPS steps of H. Prints the wall
 * and thread CPU time a step of the loop (instantiation and initialisation excluded).
 *
 *   c_host_loop STEPS H PLANT_DIR PLANT_GUID CONTROLLER_DIR CONTROLLER_GUID \
 *               Q_IN Y_OUT Y_IN R_IN D_IN Q_OUT
 *
 * The last six are the first value references of the plant's Q[1..29] and y_u[1]..y_R[1]
 * (6 consecutive), of the controller's y_u[1]..y_R[1], r_u[1]..r_R[1], D[1] and Q[1..29];
 * benchmarks/native_step.py checks that each group is consecutive and passes them. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef void *fmi2Component;
typedef unsigned int vr_t;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} callbacks_t;

static void logger(void *env, const char *name, int status, const char *category,
                   const char *message, ...)
{
    if (status > 1)
        fprintf(stderr, "[%s %d] %s\n", name, status, message);
}

typedef struct {
    fmi2Component c;
    int (*setup)(fmi2Component, int, double, double, int, double);
    int (*enter)(fmi2Component), (*exit_)(fmi2Component), (*terminate)(fmi2Component);
    int (*step)(fmi2Component, double, double, int);
    int (*get)(fmi2Component, const vr_t *, size_t, double *);
    int (*set)(fmi2Component, const vr_t *, size_t, const double *);
    void (*free_)(fmi2Component);
} fmu_t;

static callbacks_t cb = {logger, calloc, free, NULL, NULL};

static int load(fmu_t *f, const char *dir, const char *id, const char *guid)
{
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        return 1;
    }
    fmi2Component (*inst)(const char *, int, const char *, const char *, const callbacks_t *,
                          int, int) = dlsym(lib, "fmi2Instantiate");
    f->setup = dlsym(lib, "fmi2SetupExperiment");
    f->enter = dlsym(lib, "fmi2EnterInitializationMode");
    f->exit_ = dlsym(lib, "fmi2ExitInitializationMode");
    f->terminate = dlsym(lib, "fmi2Terminate");
    f->step = dlsym(lib, "fmi2DoStep");
    f->get = dlsym(lib, "fmi2GetReal");
    f->set = dlsym(lib, "fmi2SetReal");
    f->free_ = dlsym(lib, "fmi2FreeInstance");
    f->c = inst(id, 1, guid, uri, &cb, 0, 0);
    return f->c == NULL;
}

static double seconds(clockid_t clock)
{
    struct timespec t;
    clock_gettime(clock, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

#define CHECK(x) do { if ((x) > 1) { fprintf(stderr, "failed: %s\n", #x); return 1; } } while (0)

int main(int argc, char **argv)
{
    if (argc != 13) {
        fprintf(stderr, "usage: see the top of c_host_loop.c\n");
        return 2;
    }
    long steps = atol(argv[1]);
    double H = atof(argv[2]);
    fmu_t plant, ctrl;
    if (load(&plant, argv[3], "ReservoirPlant", argv[4]) ||
        load(&ctrl, argv[5], "SuperTwistingController", argv[6]))
        return 1;
    vr_t q_in[29], y_out[6], y_in[6], r_in[6], d_in[1], q_out[29];
    for (int i = 0; i < 29; i++) {
        q_in[i] = atoi(argv[7]) + i;
        q_out[i] = atoi(argv[12]) + i;
    }
    for (int i = 0; i < 6; i++) {
        y_out[i] = atoi(argv[8]) + i;
        y_in[i] = atoi(argv[9]) + i;
        r_in[i] = atoi(argv[10]) + i;
    }
    d_in[0] = atoi(argv[11]);
    double y[6], r[6], Q[29], D = -1.5;
    fmu_t *both[2] = {&plant, &ctrl};
    for (int k = 0; k < 2; k++) {
        CHECK(both[k]->setup(both[k]->c, 0, 0.0, 0.0, 0, 0.0));
        CHECK(both[k]->enter(both[k]->c));
    }
    CHECK(plant.exit_(plant.c));
    CHECK(plant.get(plant.c, y_out, 6, y));
    for (int i = 0; i < 6; i++)
        r[i] = i < 5 ? y[i] - 1e5 : y[i];  /* references just below the start */
    CHECK(ctrl.set(ctrl.c, y_in, 6, y));
    CHECK(ctrl.set(ctrl.c, r_in, 6, r));
    CHECK(ctrl.set(ctrl.c, d_in, 1, &D));
    CHECK(ctrl.exit_(ctrl.c));
    CHECK(ctrl.get(ctrl.c, q_out, 29, Q));
    double wall = seconds(CLOCK_MONOTONIC), cpu = seconds(CLOCK_THREAD_CPUTIME_ID);
    for (long k = 0; k < steps; k++) {
        double t = k * H;
        CHECK(plant.set(plant.c, q_in, 29, Q));
        CHECK(plant.step(plant.c, t, H, 1));
        CHECK(plant.get(plant.c, y_out, 6, y));
        CHECK(ctrl.set(ctrl.c, y_in, 6, y));
        CHECK(ctrl.step(ctrl.c, t, H, 1));
        CHECK(ctrl.get(ctrl.c, q_out, 29, Q));
    }
    wall = seconds(CLOCK_MONOTONIC) - wall;
    cpu = seconds(CLOCK_THREAD_CPUTIME_ID) - cpu;
    printf("%.3f %.3f %.17g\n", 1e6 * wall / steps, 1e6 * cpu / steps, y[5]);
    for (int k = 0; k < 2; k++) {
        both[k]->terminate(both[k]->c);
        both[k]->free_(both[k]->c);
    }
    return 0;
}
