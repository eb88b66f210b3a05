/* fditk_rbf.c - the adaptive RBF identifier of the soft-trunk paper (eq. 6) with the
 * running integrals for its time-averaged weights (eq. 7).
 *
 * Same numbers as fditk.rbf.identifier_step (the CasADi graph) and the NumPy path:
 *   S     = s_0 (x) s_1 (x) ... , s_d[j] = exp(-((z_sel[d] - c_dj) / eta_d)^2)
 *   Phi   = [1; v] (x) S              (row r = j N + i of W belongs to input block j)
 *   zhat+ = phi zhat + (1 - phi) z + (1 - phi) / a W' Phi,   phi = exp(-a dt)
 *   W+    = (1 - dt Gamma sigma) W - dt Gamma Phi (zhat+ - z+)'
 * (the weights move with the error the step just made, e = zhat+ - z+: the semi-implicit
 * form of (6), stable for dt^2 Gamma |Phi|^2 < 2 where explicit Euler is not)
 *   A    += w dt W+ ,  Ah += wh dt W+
 * Arrays are row-major: Z (n, p), V (n, m), W, A, Ah (N (1 + m), p).
 */
#include <math.h>
#include <string.h>

int fditk_rbf_identify(int d, const int *nc, const int *sel, const double *centers,
                       const double *eta,
                       int p, int m, double a, double g1, double g2, double gs1, double gs2,
                       int n, const double *t, const double *Z, const double *V,
                       const double *w, const double *wh,
                       double *W, double *A, double *Ah, double *zhat, double *work)
{
    int N = 1, k, i, j, r, c, dd, off;
    for (dd = 0; dd < d; ++dd) N *= nc[dd];
    double *S = work;              /* N */
    double *s1 = work + N;         /* max nc */
    double model[64], e[64];
    if (p > 64) return -1;
    for (k = 0; k + 1 < n; ++k) {
        double dt = t[k + 1] - t[k];
        const double *z = Z + (long)k * p, *v = V + (long)k * m;
        int len = 1;
        S[0] = 1.0;
        off = 0;
        for (dd = 0; dd < d; ++dd) {
            for (j = 0; j < nc[dd]; ++j) {
                double q = (z[sel[dd]] - centers[off + j]) / eta[dd];
                s1[j] = exp(-q * q);
            }
            for (i = len - 1; i >= 0; --i) {
                double si = S[i];
                for (j = nc[dd] - 1; j >= 0; --j) S[i * nc[dd] + j] = si * s1[j];
            }
            len *= nc[dd];
            off += nc[dd];
        }
        for (c = 0; c < p; ++c) model[c] = 0.0;
        for (j = 0; j <= m; ++j) {
            double vj = j == 0 ? 1.0 : v[j - 1];
            for (i = 0; i < N; ++i) {
                double ph = vj * S[i];
                const double *Wr = W + ((long)j * N + i) * p;
                for (c = 0; c < p; ++c) model[c] += ph * Wr[c];
            }
        }
        double phi = exp(-a * dt), gain = (1.0 - phi) / a;
        const double *zn = Z + (long)(k + 1) * p;
        for (c = 0; c < p; ++c) {
            zhat[c] = phi * zhat[c] + (1.0 - phi) * z[c] + gain * model[c];
            e[c] = zhat[c] - zn[c];
        }
        double wk = w[k] * dt, whk = wh[k] * dt;
        for (j = 0; j <= m; ++j) {
            double vj = j == 0 ? 1.0 : v[j - 1];
            double g = j == 0 ? g1 : g2, decay = 1.0 - dt * (j == 0 ? gs1 : gs2);
            for (i = 0; i < N; ++i) {
                double ph = dt * g * vj * S[i];
                r = j * N + i;
                double *Wr = W + (long)r * p, *Ar = A + (long)r * p, *Hr = Ah + (long)r * p;
                for (c = 0; c < p; ++c) {
                    Wr[c] = decay * Wr[c] - ph * e[c];
                }
                if (wk != 0.0) for (c = 0; c < p; ++c) Ar[c] += wk * Wr[c];
                if (whk != 0.0) for (c = 0; c < p; ++c) Hr[c] += whk * Wr[c];
            }
        }
    }
    return 0;
}
