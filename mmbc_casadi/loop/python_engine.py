"""The Python engine: the public :class:`~mmbc_casadi.loop.controller.Controller` against the plant.

The plant is the package's own (:class:`~mmbc_casadi.sim.plant.Plant`) or, with
``simulation.plant = "mujoco"``, MuJoCo (:class:`~mmbc_casadi.sim.mujoco_plant.MujocoPlant`).

Per sample k: the plant's encoders (``measure``), then :meth:`Controller.step` (the velocity
estimate, the estimator's update from k = 1 on, eq. (18) or the estimator's own law, and the
saturation, each a compiled kernel), then the plant's actuators (``actuate``: saturation and
noise) and the arm over the period (``plant_step``).  This module only moves buffers and logs:
a user's own loop drives the same Controller.  The fused engine runs the same kernels inside
one compiled call.
"""

from __future__ import annotations

import numpy as np

from mmbc_casadi.config.scenario import Scenario
from mmbc_casadi.estimators.base import Estimator
from mmbc_casadi.loop.controller import Controller
from mmbc_casadi.loop.logs import Logs
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains
from mmbc_casadi.sim.mujoco_plant import MujocoPlant
from mmbc_casadi.sim.plant import Plant


def run_controller(estimator: type[Estimator], model: Model, sc: Scenario, gains: Gains,
                   desired: tuple[np.ndarray, np.ndarray, np.ndarray], terms: tuple[np.ndarray, np.ndarray],
                   truth: np.ndarray, noise: np.ndarray, dt: float) -> Logs:
    """Run one controller over the whole run; return its logs.

    Parameters
    ----------
    estimator : type of Estimator
        The controller's estimator class (from the registry).
    model : Model
        The arm and its kernels.
    sc : Mapping
        The resolved scenario.
    gains : Gains
        The PD gains of eq. (18).
    desired : (ndarray, ndarray, ndarray), each shape (samples, n)
        Desired position (rad), velocity (rad/s) and acceleration (rad/s^2) at every sample.
    terms : (ndarray, ndarray), each shape (samples, n)
        The payload regressor and the payload-free torque at the desired motion, every sample
        (:func:`mmbc_casadi.sim.controller.desired_terms`).
    truth : ndarray, shape (samples,)
        The plant's payload at every sample (kg).
    noise : ndarray, shape (samples - 1, n)
        Torque noise of each period (N m).
    dt : float
        Control period (s).

    Returns
    -------
    Logs
        The run's state, estimate, torque, probabilities, offset estimate and saturation count.
    """
    q_des = desired[0]
    steps = len(q_des) - 1
    t = np.arange(steps + 1) * dt
    ctrl = Controller._for_run(model, estimator, sc, t, desired, gains, terms, truth)
    plant = make_plant(model, sc, q_des[0], noise, dt)
    logs = Logs.allocate(steps + 1, model.n, ctrl.probabilities, ctrl.estimator.uses_offset)
    for k in range(steps + 1):
        q_meas = logs.q_meas[k]  # type: ignore[index]
        q_meas[:] = plant.measure(q_des[k])
        tau = ctrl.step(q_meas)  # its errors name the controller and the time
        logs.record(k, plant.x, ctrl)
        plant.actuate(tau)  # the torque is saturated already: the plant adds its noise
        logs.saturated += ctrl.saturated
        logs.tau[k] = plant.applied
        if k == steps:
            break
        plant.integrate(truth[k])
    return logs


def make_plant(model: Model, sc: Scenario, q0: np.ndarray, noise: np.ndarray, dt: float) -> Plant:
    """The scenario's plant (``simulation.plant``): the package's own, or MuJoCo's, at rest at ``q0`` (rad).

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    sc : Scenario
        The resolved scenario.
    q0 : ndarray, shape (n,)
        Initial position (rad).
    noise : ndarray, shape (samples - 1, n)
        Torque noise of each period (N m).
    dt : float
        Control period (s).

    Returns
    -------
    Plant
        :class:`~mmbc_casadi.sim.plant.Plant` or :class:`~mmbc_casadi.sim.mujoco_plant.MujocoPlant`.
    """
    sim = sc.simulation
    if sim.plant == "mujoco":
        return MujocoPlant(model, q0, dt, sim.friction, sim.quantization, noise, sc.payload.offset_m,
                           sim.mujoco_friction, sim.mujoco_integrator, sim.mujoco_timestep_s)
    return Plant(model, q0, dt, sim.substeps, sim.friction, sim.quantization, noise, sc.payload.offset_m,
                 sim.friction_model)
