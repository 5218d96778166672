/* cpmpc_rt.c - the QP data of a tick from a run-time design (see cpmpc_rt.h). No heap. */
#include <string.h>
#include "cpmpc.h"
#include "cpmpc_config.h"

const cpmpc_rt_design* cpmpc_rt = 0;

#define NFLAT_MAX (4 + 2 * CPMPC_NP_MAX + 4 * CPMPC_NR_MAX)
#define NOUT (CPMPC_NV + CPMPC_A_NNZ + 2 * CPMPC_NA)
#define NOUT_MAX (CPMPC_NV_MAX + CPMPC_A_NNZ_MAX + 2 * CPMPC_NA_MAX)
static double rt_flat[NFLAT_MAX], rt_out[NOUT_MAX];

/* flat = (xi, p_prev, xi_ref, con_a, con_lb, con_ub), as the CasADi function's inputs (the
 * first n_args given, the others zero); rt_out[0 .. n_rows) = c + J flat */
static void affine(const casadi_real** arg, int n_args, int n_rows) {
  const int len[6] = {2, 2, 2 * CPMPC_NP, 2 * CPMPC_NR, CPMPC_NR, CPMPC_NR};
  const cpmpc_rt_design* d = cpmpc_rt;
  int a, k, r, o = 0;
  for (a = 0; a < 6; ++a) {
    if (a < n_args) memcpy(rt_flat + o, arg[a], len[a] * sizeof(double));
    else memset(rt_flat + o, 0, len[a] * sizeof(double));
    o += len[a];
  }
  for (r = 0; r < n_rows; ++r) {
    double v = d->j_c[r];
    for (k = d->j_rowptr[r]; k < d->j_rowptr[r + 1]; ++k) v += d->j_val[k] * rt_flat[d->j_col[k]];
    rt_out[r] = v;
  }
}

int cpmpc_qp_data(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
                  int mem) {
  (void)iw; (void)w; (void)mem;
  affine(arg, 6, NOUT);
  memcpy(res[0], rt_out, CPMPC_NV * sizeof(double));
  memcpy(res[1], rt_out + CPMPC_NV, CPMPC_A_NNZ * sizeof(double));
  memcpy(res[2], rt_out + CPMPC_NV + CPMPC_A_NNZ, CPMPC_NA * sizeof(double));
  memcpy(res[3], rt_out + CPMPC_NV + CPMPC_A_NNZ + CPMPC_NA, CPMPC_NA * sizeof(double));
  return 0;
}

int cpmpc_lfb(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
              int mem) {
  int i, j;
  (void)iw; (void)w; (void)mem;
  affine(arg, 3, CPMPC_NV);  /* g does not depend on the constraint rows */
  for (i = 0; i < CPMPC_NV; ++i) {
    double v = 0;
    for (j = 0; j < CPMPC_NV; ++j) v -= cpmpc_rt->hinv[i * CPMPC_NV + j] * rt_out[j];
    res[0][i] = v;
  }
  return 0;
}

/* whether d fits this build: a sized build's buffers hold its sizes, the affine map its rows */
static int fits(const cpmpc_rt_design* d) {
#ifdef CPMPC_RT_SIZES
  int nr = d->m * d->r, nv = 2 * d->m, na = nr + d->nterm;
  if (d->m < 1 || d->m > CPMPC_M_MAX || d->np < 1 || d->np > CPMPC_NP_MAX || d->r < 1 ||
      d->r > CPMPC_R_MAX || d->nterm < 0 || d->nterm > CPMPC_NTERM_MAX ||
      d->a_nnz < 0 || d->a_nnz > CPMPC_A_NNZ_MAX || d->as_nnz < 0 ||
      d->as_nnz > CPMPC_AS_NNZ_MAX || d->a_colind[nv] != d->a_nnz) return 0;
  return d->n_out == nv + d->a_nnz + 2 * na && d->n_flat == 4 + 2 * d->np + 4 * nr;
#else
  return d->n_out == NOUT && d->n_flat == 4 + 2 * CPMPC_NP + 4 * CPMPC_NR;
#endif
}

int cpmpc_rt_use(const cpmpc_rt_design* d) {
  static long generation = -1;
  if (d != cpmpc_rt || d->generation != generation) {
    if (!fits(d)) return -1;
    cpmpc_rt = d;
    generation = d->generation;
    cpmpc_reload();
  }
  return 0;
}
