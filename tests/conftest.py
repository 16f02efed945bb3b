from __future__ import annotations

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

