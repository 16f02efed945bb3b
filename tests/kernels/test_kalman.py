"""The bank's Kalman filter step against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

N = 3


def _set(k, **values):
    for name, v in values.items():
        k.inp[name][...] = v


def _common(k, rng):
    _set(k, q=np.radians([10.0, -120.0, 100.0]), qd=[0.3, -0.2, 0.5], tau=[5.0, 40.0, 3.0], payload=1.7,
         friction_scale=1.0, kp=[150.0, 400.0, 90.0], kv=[20.0, 50.0, 12.0], qw=[0.5, 0.7, 0.3], dt=1 / 142,
         r_var=[1e-8, 5e-9, 1.2e-8], yp=rng.normal(size=N) * 5, mismatch=0.8, closed_loop=1.0)


def test_filter_step_equals_textbook_equations(model):
    """Eqs. 8-12 written out in numpy from the transition kernel's Phi, Qd, Gamma."""
    rng = np.random.default_rng(1)
    k = model.kernels.fresh("filter_step")
    _common(k, rng)
    a = rng.normal(size=(2 * N, 2 * N)) * 1e-3
    P = a @ a.T
    xhat = rng.normal(size=2 * N) * 1e-3
    z = rng.normal(size=N) * 1e-3
    _set(k, P=P, xhat=xhat, z=z)
    k()
    i = k.inp
    phi, qd, gamma = model.transition(i["q"], i["qd"], i["tau"], i["payload"][0], i["kp"], i["kv"], i["qw"],
                                      i["dt"][0])
    H = np.hstack([np.eye(N), np.zeros((N, N))])
    R = np.diag(i["r_var"])
    x_pri = phi @ xhat + gamma @ (-i["mismatch"][0] * i["yp"])  # eq. 8 plus the payload forcing
    p_pri = phi @ P @ phi.T + qd  # eq. 9
    A = H @ p_pri @ H.T + R
    K = p_pri @ H.T @ np.linalg.inv(A)  # eq. 12
    r = z - H @ x_pri
    np.testing.assert_allclose(k.out["xhat_new"], x_pri + K @ r, rtol=1e-9, atol=1e-15)  # eq. 10
    np.testing.assert_allclose(k.out["P_new"], p_pri - K @ H @ p_pri, rtol=1e-7, atol=1e-18)  # eq. 11
    np.testing.assert_allclose(k.out["residual"], r, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(k.out["whitened"], np.linalg.solve(A, r), rtol=1e-8)
    from scipy.stats import multivariate_normal  # here: its import costs half a second of every worker's collection

    np.testing.assert_allclose(k.out["loglik"][0], multivariate_normal(np.zeros(N), A).logpdf(r), rtol=1e-10)
    np.testing.assert_allclose(k.out["dz_da"], -H @ gamma @ i["yp"], rtol=1e-10)
    np.testing.assert_allclose(k.out["P_new"], k.out["P_new"].T, rtol=0, atol=0)


def test_static_filter_equals_batch_least_squares(model):
    """dt = 0 makes Phi = I and Qd = 0: the filter must reproduce the batch weighted mean."""
    rng = np.random.default_rng(2)
    k = model.kernels.fresh("filter_step")
    _common(k, rng)
    r_var = np.array([1e-6, 4e-6, 2.5e-7])
    prior = 1e-4
    _set(k, dt=0.0, r_var=r_var, mismatch=0.0, xhat=np.zeros(2 * N), P=np.eye(2 * N) * prior)
    truth = np.array([1e-3, -2e-3, 5e-4])
    zs = truth + rng.normal(size=(50, N)) * np.sqrt(r_var)
    for z in zs:
        _set(k, z=z)
        k()
        _set(k, xhat=k.out["xhat_new"], P=k.out["P_new"])
    info = 1 / prior + len(zs) / r_var
    batch = (zs.sum(axis=0) / r_var) / info
    np.testing.assert_allclose(k.out["xhat_new"][:N], batch, rtol=1e-9)
    np.testing.assert_allclose(np.diag(k.out["P_new"])[:N], 1 / info, rtol=1e-9)
    np.testing.assert_allclose(k.out["xhat_new"][N:], 0.0, atol=1e-15)  # velocities unobserved: untouched


def test_desired_terms_split_the_inverse_dynamics_at_the_payload(model):
    """desired_terms' regressor is payload_regressor's at the desired motion, exactly, and tau_des0 + a yp_des
    is ID(desired; a): the torque model's forcing needs no inverse dynamics per sample."""
    rng = np.random.default_rng(3)
    q, qd, qdd = (rng.uniform(-1.5, 1.5, (20, N)) for _ in range(3))
    yp_des, tau_des0 = model.along("desired_terms", q_des=q, qd_des=qd, qdd_des=qdd, friction=True)
    (yp,) = model.along("payload_regressor", q=q, qdot=qd, qddot=qdd)
    np.testing.assert_array_equal(yp_des, yp)
    for a in (0.0, 1.7, 5.0):
        (tau,) = model.along("inverse_dynamics", q=q, qdot=qd, qddot=qdd, payload=a, friction=True)
        np.testing.assert_allclose(tau_des0 + a * yp_des, tau, rtol=0, atol=1e-12)


@pytest.mark.parametrize("about_desired", [0.0, 1.0])
def test_torque_model_forcing_is_the_excess_over_the_desired_torque(model, about_desired):
    """closed_loop = 0: u = tau - (tau_des0 + a_hat yp) - mismatch yp enters the prediction through Gamma; about
    the desired motion the desired torque also ramps to the next sample's, w = -(ID_next - ID) with a_j = a_hat +
    mismatch, through Gamma1 = (dt^2/2 + dt^3/6 F) G: Gamma's position rows / 3, its velocity rows / 2."""
    rng = np.random.default_rng(4)
    k = model.kernels.fresh("filter_step")
    _common(k, rng)
    _set(k, closed_loop=0.0, tau_des0=[3.0, 35.0, 2.0], payload_estimate=1.2, xhat=np.zeros(2 * N),
         P=np.eye(2 * N) * 1e-8, z=np.zeros(N), about_desired=about_desired, tau_des0_next=[3.5, 34.0, 2.2],
         yp_des_next=k.inp["yp"] + rng.normal(size=N) * 0.1)
    k()
    i = k.inp
    tr = model.kernels.fresh("transition")
    for port in tr.inp:
        tr.inp[port][...] = i[port]
    tr()
    gamma = tr.out["Gamma"]
    a_j = i["payload_estimate"][0] + i["mismatch"][0]
    u = i["tau"] - (i["tau_des0"] + i["payload_estimate"][0] * i["yp"]) - i["mismatch"][0] * i["yp"]
    w = -((i["tau_des0_next"] - i["tau_des0"]) + a_j * (i["yp_des_next"] - i["yp"])) * about_desired
    ramp = np.concatenate([(gamma @ w)[:N] / 3, (gamma @ w)[N:] / 2])
    np.testing.assert_allclose(k.out["residual"], -(gamma @ u + ramp)[:N], rtol=1e-9)


def test_covariance_stays_symmetric_positive_definite_over_a_long_run(model):
    """10,000 filter steps from P = 0 at states along a swinging motion: P+ is exactly symmetric and its smallest
    eigenvalue stays positive (the update subtracts K A K' from P-, so round-off must not make it indefinite)."""
    rng = np.random.default_rng(3)
    k = model.kernels.fresh("filter_step")
    _common(k, rng)
    P = np.zeros((2 * N, 2 * N))
    smallest = np.inf
    for step in range(10_000):
        t = step / 142
        _set(k, P=P, q=np.radians([10.0, -120.0, 100.0]) + 0.5 * np.sin([t, 1.3 * t, 0.7 * t]),
             qd=0.5 * np.cos([t, 1.3 * t, 0.7 * t]), xhat=np.zeros(2 * N), z=rng.normal(size=N) * 1e-4)
        k()
        P = k.out["P_new"].copy()
        assert np.array_equal(P, P.T)
        if step > 0:
            smallest = min(smallest, np.linalg.eigvalsh(P).min() / np.abs(P).max())
    assert smallest > 0, smallest
