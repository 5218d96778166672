/* cpmpc_check.h - the checks of a tick's data and of every solution, one rule for all steps
 * (included by cpmpc.c, cpmpc_adapt.c and cpmpc_timing.c).
 *
 * Written by workbench.codegen (template). The same rules as Python's
 * (workbench.mpc.status.holds): a solution is applied only if it is finite and every row
 * and bound holds within CPMPC_FEAS_TOL, and a NaN anywhere holds nowhere: a NaN row of the
 * data (a NaN in con_a, which DAQP's slack test never adds to its working set) is not
 * verified, so the plan is not applied, in the fixed, location and location_timing steps
 * alike. Static inline: a unit that does not call one of them does not warn. */
#ifndef CPMPC_CHECK_H
#define CPMPC_CHECK_H

/* whether x[0..n-1] holds no inf and no NaN: x - x is +0 for a finite value and NaN
 * otherwise, and a sum with a NaN in it is NaN; four independent sums, which the compiler
 * pairs into vector operations (no branch per value) */
static inline int cpmpc_all_finite(const double* x, int n) {
  double a0 = 0, a1 = 0, a2 = 0, a3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    a0 += x[i] - x[i]; a1 += x[i + 1] - x[i + 1];
    a2 += x[i + 2] - x[i + 2]; a3 += x[i + 3] - x[i + 3];
  }
  for (; i < n; ++i) a0 += x[i] - x[i];
  return a0 + a1 + a2 + a3 == 0;
}

/* lb[i] <= ub[i] for every i, a NaN bound refused (CasADi's conic checks its inputs so before
 * it calls the plugin) */
static inline int cpmpc_ordered(const double* lb, const double* ub, int n) {
  int i;
  for (i = 0; i < n; ++i) if (!(lb[i] <= ub[i])) return 0;
  return 1;
}

/* every v[i] within [lo[i] - CPMPC_FEAS_TOL, hi[i] + CPMPC_FEAS_TOL]; a NaN holds nowhere */
static inline int cpmpc_within(const double* v, const double* lo, const double* hi, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(v[i] >= lo[i] - CPMPC_FEAS_TOL && v[i] <= hi[i] + CPMPC_FEAS_TOL)) return 0;
  return 1;
}
#endif
