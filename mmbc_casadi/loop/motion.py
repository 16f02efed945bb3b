"""A scenario's sampled desired motion, one definition: for :func:`~.closed_loop.simulate` and
:class:`~.controller.Controller`.

Its own module so that the controller (which :mod:`.python_engine` imports) need not import
:mod:`.closed_loop` (which imports the engines): no import cycle.
"""

from __future__ import annotations

import numpy as np

from mmbc_casadi.config.scenario import Scenario


def desired_motion(sc: Scenario) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The sample times (s) of ``sc``'s run and the desired position (rad), velocity (rad/s) and
    acceleration (rad/s^2) at each, every array one row per sample."""
    sim, tr = sc.simulation, sc.trajectory
    t = np.arange(round(sim.duration_s * sim.sample_rate_hz) + 1) * (1.0 / sim.sample_rate_hz)
    return t, tr.motion().table(t)
