/* One communication step of the reservoir plant (plant_fmu/model.py: ReservoirModel.step
 * with the exact forms of plant_fmu/seismicity.py), written with the FMU's C layer.
 *
 * Per sub-step dt = h / n: the backward-Euler pressure update by the sparse triangular
 * solves of the LU factors Python made (Pr A Pc = L U, A = M + dt c K), then at every
 * node -g = gamma1 (u_new - u) - gamma2 R* dt, the exact logistic integral and update.
 * After the sub-steps the counted rows of the event integral, the output rows and the
 * pressure-limit outputs. The numpy model takes the cheap forms and repeats a step with
 * the exact ones where a result is not finite; a per-node branch costs nothing here, so
 * the kernel always takes the exact ones (they agree with the cheap ones to round-off
 * wherever those are finite).
 *
 * No dense product: the prototypes measured the solves with the existing factors
 * cheaper than the dense 252 x 252 map at level 0 (14.5 against 19.7 us), and they are the
 * only form that stays small at every mesh level. The loops below are dependency chains
 * (triangular solves) and sparse gathers with ordered sums, which no vector ISA speeds
 * up without reassociating them, so nothing is multiversioned: the arithmetic is the same
 * on every x86-64 machine (compiled with -ffp-contract=off, no -march).
 */
#include <math.h>
#include <string.h>
#include <float.h>

#include "kernels.h"

#define LARGE_G 30.0 /* plant_fmu.seismicity.LARGE_G */

/* row i of A times x, summed in index order (as scipy's CSR product sums it) */
static double row_dot(const struct csr *A, int64_t i, const double *x)
{
    double s = 0.0;
    for (int64_t p = A->ptr[i]; p < A->ptr[i + 1]; p++)
        s += A->val[p] * x[A->ind[p]];
    return s;
}

/* numpy's logaddexp */
static double log_add_exp(double a, double b)
{
    if (a == b)
        return a + M_LN2;
    double d = a - b;
    if (d > 0)
        return a + log1p(exp(-d));
    if (d <= 0)
        return b + log1p(exp(d));
    return d; /* NaN */
}

/* gamma2 int R dt over the sub-step (seismicity.logistic_integral, exact path) */
static double logistic_integral(double R0, double minus_g, double gamma2_dt)
{
    double y;
    if (minus_g == 0.0) {
        y = R0 * gamma2_dt;
    } else {
        y = expm1(-minus_g);
        y /= minus_g;
        y *= R0;
        y *= -gamma2_dt;
    }
    y = log1p(y);
    if (minus_g < -LARGE_G) {
        double g = -minus_g;
        double log_ratio = log(R0) + log(gamma2_dt) + log(-expm1(-g)) - log(g);
        y = g + log_add_exp(-g, log_ratio);
    }
    return y;
}

/* R after the sub-step (seismicity.logistic_update, exact path) */
static double logistic_update(double R0, double minus_g, double gamma2_dt)
{
    double em1 = expm1(minus_g);
    double denominator = R0 * gamma2_dt;
    if (minus_g == 0.0) {
        denominator = R0 * gamma2_dt;
    } else {
        denominator *= em1;
        denominator /= minus_g;
    }
    em1 += 1.0;
    denominator += em1;
    double R = R0 / denominator;
    return R >= DBL_MIN || R != R ? R : DBL_MIN; /* np.maximum(R, tiny): NaN stays NaN */
}

/* model.p1_area_below: the area where the P1 field (corners sign * u) is below level */
static double area_below(const struct plant_kernel *k, const double *u, double sign,
                         double level)
{
    const int64_t T = k->n_triangles;
    double total = 0.0;
    for (int64_t t = 0; t < T; t++) {
        double a = sign * u[k->triangles[t]], b = sign * u[k->triangles[T + t]],
               c = sign * u[k->triangles[2 * T + t]];
        double lo = fmin(a, b), hi = fmax(a, b);
        double u1 = fmin(lo, c), u2 = fmax(lo, fmin(hi, c)), u3 = fmax(hi, c);
        double share;
        if (level <= u1)
            share = 0.0;
        else if (level <= u2)
            share = (level - u1) * (level - u1) / ((u2 - u1) * (u3 - u1));
        else if (level < u3)
            share = 1.0 - (u3 - level) * (u3 - level) / ((u3 - u1) * (u3 - u2));
        else
            share = 1.0;
        total += k->triangle_area[t] * share;
    }
    return total;
}

/* u_next = A^-1 (M u + forcing) with the factors: y = Pr b, L U w = y, u_next = Pc w */
static void diffusion_step(const struct plant_kernel *k, const double *u, const double *forcing,
                           double *y, double *u_next)
{
    const int64_t N = k->n_nodes;
    for (int64_t i = 0; i < N; i++)
        y[k->perm_r[i]] = row_dot(&k->M, i, u) + forcing[i];
    for (int64_t i = 0; i < N; i++) {
        double s = y[i];
        for (int64_t p = k->L.ptr[i]; p < k->L.ptr[i + 1]; p++)
            s -= k->L.val[p] * y[k->L.ind[p]];
        y[i] = s / k->L_diag[i];
    }
    for (int64_t i = N - 1; i >= 0; i--) {
        double s = y[i];
        for (int64_t p = k->U.ptr[i]; p < k->U.ptr[i + 1]; p++)
            s -= k->U.val[p] * y[k->U.ind[p]];
        y[i] = s / k->U_diag[i];
    }
    for (int64_t i = 0; i < N; i++)
        u_next[i] = y[k->perm_c[i]];
}

/* The outputs of the state (u, R, counted) into out: model._assemble; 0 if one that
 * the step checks is not finite. */
static int outputs(const struct plant_kernel *k, const double *u, const double *R,
                   const double *counted, double *out)
{
    const int64_t N = k->n_nodes, m_u = k->m_u, n_counted = k->n_counted;
    for (int64_t r = 0; r < m_u; r++)
        out[r] = row_dot(&k->of_u, r, u);
    out[m_u] = row_dot(&k->of_R, n_counted, R);
    out[m_u + 1] = row_dot(&k->of_u, m_u, u);
    out[m_u + 2] = row_dot(&k->of_R, 0, R);
    memcpy(out + m_u + 3, counted, n_counted * sizeof(double));
    if (!(isfinite(out[m_u + 1]) && isfinite(out[m_u + 2]) && isfinite(out[m_u + 3])))
        return 0;
    const int64_t lim = m_u + 3 + n_counted;
    double u_min = u[0], u_max = u[0];
    for (int64_t i = 1; i < N; i++) {
        u_min = fmin(u_min, u[i]);
        u_max = fmax(u_max, u[i]);
    }
    out[lim] = u_min;
    out[lim + 1] = u_max;
    out[lim + 2] = u_min >= k->u_lower ? 0.0 : area_below(k, u, 1.0, k->u_lower);
    out[lim + 3] = u_max <= k->u_upper ? 0.0 : area_below(k, u, -1.0, -k->u_upper);
    return 1;
}

/* h = 0: only the outputs of the state in the buffers, written to values (after Python
 * installed a state), whether finite or not. */
int cosim_plant_step(struct plant_kernel *k, double h)
{
    const int64_t N = k->n_nodes, n_counted = k->n_counted;
    const int64_t n_out = k->m_u + 3 + n_counted + 4;
    double *ua = k->work, *ub = ua + N, *y = ub + N, *integral = y + N,
           *R_new = integral + N, *forcing = R_new + N, *counted = forcing + N,
           *out = counted + n_counted, *Q = out + n_out;
    if (h == 0.0) {
        outputs(k, k->u, k->R, k->counted, out);
        for (int64_t i = 0; i < n_out; i++)
            k->values[k->out_vr[i]] = out[i];
        return KERNEL_OK;
    }
    if (h != k->h)
        return KERNEL_OTHER_STEP;
    for (int64_t j = 0; j < k->n_wells; j++) {
        Q[j] = k->values[k->q_vr[j]];
        if (!isfinite(Q[j]))
            return KERNEL_BAD_INPUT;
    }
    for (int64_t i = 0; i < N; i++) {
        forcing[i] = k->dt * row_dot(&k->S, i, Q);
        integral[i] = 0.0;
    }
    const double *u = k->u, *R = k->R;
    double *u_next = ua;
    for (int64_t step = 0; step < k->n_substeps; step++) {
        diffusion_step(k, u, forcing, y, u_next);
        for (int64_t i = 0; i < N; i++) {
            double minus_g = (u_next[i] - u[i]) * k->gamma1[i];
            minus_g -= k->drive_dt;
            integral[i] += logistic_integral(R[i], minus_g, k->gamma2_dt);
            R_new[i] = logistic_update(R[i], minus_g, k->gamma2_dt);
        }
        R = R_new;
        u = u_next;
        u_next = u_next == ua ? ub : ua;
    }
    for (int64_t r = 0; r < n_counted; r++)
        counted[r] = k->counted[r] + row_dot(&k->of_R, r, integral) / k->gamma2;
    if (!outputs(k, u, R, counted, out))
        return KERNEL_NOT_FINITE;
    /* commit */
    memcpy(k->u, u, N * sizeof(double));
    memcpy(k->R, R, N * sizeof(double));
    memcpy(k->counted, counted, n_counted * sizeof(double));
    for (int64_t i = 0; i < N; i++) /* integral / gamma2 + node_events, as the model sums */
        k->node_events[i] = integral[i] / k->gamma2 + k->node_events[i];
    for (int64_t i = 0; i < n_out; i++)
        k->values[k->out_vr[i]] = out[i];
    k->steps++;
    return KERNEL_OK;
}
