/* cpmpc_bench.c - times cpmpc_adapt_step (location_timing: cpmpc_timing_step) over the test
 * vectors (cycled).
 * usage: cpmpc_bench [vectors.bin] [calls]   (calls >= 100000 by default) */
#define _POSIX_C_SOURCE 200112L
#include <time.h>
#include "vectors.h"

#ifdef CPMPC_TIMING
static double r_out;
#define STEP(x) cpmpc_timing_step(&(x)->in, &(x)->tin, p, P, D, &r_out)
#else
#define STEP(x) cpmpc_adapt_step(&(x)->in, p, P, D)
#endif

static double now_us(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}
static int cmp(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return x < y ? -1 : x > y;
}
static void report(const char* what, double* t, long n) {
  qsort(t, (size_t)n, sizeof(double), cmp);
  printf("%s: median %.3f us, p99 %.3f us, max %.3f us per step over %ld calls\n", what,
         t[n / 2], t[(long)(0.99 * (n - 1))], t[n - 1], n);
}

int main(int argc, char** argv) {
  const char* path = argc > 1 ? argv[1] : "test_vectors.bin";
  long calls = argc > 2 ? atol(argv[2]) : 100000, k;
  int n = 0;
  cpmpc_vector* v = cpmpc_read_vectors(path, &n);
  double p[2], P[2 * CPMPC_M], D[2 * CPMPC_K], *t, *tok, sink = 0;
  long nok = 0;
  if (!v || n < 1) return 2;
  t = (double*)malloc(sizeof(double) * (size_t)calls);
  tok = (double*)malloc(sizeof(double) * (size_t)calls);
  cpmpc_init();
  for (k = 0; k < 2000; ++k) STEP(&v[k % n]);  /* warm-up */
  for (k = 0; k < calls; ++k) {
    cpmpc_vector* x = &v[k % n];
    double t0 = now_us();
    STEP(x);
    t[k] = now_us() - t0;
    if (x->status == 0) tok[nok++] = t[k];
    sink += p[0] + D[0];
  }
  report("step", t, calls);
  if (nok > 0) report("step (status ok vectors only)", tok, nok);
  {  /* each status apart: one call per vector, repeated */
    int st;
    for (st = 1; st < 4; ++st) {
      long m = 0, r;
      for (r = 0; r < 20; ++r)
        for (k = 0; k < n && m < calls; ++k) {
          double t0;
          if ((int)v[k].status != st) continue;
          t0 = now_us();
          STEP(&v[k]);
          tok[m++] = now_us() - t0;
        }
      if (m > 0) {
        char what[64];
        snprintf(what, sizeof what, "step (status %d vectors only)", st);
        report(what, tok, m);
      }
    }
  }
#ifdef CPMPC_TIMING
  {  /* the vectors whose Gauss-Newton QPs ran (solved or fallback), repeated */
    long m = 0, r;
    for (r = 0; r < 20; ++r)
      for (k = 0; k < n && m < calls; ++k) {
        double t0;
        if ((int)v[k].timing == 0) continue;
        t0 = now_us();
        STEP(&v[k]);
        tok[m++] = now_us() - t0;
      }
    if (m > 0) report("step (timing vectors only)", tok, m);
  }
  printf("static memory of the step: %lu bytes\n",
         cpmpc_static_bytes() + cpmpc_timing_static_bytes());
#else
  printf("static memory of the step: %lu bytes\n", cpmpc_static_bytes());
#endif
  printf("solver arena high-water mark: %lu bytes\n", cpmpc_solver_heap_high_water());
  if (sink == 12345.678) printf(" \n");
  free(t); free(tok); free(v);
  return 0;
}
