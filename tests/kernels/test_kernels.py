"""Every compiled C kernel against CasADi's symbolic (VM) evaluation of the same Function."""

from __future__ import annotations

import numpy as np
import pytest

from mmbc_casadi.kernels.declaration import ANALYSIS_KERNELS, INPUTS, KERNELS, KERNELS_BY_NAME, input_shape

N_DRAWS = 25


def random_input(port: str, n: int, params, rng: np.random.Generator, k: int | None = None,
                 bank: np.ndarray | None = None) -> np.ndarray:
    """A plausible random value for each declared input port (``k``, ``bank``: the fused step's)."""
    shape = input_shape(port, n, k)
    lim = params.joint_limits
    if port in ("q", "q_des", "q_meas", "q_prev", "q_des_prev"):
        return rng.uniform(lim[:, 0], lim[:, 1])
    if port == "bank_xhat":
        return rng.normal(size=shape) * 1e-3
    if port == "log_p":
        p = rng.uniform(0.01, 1.0, k)
        return np.log(p / p.sum())
    if port == "support":
        return -rng.uniform(0, 50, k)
    if port == "best":
        return np.array([float(rng.integers(-1, k))])
    if port == "bank_kg":
        return bank
    if port == "fit":
        return np.linalg.pinv(np.vander(bank, 3)) if k >= 3 else np.zeros(shape)
    if port in ("floor",):
        return np.array([1e-3])
    if port == "memory":
        return np.array([0.97])
    if port == "window_memories":
        return np.exp(-(1 / 142) / np.array([0.04, 0.08, 0.16, 0.32, 0.64]))
    if port == "window_gamma":
        return np.array([rng.uniform(1.0, 3.0)])
    if port == "windows":
        return -rng.uniform(0, 50, shape) * np.linspace(0.1, 1.0, shape[1])
    if port == "interpolate":
        return np.array([float(rng.integers(0, 3))])
    if port in ("forcing", "first", "closed_loop"):
        return np.array([float(rng.integers(0, 2))])
    if port == "tau_prev":
        return rng.uniform(-80, 80, n)
    if port == "x":
        return np.concatenate([rng.uniform(lim[:, 0], lim[:, 1]), rng.uniform(-2.5, 2.5, n)])
    if port in ("payload", "payload_true"):  # a mass: the mass matrix is positive definite (its Cholesky factor)
        return np.array([rng.uniform(0.0, 10.0)])
    if port == "mismatch":
        return np.array([rng.uniform(-10.0, 10.0)])
    if port == "friction_scale":
        return np.array([float(rng.integers(0, 2))])
    if port in ("dt", "h"):
        return np.array([rng.uniform(1e-3, 1e-2)])
    if port in ("kp",):
        return rng.uniform(50, 500, n)
    if port in ("kv",):
        return rng.uniform(5, 50, n)
    if port in ("qw", "r_var"):
        return rng.uniform(1e-9, 1e-2, n) if port == "r_var" else rng.uniform(1e-3, 1.0, n)
    if port in ("P", "Pa"):
        a = rng.normal(size=shape) * 1e-3
        return a @ a.T + 1e-8 * np.eye(shape[0])
    if port == "tau":
        return rng.uniform(-80, 80, n)
    if port == "payload_noise":
        return np.array([rng.uniform(0.1, 20.0)])
    if port == "xa":
        return np.concatenate([rng.normal(size=shape[0] - 1) * 1e-3, rng.uniform(0.0, 5.0, 1)])
    if port == "xhat":
        return rng.normal(size=shape[0]) * 1e-3
    if port == "z":
        return rng.normal(size=n) * 1e-3
    if shape[1] == 1:
        return rng.uniform(-3, 3, shape[0])
    return rng.uniform(-1, 1, shape)


def test_every_port_has_a_generator():
    assert set(INPUTS) == {p for k in (*KERNELS, *ANALYSIS_KERNELS) for p in k.inputs}


@pytest.mark.parametrize("name", [k.name for k in (*KERNELS, *ANALYSIS_KERNELS)])
def test_compiled_equals_symbolic(name, model, vm_model, params):
    rng = np.random.default_rng(sum(map(ord, name)))
    c, v = model.kernels[name], vm_model.kernels[name]
    assert model.backend == "compiled" and vm_model.backend == "vm"
    k = KERNELS_BY_NAME[name].bank_size
    for _ in range(N_DRAWS):
        bank = np.sort(rng.choice(np.arange(0.0, 20.0, 0.25), size=k, replace=False)) if k else None
        for port in KERNELS_BY_NAME[name].inputs:
            value = random_input(port, params.dof, params, rng, k, bank)
            c.inp[port][...] = value.reshape(c.inp[port].shape)
            v.inp[port][...] = value.reshape(v.inp[port].shape)
        c()
        v()
        for out in c.out:
            a, b = c.out[out], v.out[out]
            assert np.all(np.isfinite(b)), (name, out)
            rel = np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300) if np.any(b) else np.max(np.abs(a))
            assert rel <= 1e-12, f"{name}.{out}: relative error {rel:.2e}"
