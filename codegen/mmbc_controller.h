/* The MMBC controller in C, for a real-time loop: the generated kernels behind init and step.
 *
 * One state struct per controller, sized at compile time by the macros of the configuration
 * header that `mmbc export-c SCENARIO --out DIR` writes (DIR/mmbc_config.h):
 *
 *   MMBC_ARM      the arm's name (puma560, ur5, panda): the kernels' prefix, mmbc_<arm>_
 *   MMBC_N        joints             MMBC_K     hypotheses of the bank
 *   MMBC_W        window memories    MMBC_FIT   entries of the bank's fit (MMBC_K x 3)
 *   MMBC_SZ_ARG, MMBC_SZ_RES, MMBC_SZ_IW, MMBC_SZ_W   the kernels' work-buffer sizes (the largest)
 *   MMBC_CONFIG_INIT   the constants of that scenario's controller (gains, bank, filter noise, ...)
 *
 * Use (see codegen/robot_loop_example.c):
 *
 *   #include "mmbc_config.h"
 *   #include "mmbc_controller.h"
 *   static const mmbc_config cfg = MMBC_CONFIG_INIT;
 *   static mmbc_controller ctrl;                               // no malloc, anywhere
 *   if (mmbc_puma560_controller_init(&ctrl, &cfg) != 0) ...   // once
 *   every sample k (t = k dt):
 *     mmbc_puma560_controller_step(&ctrl, q_meas, q_des, qd_des, qdd_des, tau);   // rad in, N m out
 *
 * step takes this sample's encoder reading (rad, the model's joint coordinates) and desired
 * motion, and writes the torque to hold until the next sample, saturated at the arm's limits.
 * The first sample (no velocity estimate, no history), the velocity estimate, the bank's state
 * and the history of the previous sample are kept in the struct.  One struct per thread: the
 * kernels are pure functions and a controller touches only its own struct, so controllers in
 * different threads need no lock.  Every formula is a generated kernel (control_law,
 * mmbc_step_k<K>, desired_terms, actuate): the same ones the Python Controller and the fused
 * engine call.
 */
#ifndef MMBC_CONTROLLER_H
#define MMBC_CONTROLLER_H

#if !defined(MMBC_ARM) || !defined(MMBC_N) || !defined(MMBC_K) || !defined(MMBC_W) || !defined(MMBC_FIT)
#error "include the mmbc_config.h that mmbc export-c writes before mmbc_controller.h"
#endif

#define MMBC_CAT_(a, b) a##b
#define MMBC_CAT(a, b) MMBC_CAT_(a, b)
/* mmbc_<arm>_<name> */
#define MMBC_FN(name) MMBC_CAT(MMBC_CAT(MMBC_CAT(mmbc_, MMBC_ARM), _), name)

/* step's return codes */
#define MMBC_OK 0
#define MMBC_ERR_WORK 1        /* init: the work buffers are smaller than a kernel needs (another arm's config?) */
#define MMBC_ERR_KERNEL 2      /* a kernel reported a failure */
#define MMBC_ERR_NOT_FINITE 3  /* a measurement or desired value is NaN or inf */
#define MMBC_ERR_LIKELIHOOD 4  /* a filter's likelihood stopped being finite */

/* The constants of one controller (SI units, rad; matrices column-major). */
typedef struct {
  double dt;                            /* control period (s) */
  double kp[MMBC_N], kv[MMBC_N];        /* PD gains (N m/rad, N m s/rad) */
  double limit[MMBC_N];                 /* torque limits (N m) */
  double friction_scale;                /* 1: the model compensates friction */
  double a0;                            /* the payload estimate at t = 0 (kg) */
  double bank_kg[MMBC_K];               /* the hypotheses (kg) */
  double fit[MMBC_FIT];                 /* the windowed estimate's fit */
  double qw[MMBC_N], r_var[MMBC_N];     /* process noise (N^2 m^2 s), encoder variance (rad^2) */
  double floor_, memory, window_memories[MMBC_W], window_gamma, forcing, interpolate;
  double closed_loop, about_desired, restart;
  double P0[4 * MMBC_N * MMBC_N];       /* the filters' covariance at t = 0 */
  double log_p0[MMBC_K], support0[MMBC_K], windows0[MMBC_K * MMBC_W], best0;
} mmbc_config;

/* One controller's state: two copies of the bank's state, sample k reads one and writes the other. */
typedef struct {
  const mmbc_config *cfg;
  long sample;                          /* samples stepped so far */
  int side;
  double xhat[2][2 * MMBC_N * MMBC_K], P[2][4 * MMBC_N * MMBC_N], log_p[2][MMBC_K], support[2][MMBC_K];
  double windows[2][MMBC_K * MMBC_W], best[2], payload[2];
  double q_prev[MMBC_N], qd_prev[MMBC_N], tau_prev[MMBC_N], q_des_prev[MMBC_N], qd_des_prev[MMBC_N];
  double yp_prev[MMBC_N], tau_des0_prev[MMBC_N], yp[MMBC_N], tau_des0[MMBC_N];
  double probabilities[MMBC_K];         /* after the last step */
  double estimate;                      /* the payload estimate eq. 18 used at the last step (kg) */
  double qd_est[MMBC_N], tau_cmd[MMBC_N], noise[MMBC_N], saturated, valid, first;
  const casadi_real *arg[MMBC_SZ_ARG];
  casadi_real *res[MMBC_SZ_RES];
  casadi_int iw[MMBC_SZ_IW > 0 ? MMBC_SZ_IW : 1];
  casadi_real w[MMBC_SZ_W > 0 ? MMBC_SZ_W : 1];
} mmbc_controller;

int MMBC_FN(controller_init)(mmbc_controller *ctrl, const mmbc_config *cfg);
int MMBC_FN(controller_step)(mmbc_controller *ctrl, const double *q_meas, const double *q_des, const double *qd_des,
                             const double *qdd_des, double *tau_out);

#endif
