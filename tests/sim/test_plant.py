"""The simulated arm: encoder quantization, and the fused RK4 step against its sub-steps."""

from __future__ import annotations

import numpy as np


def test_quantized_measurements_are_whole_counts(model):
    from mmbc_casadi.sim.plant import Plant

    plant = Plant(model, np.radians([0.0, -135.0, 135.0]) + 1e-5, 1 / 142, 10, True, True, np.zeros((1, 3)))
    counts = plant.measure() / model.params.quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(plant.measure() - plant.q) <= model.params.quantum / 2 + 1e-15)


def test_plant_step_equals_substeps(model):
    ks = model.kernels
    x = np.array([0.1, -2.0, 2.0, 0.3, -0.2, 0.1])
    sub = ks["rk4_substep"]
    sub.inp["tau"][:] = [5.0, 30.0, -1.0]
    sub.inp["payload"][:] = 2.3
    sub.inp["friction_scale"][:] = 1.0
    sub.inp["h"][:] = (1 / 142) / 10
    xi = x.copy()
    for _ in range(10):
        sub.inp["x"][:] = xi
        sub()
        xi = sub.out["x_next"].copy()
    qn, qdn = model.plant_step(x[:3], x[3:], [5.0, 30.0, -1.0], 2.3, 1 / 142)
    np.testing.assert_allclose(np.concatenate([qn, qdn]), xi, rtol=0, atol=1e-14)
