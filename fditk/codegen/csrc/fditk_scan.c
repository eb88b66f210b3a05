/* fditk_scan.c - the momentum residual's recursion (U) on many columns at once: the
 * regressor responses of the diagnosis (fditk.residuals.recursion.ColumnScan).
 *
 * Per column j (gain K_j, theta = 0 Euler, 1/2 trapezoid), from sample k-1 to k with
 * d = t_k - t_{k-1}:
 *   s_k = a s_{k-1} + u,   a = (1 - (1 - theta) d K_j) / (1 + theta d K_j),
 *   u   = d (A_{k-1} - theta H_{k-1} + theta H_k + K_j ((1 - theta) P_{k-1} + theta P_k))
 *         / (1 + theta d K_j),
 *   R_k = K_j (P_k - s_k).
 * The same recursion as the NumPy path (which solves it by blocks of cumulative products).
 * Arrays are row-major (n, m); prev_* hold the sample before t[0] (has_prev = 1) and s the
 * state there; without it the stretch starts the log (s_0 = P_0, R_0 = 0).  On return s
 * holds the state at the last sample.
 */

int fditk_scan_columns(int n, int m, const double *t, const double *K, double theta,
                       const double *P, const double *A, const double *H, int has_prev,
                       double t_prev, const double *P_prev, const double *A_prev,
                       const double *H_prev, double *s, double *R)
{
    int k, j;
    const double *p0, *a0, *h0;
    double t0, d;
    if (n <= 0) return 0;
    if (!has_prev) {
        for (j = 0; j < m; ++j) {
            s[j] = P[j];
            R[j] = 0.0;
        }
        k = 1;
        t0 = t[0];
        p0 = P; a0 = A; h0 = H;
    } else {
        k = 0;
        t0 = t_prev;
        p0 = P_prev; a0 = A_prev; h0 = H_prev;
    }
    for (; k < n; ++k) {
        const double *p1 = P + (long)k * m, *h1 = H + (long)k * m;
        double *r = R + (long)k * m;
        d = t[k] - t0;
        for (j = 0; j < m; ++j) {
            double dk = d * K[j];
            double den = 1.0 + theta * dk;
            double a = (1.0 - (1.0 - theta) * dk) / den;
            double u = d * (a0[j] - theta * h0[j] + theta * h1[j]
                            + K[j] * ((1.0 - theta) * p0[j] + theta * p1[j])) / den;
            s[j] = a * s[j] + u;
            r[j] = K[j] * (p1[j] - s[j]);
        }
        t0 = t[k];
        p0 = p1; a0 = A + (long)k * m; h0 = h1;
    }
    return 0;
}
