/* cpmpc_test.c - runs every test vector through cpmpc_adapt_step (location_timing:
 * cpmpc_timing_step) and compares with the Python solve (the ZMP plan P and the footprint
 * deviations D, and the status; location_timing also the touchdown r, the timing result and
 * the Gauss-Newton QPs).
 * usage: cpmpc_test [vectors.bin] [tolerance_m]   prints "N passed, M failed"; exit 1 if M > 0.
 * Each vector is a cold solve in Python. Every vector runs twice: cold (cpmpc_reset() before
 * each step), then warm (the vectors one after the other, in the order the closed loops
 * recorded them, as a controller calls the step: daqp's main QP starts from the previous
 * optimum's working set); a vector passes if both equal Python's. Built with
 * -DCPMPC_HEAPCHECK and run under LD_PRELOAD=./heapcheck.so it also counts the heap
 * allocations made inside the steps (make heapcheck). */
#include <math.h>
#include "vectors.h"
#ifdef CPMPC_HEAPCHECK
#include <dlfcn.h>
#endif

/* the largest |c - e| over n values, NaN equal to NaN only (else *ok = 0) */
static double max_diff(const double* c, const double* e, int n, int* ok) {
  double d = 0;
  int j;
  for (j = 0; j < n; ++j) {
    if (isnan(e[j]) || isnan(c[j])) { if (!(isnan(e[j]) && isnan(c[j]))) *ok = 0; continue; }
    if (fabs(c[j] - e[j]) > d) d = fabs(c[j] - e[j]);
  }
  return d;
}

int main(int argc, char** argv) {
  const char* path = argc > 1 ? argv[1] : "test_vectors.bin";
  double tol = argc > 2 ? atof(argv[2]) : 1e-9, worst = 0, worst_d = 0;
  int n = 0, i, pass, passed = 0, failed = 0, shown = 0, by_status[4] = {0, 0, 0, 0};
  double worst_pass[2] = {0, 0};
  unsigned char* bad;
  cpmpc_vector* v = cpmpc_read_vectors(path, &n);
  double p[2], P[2 * CPMPC_M], D[2 * CPMPC_K];
#ifdef CPMPC_TIMING
  double r, worst_r = 0;
  int by_timing[3] = {0, 0, 0};
#endif
#ifdef CPMPC_HEAPCHECK
  void (*arm)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "cpmpc_heapcheck_arm");
  long (*count)(void) = (long (*)(void))dlsym(RTLD_DEFAULT, "cpmpc_heapcheck_count");
  long probe;
  if (!arm || !count) { fprintf(stderr, "heapcheck: interposer not preloaded\n"); return 2; }
  { void* volatile q; arm(1); q = malloc(24); free(q); arm(0); }
  probe = count();
  if (probe < 1) { fprintf(stderr, "heapcheck: interposer does not see malloc\n"); return 2; }
#endif
  if (!v) return 2;
  bad = (unsigned char*)calloc((size_t)n + 1, 1);
  if (!bad) return 2;
  cpmpc_init();
#ifdef CPMPC_HEAPCHECK
  arm(1);
#endif
  for (pass = 0; pass < 2; ++pass)
  for (i = 0; i < n; ++i) {
    int st, ok;
    double d, dd;
    if (pass == 0 || i == 0) cpmpc_reset();
#ifdef CPMPC_TIMING
    st = cpmpc_timing_step(&v[i].in, &v[i].tin, p, P, D, &r);
#else
    st = cpmpc_adapt_step(&v[i].in, p, P, D);
#endif
    ok = st == (int)v[i].status;
    d = max_diff(P, v[i].P, 2 * CPMPC_M, &ok);
    dd = max_diff(D, v[i].D, 2 * CPMPC_K, &ok);
#ifdef CPMPC_TIMING
    {
      double dr = max_diff(&r, &v[i].r, 1, &ok);
      int tr = cpmpc_timing_last_result();
      if (dr > tol) ok = 0;
      if (dr > worst_r) worst_r = dr;
      if (tr != (int)v[i].timing || cpmpc_timing_last_iterations() != (int)v[i].iterations)
        ok = 0;
      if (pass == 0 && tr >= 0 && tr < 3) by_timing[tr]++;
      if (!ok && shown < 5)
        fprintf(stderr, "vector %d: timing %d (expected %d), QPs %d (expected %d), |r - r_python|"
                " = %.3g s\n", i, tr, (int)v[i].timing, cpmpc_timing_last_iterations(),
                (int)v[i].iterations, dr);
    }
#endif
    if (p[0] != P[0] || p[1] != P[1]) { if (!(isnan(p[0]) || isnan(p[1]))) ok = 0; }
    if (d > tol || dd > tol) ok = 0;
    if (d > worst) worst = d;
    if (dd > worst_d) worst_d = dd;
    if (d > worst_pass[pass]) worst_pass[pass] = d;
    if (dd > worst_pass[pass]) worst_pass[pass] = dd;
    if (pass == 0 && st >= 0 && st < 4) by_status[st]++;
    if (!ok) {
      bad[i] = 1;
      if (shown++ < 5)
        fprintf(stderr, "vector %d (%s): status %d (expected %d), max |P - P_python| = %.3g m, "
                "max |D - D_python| = %.3g m\n", i, pass ? "warm" : "cold", st,
                (int)v[i].status, d, dd);
    }
  }
  for (i = 0; i < n; ++i) { if (bad[i]) failed++; else passed++; }
#ifdef CPMPC_HEAPCHECK
  arm(0);
  printf("heap allocations inside the step: %ld\n", count() - probe);
#endif
  printf("statuses: ok %d, fallback_terminal %d, fallback_soft %d, failed %d\n", by_status[0],
         by_status[1], by_status[2], by_status[3]);
  printf("max |P - P_python| = %.3g m, max |D - D_python| = %.3g m (tolerance %.3g m)\n", worst,
         worst_d, tol);
  printf("largest difference: cold %.3g m, warm %.3g m\n", worst_pass[0], worst_pass[1]);
#ifdef CPMPC_TIMING
  printf("timing: not attempted %d, solved %d, fallback %d; max |r - r_python| = %.3g s\n",
         by_timing[0], by_timing[1], by_timing[2], worst_r);
#endif
  if (cpmpc_solver_arena_overflow()) {
    fprintf(stderr, "the solver's static arena overflowed: every vector counts as failed\n");
    failed += passed; passed = 0;
  }
  printf("%d passed, %d failed\n", passed, failed);
  free(bad);
  free(v);
  return failed ? 1 : 0;
}
