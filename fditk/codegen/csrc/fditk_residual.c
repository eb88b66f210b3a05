/* fditk generalized-momentum residual driver.
 *
 * Uses two CasADi-generated functions (names defined by fditk_config.h):
 *   FDITK_INGREDIENTS(q, dq, tau) -> (p, a, h): momentum, drift (dp/dt = a + tau_ext)
 *     and the drift at zero torque;
 *   FDITK_STEP(q, dq, tau, s, u, dt, K, theta, started) -> (r, s_next, u_next): one step
 *     of the residual recursion (fditk.residuals.recursion.update), the only place the
 *     recursion is written; with started = 0 the residual starts at r = 0 (s = p).
 * The online API calls FDITK_STEP once per sample.  The batch API (fditk_residual_run)
 * evaluates the same ingredients for blocks of FDITK_BLOCK samples at once, emitted by
 * fditk (fditk_block.h, structure of arrays: the compiler vectorises across samples),
 * one segment of the log per thread (POSIX threads, when built with FDITK_THREADS: made
 * and joined in each call, so nothing outlives it and a fork is safe), then runs the sequential
 * scan of the recursion (fditk_update1, emitted from the same update) over them.
 * Arrays are row-major (n_samples, FDITK_NV); K is diagonal (FDITK_NV gains).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fditk_residual.h"
#include "fditk_block.h"   /* emitted: FDITK_BLOCK, fditk_block_ingredients, fditk_update1 */
#ifdef FDITK_THREADS
#include <pthread.h>
#include <sched.h>
#include <unistd.h>
#endif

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
  struct fditk_work wk;  /* per sample: the reference the block path is tested against */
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

size_t fditk_residual_state_size(void) { return sizeof(fditk_residual_state); }

int fditk_residual_info(const fditk_residual_state *st, double *t_prev, double *s) {
  if (t_prev) *t_prev = st->t;
  if (s) memcpy(s, st->s, sizeof(st->s));
  return st->started;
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

#define FDITK_NIO (3 * FDITK_NV)   /* ingredients: inputs q, dq, tau; outputs p, a, h */
#define FDITK_MIN_SEGMENT (16L * FDITK_BLOCK)   /* fewer samples per thread: one thread */

/* Gather samples [k0, k0 + m) into structure of arrays x and check them: returns the
 * code of the first refused sample (index in *where) or FDITK_OK. */
static int fditk_gather(const double *t, const double *q, const double *dq,
                        const double *tau, long k0, int m, double kmax, double *x,
                        long *where) {
  int i, j, bad = 0;
  double zero = 0.0;   /* x * 0 is 0 for a finite x, NaN otherwise: one test per block */
  for (j = 0; j < m; ++j) {
    const long o = (k0 + j) * FDITK_NV;
    for (i = 0; i < FDITK_NV; ++i) {
      const double a = q[o + i], b = dq[o + i], c = tau[o + i];
      x[i * FDITK_BLOCK + j] = a;
      x[(FDITK_NV + i) * FDITK_BLOCK + j] = b;
      x[(2 * FDITK_NV + i) * FDITK_BLOCK + j] = c;
      zero += (a * 0.0 + b * 0.0) + c * 0.0;
    }
  }
  for (j = 0; j < m; ++j) {
    const long k = k0 + j;
    zero += t[k] * 0.0;
    if (k > 0) bad |= !(t[k] > t[k - 1]) | (kmax * (t[k] - t[k - 1]) >= 2.0);
  }
  bad |= zero != 0.0;
  if (!bad) return FDITK_OK;
  for (j = 0; j < m; ++j) {          /* slow path: which sample and why */
    const long k = k0 + j, o = k * FDITK_NV;
    *where = k;
    if (!isfinite(t[k])) return FDITK_ERR_NONFINITE;
    for (i = 0; i < FDITK_NV; ++i)
      if (!(isfinite(q[o + i]) && isfinite(dq[o + i]) && isfinite(tau[o + i])))
        return FDITK_ERR_NONFINITE;
    if (k > 0 && !(t[k] > t[k - 1])) return FDITK_ERR_TIME;
    if (k > 0 && kmax * (t[k] - t[k - 1]) >= 2.0) return FDITK_ERR_GAIN_STEP;
  }
  return FDITK_OK;
}

/* The residual of samples [a, b): ingredients block by block (vectorised across the
 * block's samples), each block scanned right after.  The scan starts at sample `start`
 * (a or a - 1) from the state s0 (NULL: s = p, r = 0), with a step of dt = 0; rows are
 * written from a on.  On return s_end holds the state s after sample b - 1. */
static int fditk_segment(const double *t, const double *q, const double *dq,
                         const double *tau, long start, long a, long b, const double *K,
                         double kmax, double theta, const double *s0, double *r,
                         double *s_end, long *where) {
  double xb[FDITK_NIO * FDITK_BLOCK], yb[FDITK_NIO * FDITK_BLOCK];
  double s[FDITK_NV], u[FDITK_NV];
  long k0, k;
  int i, j, code;
  memset(u, 0, sizeof(u));
  for (k0 = start; k0 < b; k0 += FDITK_BLOCK) {
    const int m = (int)(b - k0 < FDITK_BLOCK ? b - k0 : FDITK_BLOCK);
    code = fditk_gather(t, q, dq, tau, k0, m, kmax, xb, where);
    if (code) return code;
    fditk_block_ingredients(xb, yb, m);
    for (j = 0; j < m; ++j) {
      double dt, sum = 0.0, rk[FDITK_NV], sk[FDITK_NV], uk[FDITK_NV];
      k = k0 + j;
      if (k == start) {
        for (i = 0; i < FDITK_NV; ++i) s[i] = s0 ? s0[i] : yb[i * FDITK_BLOCK + j];  /* s = p */
        dt = 0.0;
      } else {
        dt = t[k] - t[k - 1];
      }
      /* joints inside: their recursions are independent, so they run side by side */
      for (i = 0; i < FDITK_NV; ++i) {
        double x[8], y[3];
        x[0] = yb[i * FDITK_BLOCK + j];                     /* p */
        x[1] = yb[(FDITK_NV + i) * FDITK_BLOCK + j];        /* a */
        x[2] = yb[(2 * FDITK_NV + i) * FDITK_BLOCK + j];    /* h */
        x[3] = s[i]; x[4] = u[i]; x[5] = dt; x[6] = K[i]; x[7] = theta;
        fditk_update1(x, y);
        rk[i] = y[0]; sk[i] = y[1]; uk[i] = y[2];
        sum += (y[0] + y[1]) + y[2];   /* not finite if any is (or if they overflow) */
      }
      if (!isfinite(sum)) {
        for (i = 0; i < FDITK_NV; ++i)
          if (!(isfinite(rk[i]) && isfinite(sk[i]) && isfinite(uk[i]))) break;
        if (i < FDITK_NV) {
          if (k >= a)
            for (i = 0; i < FDITK_NV; ++i) r[k * FDITK_NV + i] = NAN;
          *where = k;
          return FDITK_ERR_OVERFLOW;
        }
      }
      if (k >= a) memcpy(r + k * FDITK_NV, rk, sizeof(rk));
      memcpy(s, sk, sizeof(s));
      memcpy(u, uk, sizeof(u));
    }
  }
  memcpy(s_end, s, sizeof(s));
  return FDITK_OK;
}

int fditk_residual_threads(void) {
#ifdef FDITK_THREADS
#ifdef CPU_COUNT
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0)
    return CPU_COUNT(&set);      /* the cores this process may use */
#endif
  {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)n : 1;
  }
#else
  return 1;
#endif
}

struct fditk_job {   /* one segment for one thread */
  const double *t, *q, *dq, *tau, *K, *s0;
  double *r, *s_end, kmax, theta;
  long start, a, b, where;
  int code;
};

static void *fditk_job_run(void *arg) {
  struct fditk_job *j = (struct fditk_job *)arg;
  j->code = fditk_segment(j->t, j->q, j->dq, j->tau, j->start, j->a, j->b, j->K, j->kmax,
                          j->theta, j->s0, j->r, j->s_end, &j->where);
  return NULL;
}

/* Jobs 1.. in new threads, job 0 in this one; all joined before returning.  Returns
 * nonzero if a thread could not be made (its job is then run here). */
static int fditk_spawn(struct fditk_job *jobs, int n) {
#ifdef FDITK_THREADS
  pthread_t tid[256];
  int made[256], i;
  if (n > 256) n = 256;
  for (i = 1; i < n; ++i) made[i] = pthread_create(&tid[i], NULL, fditk_job_run, jobs + i) == 0;
  fditk_job_run(jobs);
  for (i = 1; i < n; ++i) {
    if (made[i]) pthread_join(tid[i], NULL);
    else fditk_job_run(jobs + i);
  }
#else
  int i;
  for (i = 0; i < n; ++i) fditk_job_run(jobs + i);
#endif
  return 0;
}

/* Threads: the log is cut into one segment per thread.  Segment j > 0 is run from the
 * sample before it with s = 0 (rows r0); the recursion is affine in s,
 *   s_k = alpha_k s_{k-1} + beta_k,  alpha_k = (1 - (1 - theta) dt_k K) / (1 + theta dt_k K)
 * (fditk.residuals.recursion, scan_columns), so the true rows are
 *   r_k = r0_k - K phi_k S,  phi_k = alpha_a ... alpha_k,
 * with S the true state at the end of the previous segment; phi decays geometrically and
 * the correction stops once it is below 1e-20 (far under the rounding of r). */
int fditk_residual_run(const double *t, const double *q, const double *dq, const double *tau,
                       long n, const double *K, int method, const double *s0, double *r,
                       int threads, long *where) {
  double kmax = 0.0, theta, *send, *zero;
  struct fditk_job *jobs;
  long where_local = 0, seg;
  int i, j, nthreads, code = FDITK_OK;
  if (!where) where = &where_local;
  *where = 0;
  if (n <= 0) return FDITK_OK;
  if (method != FDITK_EULER && method != FDITK_TRAPEZOID) return FDITK_ERR_METHOD;
  for (i = 0; i < FDITK_NV; ++i) {
    if (!(isfinite(K[i]) && K[i] > 0)) return FDITK_ERR_GAIN;
    if (K[i] > kmax) kmax = K[i];
  }
  if (s0)
    for (i = 0; i < FDITK_NV; ++i)
      if (!isfinite(s0[i])) return FDITK_ERR_NONFINITE;
  theta = method == FDITK_TRAPEZOID ? 0.5 : 0.0;
  nthreads = threads > 0 ? threads : fditk_residual_threads();
  if (nthreads > 256) nthreads = 256;
#ifndef FDITK_THREADS
  nthreads = 1;
#endif
  if (nthreads > n / FDITK_MIN_SEGMENT) nthreads = (int)(n / FDITK_MIN_SEGMENT);
  if (nthreads <= 1) {
    double s_end[FDITK_NV];
    return fditk_segment(t, q, dq, tau, 0, 0, n, K, kmax, theta, s0, r, s_end, where);
  }
  seg = (n / nthreads + FDITK_BLOCK - 1) / FDITK_BLOCK * FDITK_BLOCK;
  send = (double *)malloc(sizeof(double) * FDITK_NV * (nthreads + 1));
  jobs = (struct fditk_job *)malloc(sizeof(struct fditk_job) * nthreads);
  if (!send || !jobs) {
    free(send);
    free(jobs);
    return FDITK_ERR_MEMORY;
  }
  zero = send + FDITK_NV * nthreads;
  memset(zero, 0, sizeof(double) * FDITK_NV);
  for (j = 0; j < nthreads; ++j) {
    struct fditk_job *jb = jobs + j;
    jb->t = t; jb->q = q; jb->dq = dq; jb->tau = tau; jb->K = K; jb->r = r;
    jb->kmax = kmax; jb->theta = theta; jb->s_end = send + j * FDITK_NV;
    jb->a = j * seg;
    jb->b = j == nthreads - 1 ? n : (j + 1) * seg;
    jb->start = j ? jb->a - 1 : 0;      /* segment j > 0: from the sample before, s = 0 */
    jb->s0 = j ? zero : s0;
    jb->where = 0;
    jb->code = FDITK_OK;
  }
  code = fditk_spawn(jobs, nthreads);
  for (j = 0; j < nthreads; ++j) code |= jobs[j].code != 0;
  free(jobs);
  if (code) {           /* a refused sample: the one-thread run finds the first */
    double s_end[FDITK_NV];
    free(send);
    return fditk_segment(t, q, dq, tau, 0, 0, n, K, kmax, theta, s0, r, s_end, where);
  }
  /* the corrections, segment after segment (cheap: phi decays) */
  for (j = 1; j < nthreads; ++j) {
    const long a = j * seg, b = j == nthreads - 1 ? n : (j + 1) * seg;
    double S[FDITK_NV], phi[FDITK_NV], big = 1.0;
    long k;
    memcpy(S, send + (j - 1) * FDITK_NV, sizeof(S));   /* true state before a */
    for (i = 0; i < FDITK_NV; ++i) phi[i] = 1.0;
    for (k = a; k < b; ++k) {
      const double dt = t[k] - t[k - 1];
      big = 0.0;
      for (i = 0; i < FDITK_NV; ++i) {
        phi[i] *= (1.0 - (1.0 - theta) * dt * K[i]) / (1.0 + theta * dt * K[i]);
        r[k * FDITK_NV + i] -= K[i] * phi[i] * S[i];
        if (fabs(phi[i]) > big) big = fabs(phi[i]);
      }
      if (big < 1e-20) break;   /* S no longer matters: the state is s0_end */
    }
    if (k == b)                 /* still felt at the end: the true state s0_end + phi S */
      for (i = 0; i < FDITK_NV; ++i) send[j * FDITK_NV + i] += phi[i] * S[i];
  }
  free(send);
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
