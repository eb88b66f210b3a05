/* fditk generalized-momentum residual: online and batch API (see fditk_residual.c).
 *
 * Both forms run the one CasADi-generated step FDITK_STEP of the recursion
 *   s_k = (s_{k-1} + dt_k [u_{k-1} + theta (h_k + K p_k)]) / (1 + theta dt_k K),
 *   r_k = K (p_k - s_k),   u_k = a_k - theta h_k + (1 - theta) r_k,
 * theta = 0 for FDITK_EULER, 1/2 for FDITK_TRAPEZOID (fditk.residuals.recursion). */
#ifndef FDITK_RESIDUAL_H
#define FDITK_RESIDUAL_H
#include <stddef.h>
#include "fditk_config.h"

#define FDITK_EULER 0
#define FDITK_TRAPEZOID 1

/* Return codes (0: success; a positive code is the CasADi-generated function's own).
 * A step refused with FDITK_ERR_NONFINITE, FDITK_ERR_TIME, FDITK_ERR_GAIN_STEP or
 * FDITK_ERR_OVERFLOW leaves the state as it was: the next valid sample continues as if
 * the refused one had not been fed. */
#define FDITK_OK 0
#define FDITK_ERR_MEMORY -1     /* out of memory, or a state not initialised */
#define FDITK_ERR_METHOD -2     /* method neither FDITK_EULER nor FDITK_TRAPEZOID */
#define FDITK_ERR_NONFINITE -3  /* t, q, dq, tau (or s0) holds a NaN or an infinity */
#define FDITK_ERR_TIME -4       /* t not after the previous sample's time */
#define FDITK_ERR_GAIN_STEP -5  /* max(K) (t - t_prev) >= 2: the recursion diverges (euler)
                                   or oscillates (trapezoid); lower K below 2 / dt */
#define FDITK_ERR_OVERFLOW -6   /* the step overflowed to a non-finite value; r is set
                                   to NaN (the inputs are too large) */
#define FDITK_ERR_GAIN -7       /* a gain K that is not positive and finite */

typedef struct {
  double K[FDITK_NV];   /* diagonal gain, 1/s */
  double s[FDITK_NV];   /* integrator state, N m s */
  double u[FDITK_NV];   /* carried term a - theta h + (1 - theta) r of the previous sample, N m */
  double theta;         /* 0 (euler) or 0.5 (trapezoid) */
  double t;             /* time of the previous sample, s */
  int started;          /* 0: the next sample starts the residual at r = 0 (s = p);
                           2: the next sample starts from the given s (fditk_residual_start);
                           1: running */
  void *work;           /* CasADi work arrays, owned */
} fditk_residual_state;

/* Online: init once (method FDITK_EULER or FDITK_TRAPEZOID, FDITK_NV gains K > 0, 1/s),
 * then call step once per sample (t strictly increasing); writes r (FDITK_NV values, N m).
 * fditk_residual_reset forgets the past (the next sample starts at r = 0);
 * fditk_residual_start makes the next sample start from the integrator state s0.
 * All return the codes above. */
int fditk_residual_init(fditk_residual_state *st, const double *K, int method);
void fditk_residual_reset(fditk_residual_state *st);
int fditk_residual_start(fditk_residual_state *st, const double *s0);
void fditk_residual_free(fditk_residual_state *st);
/* For bindings that allocate the state themselves: its size; and what it holds (returns
 * `started` as above, writes the previous sample's time and the state s if not NULL). */
size_t fditk_residual_state_size(void);
int fditk_residual_info(const fditk_residual_state *st, double *t_prev, double *s);
int fditk_residual_step(fditk_residual_state *st, double t, const double *q, const double *dq,
                        const double *tau, double *r);

/* Whole log: row-major (n, FDITK_NV) arrays; method as above; s0 (initial integrator
 * state) may be NULL for s_0 = p_0.  The same numbers as the online step in a loop (to
 * rounding), computed for blocks of samples at once: the ingredients of FDITK_BLOCK
 * samples vectorised across samples, one segment of the log per thread (`threads`: 0 for
 * the cores this process may use, 1 for this thread; threads exist only when built with
 * -DFDITK_THREADS -pthread, and only during the call), then the sequential scan.
 * Stops at the first refused sample and returns its code with its index in *where (may
 * be NULL): rows before it are written; on FDITK_ERR_OVERFLOW its row of r is NaN.
 * fditk_residual_threads gives the default count.  fditk_residual_batch is the online
 * step in a loop (same arguments and codes, one sample at a time: the reference
 * fditk_residual_run is tested against). */
int fditk_residual_run(const double *t, const double *q, const double *dq, const double *tau,
                       long n, const double *K, int method, const double *s0, double *r,
                       int threads, long *where);
int fditk_residual_batch(const double *t, const double *q, const double *dq, const double *tau,
                         long n, const double *K, int method, const double *s0, double *r);
int fditk_residual_threads(void);
/* Momentum p, drift a and its zero-torque part h of each sample. */
int fditk_ingredients_batch(const double *q, const double *dq, const double *tau, long n,
                            double *p, double *a, double *h);
#endif
