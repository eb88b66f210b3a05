/* fditk generalized-momentum residual: online and batch API (see fditk_residual.c).
 *
 * Both forms run the one CasADi-generated step FDITK_STEP of the recursion
 *   s_k = (s_{k-1} + dt_k [u_{k-1} + theta (h_k + K p_k)]) / (1 + theta dt_k K),
 *   r_k = K (p_k - s_k),   u_k = a_k - theta h_k + (1 - theta) r_k,
 * theta = 0 for FDITK_EULER, 1/2 for FDITK_TRAPEZOID (fditk.residuals.recursion). */
#ifndef FDITK_RESIDUAL_H
#define FDITK_RESIDUAL_H
#include "fditk_config.h"

#define FDITK_EULER 0
#define FDITK_TRAPEZOID 1

typedef struct {
  double K[FDITK_NV];   /* diagonal gain, 1/s */
  double s[FDITK_NV];   /* integrator state, N m s */
  double u[FDITK_NV];   /* carried term a - theta h + (1 - theta) r of the previous sample, N m */
  double theta;         /* 0 (euler) or 0.5 (trapezoid) */
  double t;             /* time of the previous sample, s */
  int started;          /* 0: the next sample starts the residual (at r = 0) */
  void *work;           /* CasADi work arrays, owned */
} fditk_residual_state;

/* Online: init once (method FDITK_EULER or FDITK_TRAPEZOID; returns -2 for another),
 * then call step once per sample (t strictly increasing); writes r (FDITK_NV values, N m).
 * fditk_residual_reset forgets the past (the next sample starts at r = 0). */
int fditk_residual_init(fditk_residual_state *st, const double *K, int method);
void fditk_residual_reset(fditk_residual_state *st);
void fditk_residual_free(fditk_residual_state *st);
int fditk_residual_step(fditk_residual_state *st, double t, const double *q, const double *dq,
                        const double *tau, double *r);

/* Whole log (the online step in a loop): row-major (n, FDITK_NV) arrays; method as above;
 * s0 (initial integrator state) may be NULL for s_0 = p_0. */
int fditk_residual_batch(const double *t, const double *q, const double *dq, const double *tau,
                         long n, const double *K, int method, const double *s0, double *r);
/* Momentum p, drift a and its zero-torque part h of each sample. */
int fditk_ingredients_batch(const double *q, const double *dq, const double *tau, long n,
                            double *p, double *a, double *h);
#endif
