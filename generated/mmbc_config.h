/* mmbc_config.h: the C controller's sizes and constants (figure 2): arm puma560,
 * MMBC with K = 3 hypotheses, 142 Hz.  Written by mmbc export-c; do not edit.  See codegen/mmbc_controller.h. */
#ifndef MMBC_CONFIG_H
#define MMBC_CONFIG_H
#include "mmbc_puma560.h"
#define MMBC_ARM puma560
#define MMBC_N 3
#define MMBC_K 3
#define MMBC_W 5
#define MMBC_FIT 9
#define MMBC_SZ_ARG 52
#define MMBC_SZ_RES 21
#define MMBC_SZ_IW 1
#define MMBC_SZ_W 530
#define MMBC_CONFIG_INIT { \
  .dt = 0.007042253521126761, \
  .kp = {527.751491994, 934.777279992, 154.438499686}, \
  .kv = {70.3668655993, 124.636970666, 20.5917999581}, \
  .limit = {97.6, 186.4, 89.4}, \
  .friction_scale = 1.0, \
  .a0 = 0.0, \
  .bank_kg = {0.0, 2.5, 5.0}, \
  .fit = {0.08, -0.6, 1, -0.16, 0.8, 0, 0.08, -0.2, 0}, \
  .qw = {0.01, 0.01, 0.01}, \
  .r_var = {8.392173147469104e-10, 4.4221769248807734e-10, 1.1406496813777276e-09}, \
  .floor_ = 0.001, \
  .memory = 0.976799196858, \
  .window_memories = {0.49449148271, 0.70320088361, 0.868623876804, 0.931999933907, 0.982548439855}, \
  .window_gamma = 2.5, \
  .forcing = 1.0, \
  .interpolate = 2.0, \
  .closed_loop = 0.0, \
  .about_desired = 1.0, \
  .restart = 3.0, \
  .P0 = {8.39217314747e-10, 0, 0, 0, 0, 0, 0, 4.42217692488e-10, 0, 0, 0, 0, 0, 0, 1.14064968138e-09, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, \
  .log_p0 = {-1.09861228867, -1.09861228867, -1.09861228867}, \
  .support0 = {0.0, 0.0, 0.0}, \
  .windows0 = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, \
  .best0 = -1.0, \
}
#endif
