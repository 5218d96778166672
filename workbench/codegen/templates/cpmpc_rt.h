/* cpmpc_rt.h - a design's numbers as run-time data: the shared loop builds of workbench.codegen.
 *
 * Written by workbench.codegen.loop (template). A shared build compiles the step of one QP
 * *shape* (control samples, prediction samples, rows per sample, terminal rows, sparsity
 * patterns, plugin) once; the numbers of a design of that shape (H, the affine map of the QP
 * data, the schedule's times, omega, the slack weight) are set at run time through
 * cpmpc_rt_design. Included by cpmpc_config.h of such a build only (the robot packages compile
 * the numbers in).
 *
 * A *sized* build (CPMPC_RT_SIZES, the daqp plugin) takes the shape as run-time data too: the
 * sizes and the sparsity of A below, within the compile-time maxima CPMPC_*_MAX its
 * cpmpc_config.h defines (its buffers have those sizes), so one build serves every daqp design
 * up to them. */
#ifndef CPMPC_RT_H
#define CPMPC_RT_H

typedef struct {
  long generation;               /* unique per design set (an address can be reused) */
  const double* h_dense;         /* H, dense column-major (NV x NV) */
  const double* h_nz;            /* H's nonzeros in its sparsity */
  const double* hs_nz;           /* the soft QP's Hessian's nonzeros */
  const double* hinv;            /* H^-1, dense (for cpmpc_unconstrained) */
  const double* control_starts;  /* CPMPC_M [s] */
  const double* pred_times;      /* CPMPC_NP [s] */
  double omega, slack_weight;    /* [1/s], [-] */
  int n_out, n_flat;             /* the affine map out = c + J flat of the QP data */
  const int* j_rowptr;           /* CSR of J: n_out + 1 */
  const int* j_col;
  const double* j_val;
  const double* j_c;             /* c: n_out */
  /* the shape (read by a sized build only) */
  int m, np, r, nterm;           /* control samples, prediction samples, rows each, terminal */
  int a_nnz, as_nnz;             /* nonzeros of A and of the soft QP's A */
  const casadi_int* a_colind;    /* A's sparsity, CasADi column-compressed (NV + 1) */
  const casadi_int* a_row;       /* (a_nnz) */
} cpmpc_rt_design;

extern const cpmpc_rt_design* cpmpc_rt;

/* the QP data and the unconstrained step, evaluated from the run-time design */
int cpmpc_qp_data(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
                  int mem);
int cpmpc_lfb(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
              int mem);
/* make d the design of the next steps (the solver is set up again when it changes: another
 * address or another generation); 0, or -1 (nothing changed) if d does not fit this build
 * (sizes past its maxima, an affine map of other sizes) */
int cpmpc_rt_use(const cpmpc_rt_design* d);
void cpmpc_reload(void);

#define CPMPC_SLACK_WEIGHT (cpmpc_rt->slack_weight)
#define CPMPC_OMEGA (cpmpc_rt->omega)
#define cpmpc_h_dense (cpmpc_rt->h_dense)
#define cpmpc_h_nz (cpmpc_rt->h_nz)
#define cpmpc_hs_nz (cpmpc_rt->hs_nz)
#define cpmpc_control_starts (cpmpc_rt->control_starts)
#define cpmpc_pred_times (cpmpc_rt->pred_times)

#ifdef CPMPC_RT_SIZES  /* the sizes of cpmpc.h (there: the maxima) become the design's */
#undef CPMPC_M
#undef CPMPC_NP
#undef CPMPC_R
#undef CPMPC_NR
#undef CPMPC_NTERM
#define CPMPC_M (cpmpc_rt->m)
#define CPMPC_NP (cpmpc_rt->np)
#define CPMPC_R (cpmpc_rt->r)
#define CPMPC_NR (cpmpc_rt->m * cpmpc_rt->r)
#define CPMPC_NTERM (cpmpc_rt->nterm)
#define CPMPC_NV (2 * cpmpc_rt->m)
#define CPMPC_NA (CPMPC_NR + CPMPC_NTERM)
#define CPMPC_A_NNZ (cpmpc_rt->a_nnz)
#define CPMPC_AS_NNZ (cpmpc_rt->as_nnz)
#define cpmpc_a_colind (cpmpc_rt->a_colind)
#define cpmpc_a_row (cpmpc_rt->a_row)
#endif

#endif
