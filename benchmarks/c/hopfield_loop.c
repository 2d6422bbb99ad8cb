/* The Hopfield estimator's replay loop for one output (m = 1) in plain C.
 *
 * Same maths, same order of floating-point operations as
 * hopfield_id.estimators._kernels.hopfield_step (m == 1 branch) driven by
 * hopfield_id.estimators._engine.run: for every sample, read the estimate out,
 * store it and its prediction error, then take exponential Rosenbrock-Euler
 * sub-steps of the network: at least `substeps`, refined so that no sub-step moves a
 * tanh argument mu_j / beta by more than `step_tolerance` (capped at `max_substeps`).
 * The benchmark compiles this file with `cc -O2` and calls `hopfield_run` through ctypes, so both sides are timed on the
 * same arrays in the same process.
 */
#include <math.h>
#include <stddef.h>

static double phi_gain(double lam, double h)
{
    double x = h * lam;
    if (x < 1e-8)
        return h * (1.0 - 0.5 * x);
    return -expm1(-x) / lam;
}

/* tanh through expm1, as in hopfield_id.estimators._kernels.fast_tanh. */
static double fast_tanh(double u)
{
    if (u > 20.0)
        return 1.0;
    if (u < -20.0)
        return -1.0;
    double e = expm1(2.0 * u);
    return e / (e + 2.0);
}

/* Returns -1 on success, else the index of the sample whose step went non-finite. */
long hopfield_run(long N, long n, const double *hp, double *z, const double *A,
                  const double *y, const double *dts, double *thetas, double *errors)
{
    const double beta = hp[0];
    const double inv_beta = 1.0 / beta;
    const long nmin = (long)hp[1];
    const double *c = hp + 2;
    const double *d = hp + 2 + n;
    const double *lower = hp + 2 + 2 * n; /* hp = [beta, nmin, c, d, lower, upper, tol, nmax] */
    const double *upper = hp + 2 + 3 * n;
    const double tol = hp[2 + 4 * n];  /* ..., step_tolerance, max_substeps] */
    const double nmax = hp[3 + 4 * n];
    for (long k = 0; k < N; ++k) {
        const double *a = A + k * n;
        double *theta = thetas + k * n;
        double acc = -y[k];
        for (long j = 0; j < n; ++j) {
            double th = c[j] + d[j] * fast_tanh(z[j] * inv_beta);
            theta[j] = fmin(fmax(th, lower[j]), upper[j]);
            acc += a[j] * theta[j];
        }
        errors[k] = acc;
        int finite = isfinite(y[k]);
        for (long j = 0; j < n; ++j)
            finite &= isfinite(a[j]);
        if (!finite)
            return k;
        /* First sub-step's sums at the current state; they also decide the count. */
        double e0 = -y[k];
        double g = 0.0;
        double amax = 0.0;
        for (long j = 0; j < n; ++j) {
            double s = fast_tanh(z[j] * inv_beta);
            double ad = a[j] * d[j];
            g += ad * ad * (1.0 - s * s);
            e0 += a[j] * (c[j] + d[j] * s);
            amax = fmax(amax, fabs(ad));
        }
        long nsub = nmin;
        double hs = dts[k] / (double)nmin;
        double phi = phi_gain(g * inv_beta, hs);
        double r = amax * phi * fabs(e0) * inv_beta;
        if (r > tol) {
            double want = ceil((double)nmin * r / tol);
            nsub = (long)fmin(want, nmax);
            if (nsub != nmin) {
                hs = dts[k] / (double)nsub;
                phi = phi_gain(g * inv_beta, hs);
            }
        }
        for (long s_ = 0; s_ < nsub; ++s_) {
            if (s_ > 0) {
                e0 = -y[k];
                g = 0.0;
                for (long j = 0; j < n; ++j) {
                    double s = fast_tanh(z[j] * inv_beta);
                    double ad = a[j] * d[j];
                    g += ad * ad * (1.0 - s * s);
                    e0 += a[j] * (c[j] + d[j] * s);
                }
                phi = phi_gain(g * inv_beta, hs);
            }
            double xi0 = phi * e0;
            for (long j = 0; j < n; ++j)
                z[j] -= d[j] * a[j] * xi0;
        }
        for (long j = 0; j < n; ++j)
            if (!isfinite(z[j]))
                return k;
    }
    return -1;
}
