/* A stand-in robot loop around the C controller (mmbc_controller.h): what a real-time loop on an
 * arm looks like, with the arm itself simulated.
 *
 * Every sample: read the encoders, compute the desired motion, step the controller, apply its
 * torque for one period.  Here the "robot" is the package's own model of the PUMA-560 (the
 * plant_step kernel, RK4 x 10, carrying 2.3 kg) and its encoders the measure kernel; on a real
 * arm those two calls are the driver's.  The controller's constants come from mmbc_config.h
 * (`mmbc export-c fig2 --out DIR` writes one; generated/ holds figure 2's), the plant's from
 * example_params.h.  Build and run with `make -C codegen robot` (committed files only).  Prints
 * one JSON line: every sample's torque and estimate, and the final estimate.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "example_params.h"
#include "example_motion.h"
#include "mmbc_config.h"
#include "mmbc_controller.h"

/* The stand-in robot: one kernel call, with work buffers of its own (allocated once). */
typedef struct {
  const casadi_real *arg[64];
  casadi_real *res[64];
  casadi_int iw[64];
  casadi_real *w;
} robot_call;

static int robot(robot_call *r, int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int)) {
  return f(r->arg, r->res, r->iw, r->w, 0);
}

int main(void) {
  static const mmbc_config cfg = MMBC_CONFIG_INIT;
  static mmbc_controller ctrl;
  if (mmbc_puma560_controller_init(&ctrl, &cfg) != MMBC_OK) {
    fprintf(stderr, "error: the controller's work buffers are too small for these kernels\n");
    return 1;
  }
  robot_call r;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  mmbc_puma560_plant_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_arg > 64 || sz_res > 64 || sz_iw > 64) return 1;
  r.w = calloc(sz_w > 1024 ? sz_w : 1024, sizeof(casadi_real));
  double x[2 * MMBC_N] = {0}, x_next[2 * MMBC_N], q_meas[MMBC_N], z[MMBC_N], tau[MMBC_N];
  double q_des[MMBC_N], qd_des[MMBC_N], qdd_des[MMBC_N], payload = PAYLOAD, quantize = QUANTIZE;
  double friction = FRICTION, dt = DT;
  for (int j = 0; j < MMBC_N; ++j) x[j] = START[j];
  printf("{\"samples\": [");
  for (int k = 0; k <= STEPS; ++k) {
    quintic(k * DT, q_des, qd_des, qdd_des);
    r.arg[0] = x;  /* the encoders */
    r.arg[1] = q_des;
    r.arg[2] = QUANTUM;
    r.arg[3] = &quantize;
    r.res[0] = q_meas;
    r.res[1] = z;
    if (robot(&r, mmbc_puma560_measure)) return 1;
    int rc = mmbc_puma560_controller_step(&ctrl, q_meas, q_des, qd_des, qdd_des, tau);
    if (rc != MMBC_OK) {
      fprintf(stderr, "error: sample %d: controller_step returned %d\n", k, rc);
      return 1;
    }
    printf("%s[%.17g, %.17g, %.17g, %.17g]", k ? ", " : "", tau[0], tau[1], tau[2], ctrl.estimate);
    r.arg[0] = x;  /* the arm over one period, the torque held */
    r.arg[1] = tau;
    r.arg[2] = &payload;
    r.arg[3] = &friction;
    r.arg[4] = &dt;
    r.res[0] = x_next;
    if (robot(&r, mmbc_puma560_plant_step)) return 1;
    for (int j = 0; j < 2 * MMBC_N; ++j) x[j] = x_next[j];
  }
  printf("], \"payload_estimate_final\": %.17g}\n", ctrl.estimate);
  free(r.w);
  return 0;
}
