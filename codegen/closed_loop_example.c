/* The MMBC closed loop in C alone: the generated kernels, no Python.
 *
 * The figure-2 scenario without torque noise: a quintic move; before the run, one call of
 * desired_terms per sample (the payload regressor and the payload-free torque of the desired
 * motion, what the loop needs of the desired motion alone); then, at every sample, one call
 * of sample_mmbc_k<K>, the kernel the fused engine calls: the encoders (measure), the
 * velocity estimate, the bank with its probabilities and estimate, eq. 18, saturation
 * (actuate) and the PUMA-560 over the period (plant_step, RK4 x 10).  This file holds no
 * formula of the loop: only the trajectory, the gain design and the bookkeeping of the
 * logs.  Build and run it with `make -C codegen run` (committed files only: generated/
 * holds the kernels and example_params.h, the constants python -m mmbc_casadi.codegen
 * writes from the shipped parameter file and figure-2 scenario); `mmbc bench` and a test
 * build it too.  Prints one JSON line; a non-finite likelihood stops it with exit status 1
 * and an error line naming the time.  See codegen/README.md.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mmbc_puma560.h"
#include "example_params.h"
#include "example_motion.h"

#define N N_DOF
#define CAT(a, b) a##b
#define XCAT(a, b) CAT(a, b)
#define SAMPLE XCAT(mmbc_puma560_sample_mmbc_k, BANK_K)
#define SAMPLE_WORK XCAT(SAMPLE, _work)

typedef int (*kernel_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

typedef struct {
  kernel_fn f;
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
} binding;

static binding bind(kernel_fn f, work_fn work) {
  casadi_int a, r, i, w;
  work(&a, &r, &i, &w);
  binding b = {f, calloc(a, sizeof(casadi_real *)), calloc(r, sizeof(casadi_real *)),
               calloc(i > 0 ? i : 1, sizeof(casadi_int)), calloc(w > 0 ? w : 1, sizeof(casadi_real))};
  return b;
}

static void call(binding *b) {
  if (b->f(b->arg, b->res, b->iw, b->w, 0)) {
    fprintf(stderr, "kernel failed\n");
    exit(1);
  }
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(void) {
  static double qdes[STEPS + 1][N], vdes[STEPS + 1][N], ades[STEPS + 1][N];
  for (int k = 0; k <= STEPS; ++k) quintic(k * DT, qdes[k], vdes[k], ades[k]);
  double fr = FRICTION;

  /* What depends on the desired motion alone, once per sample before the run (desired_terms). */
  static double ypdes[STEPS + 1][N], taudes0[STEPS + 1][N];
  binding terms = bind(mmbc_puma560_desired_terms, mmbc_puma560_desired_terms_work);
  for (int k = 0; k <= STEPS; ++k) {
    terms.arg[0] = qdes[k];
    terms.arg[1] = vdes[k];
    terms.arg[2] = ades[k];
    terms.arg[3] = &fr;
    terms.res[0] = ypdes[k];
    terms.res[1] = taudes0[k];
    call(&terms);
  }

  /* PD gains: critical damping at the smallest no-payload inertia along the path. */
  double kp[N], kv[N], jmin[N], zero = 0.0, mm[N * N];
  for (int j = 0; j < N; ++j) jmin[j] = INFINITY;
  binding mass = bind(mmbc_puma560_mass_matrix, mmbc_puma560_mass_matrix_work);
  for (int k = 0; k <= STEPS; ++k) {
    mass.arg[0] = qdes[k];
    mass.arg[1] = &zero;
    mass.res[0] = mm;
    call(&mass);
    for (int j = 0; j < N; ++j) jmin[j] = fmin(jmin[j], mm[j * N + j]);
  }
  for (int j = 0; j < N; ++j) {
    kp[j] = WN * WN * jmin[j];
    kv[j] = 2 * ZETA * WN * jmin[j];
  }

  /* Loop state, twice: sample k reads one copy and writes the other (ping-pong). */
  double x[2][2 * N], qm[2][N], qdest[2][N], applied[2][N];
  double xh[2][2 * N * BANK_K], cov[2][4 * N * N], logp[2][BANK_K], sup[2][BANK_K], win[2][BANK_K * N_WINDOWS];
  double best[2];
  double ahat[2];
  memset(x, 0, sizeof x);
  memset(qm, 0, sizeof qm);
  memset(qdest, 0, sizeof qdest);
  memset(applied, 0, sizeof applied);
  memset(xh, 0, sizeof xh);
  memset(cov, 0, sizeof cov);
  memset(sup, 0, sizeof sup);
  memset(win, 0, sizeof win);
  memcpy(cov[0], P0, sizeof cov[0]);
  for (int j = 0; j < BANK_K; ++j) logp[0][j] = -log((double)BANK_K);
  best[0] = -1.0;
  ahat[0] = A0;
  for (int j = 0; j < N; ++j) x[0][j] = qdes[0][j];
  double dt = DT, floor_ = FLOOR, memory = MEMORY, forcing = FORCING, interp = INTERPOLATE;
  double gamma = WINDOW_GAMMA, closed_loop = CLOSED_LOOP, about_desired = ABOUT_DESIRED, restart = RESTART;
  double quantize = QUANTIZE, payload = PAYLOAD, first = 1.0, valid = 1.0, saturated = 0.0;
  double noise[N] = {0}, prob[BANK_K];

  binding step = bind(SAMPLE, SAMPLE_WORK);
  double sum_e2 = 0.0, lock = -1.0, step_time = 0.0;
  int side = 0;
  for (int k = 0; k <= STEPS; ++k) {
    int o = 1 - side;
    int prev = k > 0 ? k - 1 : 0;
    const casadi_real *in[] = {x[side], qm[side], qdest[side], applied[side], ades[prev], qdes[k], vdes[k], ades[k],
                               xh[side], cov[side], logp[side], sup[side], &best[side], win[side], &ahat[side],
                               BANK, FIT, kp, kv, QW, &dt, RVAR, &fr, &floor_, &memory, WINDOW_MEMORIES, &gamma,
                               &forcing, &interp, &closed_loop, ypdes[prev], taudes0[prev], &about_desired, ypdes[k],
                               taudes0[k], qdes[prev], vdes[prev], &restart, &first, &payload, noise, QUANTUM, &quantize, LIMIT};
    casadi_real *out[] = {xh[o], cov[o], logp[o], sup[o], win[o], &best[o], &ahat[o], prob, qdest[o], &valid,
                          x[o], qm[o], applied[o], &saturated};
    memcpy(step.arg, in, sizeof in);
    memcpy(step.res, out, sizeof out);
    double t0 = now_s();
    call(&step);
    step_time += now_s() - t0;
    if (valid != 1.0) {
      fprintf(stderr, "error: t = %.4f s: a filter gave a non-finite likelihood\n", k * DT);
      return 1;
    }
    double e2 = qdes[k][1] - x[side][1];
    sum_e2 += e2 * e2;
    if (fabs(ahat[o] - payload) > LOCK_TOLERANCE) lock = -1.0;
    else if (lock < 0) lock = k * DT;
    first = 0.0;
    side = o;
  }
  printf("{\"payload_estimate_final\": %.17g, \"lock_time_s\": %.17g, \"rms_e2_deg\": %.17g, "
         "\"sample_ns\": %.1f}\n",
         ahat[side], lock, sqrt(sum_e2 / (STEPS + 1)) * 180.0 / M_PI, 1e9 * step_time / (STEPS + 1));
  return 0;
}
