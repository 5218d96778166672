/* cpmpc_rt.h - a design's numbers as run-time data: the shared loop builds of workbench.codegen.
 *
 * Written by workbench.codegen.loop (template). A shared build compiles the step of one QP
 * *shape* (control samples, prediction samples, rows per sample, terminal rows, sparsity
 * patterns, plugin) once; the numbers of a design of that shape (H, the affine map of the QP
 * data, the schedule's times, omega, the slack weight) are set at run time through
 * cpmpc_rt_design. Included by cpmpc_config.h of such a build only (the robot packages compile
 * the numbers in). */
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
} cpmpc_rt_design;

extern const cpmpc_rt_design* cpmpc_rt;

/* the QP data and the unconstrained step, evaluated from the run-time design */
int cpmpc_qp_data(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
                  int mem);
int cpmpc_lfb(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
              int mem);
/* make d the design of the next steps (the solver is set up again when it changes: another
 * address or another generation) */
void cpmpc_rt_use(const cpmpc_rt_design* d);
void cpmpc_reload(void);

#define CPMPC_SLACK_WEIGHT (cpmpc_rt->slack_weight)
#define CPMPC_OMEGA (cpmpc_rt->omega)
#define cpmpc_h_dense (cpmpc_rt->h_dense)
#define cpmpc_h_nz (cpmpc_rt->h_nz)
#define cpmpc_hs_nz (cpmpc_rt->hs_nz)
#define cpmpc_control_starts (cpmpc_rt->control_starts)
#define cpmpc_pred_times (cpmpc_rt->pred_times)

#endif
