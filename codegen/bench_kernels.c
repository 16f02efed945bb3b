/* Time every generated kernel from C, with no Python in the loop.
 *
 * Built by `mmbc bench kernels`: compiled together with the generated source and a
 * kernel_list.h of X(symbol) lines written from mmbc_casadi.kernels.KERNELS (each symbol
 * prefixed, mmbc_<arm>_<kernel>).  Prints one line per kernel: "<symbol> <ns per call>", in the
 * thread's CPU time (on a shared machine a wall-clock run is preempted), the fastest of ROUNDS rounds.
 *
 * Usage: bench_kernels [MIN_SECONDS [INPUT_FOLDER]].  A kernel's inputs are 0.1 everywhere, or,
 * where INPUT_FOLDER holds <symbol>.bin, the doubles in it: one or more sets of inputs, each every
 * input's entries in port order, column-major (the samples of a real run, as the bench writes them for
 * the fused MMBC step, whose time depends on the state).  A round calls each set BATCH times in turn, in
 * order, so the time printed is the mean over the sets.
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

/* The input sets from <folder>/<name>.bin, *sets of them, each set's inputs contiguous in port order; NULL with
   *sets = 1 when there is no such file (the caller fills 0.1), NULL with *sets = 0 when the file is not a whole
   number of sets (or is empty, or the path does not fit). */
static casadi_real *read_inputs(const char *folder, const char *name, size_t per_set, size_t *sets) {
  char path[4096];
  *sets = 1;
  if (!folder) return NULL;
  if (snprintf(path, sizeof path, "%s/%s.bin", folder, name) >= (int)sizeof path) {
    *sets = 0;
    return NULL;
  }
  FILE *file = fopen(path, "rb");
  if (!file) return NULL;
  size_t cap = per_set, count = 0;
  casadi_real *data = malloc(sizeof(casadi_real) * cap);
  for (size_t got; (got = fread(data + count, sizeof(casadi_real), cap - count, file)) > 0;) {
    count += got;
    if (count == cap) data = realloc(data, sizeof(casadi_real) * (cap *= 2));
  }
  fclose(file);
  *sets = count > 0 && count % per_set == 0 ? count / per_set : 0;
  return data;
}

static int bench(const char *name, kernel_fn f, work_fn work, sparsity_fn sp_in, sparsity_fn sp_out,
                 count_fn n_in, count_fn n_out, double min_seconds, const char *folder) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  size_t per_set = 0, sets;
  for (casadi_int i = 0; i < n_in(); ++i) {
    const casadi_int *s = sp_in(i); /* dense: s[0] rows, s[1] cols */
    per_set += (size_t)(s[0] * s[1]);
  }
  casadi_real *data = read_inputs(folder, name, per_set > 0 ? per_set : 1, &sets);
  if (sets == 0) {
    fprintf(stderr, "%s/%s.bin: not whole sets of the kernel's inputs (or the path is too long)\n", folder, name);
    return 1;
  }
  if (!data) data = filled((casadi_int)per_set, 0.1);
  /* one argument vector per set, pointing into data */
  const casadi_real **arg = calloc(sets * (size_t)sz_arg, sizeof(*arg));
  for (size_t k = 0; k < sets; ++k) {
    size_t offset = k * per_set;
    for (casadi_int i = 0; i < n_in(); ++i) {
      const casadi_int *s = sp_in(i);
      arg[k * (size_t)sz_arg + (size_t)i] = data + offset;
      offset += (size_t)(s[0] * s[1]);
    }
  }
  casadi_real **res = calloc(sz_res, sizeof(*res));
  casadi_int *iw = calloc(sz_iw > 0 ? sz_iw : 1, sizeof(*iw));
  casadi_real *w = calloc(sz_w > 0 ? sz_w : 1, sizeof(*w));
  for (casadi_int i = 0; i < n_out(); ++i) {
    const casadi_int *s = sp_out(i);
    res[i] = filled(s[0] * s[1], 0.0);
  }
  /* ROUNDS rounds of at least min_seconds / ROUNDS each, every set called batch times in turn; the fastest
     round's time per call is printed: on a shared machine the others are slowed by what else runs, and the
     least disturbed is the kernel's own cost */
  double best = -1.0;
  for (int round = 0; round < ROUNDS; ++round) {
    long calls = 0, batch = 16;
    double t0 = now_s(), t;
    do {
      for (size_t k = 0; k < sets; ++k)
        for (long c = 0; c < batch; ++c) f(arg + k * (size_t)sz_arg, res, iw, w, 0);
      calls += batch * (long)sets;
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
