/* The MMBC closed loop in C alone: the generated kernels, no Python.
 *
 * The figure-2 scenario without torque noise: a quintic move, the PUMA-560 integrated by
 * the plant_step kernel (RK4 x 10, torque held and saturated), quantized encoders, the
 * fused mmbc_step_k<K> kernel for the bank, the estimate and eq. 18 at every sample.
 * Built and run by `mmbc bench` (and a test), which writes example_params.h from the
 * shipped parameter file and scenario.  Prints one JSON line.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "kernel_header.h"
#include "example_params.h"

#define N N_DOF
#define CAT(a, b) a##b
#define XCAT(a, b) CAT(a, b)
#define STEP XCAT(mmbc_step_k, BANK_K)
#define STEP_WORK XCAT(STEP, _work)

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

static void quintic(double t, double *q, double *qd, double *qdd) {
  for (int j = 0; j < N; ++j) {
    double d = END[j] - START[j];
    if (t <= 0.0 || t >= DURATION) {
      q[j] = t <= 0.0 ? START[j] : END[j];
      qd[j] = qdd[j] = 0.0;
      continue;
    }
    double s = t / DURATION;
    q[j] = START[j] + d * (10 * s * s * s - 15 * s * s * s * s + 6 * s * s * s * s * s);
    qd[j] = d / DURATION * (30 * s * s - 60 * s * s * s + 30 * s * s * s * s);
    qdd[j] = d / (DURATION * DURATION) * (60 * s - 180 * s * s + 120 * s * s * s);
  }
}

int main(void) {
  static double qdes[STEPS + 1][N], vdes[STEPS + 1][N], ades[STEPS + 1][N];
  for (int k = 0; k <= STEPS; ++k) quintic(k * DT, qdes[k], vdes[k], ades[k]);

  /* PD gains: critical damping at the smallest no-payload inertia along the path. */
  double kp[N], kv[N], jmin[N], zero = 0.0, mm[N * N];
  for (int j = 0; j < N; ++j) jmin[j] = INFINITY;
  binding mass = bind(mass_matrix, mass_matrix_work);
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

  /* Estimator state, twice: the step reads one copy and writes the other. */
  double xh[2][2 * N * BANK_K], cov[2][4 * N * N], logp[2][BANK_K], sup[2][BANK_K], best[2], ahat[2];
  memset(xh, 0, sizeof xh);
  memset(cov, 0, sizeof cov);
  memset(sup, 0, sizeof sup);
  for (int j = 0; j < BANK_K; ++j) logp[0][j] = -log((double)BANK_K);
  best[0] = -1.0;
  ahat[0] = A0;
  double dt = DT, fr = FRICTION, floor_ = FLOOR, memory = MEMORY, forcing = FORCING, interp = INTERPOLATE;
  double payload = PAYLOAD;

  double x[2 * N] = {0}, xn[2 * N], qm[N], qprev[N], qdprev[N] = {0}, qdest[N], tau[N], applied[N] = {0};
  double prob[BANK_K];
  for (int j = 0; j < N; ++j) x[j] = qdes[0][j];

  binding step = bind(STEP, STEP_WORK), law = bind(control_law, control_law_work);
  binding plant = bind(plant_step, plant_step_work);
  plant.arg[0] = x; plant.arg[1] = applied; plant.arg[2] = &payload; plant.arg[3] = &fr; plant.arg[4] = &dt;
  plant.res[0] = xn;

  double sum_e2 = 0.0, lock = -1.0, step_time = 0.0;
  int side = 0;
  for (int k = 0; k <= STEPS; ++k) {
    for (int j = 0; j < N; ++j) qm[j] = round(x[j] / QUANTUM[j]) * QUANTUM[j];
    if (k == 0) {
      double a0 = A0;
      const casadi_real *in[] = {qm, qdprev, qdes[0], vdes[0], ades[0], &a0, &fr, kp, kv};
      memcpy(law.arg, in, sizeof in);
      law.res[0] = tau;
      call(&law);
    } else {
      const casadi_real *in[] = {qm, qprev, qdprev, applied, ades[k - 1], qdes[k], vdes[k], ades[k],
                                 xh[side], cov[side], logp[side], sup[side], &best[side], &ahat[side], BANK, FIT,
                                 kp, kv, QW, &dt, RVAR, &fr, &floor_, &memory, &forcing, &interp};
      casadi_real *out[] = {xh[1 - side], cov[1 - side], logp[1 - side], sup[1 - side], &best[1 - side],
                            &ahat[1 - side], prob, qdest, tau};
      memcpy(step.arg, in, sizeof in);
      memcpy(step.res, out, sizeof out);
      double t0 = now_s();
      call(&step);
      step_time += now_s() - t0;
      side = 1 - side;
      memcpy(qdprev, qdest, sizeof qdest);
    }
    double e2 = qdes[k][1] - x[1];
    sum_e2 += e2 * e2;
    if (fabs(ahat[side] - payload) > LOCK_TOLERANCE) lock = -1.0;
    else if (lock < 0) lock = k * DT;
    if (k == STEPS) break;
    for (int j = 0; j < N; ++j) applied[j] = fmax(-LIMIT[j], fmin(LIMIT[j], tau[j]));
    call(&plant);
    memcpy(x, xn, sizeof x);
    memcpy(qprev, qm, sizeof qm);
  }
  printf("{\"payload_estimate_final\": %.17g, \"lock_time_s\": %.17g, \"rms_e2_deg\": %.17g, "
         "\"fused_step_ns\": %.1f}\n",
         ahat[side], lock, sqrt(sum_e2 / (STEPS + 1)) * 180.0 / M_PI, 1e9 * step_time / STEPS);
  return 0;
}
