/* fditk generalized-momentum residual driver.
 *
 * Uses two CasADi-generated functions (names defined by fditk_config.h):
 *   FDITK_INGREDIENTS(q, dq, tau) -> (p, a, h): momentum, drift (dp/dt = a + tau_ext)
 *     and the drift at zero torque;
 *   FDITK_STEP(q, dq, tau, s, u, dt, K, theta, started) -> (r, s_next, u_next): one step
 *     of the residual recursion (fditk.residuals.recursion.update), the only place the
 *     recursion is written; with started = 0 the residual starts at r = 0 (s = p).
 * The online API calls FDITK_STEP once per sample; the batch API is that loop.
 * Arrays are row-major (n_samples, FDITK_NV); K is diagonal (FDITK_NV gains).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fditk_residual.h"

#define FDITK_CAT_(a, b) a##b
#define FDITK_CAT(a, b) FDITK_CAT_(a, b)

struct fditk_work {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
};

static int fditk_work_init(struct fditk_work *wk) {
  casadi_int a2, r2, i2, w2;
  FDITK_CAT(FDITK_INGREDIENTS, _work)(&wk->sz_arg, &wk->sz_res, &wk->sz_iw, &wk->sz_w);
  FDITK_CAT(FDITK_STEP, _work)(&a2, &r2, &i2, &w2);
  if (a2 > wk->sz_arg) wk->sz_arg = a2;
  if (r2 > wk->sz_res) wk->sz_res = r2;
  if (i2 > wk->sz_iw) wk->sz_iw = i2;
  if (w2 > wk->sz_w) wk->sz_w = w2;
  if (wk->sz_arg < 9) wk->sz_arg = 9;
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

int fditk_ingredients_batch(const double *q, const double *dq, const double *tau, long n,
                            double *p, double *a, double *h) {
  struct fditk_work wk;
  long k;
  int ret = 0;
  if (fditk_work_init(&wk)) return -1;
  for (k = 0; k < n && !ret; ++k) {
    long o = k * FDITK_NV;
    wk.arg[0] = q + o; wk.arg[1] = dq + o; wk.arg[2] = tau + o;
    wk.res[0] = p + o; wk.res[1] = a + o; wk.res[2] = h + o;
    ret = FDITK_INGREDIENTS(wk.arg, wk.res, wk.iw, wk.w, 0);
  }
  fditk_work_free(&wk);
  return ret;
}

int fditk_residual_init(fditk_residual_state *st, const double *K, int method) {
  struct fditk_work *wk;
  int i;
  memset(st, 0, sizeof(*st));
  if (method != FDITK_EULER && method != FDITK_TRAPEZOID) return FDITK_ERR_METHOD;
  for (i = 0; i < FDITK_NV; ++i)
    if (!(isfinite(K[i]) && K[i] > 0)) return FDITK_ERR_GAIN;
  memcpy(st->K, K, sizeof(double) * FDITK_NV);
  st->theta = method == FDITK_TRAPEZOID ? 0.5 : 0.0;
  wk = (struct fditk_work *)malloc(sizeof(struct fditk_work));
  if (!wk) return FDITK_ERR_MEMORY;
  if (fditk_work_init(wk)) {
    fditk_work_free(wk);
    free(wk);
    return FDITK_ERR_MEMORY;
  }
  st->work = wk;
  return FDITK_OK;
}

void fditk_residual_reset(fditk_residual_state *st) {
  st->started = 0;
}

int fditk_residual_start(fditk_residual_state *st, const double *s0) {
  int i;
  for (i = 0; i < FDITK_NV; ++i)
    if (!isfinite(s0[i])) return FDITK_ERR_NONFINITE;
  memcpy(st->s, s0, sizeof(st->s));
  memset(st->u, 0, sizeof(st->u));
  st->started = 2;
  return FDITK_OK;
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
  struct fditk_work *wk = (struct fditk_work *)st->work;
  double r_new[FDITK_NV], s_next[FDITK_NV], u_next[FDITK_NV];
  double dt = 0.0, started = st->started ? 1.0 : 0.0, kmax = 0.0;
  int i, ret;
  if (!wk) return FDITK_ERR_MEMORY;
  /* refuse a bad sample before anything changes */
  if (!isfinite(t)) return FDITK_ERR_NONFINITE;
  for (i = 0; i < FDITK_NV; ++i)
    if (!(isfinite(q[i]) && isfinite(dq[i]) && isfinite(tau[i]))) return FDITK_ERR_NONFINITE;
  if (st->started == 1) {
    if (!(t > st->t)) return FDITK_ERR_TIME;
    dt = t - st->t;
    for (i = 0; i < FDITK_NV; ++i)
      if (st->K[i] > kmax) kmax = st->K[i];
    if (kmax * dt >= 2.0) return FDITK_ERR_GAIN_STEP;
  }
  wk->arg[0] = q; wk->arg[1] = dq; wk->arg[2] = tau;
  wk->arg[3] = st->s; wk->arg[4] = st->u; wk->arg[5] = &dt;
  wk->arg[6] = st->K; wk->arg[7] = &st->theta; wk->arg[8] = &started;
  wk->res[0] = r_new; wk->res[1] = s_next; wk->res[2] = u_next;
  ret = FDITK_STEP(wk->arg, wk->res, wk->iw, wk->w, 0);
  if (ret) return ret;
  for (i = 0; i < FDITK_NV; ++i) {
    if (!(isfinite(r_new[i]) && isfinite(s_next[i]) && isfinite(u_next[i]))) {
      for (i = 0; i < FDITK_NV; ++i) r[i] = NAN;
      return FDITK_ERR_OVERFLOW;
    }
  }
  memcpy(r, r_new, sizeof(r_new));
  memcpy(st->s, s_next, sizeof(s_next));
  memcpy(st->u, u_next, sizeof(u_next));
  st->t = t;
  st->started = 1;
  return FDITK_OK;
}

int fditk_residual_batch(const double *t, const double *q, const double *dq, const double *tau,
                         long n, const double *K, int method, const double *s0, double *r) {
  fditk_residual_state st;
  long k;
  int ret;
  if (n <= 0) return FDITK_OK;
  ret = fditk_residual_init(&st, K, method);
  if (!ret && s0) ret = fditk_residual_start(&st, s0);   /* a step of dt = 0 keeps s0 */
  for (k = 0; k < n && !ret; ++k) {
    long o = k * FDITK_NV;
    ret = fditk_residual_step(&st, t[k], q + o, dq + o, tau + o, r + o);
  }
  fditk_residual_free(&st);
  return ret;
}
