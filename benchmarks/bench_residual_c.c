/* fditk's generated batch residual called from C (the peer of MomentumResidual.run in
 * benchmarks/bench_residual.py).
 * Usage: bench_residual_c LIB.so DATA.bin K threads repeats
 *   DATA.bin as in bench_residual_pinocchio.cpp; prints the best wall time and the CPU
 *   time of that run, in seconds. */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef int (*run_fn)(const double *, const double *, const double *, const double *, long,
                      const double *, int, const double *, double *, int, long *);

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
  long long n, nv;
  long where, i;
  double *t, *q, *dq, *tau, *r, K[64], best = 1e300, best_cpu = 0.0;
  int rep, threads, repeats;
  void *lib;
  run_fn run;
  FILE *f;
  if (argc != 6) return 2;
  lib = dlopen(argv[1], RTLD_NOW);
  if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
  run = (run_fn)dlsym(lib, "fditk_residual_run");
  f = fopen(argv[2], "rb");
  if (!run || !f || fread(&n, 8, 1, f) != 1 || fread(&nv, 8, 1, f) != 1 || nv > 64) return 1;
  t = malloc(8 * n); q = malloc(8 * n * nv); dq = malloc(8 * n * nv);
  tau = malloc(8 * n * nv); r = malloc(8 * n * nv);
  if (fread(t, 8, n, f) != (size_t)n || fread(q, 8, n * nv, f) != (size_t)(n * nv) ||
      fread(dq, 8, n * nv, f) != (size_t)(n * nv) || fread(tau, 8, n * nv, f) != (size_t)(n * nv))
    return 1;
  fclose(f);
  for (i = 0; i < nv; ++i) K[i] = atof(argv[3]);
  threads = atoi(argv[4]);
  repeats = atoi(argv[5]);
  for (rep = 0; rep < repeats; ++rep) {
    double t0 = now(), el;
    clock_t c0 = clock();
    /* like run(): the output allocated per call (np.empty), method trapezoid */
    double *rr = malloc(8 * n * nv);
    if (run(t, q, dq, tau, n, K, 1, NULL, rr, threads, &where)) return 1;
    el = now() - t0;
    free(rr);
    if (el < best) {
      best = el;
      best_cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    }
  }
  printf("%.9f %.9f\n", best, best_cpu);
  return 0;
}
