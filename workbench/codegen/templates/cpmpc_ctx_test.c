/* cpmpc_ctx_test.c - two controllers of this package in one process: contexts (cpmpc_ctx).
 * usage: cpmpc_ctx_test [vectors.bin] [tolerance_m]
 *
 * Controller A runs the test vectors in file order; controller B in reverse order, forgetting
 * its previous tick (cpmpc_ctx_reset) before every RESET_EVERY-th call. Each runs first alone
 * (a fresh context), then both interleaved (A's k-th call, then B's k-th call, on contexts
 * of their own): every interleaved call must give the same bits as the same call alone (status,
 * QPs solved, p, P; adapting designs D too; location_timing r, the timing result and its QPs),
 * the warm-started solve counts of each context the same as alone, and every output equal to
 * the Python solve of its vector (within the tolerance, same status). Then the same interleaved
 * sequence on one shared state (the functions without ctx): its outputs too must equal
 * Python's (the plan is the QP's optimum from any working set), but its warm starts come from
 * the other controller's ticks: its warm-started solve count is printed beside the two
 * contexts' (the tests check that it differs). Prints "ctx test: passed" and exits 0, or
 * "ctx test: failed" and exits 1. Uses malloc (the step does not: make heapcheck). */
#include <math.h>
#include "vectors.h"

#define RESET_EVERY 50

#ifdef CPMPC_ADAPT
#ifdef CPMPC_TIMING
#define NOUT (2 + 2 * CPMPC_M + 2 * CPMPC_K + 3)  /* p, P, D, r, timing result, its QPs */
#else
#define NOUT (2 + 2 * CPMPC_M + 2 * CPMPC_K)      /* p, P, D */
#endif
#else
#define NOUT (2 + 2 * CPMPC_M)                    /* p, P */
#endif
#define NREC (NOUT + 2)                           /* then status, QPs solved */

/* one call on ctx (0: the default context of the functions without ctx); rec: NREC doubles */
static void call(cpmpc_ctx* ctx, const cpmpc_vector* v, double* rec) {
  double* p = rec;
  double* P = rec + 2;
  int st, nq;
#ifdef CPMPC_ADAPT
  double* D = rec + 2 + 2 * CPMPC_M;
#ifdef CPMPC_TIMING
  double* r = D + 2 * CPMPC_K;
  st = ctx ? cpmpc_ctx_timing_step(ctx, &v->in, &v->tin, p, P, D, r)
           : cpmpc_timing_step(&v->in, &v->tin, p, P, D, r);
  r[1] = ctx ? cpmpc_ctx_timing_last_result(ctx) : cpmpc_timing_last_result();
  r[2] = ctx ? cpmpc_ctx_timing_last_iterations(ctx) : cpmpc_timing_last_iterations();
#else
  st = ctx ? cpmpc_ctx_adapt_step(ctx, &v->in, p, P, D) : cpmpc_adapt_step(&v->in, p, P, D);
#endif
#else
  st = ctx ? cpmpc_ctx_step(ctx, v->xi, v->p_prev, v->xi_ref, v->con_a, v->con_lb, v->con_ub,
                            p, P)
           : cpmpc_step(v->xi, v->p_prev, v->xi_ref, v->con_a, v->con_lb, v->con_ub, p, P);
#endif
  nq = ctx ? cpmpc_ctx_last_n_qp(ctx) : cpmpc_last_n_qp();
  rec[NOUT] = st;
  rec[NOUT + 1] = nq;
}

static void reset(cpmpc_ctx* ctx) {
  if (ctx) cpmpc_ctx_reset(ctx); else cpmpc_reset();
}

/* |a - e| <= tol, NaN equal to NaN only */
static int close_to(double a, double e, double tol) {
  if (isnan(a) || isnan(e)) return isnan(a) && isnan(e);
  return fabs(a - e) <= tol;
}

/* whether a call's record equals its vector's Python solution */
static int matches_python(const double* rec, const cpmpc_vector* v, double tol) {
  int j, ok = (int)rec[NOUT] == (int)v->status;
  for (j = 0; j < 2 * CPMPC_M; ++j) ok &= close_to(rec[2 + j], v->P[j], tol);
#ifdef CPMPC_ADAPT
  for (j = 0; j < 2 * CPMPC_K; ++j) ok &= close_to(rec[2 + 2 * CPMPC_M + j], v->D[j], tol);
#ifdef CPMPC_TIMING
  ok &= close_to(rec[NOUT - 3], v->r, tol);
  ok &= (int)rec[NOUT - 2] == (int)v->timing && (int)rec[NOUT - 1] == (int)v->iterations;
#endif
#endif
  return ok;
}

/* the vector of controller c's k-th call (c = 0: A, file order; 1: B, reverse) */
static int vector_of(int c, int k, int n) { return c == 0 ? k : n - 1 - k; }
/* the bytes of a context the step uses (location_timing: to the end of the timing part) */
static unsigned long ctx_used(void) {
#ifdef CPMPC_TIMING
  return CPMPC_CTX_ADAPT_BYTES + cpmpc_timing_ctx_bytes();
#else
  return cpmpc_ctx_bytes();
#endif
}

/* whether controller c forgets its previous tick before its k-th call */
static int resets_at(int c, int k) { return c == 1 && k % RESET_EVERY == RESET_EVERY - 1; }

static cpmpc_ctx ctx_a, ctx_b;  /* the caller's contexts (static: no heap) */

int main(int argc, char** argv) {
  const char* path = argc > 1 ? argv[1] : "test_vectors.bin";
  double tol = argc > 2 ? atof(argv[2]) : 1e-9;
  int n = 0, k, c, same = 0, python_bad = 0, failed;
  unsigned long warm_alone[2], warm_mixed[2], warm_shared;
  cpmpc_ctx* ctx[2] = {&ctx_a, &ctx_b};
  cpmpc_vector* v = cpmpc_read_vectors(path, &n);
  double *alone, *mixed, *shared;
  if (!v) return 2;
  alone = (double*)malloc(sizeof(double) * NREC * 2 * (size_t)(n > 0 ? n : 1));
  mixed = (double*)malloc(sizeof(double) * NREC * 2 * (size_t)(n > 0 ? n : 1));
  shared = (double*)malloc(sizeof(double) * NREC * 2 * (size_t)(n > 0 ? n : 1));
  if (!alone || !mixed || !shared) return 2;
  if (sizeof(cpmpc_ctx) < ctx_used()) { fprintf(stderr, "context too small\n"); return 2; }
  /* each controller alone, on a fresh context */
  for (c = 0; c < 2; ++c) {
    cpmpc_ctx_init(ctx[c]);
    for (k = 0; k < n; ++k) {
      if (resets_at(c, k)) reset(ctx[c]);
      call(ctx[c], &v[vector_of(c, k, n)], alone + NREC * (2 * (size_t)k + c));
    }
    warm_alone[c] = cpmpc_ctx_warm_solves(ctx[c]);
  }
  /* both interleaved, on fresh contexts */
  cpmpc_ctx_init(&ctx_a);
  cpmpc_ctx_init(&ctx_b);
  for (k = 0; k < n; ++k)
    for (c = 0; c < 2; ++c) {
      if (resets_at(c, k)) reset(ctx[c]);
      call(ctx[c], &v[vector_of(c, k, n)], mixed + NREC * (2 * (size_t)k + c));
    }
  for (c = 0; c < 2; ++c) warm_mixed[c] = cpmpc_ctx_warm_solves(ctx[c]);
  /* the same interleaved calls on one shared state: the default context */
  cpmpc_init();
  cpmpc_reset();
  warm_shared = cpmpc_warm_solves();
  for (k = 0; k < n; ++k)
    for (c = 0; c < 2; ++c) {
      if (resets_at(c, k)) reset(0);
      call(0, &v[vector_of(c, k, n)], shared + NREC * (2 * (size_t)k + c));
    }
  warm_shared = cpmpc_warm_solves() - warm_shared;
  for (k = 0; k < 2 * n; ++k) {
    const cpmpc_vector* e = &v[vector_of(k % 2, k / 2, n)];
    if (memcmp(alone + NREC * (size_t)k, mixed + NREC * (size_t)k, sizeof(double) * NREC) == 0)
      same++;
    else if (2 * n - same <= 5)
      fprintf(stderr, "call %d of controller %c: interleaved differs from alone\n", k / 2,
              "AB"[k % 2]);
    if (!matches_python(alone + NREC * (size_t)k, e, tol) ||
        !matches_python(shared + NREC * (size_t)k, e, tol)) {
      if (python_bad++ < 5)
        fprintf(stderr, "call %d of controller %c (vector %d): differs from Python\n", k / 2,
                "AB"[k % 2], vector_of(k % 2, k / 2, n));
    }
  }
  printf("contexts: %d calls each; interleaved equal to alone, bit for bit: %d of %d calls\n", n,
         same, 2 * n);
  printf("warm solves: A %lu (alone %lu), B %lu (alone %lu), one shared state %lu\n",
         warm_mixed[0], warm_alone[0], warm_mixed[1], warm_alone[1], warm_shared);
  printf("differing from Python (tolerance %.3g): %d calls\n", tol, python_bad);
  printf("context: %lu of CPMPC_CTX_BYTES = %lu bytes\n", ctx_used(),
         (unsigned long)sizeof(cpmpc_ctx));
  failed = same != 2 * n || python_bad != 0 || warm_mixed[0] != warm_alone[0] ||
           warm_mixed[1] != warm_alone[1] || cpmpc_ctx_solver_arena_overflow(&ctx_a) ||
           cpmpc_ctx_solver_arena_overflow(&ctx_b) || cpmpc_solver_arena_overflow();
  printf("ctx test: %s\n", failed ? "failed" : "passed");
  free(alone); free(mixed); free(shared); free(v);
  return failed ? 1 : 0;
}
