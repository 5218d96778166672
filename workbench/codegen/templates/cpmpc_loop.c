/* cpmpc_loop.c - one whole controller tick in C, for the workbench's simulation loops.
 *
 * Written by workbench.codegen.loop (template). Per tick: the CP reference over the horizon
 * (cpmpc_reference), the support rows of each control sample looked up in a table of the walk's
 * phases, then cpmpc_step. The design's numbers (cpmpc_rt.h), the walk and its phase table are
 * data set by the caller, so one build serves every design of the same QP shape. The same inputs as workbench.mpc.HorizonInputs:
 * the rows of a control sample are those of the last phase starting at or before its start
 * time t + cpmpc_control_starts[i] (the first phase before that). No heap. */
#include "cpmpc.h"
#include "cpmpc_config.h"

/* the walk's phases: n_phases start times [s] (non-decreasing) and CPMPC_R rows each:
 * a[2*(j*R + r) + {0,1}], lb[j*R + r], ub[j*R + r] */
typedef struct {
  int n_phases;
  const double* t_start;
  const double* a;
  const double* lb;
  const double* ub;
} cpmpc_supports;

static int phase_of(const cpmpc_supports* s, double t) {
  int lo = 0, hi = s->n_phases - 1, mid;  /* the last j with t_start[j] <= t, else 0 */
  if (s->n_phases < 1 || t < s->t_start[0]) return 0;
  while (lo < hi) {
    mid = (lo + hi + 1) / 2;
    if (s->t_start[mid] <= t) lo = mid; else hi = mid - 1;
  }
  return lo;
}

/* the step's inputs at time t [s] of design d; 0, -1 if the walk is too long for the C
 * reference, -2 if d does not fit this build (cpmpc_rt_use) */
int cpmpc_loop_inputs(const cpmpc_rt_design* d, const cpmpc_walk* w, const cpmpc_supports* s,
                      double t, double xi_ref[2 * CPMPC_NP_MAX],
                      double con_a[2 * CPMPC_NR_MAX], double con_lb[CPMPC_NR_MAX],
                      double con_ub[CPMPC_NR_MAX]) {
  int i, r;
  if (cpmpc_rt_use(d) != 0) return -2;
  if (cpmpc_reference(w, t, xi_ref) != 0) return -1;
  for (i = 0; i < CPMPC_M; ++i) {
    int j = phase_of(s, t + cpmpc_control_starts[i]);
    for (r = 0; r < CPMPC_R; ++r) {
      int k = i * CPMPC_R + r, q = j * CPMPC_R + r;
      con_a[2 * k] = s->a[2 * q];
      con_a[2 * k + 1] = s->a[2 * q + 1];
      con_lb[k] = s->lb[q];
      con_ub[k] = s->ub[q];
    }
  }
  return 0;
}

/* one tick of design d: the status of cpmpc_step, or the negative code of cpmpc_loop_inputs */
int cpmpc_loop_tick(const cpmpc_rt_design* d, const cpmpc_walk* w, const cpmpc_supports* s,
                    double t, const double xi[2], const double p_prev[2], double p[2],
                    double P[2 * CPMPC_M_MAX]) {
  static double xi_ref[2 * CPMPC_NP_MAX], con_a[2 * CPMPC_NR_MAX], con_lb[CPMPC_NR_MAX];
  static double con_ub[CPMPC_NR_MAX];
  int r = cpmpc_loop_inputs(d, w, s, t, xi_ref, con_a, con_lb, con_ub);
  if (r != 0) return r;
  return cpmpc_step(xi, p_prev, xi_ref, con_a, con_lb, con_ub, p, P);
}

/* the sizes the library was built for: M, NP, R (a sized build: their maxima), the longest
 * walk (steps) it previews, and whether it is sized (1: any design within those maxima, the
 * terminal rows of CPMPC_NTERM_MAX included; 0: the one shape) */
void cpmpc_loop_sizes(int out[5]) {
  out[0] = CPMPC_M_MAX;
  out[1] = CPMPC_NP_MAX;
  out[2] = CPMPC_R_MAX;
  out[3] = CPMPC_REF_MAX_SEGMENTS - 2;
#ifdef CPMPC_RT_SIZES
  out[4] = 1;
#else
  out[4] = 0;
#endif
}
