/* Time every generated kernel from C, with no Python in the loop.
 *
 * Built by `mmbc bench kernels`: compiled together with the generated source and a
 * kernel_list.h of X(symbol) lines written from mmbc_casadi.kernels.KERNELS (each symbol
 * prefixed, mmbc_<arm>_<kernel>).  Prints one line per kernel: "<symbol> <ns per call>", in the
 * thread's CPU time (on a shared machine a wall-clock run is preempted), the fastest of ROUNDS rounds.
 *
 * Usage: bench_kernels [MIN_SECONDS [INPUT_FOLDER]].  A kernel's inputs are 0.1 everywhere, or,
 * where INPUT_FOLDER holds <symbol>.bin, the doubles in it: every input's entries in port order,
 * column-major (a real sample's inputs, as the bench writes them for the fused MMBC step).
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "arm_header.h" /* written by the bench: #include "mmbc_<arm>.h" */

#define ROUNDS 5

typedef int (*kernel_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef const casadi_int *(*sparsity_fn)(casadi_int);
typedef casadi_int (*count_fn)(void);

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts); /* CPU time: a shared machine preempts wall-clock runs */
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static casadi_real *filled(casadi_int nnz, casadi_real value) {
  casadi_real *p = malloc(sizeof(casadi_real) * (nnz > 0 ? nnz : 1));
  for (casadi_int i = 0; i < nnz; ++i) p[i] = value;
  return p;
}

/* Fill the inputs from <folder>/<name>.bin when there is one: 0 if read whole (or no file), 1 if malformed
   or if the path does not fit. */
static int read_inputs(const char *folder, const char *name, const casadi_real **arg, sparsity_fn sp_in,
                       count_fn n_in) {
  char path[4096];
  if (!folder) return 0;
  if (snprintf(path, sizeof path, "%s/%s.bin", folder, name) >= (int)sizeof path) return 1;
  FILE *file = fopen(path, "rb");
  if (!file) return 0;
  int bad = 0;
  for (casadi_int i = 0; i < n_in() && !bad; ++i) {
    const casadi_int *s = sp_in(i);
    size_t count = (size_t)(s[0] * s[1]);
    bad = fread((casadi_real *)arg[i], sizeof(casadi_real), count, file) != count;
  }
  bad = bad || fgetc(file) != EOF;
  fclose(file);
  return bad;
}

static int bench(const char *name, kernel_fn f, work_fn work, sparsity_fn sp_in, sparsity_fn sp_out,
                 count_fn n_in, count_fn n_out, double min_seconds, const char *folder) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real **arg = calloc(sz_arg, sizeof(*arg));
  casadi_real **res = calloc(sz_res, sizeof(*res));
  casadi_int *iw = calloc(sz_iw > 0 ? sz_iw : 1, sizeof(*iw));
  casadi_real *w = calloc(sz_w > 0 ? sz_w : 1, sizeof(*w));
  for (casadi_int i = 0; i < n_in(); ++i) {
    const casadi_int *s = sp_in(i); /* dense: s[0] rows, s[1] cols */
    arg[i] = filled(s[0] * s[1], 0.1);
  }
  for (casadi_int i = 0; i < n_out(); ++i) {
    const casadi_int *s = sp_out(i);
    res[i] = filled(s[0] * s[1], 0.0);
  }
  if (read_inputs(folder, name, arg, sp_in, n_in)) {
    fprintf(stderr, "%s/%s.bin: not the kernel's inputs (wrong size, or the path is too long)\n", folder, name);
    return 1;
  }
  /* ROUNDS rounds of at least min_seconds / ROUNDS each; the fastest round's time per call is printed: on a
     shared machine the others are slowed by what else runs, and the least disturbed is the kernel's own cost */
  double best = -1.0;
  for (int round = 0; round < ROUNDS; ++round) {
    long calls = 0, batch = 16;
    double t0 = now_s(), t;
    do {
      for (long k = 0; k < batch; ++k) f(arg, res, iw, w, 0);
      calls += batch;
      if (batch < (1L << 20)) batch *= 2;
      t = now_s() - t0;
    } while (t < min_seconds / ROUNDS);
    if (best < 0 || t / calls < best) best = t / calls;
  }
  printf("%s %.1f\n", name, 1e9 * best);
  return 0;
}

int main(int argc, char **argv) {
  double min_seconds = argc > 1 ? atof(argv[1]) : 0.2;
  const char *folder = argc > 2 ? argv[2] : NULL;
#define X(name) \
  if (bench(#name, name, name##_work, name##_sparsity_in, name##_sparsity_out, name##_n_in, name##_n_out, \
            min_seconds, folder)) return 1;
#include "kernel_list.h"
#undef X
  return 0;
}
