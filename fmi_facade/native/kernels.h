/* One communication step of each FMU as straight C: the same arithmetic as the numpy
 * model (plant_fmu/model.py, controller_fmu/law.py), which stays its definition and the
 * reference it is tested against (tests/kernels).
 *
 * Python sets up, C steps. The slave fills one of the structs below with pointers into
 * numpy arrays it keeps alive (plant_fmu/kernel.py, controller_fmu/kernel.py mirror
 * them with ctypes; change both together). Every field is 8 bytes wide, so the layout
 * has no padding on any 64-bit ABI. A step reads its inputs from `values` (the slave's
 * values by value reference), works aside, and commits the state and writes the outputs
 * only if every output it checks is finite: a refused step leaves everything as it was.
 *
 * Return codes: KERNEL_OK (committed), KERNEL_BAD_INPUT (an input is not finite: the
 * Python path names it), KERNEL_NOT_FINITE (the result would not be finite), and for the
 * plant KERNEL_OTHER_STEP (the factors are for another step size: Python refactorises).
 */
#ifndef COSIM_KERNELS_H
#define COSIM_KERNELS_H
#include <stdint.h>

#define KERNEL_OK 0
#define KERNEL_BAD_INPUT 1
#define KERNEL_NOT_FINITE 2
#define KERNEL_OTHER_STEP 3

/* which kernel a slave asks the layer to run in fmi2DoStep (cosim_outcome.kernel) */
#define KERNEL_NONE 0
#define KERNEL_PLANT 1
#define KERNEL_CONTROLLER 2

/* compressed sparse rows; the diagonal of a triangular factor is kept apart */
struct csr {
    int64_t n_rows;
    const int64_t *ptr, *ind;
    const double *val;
};

struct plant_kernel {
    int64_t n_nodes, n_wells, m_u, n_counted; /* n_counted: events, then each region's */
    int64_t n_substeps, n_triangles, steps;   /* steps: committed steps (for the tests) */
    double h, dt, drive_dt, gamma2_dt, gamma2, u_lower, u_upper;
    /* the step: (M + dt c K) u_new = M u + dt S Q, with Pr (M + dt c K) Pc = L U */
    struct csr M, S, L, U, of_u, of_R; /* of_u: y_u rows, then u_mean; of_R: R_mean, the
                                          counted region rows, then y_R */
    const double *L_diag, *U_diag, *gamma1, *triangle_area;
    const int64_t *perm_r, *perm_c, *triangles; /* triangles: (3, T), row-major */
    double *values;
    const int64_t *q_vr, *out_vr;
    double *u, *R, *counted; /* the state, written in place on commit */
    double *work; /* 6 n_nodes + n_counted + the outputs + n_wells */
    double *node_events; /* the state: int R dt at each node [events] */
};

struct controller_kernel {
    int64_t m, n, n_r, n_inputs, rate_limit, steps;
    double a1, a2, sigma_R_scale, Q_max; /* sigma_R_scale = gamma10 R*0 */
    const double *P, *W, *W_pinv, *minus_K1, *minus_K2; /* row-major (n, m) (n_r, n) (n, n_r) */
    /* the demand rows' wells, for the projection on separate rows (rows_ptr: n_r + 1) */
    const int64_t *rows_ptr, *rows_well;
    const double *rows_w, *rows_reach;
    double *values;
    const int64_t *input_vr, *y_vr, *r_vr, *D_vr, *ff_vr, *Q_vr, *sigma_vr, *nu_vr,
        *residual_vr, *limit_vr;
    /* the state: nu, the held sample (sigma, D, Q_ff) and flags [Q_ff given, limited] */
    double *nu, *sigma, *demand, *feedforward;
    int64_t *flags;
    double *work; /* 9 n + 4 m + 2 n_r */
};

int cosim_plant_step(struct plant_kernel *k, double h);
int cosim_controller_step(struct controller_kernel *k, double h);
#endif
