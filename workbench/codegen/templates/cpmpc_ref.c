/* cpmpc_ref.c - capture-point reference of a walk over the MPC horizon (Sec. 3.5, eq. 22).
 *
 * The same computation as workbench.model.reference (CPReference.xi(t + pred_times, t_now=t)):
 * segment 0 = initial double support, segment k = 1..n = step k (ZMP at the centre of f_k),
 * segment n+1 = final stance (ZMP between f_n and f_{n+1}); the window of the segment of t
 * previews `preview` next segments, the last previewed one being a stop. No heap. */
#include <math.h>
#include "cpmpc.h"
#include "cpmpc_config.h"

#define MAXSEG CPMPC_REF_MAX_SEGMENTS

static double seg_start(const cpmpc_walk* w, int i) {
  double t_step = w->t_ds + w->t_ss;
  if (i <= 0) return 0.0;
  if (i <= w->n_steps) return w->t_init + (i - 1) * t_step;
  return w->t_init + w->n_steps * t_step;
}

static int segment(const cpmpc_walk* w, double t) {
  int nseg = w->n_steps + 2, i = 0, k;
  for (k = 0; k < nseg; ++k) if (seg_start(w, k) <= t) i = k;  /* searchsorted right - 1 */
  return i;
}

static void zmp_of(const cpmpc_walk* w, int i, double p[2]) {
  const double* f = w->feet;
  int n = w->n_steps;
  if (i >= 1 && i <= n) { p[0] = f[2 * i]; p[1] = f[2 * i + 1]; }
  else if (i == n + 1) {
    p[0] = 0.5 * f[2 * n] + 0.5 * f[2 * (n + 1)];
    p[1] = 0.5 * f[2 * n + 1] + 0.5 * f[2 * (n + 1) + 1];
  } else { p[0] = 0; p[1] = 0; }
}

int cpmpc_reference(const cpmpc_walk* w, double t, double xi_ref[2 * CPMPC_NP_MAX]) {
  static double xi_ini[MAXSEG][2], zmp[MAXSEG][2];
  const double om = CPMPC_OMEGA;
  int n1 = w->n_steps + 1, jw, last, i, k, c;
  if (w->n_steps < 1 || w->n_steps + 2 > MAXSEG) return -1;
  jw = segment(w, t);
  last = w->preview <= 0 ? n1 : (jw + w->preview < n1 ? jw + w->preview : n1);
  for (i = 0; i <= n1; ++i) zmp_of(w, i, zmp[i]);
  xi_ini[last][0] = zmp[last][0]; xi_ini[last][1] = zmp[last][1];
  for (i = last - 1; i >= (jw > 1 ? jw : 1); --i) {
    double decay = exp(-om * (seg_start(w, i + 1) - seg_start(w, i)));
    for (c = 0; c < 2; ++c) xi_ini[i][c] = zmp[i][c] + (xi_ini[i + 1][c] - zmp[i][c]) * decay;
  }
  if (jw == 0) {
    double decay = exp(-om * (seg_start(w, 1) - seg_start(w, 0)));
    for (c = 0; c < 2; ++c) {
      double rest = 0.5 * w->feet[c] + 0.5 * w->feet[2 + c];
      zmp[0][c] = (rest - decay * xi_ini[1][c]) / (1.0 - decay);
      xi_ini[0][c] = rest;
    }
  }
  for (k = 0; k < CPMPC_NP; ++k) {
    double tau = t + cpmpc_pred_times[k], dt, growth;
    int s = segment(w, tau), stop;
    i = s > jw ? s : jw;
    stop = i >= last;
    if (i > last) i = last;
    dt = tau - seg_start(w, i);
    if (dt < 0) dt = 0;
    growth = stop ? 0.0 : exp(om * dt);
    for (c = 0; c < 2; ++c) xi_ref[2 * k + c] = zmp[i][c] + growth * (xi_ini[i][c] - zmp[i][c]);
  }
  return 0;
}
