/* The MMBC controller in C: see mmbc_controller.h.  Compile with the configuration header of
 * `mmbc export-c` on the include path, and the arm's generated kernels (generated/mmbc_<arm>.c). */
#include <math.h>
#include <string.h>

#include "mmbc_config.h"
#include "mmbc_controller.h"

#define STEP_K MMBC_CAT(mmbc_step_k, MMBC_K)

typedef int (*kernel_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

static int fits(work_fn work) {
  casadi_int a, r, i, w;
  if (work(&a, &r, &i, &w) != 0) return 0;
  return a <= MMBC_SZ_ARG && r <= MMBC_SZ_RES && i <= (MMBC_SZ_IW > 0 ? MMBC_SZ_IW : 1) &&
         w <= (MMBC_SZ_W > 0 ? MMBC_SZ_W : 1);
}

static int call(mmbc_controller *c, kernel_fn f) { return f(c->arg, c->res, c->iw, c->w, 0) ? MMBC_ERR_KERNEL : 0; }

static int all_finite(const double *v, int n) {
  for (int j = 0; j < n; ++j)
    if (!isfinite(v[j])) return 0;
  return 1;
}

int MMBC_FN(controller_init)(mmbc_controller *c, const mmbc_config *cfg) {
  if (!fits(MMBC_FN(control_law_work)) || !fits(MMBC_FN(desired_terms_work)) || !fits(MMBC_FN(actuate_work)) ||
      !fits(MMBC_FN(MMBC_CAT(STEP_K, _work))))
    return MMBC_ERR_WORK;
  memset(c, 0, sizeof *c);
  c->cfg = cfg;
  memcpy(c->P[0], cfg->P0, sizeof c->P[0]);
  memcpy(c->log_p[0], cfg->log_p0, sizeof c->log_p[0]);
  memcpy(c->support[0], cfg->support0, sizeof c->support[0]);
  memcpy(c->windows[0], cfg->windows0, sizeof c->windows[0]);
  c->best[0] = cfg->best0;
  c->payload[0] = cfg->a0;
  c->estimate = cfg->a0;
  for (int j = 0; j < MMBC_K; ++j) c->probabilities[j] = exp(cfg->log_p0[j]);
  c->valid = 1.0;
  return MMBC_OK;
}

int MMBC_FN(controller_step)(mmbc_controller *c, const double *q_meas, const double *q_des, const double *qd_des,
                             const double *qdd_des, double *tau_out) {
  const mmbc_config *g = c->cfg;
  if (!all_finite(q_meas, MMBC_N) || !all_finite(q_des, MMBC_N) || !all_finite(qd_des, MMBC_N) ||
      !all_finite(qdd_des, MMBC_N))
    return MMBC_ERR_NOT_FINITE;
  /* what depends on the desired motion alone: the payload regressor and the payload-free torque */
  c->arg[0] = q_des;
  c->arg[1] = qd_des;
  c->arg[2] = qdd_des;
  c->arg[3] = &g->friction_scale;
  c->res[0] = c->yp;
  c->res[1] = c->tau_des0;
  if (call(c, MMBC_FN(desired_terms))) return MMBC_ERR_KERNEL;
  int s = c->side, o = 1 - s;
  if (c->sample == 0) { /* the first sample: no velocity estimate, no history; eq. 18 with a0 */
    memset(c->qd_est, 0, sizeof c->qd_est);
    const casadi_real *in[] = {q_meas, c->qd_est, q_des, qd_des, qdd_des, &g->a0, &g->friction_scale, g->kp, g->kv};
    memcpy(c->arg, in, sizeof in);
    c->res[0] = c->tau_cmd;
    if (call(c, MMBC_FN(control_law))) return MMBC_ERR_KERNEL;
    c->estimate = g->a0;
  } else { /* the bank's update from the last sample's history, then eq. 18 with the new estimate */
    const casadi_real *in[] = {q_meas, c->q_prev, c->qd_prev, c->tau_prev, q_des, qd_des, qdd_des, c->xhat[s],
                               c->P[s], c->log_p[s], c->support[s], &c->best[s], c->windows[s], &c->payload[s],
                               g->bank_kg, g->fit, g->kp, g->kv, g->qw, &g->dt, g->r_var, &g->friction_scale,
                               &g->floor_, &g->memory, g->window_memories, &g->window_gamma, &g->forcing,
                               &g->interpolate, &g->closed_loop, c->yp_prev, c->tau_des0_prev, &g->about_desired,
                               c->yp, c->tau_des0, c->q_des_prev, c->qd_des_prev, &g->restart};
    casadi_real *out[] = {c->xhat[o], c->P[o], c->log_p[o], c->support[o], c->windows[o], &c->best[o],
                          &c->payload[o], c->probabilities, c->qd_est, c->tau_cmd, &c->valid};
    memcpy(c->arg, in, sizeof in);
    memcpy(c->res, out, sizeof out);
    if (call(c, MMBC_FN(STEP_K))) return MMBC_ERR_KERNEL;
    if (c->valid != 1.0) return MMBC_ERR_LIKELIHOOD;
    c->estimate = c->payload[o];
    c->side = o;
  }
  /* saturation at the arm's limits (the actuate kernel, without noise) */
  c->arg[0] = c->tau_cmd;
  c->arg[1] = c->noise;
  c->arg[2] = g->limit;
  c->res[0] = tau_out;
  c->res[1] = 0; /* tau_plant: not needed */
  c->res[2] = &c->saturated;
  if (call(c, MMBC_FN(actuate))) return MMBC_ERR_KERNEL;
  /* this sample is the next one's history */
  memcpy(c->q_prev, q_meas, sizeof c->q_prev);
  memcpy(c->qd_prev, c->qd_est, sizeof c->qd_prev);
  memcpy(c->tau_prev, tau_out, sizeof c->tau_prev);
  memcpy(c->q_des_prev, q_des, sizeof c->q_des_prev);
  memcpy(c->qd_des_prev, qd_des, sizeof c->qd_des_prev);
  memcpy(c->yp_prev, c->yp, sizeof c->yp_prev);
  memcpy(c->tau_des0_prev, c->tau_des0, sizeof c->tau_des0_prev);
  c->sample += 1;
  return MMBC_OK;
}
