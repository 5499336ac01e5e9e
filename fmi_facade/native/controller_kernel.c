/* One communication step of the sampled super-twisting controller
 * (controller_fmu/law.py: SampledSuperTwisting.step, with the rate limits of
 * controller_fmu/saturation.py for demand rows that share no well), written with the
 * FMU's C layer. Rows that share wells take scipy's bounded least squares: those FMUs
 * step in Python (the slave does not offer this kernel).
 *
 *   nu+ = nu - H K2 ⌈sigma_k⌋^a2        (kept only if it does not push a limited held
 *                                        command further outside the box: anti-windup)
 *   Q*  = P (-K1 ⌈sigma_k+1⌋^a1 + nu+) + Q_ff + W^+ (D - W Q_ff),
 *   Q   = the projection of Q* onto {|Q_i| <= Q_max, W Q = D} (saturation.RowProjection).
 */
#include <math.h>
#include <string.h>

#include "kernels.h"

/* law.spow, with numpy's exact forms of x**1, x**0.5 and x**2 */
static double spow(double x, double p)
{
    if (p == 0.0)
        return x > 0 ? 1.0 : x < 0 ? -1.0 : x; /* np.sign: 0 stays 0, NaN stays NaN */
    double a = fabs(x);
    double y = p == 1.0 ? a : p == 0.5 ? sqrt(a) : p == 2.0 ? a * a : pow(a, p);
    return copysign(y, x);
}

/* a . x over n entries, summed in order */
static double dot(const double *a, const double *x, int64_t n)
{
    double s = 0.0;
    for (int64_t j = 0; j < n; j++)
        s += a[j] * x[j];
    return s;
}

/* y = A x, A row-major (rows, cols) */
static void matvec(const double *A, int64_t rows, int64_t cols, const double *x, double *y)
{
    for (int64_t i = 0; i < rows; i++)
        y[i] = dot(A + i * cols, x, cols);
}

/* law.SuperTwistingLaw.unconstrained into Q; tmp holds n_r values */
static void unconstrained(const struct controller_kernel *k, const double *sigma,
                          const double *nu, const double *D, const double *ff, double *f,
                          double *tmp, double *Q)
{
    for (int64_t i = 0; i < k->m; i++) {
        f[i] = k->minus_K1[i] * spow(sigma[i], k->a1);
        f[i] += nu[i];
    }
    matvec(k->P, k->n, k->m, f, Q);
    memcpy(tmp, D, k->n_r * sizeof(double));
    if (ff) {
        for (int64_t j = 0; j < k->n; j++)
            Q[j] += ff[j];
        for (int64_t r = 0; r < k->n_r; r++)
            tmp[r] = D[r] - dot(k->W + r * k->n, ff, k->n);
    }
    for (int64_t j = 0; j < k->n; j++)
        Q[j] += dot(k->W_pinv + j * k->n_r, tmp, k->n_r);
}

/* saturation.excess */
static double excess(const double *Q, int64_t n, double Q_max)
{
    double s = 0.0;
    for (int64_t j = 0; j < n; j++) {
        double o = fabs(Q[j]) - Q_max;
        o = o > 0.0 ? o : 0.0;
        s += o * o;
    }
    return sqrt(s);
}

static double clip(double x, double u) { return x < -u ? -u : x > u ? u : x; }

static void sort(double *a, int64_t n)
{
    for (int64_t i = 1; i < n; i++) {
        double v = a[i];
        int64_t j = i - 1;
        for (; j >= 0 && a[j] > v; j--)
            a[j + 1] = a[j];
        a[j + 1] = v;
    }
}

/* saturation.RowProjection on row r: Q[wells] from Q*[wells]; returns whether d was
 * reachable */
static int project_row(const struct controller_kernel *k, int64_t r, const double *Q_star,
                       double d, double *Q, double *kinks, double *phi)
{
    const int64_t *well = k->rows_well + k->rows_ptr[r];
    const double *w = k->rows_w + k->rows_ptr[r];
    const int64_t n_on = k->rows_ptr[r + 1] - k->rows_ptr[r], n_kinks = 2 * n_on;
    const double u = k->Q_max, reach = k->rows_reach[r];
    if (n_on == 0)
        return 1;
    int feasible = fabs(d) <= reach + 1e-12 * (reach + fabs(d));
    d = d < -reach ? -reach : d > reach ? reach : d;
    for (int64_t i = 0; i < n_on; i++) {
        kinks[i] = (u - Q_star[well[i]]) / w[i];
        kinks[n_on + i] = (-u - Q_star[well[i]]) / w[i];
    }
    sort(kinks, n_kinks);
    for (int64_t c = 0; c < n_kinks; c++) {
        double s = 0.0;
        for (int64_t i = 0; i < n_on; i++) {
            double x = kinks[c] * w[i];
            x += Q_star[well[i]];
            s += clip(x, u) * w[i];
        }
        phi[c] = s;
    }
    int64_t c = 0; /* phi[c - 1] < d <= phi[c] (searchsorted, left) */
    while (c < n_kinks && phi[c] < d)
        c++;
    double lam;
    if (c == 0) {
        lam = kinks[0];
    } else if (c == n_kinks) {
        lam = kinks[n_kinks - 1];
    } else {
        double lo = kinks[c - 1], hi = kinks[c];
        double slope = hi > lo ? (phi[c] - phi[c - 1]) / (hi - lo) : 0.0;
        lam = slope > 0 ? lo + (d - phi[c - 1]) / slope : hi;
    }
    for (int64_t i = 0; i < n_on; i++) {
        double x = lam * w[i];
        x += Q_star[well[i]];
        Q[well[i]] = clip(x, u);
    }
    return feasible;
}

/* law.SuperTwistingLaw.limit: Q from Q*; returns whether a bound changed the command */
static int limit(const struct controller_kernel *k, const double *Q_star, const double *D,
                 double *Q, double *kinks, double *phi)
{
    const int64_t n = k->n;
    memcpy(Q, Q_star, n * sizeof(double));
    if (!k->rate_limit || n == 0)
        return 0;
    double largest = Q_star[0], smallest = Q_star[0];
    for (int64_t j = 1; j < n; j++) {
        largest = fmax(largest, Q_star[j]);
        smallest = fmin(smallest, Q_star[j]);
    }
    if (fmax(largest, -smallest) <= k->Q_max)
        return 0;
    for (int64_t j = 0; j < n; j++)
        Q[j] = clip(Q_star[j], k->Q_max);
    for (int64_t r = 0; r < k->n_r; r++)
        project_row(k, r, Q_star, D[r], Q, kinks, phi);
    return 1;
}

int cosim_controller_step(struct controller_kernel *k, double h)
{
    const int64_t m = k->m, n = k->n, n_r = k->n_r;
    double *v = k->values;
    for (int64_t i = 0; i < k->n_inputs; i++)
        if (!isfinite(v[k->input_vr[i]]))
            return KERNEL_BAD_INPUT;
    double *Q_star = k->work, *Q = Q_star + n, *ff = Q + n, *held = ff + n, *delta_Q = held + n,
           *kinks = delta_Q + n, *phi = kinks + 2 * n, *f = phi + 2 * n, *delta = f + m,
           *nu = delta + m, *sigma = nu + m, *D = sigma + m, *tmp = D + n_r;
    /* the integrator, with the sample held from the last step */
    for (int64_t i = 0; i < m; i++) {
        delta[i] = k->minus_K2[i] * spow(k->sigma[i], k->a2);
        delta[i] *= h;
        nu[i] = k->nu[i] + delta[i];
    }
    if (k->flags[1]) { /* limited at the held sample: Q* is affine in nu */
        unconstrained(k, k->sigma, k->nu, k->demand, k->flags[0] ? k->feedforward : NULL, f,
                      tmp, held);
        double before = excess(held, n, k->Q_max);
        matvec(k->P, n, m, delta, delta_Q);
        for (int64_t j = 0; j < n; j++)
            delta_Q[j] += held[j];
        if (excess(delta_Q, n, k->Q_max) > before)
            memcpy(nu, k->nu, m * sizeof(double));
    }
    /* the new sample */
    for (int64_t i = 0; i < m; i++)
        sigma[i] = v[k->y_vr[i]] - v[k->r_vr[i]];
    sigma[m - 1] /= k->sigma_R_scale;
    for (int64_t r = 0; r < n_r; r++)
        D[r] = v[k->D_vr[r]];
    int64_t has_ff = 0;
    for (int64_t j = 0; j < n; j++) {
        ff[j] = v[k->ff_vr[j]];
        has_ff |= ff[j] != 0.0;
    }
    unconstrained(k, sigma, nu, D, has_ff ? ff : NULL, f, tmp, Q_star);
    int active = limit(k, Q_star, D, Q, kinks, phi);
    for (int64_t j = 0; j < n; j++)
        if (!isfinite(Q[j]))
            return KERNEL_NOT_FINITE;
    for (int64_t i = 0; i < m; i++)
        if (!isfinite(nu[i]))
            return KERNEL_NOT_FINITE;
    /* commit */
    memcpy(k->nu, nu, m * sizeof(double));
    memcpy(k->sigma, sigma, m * sizeof(double));
    memcpy(k->demand, D, n_r * sizeof(double));
    if (has_ff)
        memcpy(k->feedforward, ff, n * sizeof(double));
    k->flags[0] = has_ff;
    k->flags[1] = active;
    for (int64_t j = 0; j < n; j++)
        v[k->Q_vr[j]] = Q[j];
    for (int64_t i = 0; i < m; i++) {
        v[k->sigma_vr[i]] = sigma[i];
        v[k->nu_vr[i]] = nu[i];
    }
    for (int64_t r = 0; r < n_r; r++)
        v[k->residual_vr[r]] = dot(k->W + r * n, Q, n) - D[r];
    v[k->limit_vr[0]] = active ? 1.0 : 0.0;
    k->steps++;
    return KERNEL_OK;
}
