"""The symbolic model against an independent oracle and physical properties."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.lagrangian import lagrangian_functions
from helpers.oracle import mass_matrix as rne_mass_matrix
from helpers.oracle import payload_position as fk_payload_position
from helpers.oracle import potential, rne
from helpers.states import random_state

N_SAMPLES = 40


@pytest.fixture(scope="module")
def states(params):
    rng = np.random.default_rng(20261212)
    return [random_state(rng, params) for _ in range(N_SAMPLES)]


def _close(a, b, tol):
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.max(np.abs(a - b)) <= tol * scale, f"max diff {np.max(np.abs(a - b)):.3e} (scale {scale:.3g})"


def test_mass_matrix_matches_rne(model, params, states):
    for s in states:
        _close(model.mass_matrix(s["q"], s["payload"]), rne_mass_matrix(params, s["q"], s["payload"]), 1e-10)


def test_coriolis_gravity_and_inverse_dynamics_match_rne(model, params, states):
    z = np.zeros(params.dof)
    for s in states:
        q, qd, qdd, a = s["q"], s["qdot"], s["qddot"], s["payload"]
        _close(model.coriolis(q, qd, a), rne(params, q, qd, z, a, gravity=False), 1e-10)
        _close(model.gravity(q, a), rne(params, q, z, z, a), 1e-10)
        tau = model.inverse_dynamics(q, qd, qdd, a, friction=False)
        _close(tau, rne(params, q, qd, qdd, a), 1e-10)
        _close(model.inverse_dynamics(q, qd, qdd, a) - tau, model.friction(qd), 1e-12)


def test_newton_euler_model_matches_the_lagrangian(model, params, states):
    """The product's recursive Newton-Euler model against the energy-based Lagrangian form."""
    lag = lagrangian_functions(params)
    for s in states:
        q, qd, a = s["q"], s["qdot"], s["payload"]
        m, c, g = (np.array(v).squeeze() for v in lag(q, qd, a))
        _close(model.mass_matrix(q, a), m, 1e-10)
        _close(model.coriolis(q, qd, a), c, 1e-10)
        _close(model.gravity(q, a), g, 1e-10)


def test_mass_matrix_symmetric_positive_definite(model, states):
    for s in states:
        m = model.mass_matrix(s["q"], s["payload"])
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-14)
        assert np.linalg.eigvalsh(m).min() > 0


def test_mdot_minus_2c_is_skew(model, states):
    eps = 1e-6
    for s in states:
        q, qd, a = s["q"], s["qdot"], s["payload"]
        mdot = (model.mass_matrix(q + eps * qd, a) - model.mass_matrix(q - eps * qd, a)) / (2 * eps)
        c = model.coriolis_matrix(q, qd, a)
        skew = mdot - 2 * c
        assert np.max(np.abs(skew + skew.T)) < 1e-7
        _close(c @ qd, model.coriolis(q, qd, a), 1e-12)


def test_gravity_is_gradient_of_potential(model, params, states):
    eps = 1e-6
    for s in states:
        q, a = s["q"], s["payload"]
        grad = [(potential(params, q + eps * e, a) - potential(params, q - eps * e, a)) / (2 * eps)
                for e in np.eye(params.dof)]
        np.testing.assert_allclose(model.gravity(q, a), grad, atol=1e-6)


def test_payload_enters_affinely(model, params, states):
    for s in states:
        q, qd, qdd, a = s["q"], s["qdot"], s["qddot"], s["payload"]
        split = model.payload_split(q, qd)
        _close(split["M0"] + a * split["Mp"], model.mass_matrix(q, a), 1e-12)
        n_total = model.coriolis(q, qd, a) + model.gravity(q, a) + model.friction(qd)
        _close(split["n0"] + a * split["np"], n_total, 1e-12)
        yp = model.payload_regressor(q, qd, qdd)
        _close(model.inverse_dynamics(q, qd, qdd, a) - model.inverse_dynamics(q, qd, qdd, 0.0), a * yp, 1e-11)
        _close(yp, split["Mp"] @ qdd + split["np"], 1e-12)


def test_forward_dynamics_inverts_inverse_dynamics(model, states):
    for s in states:
        q, qd, qdd, a = s["q"], s["qdot"], s["qddot"], s["payload"]
        tau = model.inverse_dynamics(q, qd, qdd, a)
        _close(model.forward_dynamics(q, qd, tau, a), qdd, 1e-10)


def test_perturbation_jacobian_matches_central_differences(model, params, states):
    n, eps = params.dof, 1e-6
    for s in states[:15]:
        q, qd, a = s["q"], s["qdot"], s["payload"]
        tau = model.inverse_dynamics(q, qd, s["qddot"], a, friction=False)

        def rhs(x, tau=tau, a=a):
            return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], tau, a, friction=False)])

        x0 = np.concatenate([q, qd])
        fd = np.column_stack([(rhs(x0 + eps * e) - rhs(x0 - eps * e)) / (2 * eps) for e in np.eye(2 * n)])
        jac = model.perturbation_jacobian(q, qd, tau, a, friction=False)
        np.testing.assert_allclose(jac, fd, atol=1e-5 * max(1.0, np.abs(fd).max()))


def test_closed_loop_and_noise_input(model, params, states):
    n = params.dof
    kp, kv = np.array([100.0, 200.0, 50.0]), np.array([20.0, 30.0, 10.0])
    s = states[0]
    q, qd, a = s["q"], s["qdot"], s["payload"]
    tau = model.gravity(q, a)
    g = model.noise_input(q, a)
    np.testing.assert_array_equal(g[:n], 0.0)
    _close(g[n:], np.linalg.inv(model.mass_matrix(q, a)), 1e-12)
    f = model.closed_loop_matrix(q, qd, tau, a, kp, kv)
    expect = model.perturbation_jacobian(q, qd, tau, a) - g @ np.hstack([np.diag(kp), np.diag(kv)])
    _close(f, expect, 1e-12)


def test_phi_second_order_series_error_shrinks_as_dt_cubed(model, params, states):
    from scipy.linalg import expm  # here: its import costs a quarter second of every worker's collection

    kp, kv = np.array([100.0, 200.0, 50.0]), np.array([20.0, 30.0, 10.0])
    qw = np.ones(params.dof)
    s = states[1]
    q, qd, a = s["q"], s["qdot"], s["payload"]
    tau = model.gravity(q, a)
    f = model.closed_loop_matrix(q, qd, tau, a, kp, kv)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        phi, qd_mat, gamma = model.transition(q, qd, tau, a, kp, kv, qw, dt)
        errors.append(np.abs(phi - expm(f * dt)).max())
        g = model.noise_input(q, a)
        _close(qd_mat, g @ np.diag(qw) @ g.T * dt, 1e-12)
        _close(gamma, (np.eye(2 * params.dof) * dt + f * dt**2 / 2) @ g, 1e-12)
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(7.0 < r < 9.0 for r in ratios), (errors, ratios)  # halving dt divides the error by 2^3


def test_energy_is_conserved_in_unforced_frictionless_run(model, params):
    q = np.radians([10.0, -60.0, 120.0])
    qd = np.array([0.5, -0.3, 0.8])
    a, dt = 2.3, 1.0 / 142
    tau = np.zeros(params.dof)

    def energy(q, qd):
        return 0.5 * qd @ model.mass_matrix(q, a) @ qd + potential(params, q, a)

    e0 = energy(q, qd)
    assert sum(model.energy(q, qd, a)) == pytest.approx(e0, abs=1e-10)  # the kernel against the oracle's
    drift = 0.0
    for _ in range(142):  # 1 s of free fall, RK4 x 10 per period
        q, qd = model.plant_step(q, qd, tau, a, dt, friction=False)
        drift = max(drift, abs(energy(q, qd) - e0))
    assert np.all(np.isfinite(q))
    assert drift < 1e-6 * max(1.0, abs(e0)), f"energy drift {drift:.3e} J of {e0:.3f} J"


@pytest.mark.parametrize(
    ("pose_deg", "height", "reach"),
    [((0, -90, 90), 0.8636, 0.15141), ((0, -135, 135), 0.737129, 0.32211), ((90, -90, 45), 0.751483, 0.32739)],
)
def test_paper_poses_map_to_wrist_positions(model, params, pose_deg, height, reach):
    q = np.radians(pose_deg)
    p = model.payload_position(q)
    np.testing.assert_allclose(p, fk_payload_position(params, q), atol=1e-12)
    assert p[2] == pytest.approx(height, abs=1e-5)
    assert np.hypot(p[0], p[1]) == pytest.approx(reach, abs=1e-4)


def test_paper_to_dh_round_trip(model):
    q = np.radians([0.0, -90.0, 90.0])
    np.testing.assert_allclose(model.paper_to_dh(q), np.radians([0.0, 90.0, -90.0]))  # RTB's "qr" ready pose
    np.testing.assert_allclose(model.dh_to_paper(model.paper_to_dh(q)), q)


def test_payload_offset_against_the_oracle(model, params, states):
    """The payload's centre of mass moved along the forearm: the offset kernels against the RNE oracle."""
    from dataclasses import replace

    off = 0.25
    moved = replace(params, payload_offset_m=(params.payload_offset_m[0], params.payload_offset_m[1],
                                              params.payload_offset_m[2] + off))
    k = model.kernels.fresh("payload_torque")
    for s in states[:10]:
        q, qd, qdd, a = s["q"], s["qdot"], s["qddot"], s["payload"]
        for port, v in (("q", q), ("qd", qd), ("qdd", qdd), ("payload", a), ("payload_offset", off)):
            k.inp[port][...] = v
        k()
        expect = rne(moved, q, qd, qdd, a, motor=False) - rne(moved, q, qd, qdd, 0.0, motor=False)
        _close(k.out["tau_p"], expect, 1e-10)
        k.inp["payload_offset"][0] = 0.0
        k()
        _close(k.out["tau_p"], a * model.payload_regressor(q, qd, qdd), 1e-10)
