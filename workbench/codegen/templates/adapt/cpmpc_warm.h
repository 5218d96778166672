/* cpmpc_warm.h - a QP of an adapting step on a persistent, warm-started DAQP workspace
 * (daqp packages; included by cpmpc_adapt.c for the location QP and by cpmpc_timing.c for the
 * Gauss-Newton QP of the touchdown time, each with its own sizes: every function is static).
 *
 * The includer may define WARM_FACTORS(q): R^-1, DAQP's M and its row scaling of the call
 * (from what it knows of the QP), 1 if it wrote them, 0 for the generic ones below.
 * The includer defines WARM_N (variables), WARM_NA (rows of CasADi's QP), WARM_NR (ZMP rows:
 * rows i and WARM_NR + i are the lower and upper copy of ZMP row i), WARM_NB (variables with a
 * box, the last WARM_NB, taken as rows) and WARM_BL (variables of an axis block, 0 for none),
 * and provides ARENA_REWIND() (the arena back to its kept part) and ARENA_KEEP() (what it holds
 * now is kept: a persistent workspace), on cpmpc_adapt.c's arena (cpmpc_arena.h).
 *
 * The QP is CasADi's generated DAQP call's (H, g, A and the row bounds, the box, equality rows
 * marked active and immutable, DAQP's default settings), laid out for speed:
 *  - variables in the order of warm.perm: with WARM_BL, (p_x, d_x, p_y, d_y): H is then block
 *    diagonal when the cost weighs each axis on its own (location), and R^-1 is two blocks of
 *    WARM_BL (one, copied, when they are equal); otherwise DAQP factors H whole;
 *  - M = A R^-1 from A's nonzeros only (DAQP's update_M runs over dense rows);
 *  - rows packed: a ZMP row whose lower and upper copies are the same row of A (the row of one
 *    foot: its bounds move alike with the footprints) is one two-sided row; the box is rows;
 *    the bounds -inf <= P <= inf of CasADi's call are left out (no such bound can enter the
 *    working set, so the iterates are the same); DAQP runs over the tick's rows only (its m is
 *    the tick's count, at most WARM_NW, the size it was set up with).
 * H changes every call, so R^-1, M and the working set's factors are computed every call. A
 * solve starts from the working set of the previous accepted optimum (DAQP's warm start: those
 * rows marked active in sense): the dual active set method goes from it to the unique optimum
 * of the strictly convex QP, so the solution is the cold solve's up to rounding. A warm solve
 * that fails is solved again cold, as Python's cold call would have been. */
#ifndef CPMPC_WARM_H
#define CPMPC_WARM_H
#include "cpmpc_daqp_names.h"  /* DAQP's names, prefixed */
#include <daqp/api.h>
#include <daqp/daqp.h>
#include <daqp/utils.h>
#include <daqp/auxiliary.h>

#define WARM_NW (WARM_NA + WARM_NB)  /* rows of the workspace, at most */
#define WARM_RB (WARM_BL > 0 ? WARM_BL * (WARM_BL + 1) / 2 : 1)

typedef struct warm_qp {
  DAQPWorkspace work;
  DAQPProblem qp;
  DAQPSettings set;
  c_float H[WARM_N * WARM_N], A[WARM_NW * WARM_N], bl[WARM_NW], bu[WARM_NW], f[WARM_N];
  c_float rb[WARM_RB];    /* R^-1 of one axis block, row-packed */
  int sense[WARM_NW];
  int prev[WARM_NW];      /* the last accepted optimum's working set, by row of CasADi's QP (then
                             the box rows): ACTIVE + LOWER, ACTIVE (upper) or 0 */
  int perm[WARM_N];       /* variable of CasADi's QP -> variable of the workspace */
  int slot[WARM_NW];      /* row of CasADi's QP (then box) -> row of the workspace, -1: merged */
  int src[WARM_NW];       /* row of the workspace -> row of CasADi's QP (then box) */
  int merged[WARM_NR > 0 ? WARM_NR : 1];  /* ZMP row i's two copies are one row this call */
  int m;                  /* rows of the workspace this call */
  int blocks;             /* H is block diagonal in the workspace's order */
  int has_prev;           /* prev holds a working set */
  int ready;
} warm_qp;

/* row-packed upper triangle of an n x n matrix: row i starts at i n - i (i - 1) / 2 */
#define PACKED_ROW(i, n) ((i) * (n) - (i) * ((i) - 1) / 2)

/* DAQP's update_Rinv (Cholesky H = R'R, then R^-1 in place) on the diagonal block of H at
 * (o, o) of size WARM_BL, into q->rb; 0 if the block is not positive definite */
static int warm_block_rinv(warm_qp* q, int o) {
  c_float* r = q->rb;
  const c_float* h = q->H;
  int i, j, k, disp, disp2;
  const int n = WARM_BL;
  for (i = 0, disp = 0; i < n; disp += n - i, i++) {
    r[disp] = h[(o + i) * WARM_N + o + i] + q->set.eps_prox;
    for (k = 0, disp2 = i; k < i; k++, disp2 += n - k) r[disp] -= r[disp2] * r[disp2];
    if (r[disp] <= 0) return 0;
    r[disp] = sqrt(r[disp]);
    for (j = 1; j < n - i; j++) {
      r[disp + j] = h[(o + i) * WARM_N + o + i + j];
      for (k = 0, disp2 = i; k < i; k++, disp2 += n - k) r[disp + j] -= r[disp2] * r[disp2 + j];
      r[disp + j] /= r[disp];
    }
    r[disp] = 1 / r[disp];
  }
  for (k = 0, disp = 0; k < n; k++) {
    disp2 = disp;
    r[disp] = r[disp2++];
    for (j = k + 1; j < n; j++) r[disp2++] *= -r[disp];
    disp++;
    for (i = k + 1; i < n; i++, disp++) {
      r[disp] *= r[disp2++];
      for (j = 1; j < n - i; j++) r[disp + j] -= r[disp2++] * r[disp];
    }
  }
  return 1;
}

/* the call's R^-1 into the workspace (two blocks, or DAQP's whole factorisation) */
static int warm_rinv(warm_qp* q) {
  DAQPWorkspace* w = &q->work;
  int b, i, j, same = 1;
  if (!q->blocks) return update_Rinv(w) >= 0 && w->Rinv != 0;
  for (i = 0; i < WARM_BL && same; ++i)
    for (j = 0; j < WARM_BL; ++j)
      if (!(q->H[i * WARM_N + j] == q->H[(WARM_BL + i) * WARM_N + WARM_BL + j])) { same = 0; break; }
  memset(w->Rinv, 0, sizeof(c_float) * (size_t)(WARM_N * (WARM_N + 1) / 2));
  for (b = 0; b < 2; ++b) {
    if ((b == 0 || !same) && !warm_block_rinv(q, b * WARM_BL)) return 0;
    for (i = 0; i < WARM_BL; ++i)
      memcpy(w->Rinv + PACKED_ROW(b * WARM_BL + i, WARM_N), q->rb + PACKED_ROW(i, WARM_BL),
             sizeof(c_float) * (size_t)(WARM_BL - i));
  }
  return 1;
}

/* the end (exclusive) of workspace variable pc's block */
static int warm_block_end(const warm_qp* q, int pc) {
  return q->blocks ? (pc < WARM_BL ? WARM_BL : WARM_N) : WARM_N;
}

/* the sum of squares of x[0..n-1] (four partial sums: the additions of a row overlap) */
static c_float warm_sumsq(const c_float* x, int n) {
  c_float s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int j;
  for (j = 0; j + 3 < n; j += 4) {
    s0 += x[j] * x[j]; s1 += x[j + 1] * x[j + 1];
    s2 += x[j + 2] * x[j + 2]; s3 += x[j + 3] * x[j + 3];
  }
  for (; j < n; ++j) s0 += x[j] * x[j];
  return (s0 + s1) + (s2 + s3);
}

/* DAQP's normalize_M on the call's m rows: each row of M scaled to unit norm (its scaling the
 * factor), a row of norm^2 below zero_tol left and made immutable */
static void warm_normalize(DAQPWorkspace* w, int m) {
  int i, j;
  for (i = 0; i < m; ++i) {
    c_float* r = w->M + (size_t)i * WARM_N;
    c_float sc = warm_sumsq(r, WARM_N);
    if (sc < w->settings->zero_tol) { w->sense[i] = IMMUTABLE; continue; }
    sc = 1 / sqrt(sc);
    w->scaling[i] = sc;
    for (j = 0; j < WARM_N; ++j) r[j] *= sc;
  }
}

/* M = A R^-1 from A's nonzeros (column-compressed: colind, row, a), then DAQP's row scaling */
static void warm_update_m(warm_qp* q, const casadi_int* colind, const casadi_int* row,
                          const casadi_real* a) {
  DAQPWorkspace* w = &q->work;
  const c_float* ri;
  c_float* mr;
  int c, k, j, pc, end, s;
  memset(w->M, 0, sizeof(c_float) * (size_t)q->m * (size_t)WARM_N);
  for (c = 0; c < WARM_N; ++c) {
    pc = q->perm[c];
    end = warm_block_end(q, pc);
    ri = w->Rinv + PACKED_ROW(pc, WARM_N);
    for (k = (int)colind[c]; k < (int)colind[c + 1]; ++k) {
      c_float v = a[k];
      if (v == 0 || (s = q->slot[row[k]]) < 0) continue;
      mr = w->M + (size_t)s * WARM_N + pc;
      for (j = 0; j < end - pc; ++j) mr[j] += v * ri[j];
    }
  }
  for (k = 0; k < WARM_NB; ++k) {  /* box row k: the variable WARM_N - WARM_NB + k */
    pc = q->perm[WARM_N - WARM_NB + k];
    end = warm_block_end(q, pc);
    ri = w->Rinv + PACKED_ROW(pc, WARM_N);
    mr = w->M + (size_t)q->slot[WARM_NA + k] * WARM_N + pc;
    for (j = 0; j < end - pc; ++j) mr[j] = ri[j];
  }
  warm_normalize(w, q->m);
}

/* H (column-compressed nonzeros h) as a dense row-major matrix in the workspace's order */
static void warm_fill_h(warm_qp* q, const casadi_int* colind, const casadi_int* row,
                        const casadi_real* h) {
  int c, k;
  memset(q->H, 0, sizeof q->H);
  for (c = 0; c < WARM_N; ++c)
    for (k = (int)colind[c]; k < (int)colind[c + 1]; ++k)
      q->H[q->perm[row[k]] * WARM_N + q->perm[c]] = h[k];
}

/* the variable order (perm: CasADi's variable -> the workspace's; 0 for the identity), whether
 * H (sparsity colind, row) is block diagonal in it, and the workspace, set up once at
 * WARM_NW rows on a neutral QP (every call then writes all that DAQP reads) and kept in the
 * arena (ARENA_KEEP) */
static int warm_setup(warm_qp* q, const int* perm, const casadi_int* h_colind,
                      const casadi_int* h_row) {
  int c, k, i;
  for (i = 0; i < WARM_N; ++i) q->perm[i] = perm ? perm[i] : i;
  q->blocks = WARM_BL > 0;
  for (c = 0; c < WARM_N && q->blocks; ++c)
    for (k = (int)h_colind[c]; k < (int)h_colind[c + 1]; ++k)
      if ((q->perm[h_row[k]] < WARM_BL) != (q->perm[c] < WARM_BL)) q->blocks = 0;
  memset(q->A, 0, sizeof q->A);
  memset(q->H, 0, sizeof q->H);
  for (i = 0; i < WARM_N; ++i) {  /* positive definite, not diagonal (DAQP keeps no R^-1 then) */
    q->H[i * WARM_N + i] = 1; q->f[i] = 0;
    if (i > 0) q->H[i * WARM_N + i - 1] = q->H[(i - 1) * WARM_N + i] = 0.25;
  }
  for (i = 0; i < WARM_NW; ++i) { q->bl[i] = -INFINITY; q->bu[i] = INFINITY; q->sense[i] = 0; }
  q->qp.n = WARM_N; q->qp.m = WARM_NW; q->qp.ms = 0;
  q->qp.H = q->H; q->qp.f = q->f; q->qp.A = q->A; q->qp.blower = q->bl; q->qp.bupper = q->bu;
  q->qp.sense = q->sense;
  daqp_default_settings(&q->set);
  q->work.settings = &q->set;
  ARENA_REWIND();
  if (setup_daqp(&q->qp, &q->work, 0) < 0) return 0;
  ARENA_KEEP();
  q->ready = 1;
  q->has_prev = 0;
  return 1;
}

/* the initial sense of workspace row s (CasADi's rows lower_row / upper_row hold its lower /
 * upper bound) from the last optimum's working set, where that bound is finite; equality rows
 * active and immutable, as CasADi's call marks them */
static int warm_sense(const warm_qp* q, int s, int lower_row, int upper_row, int warm) {
  if (q->bl[s] == q->bu[s]) return ACTIVE + IMMUTABLE;
  if (!warm) return 0;
  if (q->prev[lower_row] == ACTIVE + LOWER) return isfinite(q->bl[s]) ? ACTIVE + LOWER : 0;
  if (q->prev[upper_row] == ACTIVE) return isfinite(q->bu[s]) ? ACTIVE : 0;
  return 0;
}

/* the call's rows (packed), bounds (lba, uba of CasADi's rows; lbx, ubx of its variables),
 * gradient g and initial working set; q->merged set by the caller */
static void warm_rows(warm_qp* q, const casadi_real* g, const casadi_real* lba,
                      const casadi_real* uba, const casadi_real* lbx, const casadi_real* ubx,
                      int warm) {
  int i, s = 0, r;
  for (r = 0; r < WARM_NW; ++r) q->slot[r] = -1;
  for (i = 0; i < WARM_NR; ++i) {  /* ZMP rows: one (merged) or the lower copy here, ... */
    q->slot[i] = s; q->src[s] = i;
    q->bl[s] = lba[i]; q->bu[s] = q->merged[i] ? uba[WARM_NR + i] : uba[i];
    q->sense[s] = warm_sense(q, s, i, q->merged[i] ? WARM_NR + i : i, warm);
    ++s;
  }
  for (r = WARM_NR; r < WARM_NW; ++r) {  /* ... unmerged upper copies, the other rows, box */
    if (r < 2 * WARM_NR && q->merged[r - WARM_NR]) continue;
    q->slot[r] = s; q->src[s] = r;
    q->bl[s] = r < WARM_NA ? lba[r] : lbx[WARM_N - WARM_NB + r - WARM_NA];
    q->bu[s] = r < WARM_NA ? uba[r] : ubx[WARM_N - WARM_NB + r - WARM_NA];
    q->sense[s] = warm_sense(q, s, r, r, warm);
    ++s;
  }
  q->m = s;
  for (i = 0; i < WARM_N; ++i) q->f[q->perm[i]] = g[i];
}

/* one solve of the workspace from the call's rows and q->sense; x: WARM_N (CasADi's order) */
static int warm_run(warm_qp* q, const casadi_int* a_colind, const casadi_int* a_row,
                    const casadi_real* a, casadi_real* x) {
  DAQPWorkspace* w = &q->work;
  int i, ex;
  w->m = q->qp.m = q->m;
  memcpy(w->sense, q->sense, sizeof(int) * (size_t)q->m);
#ifdef WARM_FACTORS
  if (!WARM_FACTORS(q))  /* the includer's R^-1 and M (1), else (0) the generic ones */
#endif
  {
    if (!warm_rinv(q)) return 0;
    warm_update_m(q, a_colind, a_row, a);
  }
  if (update_ldp(UPDATE_v + UPDATE_d, w) < 0) return 0;
  reset_daqp_workspace(w);
  if (activate_constraints(w) < 0) return 0;
  ex = daqp_ldp(w);
  if (ex > 0) ldp2qp_solution(w);
  if (ex != EXIT_OPTIMAL) return 0;
  for (i = 0; i < WARM_N; ++i) x[i] = w->x[q->perm[i]];
  return 1;
}

/* the QP (H's nonzeros h with pattern h_colind, h_row; g; A's nonzeros a with a_colind, a_row;
 * row bounds lba, uba; variable bounds lbx, ubx, of which only the box's are read), warm from
 * the last accepted optimum when warm and one is kept, else (or when that fails) cold; x:
 * WARM_N. The optimum's working set is kept for the next call (warm_forget drops it). */
static int warm_solve(warm_qp* q, const casadi_int* h_colind, const casadi_int* h_row,
                      const casadi_real* h, const casadi_real* g, const casadi_int* a_colind,
                      const casadi_int* a_row, const casadi_real* a, const casadi_real* lba,
                      const casadi_real* uba, const casadi_real* lbx, const casadi_real* ubx,
                      int warm, casadi_real* x) {
  int s, r, act;
  warm_fill_h(q, h_colind, h_row, h);
  if (warm && q->has_prev) {
    warm_rows(q, g, lba, uba, lbx, ubx, 1);
    if (warm_run(q, a_colind, a_row, a, x)) goto solved;
  }
  warm_rows(q, g, lba, uba, lbx, ubx, 0);
  if (!warm_run(q, a_colind, a_row, a, x)) return 0;
solved:
  memset(q->prev, 0, sizeof q->prev);
  for (s = 0; s < q->m; ++s) {
    act = q->work.sense[s];
    if (!(act & ACTIVE) || (act & IMMUTABLE)) continue;
    r = q->src[s];
    if (r < WARM_NR && q->merged[r] && !(act & LOWER)) q->prev[WARM_NR + r] = ACTIVE;
    else q->prev[r] = act & (ACTIVE + LOWER);
  }
  q->has_prev = 1;
  return 1;
}

#define WARM_STATIC_BYTES(q) (sizeof(q))
#endif
