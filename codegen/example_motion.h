/* The examples' desired motion: the quintic rest-to-rest move of example_params.h (START, END, DURATION), the
 * formula of mmbc_casadi.sim.trajectory.Trajectory.rest_to_rest, for closed_loop_example.c and
 * robot_loop_example.c.  Include after example_params.h. */
#ifndef EXAMPLE_MOTION_H
#define EXAMPLE_MOTION_H

static void quintic(double t, double *q, double *qd, double *qdd) {
  for (int j = 0; j < N_DOF; ++j) {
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

#endif
