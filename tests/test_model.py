"""The numpy API: names, shapes, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError

Q = np.radians([0.0, -135.0, 135.0])


def test_api_shapes(model):
    z = np.zeros(3)
    assert model.mass_matrix(Q, 2.3).shape == (3, 3)
    for v in (model.coriolis(Q, z, 1.0), model.gravity(Q, 1.0), model.friction(z),
              model.inverse_dynamics(Q, z, z, 1.0), model.forward_dynamics(Q, z, z, 1.0)):
        assert v.shape == (3,)
    assert model.perturbation_jacobian(Q, z, z, 1.0).shape == (6, 6)
    assert model.noise_input(Q, 1.0).shape == (6, 3)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda m: m.mass_matrix(np.zeros(2)), "q"),
        (lambda m: m.mass_matrix(np.zeros((3, 1))), "q"),
        (lambda m: m.mass_matrix([0.0, np.nan, 0.0]), "q"),
        (lambda m: m.coriolis(Q, [0.0, np.inf, 0.0]), "qdot"),
        (lambda m: m.gravity(Q, -1.0), "payload"),
        (lambda m: m.gravity(Q, np.nan), "payload"),
        (lambda m: m.gravity(Q, 1e3), "payload"),
        (lambda m: m.gravity(Q, "heavy"), "payload"),
        (lambda m: m.inverse_dynamics(Q, Q, "abc"), "qddot"),
        (lambda m: m.forward_dynamics(Q, Q, [1.0, 2.0]), "tau"),
        (lambda m: m.plant_step(Q, Q, Q, 1.0, -0.1), "dt"),
    ],
)
def test_bad_input_names_the_argument(model, call, field):
    with pytest.raises(ValidationError) as err:
        call(model)
    assert err.value.field == field
    assert str(err.value).startswith(f"{field}:")


def test_unknown_model_name():
    with pytest.raises(ValidationError, match=r"unknown model 'puma600'.*puma560"):
        mmbc_casadi.load_model("puma600")


def test_unknown_backend():
    with pytest.raises(mmbc_casadi.errors.KernelError, match="backend: unknown 'gpu'"):
        mmbc_casadi.load_model(backend="gpu")
