/* fditk generalized-momentum residual driver.
 *
 * Uses the CasADi-generated function FDITK_INGREDIENTS(q, dq, tau) -> (p, a, h),
 * with p the generalized momentum, a = tau + effect forces - beta(q, dq), so
 * that dp/dt = a + tau_ext, and h = a at tau = 0 (the state-dependent part).
 * The residual r estimates tau_ext:
 *
 *   euler (default):  r_k = K (p_k - s_k),  s_{k+1} = s_k + dt_k (a_k + r_k),  s_0 = p_0
 *   trapezoid:        s_{k+1} = s_k + dt_k ((a_k - h_k) + (h_k + h_{k+1})/2 + (r_k + r_{k+1})/2)
 *                     (torque held over the step as a zero-order hold, the rest trapezoidal)
 *
 * Arrays are row-major (n_samples, FDITK_NV); K is diagonal (FDITK_NV gains).
 * FDITK_INGREDIENTS, FDITK_NV and the *_work names are defined by the includer.
 */
#include <stdlib.h>
#include <string.h>
#include "fditk_residual.h"

#define FDITK_CAT_(a, b) a##b
#define FDITK_CAT(a, b) FDITK_CAT_(a, b)
#define FDITK_WORK FDITK_CAT(FDITK_INGREDIENTS, _work)

struct fditk_work {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
};

static int fditk_work_init(struct fditk_work *wk) {
  FDITK_WORK(&wk->sz_arg, &wk->sz_res, &wk->sz_iw, &wk->sz_w);
  if (wk->sz_arg < 3) wk->sz_arg = 3;
  if (wk->sz_res < 3) wk->sz_res = 3;
  wk->arg = (const casadi_real **)malloc(sizeof(casadi_real *) * wk->sz_arg);
  wk->res = (casadi_real **)malloc(sizeof(casadi_real *) * wk->sz_res);
  wk->iw = (casadi_int *)malloc(sizeof(casadi_int) * (wk->sz_iw + 1));
  wk->w = (casadi_real *)malloc(sizeof(casadi_real) * (wk->sz_w + 1));
  return (wk->arg && wk->res && wk->iw && wk->w) ? 0 : -1;
}

static void fditk_work_free(struct fditk_work *wk) {
  free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
}

static int fditk_eval(struct fditk_work *wk, const casadi_real *q, const casadi_real *dq,
                      const casadi_real *tau, casadi_real *p, casadi_real *a,
                      casadi_real *h) {
  wk->arg[0] = q; wk->arg[1] = dq; wk->arg[2] = tau;
  wk->res[0] = p; wk->res[1] = a; wk->res[2] = h;
  return FDITK_INGREDIENTS(wk->arg, wk->res, wk->iw, wk->w, 0);
}

int fditk_ingredients_batch(const double *q, const double *dq, const double *tau, long n,
                            double *p, double *a, double *h) {
  struct fditk_work wk;
  long k;
  int ret = 0;
  if (fditk_work_init(&wk)) return -1;
  for (k = 0; k < n && !ret; ++k) {
    long o = k * FDITK_NV;
    ret = fditk_eval(&wk, q + o, dq + o, tau + o, p + o, a + o, h + o);
  }
  fditk_work_free(&wk);
  return ret;
}

int fditk_residual_batch(const double *t, const double *q, const double *dq, const double *tau,
                         long n, const double *K, int method, const double *s0, double *r) {
  struct fditk_work wk;
  double s[FDITK_NV], p[FDITK_NV], a[FDITK_NV], h[FDITK_NV];
  double pn[FDITK_NV], an[FDITK_NV], hn[FDITK_NV];
  long k;
  int i, ret = 0;
  if (n <= 0) return 0;
  if (fditk_work_init(&wk)) return -1;
  ret = fditk_eval(&wk, q, dq, tau, p, a, h);
  for (i = 0; i < FDITK_NV; ++i) {
    s[i] = s0 ? s0[i] : p[i];
    r[i] = K[i] * (p[i] - s[i]);
  }
  for (k = 1; k < n && !ret; ++k) {
    long o = k * FDITK_NV;
    double dt = t[k] - t[k - 1];
    ret = fditk_eval(&wk, q + o, dq + o, tau + o, pn, an, hn);
    for (i = 0; i < FDITK_NV; ++i) {
      double rp = r[o - FDITK_NV + i];
      if (method == 1) {
        s[i] = (s[i] + dt * (a[i] - 0.5 * h[i] + 0.5 * hn[i] + 0.5 * rp + 0.5 * K[i] * pn[i]))
               / (1.0 + 0.5 * dt * K[i]);
      } else {
        s[i] += dt * (a[i] + rp);
      }
      r[o + i] = K[i] * (pn[i] - s[i]);
      p[i] = pn[i];
      a[i] = an[i];
      h[i] = hn[i];
    }
  }
  fditk_work_free(&wk);
  return ret;
}

int fditk_residual_init(fditk_residual_state *st, const double *K) {
  struct fditk_work *wk;
  memset(st, 0, sizeof(*st));
  memcpy(st->K, K, sizeof(double) * FDITK_NV);
  wk = (struct fditk_work *)malloc(sizeof(struct fditk_work));
  if (!wk || fditk_work_init(wk)) return -1;
  st->work = wk;
  return 0;
}

void fditk_residual_free(fditk_residual_state *st) {
  if (st->work) {
    fditk_work_free((struct fditk_work *)st->work);
    free(st->work);
    st->work = NULL;
  }
}

int fditk_residual_step(fditk_residual_state *st, double t, const double *q, const double *dq,
                        const double *tau, double *r) {
  double p[FDITK_NV], a[FDITK_NV], h[FDITK_NV];
  int i, ret;
  if (!st->work) return -1;
  ret = fditk_eval((struct fditk_work *)st->work, q, dq, tau, p, a, h);
  if (ret) return ret;
  for (i = 0; i < FDITK_NV; ++i) {
    if (!st->started) st->s[i] = p[i];
    else st->s[i] += (t - st->t) * st->u[i];
    r[i] = st->K[i] * (p[i] - st->s[i]);
    st->u[i] = a[i] + r[i];
  }
  st->t = t;
  st->started = 1;
  return 0;
}
