from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.arm.params import load_params


@pytest.fixture(scope="session")
def params():
    return load_params("puma560")


@pytest.fixture(scope="session")
def model():
    return mmbc_casadi.load_model("puma560", backend="compiled")


@pytest.fixture(scope="session")
def vm_model():
    return mmbc_casadi.load_model("puma560", backend="vm")


def random_state(rng: np.random.Generator, params, payload_max: float = 10.0) -> dict:
    """Random joint state over the workspace (joint limits) and payloads 0-10 kg."""
    lim = params.joint_limits
    return {
        "q": rng.uniform(lim[:, 0], lim[:, 1]),
        "qdot": rng.uniform(-2.5, 2.5, params.dof),
        "qddot": rng.uniform(-5, 5, params.dof),
        "payload": float(rng.uniform(0.0, payload_max)),
    }
