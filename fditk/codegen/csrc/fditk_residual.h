/* fditk generalized-momentum residual: batch and online API (see fditk_residual.c). */
#ifndef FDITK_RESIDUAL_H
#define FDITK_RESIDUAL_H
#include "fditk_config.h"

typedef struct {
  double K[FDITK_NV];   /* diagonal gain, 1/s */
  double s[FDITK_NV];   /* integrator state, N m s */
  double u[FDITK_NV];   /* a + r of the previous sample, N m */
  double t;             /* time of the previous sample, s */
  int started;
  void *work;           /* CasADi work arrays, owned */
} fditk_residual_state;

/* Online: call once per sample (t strictly increasing); writes r (FDITK_NV values, N m). */
int fditk_residual_init(fditk_residual_state *st, const double *K);
void fditk_residual_free(fditk_residual_state *st);
int fditk_residual_step(fditk_residual_state *st, double t, const double *q, const double *dq,
                        const double *tau, double *r);

/* Whole log: row-major (n, FDITK_NV) arrays; method 0 = euler, 1 = trapezoid; s0 may be NULL. */
int fditk_residual_batch(const double *t, const double *q, const double *dq, const double *tau,
                         long n, const double *K, int method, const double *s0, double *r);
int fditk_ingredients_batch(const double *q, const double *dq, const double *tau, long n,
                            double *p, double *a, double *h);
#endif
