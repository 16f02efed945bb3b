/* The C controller's step latency: mmbc bench controller builds this against an arm's kernel library and the
 * mmbc_config.h of that arm's figure-2 controller, and feeds it a recorded run (samples.bin: per sample the encoder
 * reading and the desired position, velocity and acceleration, doubles), cycled until STEPS steps are timed (the
 * controller is initialised again at each pass, outside the timing).  Prints one JSON line: every step's
 * nanoseconds' median, p99, p99.9 and max, and the mean.
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "mmbc_config.h"
#include "mmbc_controller.h"

static int by_value(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: controller_bench SAMPLES.bin STEPS\n");
    return 2;
  }
  long steps = atol(argv[2]);
  FILE *f = fopen(argv[1], "rb");
  if (!f || steps <= 0) return 2;
  fseek(f, 0, SEEK_END);
  long rows = ftell(f) / (long)(4 * MMBC_N * sizeof(double));
  fseek(f, 0, SEEK_SET);
  double *data = malloc((size_t)rows * 4 * MMBC_N * sizeof(double));
  double *ns = malloc((size_t)steps * sizeof(double));
  if (!data || !ns || fread(data, sizeof(double), (size_t)rows * 4 * MMBC_N, f) != (size_t)rows * 4 * MMBC_N) return 2;
  fclose(f);
  static const mmbc_config cfg = MMBC_CONFIG_INIT;
  static mmbc_controller ctrl;
  double tau[MMBC_N], sum = 0.0;
  for (long done = 0; done < steps;) {
    if (MMBC_FN(controller_init)(&ctrl, &cfg) != MMBC_OK) return 1;
    for (long k = 0; k < rows && done < steps; ++k, ++done) {
      const double *row = data + k * 4 * MMBC_N;
      struct timespec t0, t1;
      clock_gettime(CLOCK_MONOTONIC, &t0);
      int rc = MMBC_FN(controller_step)(&ctrl, row, row + MMBC_N, row + 2 * MMBC_N, row + 3 * MMBC_N, tau);
      clock_gettime(CLOCK_MONOTONIC, &t1);
      if (rc != MMBC_OK) return 1;
      ns[done] = 1e9 * (double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec);
      sum += ns[done];
    }
  }
  qsort(ns, (size_t)steps, sizeof(double), by_value);
  printf("{\"steps\": %ld, \"mean_ns\": %.1f, \"median_ns\": %.1f, \"p99_ns\": %.1f, \"p999_ns\": %.1f, "
         "\"max_ns\": %.1f}\n", steps, sum / steps, ns[steps / 2], ns[(long)(0.99 * (steps - 1))],
         ns[(long)(0.999 * (steps - 1))], ns[steps - 1]);
  free(data);
  free(ns);
  return 0;
}
