"""The one declaration of every kernel: its name, inputs and outputs.

The code generator, the runtime loader, the VM fallback and the equivalence tests all
read :data:`KERNELS`.  Shapes are written in terms of ``n`` (the arm's joints).  Every
input is a dense column vector or matrix in SI units, angles in the paper's convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .symbolic import SymbolicArm

PLANT_SUBSTEPS = 10
"""RK4 sub-steps per control period fused into the ``plant_step`` kernel."""

# Every input port, its shape and meaning.  Shapes: "n" joints, "2n" state, "1" scalar.
INPUTS: dict[str, tuple[str, str, str]] = {
    "q": ("n", "1", "joint angles, paper convention (rad)"),
    "qd": ("n", "1", "joint velocities (rad/s)"),
    "qdd": ("n", "1", "joint accelerations (rad/s^2)"),
    "tau": ("n", "1", "joint torques, link side (N m)"),
    "payload": ("1", "1", "point-mass payload at the wrist centre (kg)"),
    "friction_scale": ("1", "1", "1 = friction on, 0 = off"),
    "x": ("2n", "1", "plant state [q; qd]"),
    "dt": ("1", "1", "control period (s)"),
    "h": ("1", "1", "integration step (s)"),
    "kp": ("n", "1", "proportional gains (N m/rad)"),
    "kv": ("n", "1", "derivative gains (N m s/rad)"),
    "qw": ("n", "1", "torque noise strength Q, diagonal (N^2 m^2 s)"),
    "q_des": ("n", "1", "desired angles (rad)"),
    "qd_des": ("n", "1", "desired velocities (rad/s)"),
    "qdd_des": ("n", "1", "desired accelerations (rad/s^2)"),
    "xhat": ("2n", "1", "filter state: [q - q_des; qd - qd_des] estimate"),
    "P": ("2n", "2n", "filter covariance"),
    "z": ("n", "1", "measured position error q_meas - q_des (rad)"),
    "r_var": ("n", "1", "measurement noise variance, diagonal of R (rad^2)"),
    "yp": ("n", "1", "payload regressor Y_p (N m/kg)"),
    "mismatch": ("1", "1", "hypothesis payload minus the controller's estimate (kg)"),
}


@dataclass(frozen=True)
class Kernel:
    """One generated C function: name, ordered inputs, (name, rows, cols) outputs."""

    name: str
    doc: str
    inputs: tuple[str, ...]
    outputs: tuple[tuple[str, str, str], ...]
    bank_size: int | None = None  # K, for the ports whose shapes say "K"


KERNELS: tuple[Kernel, ...] = (
    Kernel("mass_matrix", "M(q; a) = D(q; a) + N^2 M, kg m^2", ("q", "payload"), (("M", "n", "n"),)),
    Kernel("coriolis", "Coriolis/centripetal vector C(q, qd) qd, N m", ("q", "qd", "payload"), (("c", "n", "1"),)),
    Kernel("coriolis_matrix", "C(q, qd) from Christoffel symbols", ("q", "qd", "payload"), (("C", "n", "n"),)),
    Kernel("gravity", "gravity load g(q; a), N m", ("q", "payload"), (("g", "n", "1"),)),
    Kernel("friction", "viscous + Coulomb friction, N m", ("qd", "friction_scale"), (("f", "n", "1"),)),
    Kernel(
        "payload_split", "affine payload split M = M0 + a Mp, n = n0 + a np (n: c + g + friction)",
        ("q", "qd", "friction_scale"), (("M0", "n", "n"), ("Mp", "n", "n"), ("n0", "n", "1"), ("np", "n", "1")),
    ),
    Kernel("payload_regressor", "Y_p = d tau / d a, N m/kg", ("q", "qd", "qdd"), (("yp", "n", "1"),)),
    Kernel(
        "inverse_dynamics", "tau = M qdd + c + g + friction", ("q", "qd", "qdd", "payload", "friction_scale"),
        (("tau", "n", "1"),),
    ),
    Kernel(
        "forward_dynamics", "qdd = M^-1 (tau - c - g - friction)", ("q", "qd", "tau", "payload", "friction_scale"),
        (("qdd", "n", "1"),),
    ),
    Kernel(
        "perturbation_jacobian", "F' = d[qd; f] / d[q; qd] at fixed tau",
        ("q", "qd", "tau", "payload", "friction_scale"), (("Fp", "2n", "2n"),),
    ),
    Kernel("noise_input", "G = [0; M^-1] (eq. 20)", ("q", "payload"), (("G", "2n", "n"),)),
    Kernel(
        "closed_loop_matrix", "F = F' - G K (eq. 19), K = [diag(kp) diag(kv)]",
        ("q", "qd", "tau", "payload", "friction_scale", "kp", "kv"), (("F", "2n", "2n"),),
    ),
    Kernel(
        "transition", "Phi (eq. 22), Qd (eq. 23) and the input matrix Gamma = (I dt + F dt^2/2) G",
        ("q", "qd", "tau", "payload", "friction_scale", "kp", "kv", "qw", "dt"),
        (("Phi", "2n", "2n"), ("Qd", "2n", "2n"), ("Gamma", "2n", "n")),
    ),
    Kernel(
        "filter_step",
        "one Kalman filter of the bank: predict (eqs. 8-9 with the payload forcing Gamma u,"
        " u = -mismatch yp) and update (eqs. 10-12, Joseph form); Gaussian log-likelihood of"
        " the residual and its whitened form A^-1 r; dz_da = -H Gamma yp, the measurement's sensitivity"
        " to the payload (rad/kg); r' A^-1 r; the score dz_da' A^-1 r",
        ("xhat", "P", "z", "q", "qd", "tau", "payload", "friction_scale", "kp", "kv", "qw", "dt",
         "r_var", "yp", "mismatch"),
        (("xhat_new", "2n", "1"), ("P_new", "2n", "2n"), ("residual", "n", "1"), ("loglik", "1", "1"),
         ("whitened", "n", "1"), ("dz_da", "n", "1"), ("mahalanobis", "1", "1"), ("score", "1", "1")),
    ),
    Kernel(
        "control_law", "eq. 18: M(q; a) qdd_des + c(q, qd; a) + g(q; a) + friction(qd_des) + kv e' + kp e",
        ("q", "qd", "q_des", "qd_des", "qdd_des", "payload", "friction_scale", "kp", "kv"),
        (("tau", "n", "1"),),
    ),
    Kernel("rk4_substep", "one RK4 step of [qd; f] with tau held", ("x", "tau", "payload", "friction_scale", "h"),
           (("x_next", "2n", "1"),)),
    Kernel(
        "plant_step", f"one control period dt: {PLANT_SUBSTEPS} RK4 sub-steps with tau held",
        ("x", "tau", "payload", "friction_scale", "dt"), (("x_next", "2n", "1"),),
    ),
    Kernel("payload_position", "payload (wrist centre) position in the base frame, m", ("q",), (("p", "3", "1"),)),
)

KERNELS_BY_NAME: dict[str, Kernel] = {k.name: k for k in KERNELS}


def dim(expr: str, n: int, bank_size: int | None = None) -> int:
    """Evaluate a shape string of the declaration ("n", "2n", "K", "1", "3")."""
    if expr == "K":
        if bank_size is None:
            raise ValueError("shape 'K' outside a bank kernel")
        return bank_size
    return 2 * n if expr == "2n" else n if expr == "n" else int(expr)


def input_shape(port: str, n: int, bank_size: int | None = None) -> tuple[int, int]:
    rows, cols, _ = INPUTS[port]
    return dim(rows, n, bank_size), dim(cols, n, bank_size)


def _rk4(arm: SymbolicArm, fd: ca.Function, x: ca.SX, tau: ca.SX, h: ca.SX) -> ca.SX:
    n = arm.n

    def rhs(s: ca.SX) -> ca.SX:
        return ca.vertcat(s[n:], fd(s[:n], s[n:], tau, arm.payload, arm.friction_scale))

    k1 = rhs(x)
    k2 = rhs(x + h / 2 * k1)
    k3 = rhs(x + h / 2 * k2)
    k4 = rhs(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def build_expressions(arm: SymbolicArm) -> dict[str, tuple[list[ca.SX], list[ca.SX]]]:
    """Return ``{kernel name: (input symbols, output expressions)}`` for every kernel."""
    n = arm.n
    sym: dict[str, ca.SX] = {
        "q": arm.q, "qd": arm.qd, "qdd": arm.qdd, "tau": arm.tau, "payload": arm.payload,
        "friction_scale": arm.friction_scale,
    }
    for port in INPUTS:
        if port not in sym:
            sym[port] = ca.SX.sym(port, *input_shape(port, n))
    kp, kv, dt = sym["kp"], sym["kv"], sym["dt"]

    m = arm.mass_matrix
    fd_expr = arm.forward_dynamics()
    fd = ca.Function("fd", [arm.q, arm.qd, arm.tau, arm.payload, arm.friction_scale], [fd_expr])
    minv = ca.solve(m, ca.SX.eye(n))
    g_noise = ca.vertcat(ca.SX.zeros(n, n), minv)
    # F' through the inverse dynamics: df/dx = -M^-1 dID/dx at qdd = f.
    d_id = ca.jacobian(arm.inverse_dynamics(), ca.vertcat(arm.q, arm.qd))
    d_id = ca.substitute(d_id, arm.qdd, fd_expr)
    f_prime = ca.vertcat(ca.horzcat(ca.SX.zeros(n, n), ca.SX.eye(n)), -ca.mtimes(minv, d_id))
    gain = ca.horzcat(ca.diag(kp), ca.diag(kv))
    f_closed = f_prime - ca.mtimes(g_noise, gain)
    eye2 = ca.SX.eye(2 * n)
    phi = eye2 + f_closed * dt + 0.5 * ca.mtimes(f_closed, f_closed) * dt**2
    q_d = ca.mtimes([g_noise, ca.diag(sym["qw"]), g_noise.T]) * dt
    gamma = ca.mtimes(eye2 * dt + 0.5 * f_closed * dt**2, g_noise)

    # One Kalman filter of the bank.
    xhat, cov, z, r_var = sym["xhat"], sym["P"], sym["z"], sym["r_var"]
    hmat = ca.horzcat(ca.SX.eye(n), ca.SX.zeros(n, n))
    u = -sym["mismatch"] * sym["yp"]
    x_pri = ca.mtimes(phi, xhat) + ca.mtimes(gamma, u)
    p_pri = ca.mtimes([phi, cov, phi.T]) + q_d
    p_pri = 0.5 * (p_pri + p_pri.T)
    resid = z - ca.mtimes(hmat, x_pri)
    a_cov = ca.mtimes([hmat, p_pri, hmat.T]) + ca.diag(r_var)
    k_gain = ca.solve(a_cov, ca.mtimes(hmat, p_pri)).T
    ikh = eye2 - ca.mtimes(k_gain, hmat)
    p_post = ca.mtimes([ikh, p_pri, ikh.T]) + ca.mtimes([k_gain, ca.diag(r_var), k_gain.T])
    p_post = 0.5 * (p_post + p_post.T)
    whitened = ca.solve(a_cov, resid)
    loglik = -0.5 * (ca.dot(resid, whitened) + ca.log(ca.det(a_cov)) + n * ca.log(2 * ca.pi))
    dz_da = -ca.mtimes([hmat, gamma, sym["yp"]])

    e, ed = sym["q_des"] - arm.q, sym["qd_des"] - arm.qd
    ff = (ca.mtimes(m, sym["qdd_des"]) + arm.coriolis + arm.gravity
          + ca.substitute(arm.friction, arm.qd, sym["qd_des"]))
    control = ff + kv * ed + kp * e

    x = sym["x"]
    outputs: dict[str, list[ca.SX]] = {
        "mass_matrix": [m],
        "coriolis": [arm.coriolis],
        "coriolis_matrix": [arm.coriolis_matrix()],
        "gravity": [arm.gravity],
        "friction": [arm.friction],
        "payload_split": [*arm.split(m), *arm.split(arm.rne(arm.qd, ca.SX.zeros(n), gravity=True) + arm.friction)],
        "payload_regressor": [arm.payload_regressor()],
        "inverse_dynamics": [arm.inverse_dynamics()],
        "forward_dynamics": [fd_expr],
        "perturbation_jacobian": [f_prime],
        "noise_input": [g_noise],
        "closed_loop_matrix": [f_closed],
        "transition": [phi, q_d, gamma],
        "filter_step": [x_pri + ca.mtimes(k_gain, resid), p_post, resid, loglik, whitened, dz_da,
                        ca.dot(resid, whitened), ca.dot(dz_da, whitened)],
        "control_law": [control],
        "rk4_substep": [_rk4(arm, fd, x, arm.tau, sym["h"])],
        "payload_position": [arm.payload_position],
    }
    return {k.name: ([sym[p] for p in k.inputs], outputs[k.name]) for k in KERNELS if k.name in outputs}


def _plant_step(substep: ca.Function, n: int) -> tuple[list[ca.MX], list[ca.MX]]:
    """PLANT_SUBSTEPS calls of the ``rk4_substep`` kernel (MX: its C is emitted once, not inlined)."""
    ports = ("x", "tau", "payload", "friction_scale", "dt")
    x, tau, payload, fs, dt = (ca.MX.sym(p, *input_shape(p, n)) for p in ports)
    xk = x
    for _ in range(PLANT_SUBSTEPS):
        xk = substep(xk, tau, payload, fs, dt / PLANT_SUBSTEPS)
    return [x, tau, payload, fs, dt], [xk]


def build_functions(arm: SymbolicArm) -> dict[str, ca.Function]:
    """CasADi Functions of every kernel, named and ported as declared in :data:`KERNELS`."""
    exprs = build_expressions(arm)
    funcs: dict[str, ca.Function] = {}
    for k in KERNELS:
        ins, outs = _plant_step(funcs["rk4_substep"], arm.n) if k.name == "plant_step" else exprs[k.name]
        outs = [ca.densify(o) for o in outs]  # the loader's buffers are dense, column-major
        funcs[k.name] = ca.Function(
            k.name, ins, outs, list(k.inputs), [o[0] for o in k.outputs], {"cse": True}
        )
        for o, (name, rows, cols) in zip(outs, k.outputs):
            expect = (dim(rows, arm.n), dim(cols, arm.n))
            if o.shape != expect:
                raise AssertionError(f"kernel {k.name}: output {name} is {o.shape}, declared {expect}")
    return funcs
