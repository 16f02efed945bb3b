"""The mathematics of every kernel: CasADi expressions built from the symbolic model.

:class:`KernelBuilder` gives each kernel declared in :mod:`.declaration` as a CasADi Function (its input
symbols and output expressions: :meth:`KernelBuilder.expressions`), built when first asked for.
Equation numbers are the paper's.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca

from mmbc_casadi.arm.linalg import (
    backward_solve,
    cholesky,
    cholesky_inverse,
    cholesky_log_det,
    factor_matrix,
    factor_rows,
    forward_solve,
    symmetric,
)
from mmbc_casadi.arm.symbolic import SymbolicArm
from mmbc_casadi.errors import KernelError
from mmbc_casadi.kernels.declaration import (
    INPUTS,
    KERNELS_BY_NAME,
    PLANT_SUBSTEPS,
    dim,
    input_shape,
)


def _rk4(arm: SymbolicArm, fd: ca.Function, x: ca.SX, tau: ca.SX, h: ca.SX, offset: bool = False) -> ca.SX:
    n = arm.n
    extra = [arm.payload_offset] if offset else []

    def rhs(s: ca.SX) -> ca.SX:
        return ca.vertcat(s[n:], fd(s[:n], s[n:], tau, arm.payload, *extra, arm.friction_scale))

    k1 = rhs(x)
    k2 = rhs(x + h / 2 * k1)
    k3 = rhs(x + h / 2 * k2)
    k4 = rhs(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


STICTION_SWEEPS = 8
"""Coordinate-descent sweeps of the stiction plant's implicit dry-friction step (:func:`_dry_friction`)."""


def coulomb_levels(arm: SymbolicArm) -> tuple[ca.DM, ca.DM]:
    """(up, down): each joint's Coulomb friction torque (N m, paper convention) while it turns with qd > 0
    (up >= 0) and with qd < 0 (down <= 0): the limits of the arm's smooth law ``arm.friction`` (its
    DH-direction levels mapped through ``paper_sign``, as :func:`mmbc_casadi.arm.symbolic.build` maps them)."""
    up, down = [], []
    for sign, joint in zip(arm.params.paper_sign, arm.params.joints):
        pos, neg = joint.coulomb_link
        up.append(pos if sign > 0 else -neg)
        down.append(neg if sign > 0 else -pos)
    return ca.DM(up), ca.DM(down)


def _dry_friction(mass: ca.SX, v_free: ca.SX, h: ca.SX, up: ca.SX, down: ca.SX) -> ca.SX:
    """The dry-friction torque (N m) of one implicit step: the velocity after the step, w = v_free - h M^-1 f,
    minimises 1/2 (w - v_free)' M (w - v_free) + h sum_i (up_i max(w_i, 0) - down_i max(-w_i, 0)), the
    maximal-dissipation (set-valued Coulomb) step of Kikuuwe et al., "Fixed-step friction simulation: from
    classical Coulomb model to modern continuous models", IEEE/RSJ IROS 2005, and of MuJoCo's ``frictionloss``
    (Todorov, "Convex and analytically-invertible dynamics with contacts and constraints", ICRA 2014).

    Solved by STICTION_SWEEPS coordinate-descent sweeps from w = 0, each a soft threshold; f = M (v_free - w) / h
    clipped to [down, up].  From w = 0, a joint whose torque M v_free / h lies inside its band stays at w = 0
    exactly: a stuck arm is held to rounding, not to the sweeps' convergence.
    """
    n = mass.shape[0]
    w = [ca.SX(0.0)] * n
    for _ in range(STICTION_SWEEPS):
        for i in range(n):
            c = v_free[i] - sum((mass[i, j] * (w[j] - v_free[j]) for j in range(n) if j != i), ca.SX(0.0)) / mass[i, i]
            w[i] = ca.fmax(c - h * up[i] / mass[i, i], 0) + ca.fmin(c - h * down[i] / mass[i, i], 0)
    f = ca.mtimes(mass, v_free - ca.vertcat(*w)) / h
    return ca.fmin(ca.fmax(f, down), up)


def _rk4_stiction(arm: SymbolicArm, fd: ca.Function, mass: ca.Function, x: ca.SX, tau: ca.SX, h: ca.SX,
                  offset: bool = False) -> ca.SX:
    """One RK4 step of the arm with dry friction that can hold a joint still (``friction_model = "stiction"``).

    The Coulomb torque is found implicitly at the step's start (:func:`_dry_friction`, from the velocity the
    step would reach without it, by explicit Euler) and held over the step, which RK4 integrates with the
    viscous friction and no smooth Coulomb law.  At rest with the torques inside the bands, the held friction
    cancels them exactly and the step leaves the state unchanged.
    """
    n = arm.n
    extra = [arm.payload_offset] if offset else []
    fs = arm.friction_scale
    viscous = ca.DM([j.viscous_link for j in arm.params.joints])  # paper direction: s * visc * (s qd)
    up, down = coulomb_levels(arm)

    def accel(s: ca.SX, torque: ca.SX) -> ca.SX:
        return fd(s[:n], s[n:], torque - fs * viscous * s[n:], arm.payload, *extra, 0.0)

    m = mass(x[:n], arm.payload, *extra)
    f_dry = _dry_friction(m, x[n:] + h * accel(x, tau), h, fs * up, fs * down)
    held = tau - f_dry

    def rhs(s: ca.SX) -> ca.SX:
        return ca.vertcat(s[n:], accel(s, held))

    k1 = rhs(x)
    k2 = rhs(x + h / 2 * k1)
    k3 = rhs(x + h / 2 * k2)
    k4 = rhs(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _kalman_covariance(phi: ca.SX, q_d: ca.SX, cov: ca.SX, r_var: ca.SX, n: int) -> tuple[ca.SX, ...]:
    """Eqs. 9, 11, 12: (P+, W = L^-1 H P-, L), L the Cholesky factor of the innovation covariance
    A = H P- H' + R = L L' (a matrix, zeros above the diagonal).

    The state's first ``n`` entries are measured (H = [I 0]); it may carry more (the augmented filter).
    P- = Phi P Phi' + Qd and P+ = P- - K A K' = P- - W' W (eq. 11 with the optimal gain K = P- H' A^-1 =
    W' L^-1) are formed symmetric, each entry of the upper triangle once; P- and P+ are exactly symmetric.
    A is positive definite (R > 0).  The gain is applied as K r = W' (L^-1 r) (:func:`_kalman_mean`).
    """
    m = phi.shape[0]
    phi_cov = ca.mtimes(phi, cov)
    p_pri = symmetric(m, lambda i, j: ca.dot(phi_cov[i, :].T, phi[j, :].T) + q_d[i, j])
    low = cholesky(p_pri[:n, :n] + ca.diag(r_var))
    gain_factor = forward_solve(low, p_pri[:n, :])  # W = L^-1 H P-
    p_post = symmetric(m, lambda i, j: p_pri[i, j] - ca.dot(gain_factor[:, i], gain_factor[:, j]))
    return p_post, gain_factor, factor_matrix(low)


def _forcing(closed_loop: ca.SX, tau: ca.SX, tau_des0: ca.SX, a_hat: ca.SX, yp: ca.SX, mismatch: ca.SX) -> ca.SX:
    """The filters' input u: the hypothesis' payload torque against a_hat's, -mismatch yp, plus (the arm's own
    model, closed_loop = 0) the applied torque's excess over what the desired motion needs with a_hat,
    tau - ID(desired; a_hat), with ID(desired; a_hat) = tau_des0 + a_hat yp (ID is affine in the payload; yp is
    then the regressor at the desired motion)."""
    return (1 - closed_loop) * (tau - (tau_des0 + a_hat * yp)) - mismatch * yp


def _desired_terms(arm: SymbolicArm, sym: dict) -> list:
    """(Y_p, ID(.; 0)) at the desired motion: the parts of a sample that depend on the desired motion alone."""
    at_desired = [arm.q, arm.qd, arm.qdd, arm.payload], [sym["q_des"], sym["qd_des"], sym["qdd_des"], ca.SX(0.0)]
    return [ca.substitute(e, *(ca.vertcat(*v) for v in at_desired))
            for e in (arm.payload_regressor(), arm.inverse_dynamics())]


def _ramp(gamma: ca.SX, w: ca.SX, n: int) -> ca.SX:
    """Gamma1 rho dt for a forcing that ramps by w over the period (first-order hold), Gamma1 = int_0^dt
    e^(F (dt - s)) G s ds: (Gamma w)'s position rows / 3 (exact at Gamma's order: dt^3/6 M^-1 against
    dt^2/2 M^-1) and velocity rows / 2 (dt^2/2 M^-1 + dt^3/6 F22 M^-1 against dt^3/4; the gap is
    of the order Phi and Gamma leave out)."""
    gw = ca.mtimes(gamma, w)
    return ca.vertcat(gw[:n] / 3, gw[n:] / 2)


def _kalman_mean(phi: ca.SX, xhat: ca.SX, forced: ca.SX, z: ca.SX, gain_factor: ca.SX, a_factor: ca.SX,
                 n: int) -> tuple[ca.SX, ...]:
    """Eqs. 8, 10 with the forcing's effect ``forced`` (Gamma u, plus a ramp's), given :func:`_kalman_covariance`'s
    W and L: (x+, residual, A^-1 r, r' A^-1 r, log-likelihood).  With s = L^-1 r: K r = W' s, r' A^-1 r =
    s' s, A^-1 r = L'^-1 s (computed only where it is an output)."""
    x_pri = ca.mtimes(phi, xhat) + forced
    resid = z - x_pri[:n]
    low = factor_rows(a_factor)
    scaled = forward_solve(low, resid)
    maha = ca.dot(scaled, scaled)
    loglik = -0.5 * (maha + cholesky_log_det(low) + n * ca.log(2 * ca.pi))
    return x_pri + ca.mtimes(gain_factor.T, scaled), resid, backward_solve(low, scaled), maha, loglik


def _function(name: str, ins: list, outs: list, n: int) -> ca.Function:
    """Kernel ``name`` as a CasADi Function: dense outputs (the loader's buffers are column-major), ports
    named as declared, common subexpressions merged."""
    k = KERNELS_BY_NAME[name]
    outs = [ca.densify(o) for o in outs]
    for o, (port, rows, cols) in zip(outs, k.outputs):
        expect = (dim(rows, n, k.bank_size), dim(cols, n, k.bank_size))
        if o.shape != expect:
            raise KernelError(f"kernel {k.name}: output {port} is {o.shape}, declared {expect}")
    return ca.Function(name, ins, outs, list(k.inputs), [o[0] for o in k.outputs], {"cse": True})


def linearization(arm: SymbolicArm, kp: ca.SX, kv: ca.SX, qw: ca.SX, dt: ca.SX, closed_loop: ca.SX) -> dict[str, ca.SX]:
    """The filters' linear model about (q, qd, tau; a) of ``arm``: eqs. 19-23 as expressions.

    Returns ``{"G": [0; M^-1] (eq. 20), "Fp": F' = d[qd; f] / d[q; qd] at fixed tau, "F": F' - closed_loop G K
    (eq. 19, K = [diag(kp) diag(kv)]), "Phi": I + F dt + F^2 dt^2 / 2 (eq. 22), "Qd": G diag(qw) G' dt (eq. 23),
    "Gamma": (I dt + F dt^2 / 2) G}``.  F' is taken through the inverse dynamics, -M^-1 dID/d[q; qd] at
    qdd = f, which is smaller than differentiating the forward dynamics.
    """
    n = arm.n
    fd_expr = arm.forward_dynamics()
    minv = cholesky_inverse(cholesky(arm.mass_matrix))
    g_noise = ca.vertcat(ca.SX.zeros(n, n), minv)
    # reverse mode, one sweep per joint's torque: 20 % fewer operations than ca.jacobian's choice at n = 7
    d_id = ca.jtimes(arm.inverse_dynamics(), ca.vertcat(arm.q, arm.qd), ca.SX.eye(n), True).T
    d_id = ca.substitute(d_id, arm.qdd, fd_expr)
    f_prime = ca.vertcat(ca.horzcat(ca.SX.zeros(n, n), ca.SX.eye(n)), -ca.mtimes(minv, d_id))
    gain = ca.horzcat(ca.diag(kp), ca.diag(kv))
    f_closed = f_prime - closed_loop * ca.mtimes(g_noise, gain)
    eye2 = ca.SX.eye(2 * n)
    phi = eye2 + f_closed * dt + 0.5 * ca.mtimes(f_closed, f_closed) * dt**2
    # G diag(qw) G' dt = [0 0; 0 M^-1 diag(qw) M^-1] dt, formed symmetric (M^-1 is symmetric)
    q_d = ca.diagcat(ca.SX.zeros(n, n), symmetric(n, lambda i, j: ca.dot(minv[:, i] * qw, minv[:, j]) * dt))
    gamma = ca.mtimes(eye2 * dt + 0.5 * f_closed * dt**2, g_noise)
    return {"G": g_noise, "Fp": f_prime, "F": f_closed, "Phi": phi, "Qd": q_d, "Gamma": gamma}


def arm_free_function(name: str) -> ca.Function:
    """A kernel that depends on no arm (``bank_update_k<K>``: no port's shape has ``n``) as a CasADi Function,
    built without a symbolic model: the same Function :meth:`KernelBuilder.function` gives for any arm."""
    kernel = KERNELS_BY_NAME[name]
    if kernel.bank_size is None or not name.startswith("bank_update_k"):
        raise KeyError(f"kernel {name!r} depends on the arm")
    k = kernel.bank_size
    return _function(name, *_ports(name, 0, k, lambda s: _bank_update(s, k)), 0)


class KernelBuilder:
    """Every kernel of one arm as a CasADi Function, each built when first asked for (with what it calls).

    A kernel another one calls (``rk4_substep`` in ``plant_step``, ``bank_update_k3`` in ``mmbc_step_k3``, ...)
    is built once and shared, so that its C is emitted once.  The code generator builds them all
    (``generate.render``); the VM builds only those it runs (``loader.vm_functions``).

    Parameters
    ----------
    arm : SymbolicArm
        The symbolic model (:func:`mmbc_casadi.arm.symbolic.build`).
    """

    def __init__(self, arm: SymbolicArm) -> None:
        self.arm = arm
        sym: dict[str, ca.SX] = {
            "q": arm.q, "qd": arm.qd, "qdd": arm.qdd, "tau": arm.tau, "payload": arm.payload,
            "payload_offset": arm.payload_offset, "friction_scale": arm.friction_scale,
        }
        for port, (rows, cols, _) in INPUTS.items():
            if port not in sym and "K" not in (rows, cols):
                sym[port] = ca.SX.sym(port, *input_shape(port, arm.n))
        self.sym = sym
        self._functions: dict[str, ca.Function] = {}
        self._pieces: dict[str, ca.Function] = {}
        self.pieces = _Pieces(self)

    def function(self, name: str) -> ca.Function:
        """Kernel ``name`` (one of :data:`KERNELS`) as a CasADi Function, built on the first call."""
        if name not in self._functions:
            self._functions[name] = _function(name, *self.expressions(name), self.arm.n)
        return self._functions[name]

    # --- the pieces several kernels share ---------------------------------------------------------------------

    @cached_property
    def _forward_dynamics(self) -> ca.SX:
        return self.arm.forward_dynamics()

    @cached_property
    def _linearization(self) -> dict[str, ca.SX]:
        s = self.sym
        return linearization(self.arm, s["kp"], s["kv"], s["qw"], s["dt"], s["closed_loop"])

    @cached_property
    def _control(self) -> ca.SX:
        """Eq. 18: M qdd_des + c + g by one recursion (the inverse dynamics at qdd_des: a third of the operations
        of forming M), plus the feedback."""
        arm, s = self.arm, self.sym
        ff = (arm.rne(arm.qd, s["qdd_des"], gravity=True) + arm.reflected_inertia * s["qdd_des"]
              + ca.substitute(arm.friction, arm.qd, s["qd_des"]))
        return ff + s["kv"] * (s["qd_des"] - arm.qd) + s["kp"] * (s["q_des"] - arm.q)

    def _rk4_substep(self, offset: bool, stiction: bool = False) -> ca.SX:
        arm = self.arm
        if offset:
            fd = ca.Function("fd_offset", [arm.q, arm.qd, arm.tau, arm.payload, arm.payload_offset,
                                           arm.friction_scale], [self._forward_dynamics])
        else:
            fd = ca.Function("fd", [arm.q, arm.qd, arm.tau, arm.payload, arm.friction_scale],
                             [ca.substitute(self._forward_dynamics, arm.payload_offset, ca.SX(0.0))])
        if not stiction:
            return _rk4(arm, fd, self.sym["x"], arm.tau, self.sym["h"], offset=offset)
        at = [arm.q, arm.payload, *([arm.payload_offset] if offset else [])]
        mass = ca.Function("mass", at, [arm.mass_matrix if offset
                                        else ca.substitute(arm.mass_matrix, arm.payload_offset, ca.SX(0.0))])
        return _rk4_stiction(arm, fd, mass, self.sym["x"], arm.tau, self.sym["h"], offset=offset)

    def _model_outputs(self, name: str) -> list[ca.SX] | None:
        """The outputs of a kernel that is an expression of the symbolic model, or None for another kernel."""
        arm, lin = self.arm, (lambda key: self._linearization[key])
        n = arm.n
        outputs = {
            "mass_matrix": lambda: [arm.mass_matrix],
            "coriolis": lambda: [arm.coriolis],
            "coriolis_matrix": lambda: [arm.coriolis_matrix()],
            "gravity": lambda: [arm.gravity],
            "friction": lambda: [arm.friction],
            "payload_split": lambda: [*arm.split(arm.mass_matrix),
                                      *arm.split(arm.rne(arm.qd, ca.SX.zeros(n), gravity=True) + arm.friction)],
            "payload_regressor": lambda: [arm.payload_regressor()],
            "desired_terms": lambda: _desired_terms(arm, self.sym),
            "inverse_dynamics": lambda: [arm.inverse_dynamics()],
            "forward_dynamics": lambda: [self._forward_dynamics],
            "perturbation_jacobian": lambda: [lin("Fp")],
            "noise_input": lambda: [lin("G")],
            "closed_loop_matrix": lambda: [ca.substitute(lin("F"), self.sym["closed_loop"], ca.SX(1.0))],
            "transition": lambda: [lin("Phi"), lin("Qd"), lin("Gamma")],
            "control_law": lambda: [self._control],
            "rk4_substep": lambda: [self._rk4_substep(offset=False)],
            "payload_position": lambda: [arm.payload_position],
            "energy": lambda: list(arm.energy()),
            "payload_torque": lambda: [arm.payload_torque()],
            "control_law_offset": lambda: [self._control],
            "rk4_substep_offset": lambda: [self._rk4_substep(offset=True)],
            "rk4_substep_stiction": lambda: [self._rk4_substep(offset=False, stiction=True)],
            "rk4_substep_stiction_offset": lambda: [self._rk4_substep(offset=True, stiction=True)],
        }
        if name not in outputs:
            return None
        outs = outputs[name]()
        if "payload_offset" not in KERNELS_BY_NAME[name].inputs:  # the payload at the parameter file's position
            outs = [ca.substitute(o, arm.payload_offset, ca.SX(0.0)) for o in outs]
        return outs

    def expressions(self, name: str) -> tuple[list, list]:
        """(input symbols, output expressions) of kernel ``name``, in the order :data:`KERNELS` declares."""
        n, pieces = self.arm.n, self.pieces
        outs = self._model_outputs(name)
        if outs is not None:
            return [self.sym[p] for p in KERNELS_BY_NAME[name].inputs], outs
        if name.startswith("plant_step"):
            return _plant_step(self.function(name.replace("plant_step", "rk4_substep")), n,
                               offset=name.endswith("_offset"))
        builders = {"measure": _measure, "velocity_estimate": _velocity_estimate, "actuate": _actuate,
                    "bank_restart": _bank_restart}
        if name in builders:
            return _ports(name, n, None, builders[name])
        if name == "filter_step":
            return _ports(name, n, None, lambda s: _filter_step(s, n, pieces), ca.MX)
        if name == "augmented_filter_step":
            return _ports(name, n, None, lambda s: _augmented_filter_step(s, pieces), ca.MX)
        if name == "sample_smbc":
            return _ports(name, n, None, lambda s: _sample(s, pieces["control_law"], pieces), ca.MX)
        kind, _, size = name.rpartition("_k")
        k = int(size) if size.isdigit() else 0
        if kind == "bank_update":
            return _ports(name, n, k, lambda s: _bank_update(s, k))
        if kind == "mmbc_step":
            return _ports(name, n, k, lambda s: _mmbc_step(s, k, pieces), ca.MX)
        if kind == "sample_mmbc":
            return _ports(name, n, k, lambda s: _sample(s, pieces[f"mmbc_step_k{k}"], pieces), ca.MX)
        raise KeyError(f"no expressions for kernel {name!r}")

    def piece(self, name: str) -> ca.Function:
        """A Function the composite kernels call: a kernel, or a part of one (Kalman steps, the bank's means,
        the switch at sample 0)."""
        if name not in self._pieces:
            self._pieces[name] = self._make_piece(name)
        return self._pieces[name]

    def _make_piece(self, name: str) -> ca.Function:
        n = self.arm.n
        made = {"linearised_regressor": lambda: _linearised_regressor(n, self.function("payload_regressor")),
                "kalman_covariance": lambda: _covariance_function(n), "kalman_mean": lambda: _mean_function(n),
                "augmented_update": lambda: _augmented_update(n)}
        if name in made:
            return made[name]()
        if name.startswith("bank_means_k"):
            return _bank_means(int(name.rpartition("_k")[2]), n)
        if name.startswith("mmbc_step_k"):  # at sample 0 the switch calls mmbc_first_k<K>, else mmbc_step_k<K>
            k = int(name.rpartition("_k")[2])
            kernel = KERNELS_BY_NAME[name]
            first = ca.Function(f"mmbc_first_k{k}", *_ports(name, n, k, lambda s: _mmbc_first(s, self.pieces), ca.MX),
                                list(kernel.inputs), [o[0] for o in kernel.outputs])
            return ca.Function.conditional(f"mmbc_step_or_first_k{k}", [self.function(name)], first)
        return self.function(name)


class _Pieces:
    """``pieces[name]``: :meth:`KernelBuilder.piece`, for the composite kernels' builders (indexing only: a piece
    is built when first asked for, so there is no list of them to iterate)."""

    def __init__(self, builder: KernelBuilder) -> None:
        self._builder = builder

    def __getitem__(self, name: str) -> ca.Function:
        return self._builder.piece(name)


def _linearised_regressor(n: int, regressor: ca.Function) -> ca.Function:
    """A switch on closed_loop: 0, the torque model, passes yp_des_prev through (the regressor at the desired
    motion, precomputed); otherwise payload_regressor at the measured state.  Only the chosen case runs."""
    ports = ("yp_des_prev", "q_prev", "qd_prev", "qdd_des_prev")
    syms = [ca.MX.sym(p, *input_shape(p, n)) for p in ports]
    desired = ca.Function("regressor_desired", syms, [syms[0]], list(ports), ["yp_prev"])
    measured = ca.Function("regressor_measured", syms, [regressor(*syms[1:])], list(ports), ["yp_prev"])
    return ca.Function.conditional("linearised_regressor", [desired], measured)


def _plant_step(substep: ca.Function, n: int, offset: bool = False) -> tuple[list[ca.MX], list[ca.MX]]:
    """PLANT_SUBSTEPS calls of an RK4 sub-step kernel (MX: its C is emitted once, not inlined)."""
    ports = ("x", "tau", "payload", *(("payload_offset",) if offset else ()), "friction_scale", "dt")
    syms = [ca.MX.sym(p, *input_shape(p, n)) for p in ports]
    xk = syms[0]
    for _ in range(PLANT_SUBSTEPS):
        xk = substep(xk, *syms[1:-1], syms[-1] / PLANT_SUBSTEPS)
    return syms, [xk]


def _ports(name: str, n: int, k: int | None, build_outputs, kind=ca.SX) -> tuple[list, list]:
    """(input symbols, outputs) of kernel ``name``: a symbol per declared input, the outputs built from them."""
    kernel = KERNELS_BY_NAME[name]
    s = {p: kind.sym(p, *input_shape(p, n, k)) for p in kernel.inputs}
    return [s[p] for p in kernel.inputs], list(build_outputs(s))


def _measure(s: dict) -> list:
    """(encoder reading: whole counts, floor(q / quantum + 1/2) quantum, rounding half up, or q exactly;
    the measured position error z = q_meas - q_des)."""
    exact = s["x"][: s["quantum"].shape[0]]
    q_meas = ca.if_else(s["quantize"] > 0.5, ca.floor(exact / s["quantum"] + 0.5) * s["quantum"], exact)
    return [q_meas, _position_error(q_meas, s["q_des"])]


def _position_error(q_meas: ca.SX, q_des: ca.SX) -> ca.SX:
    """The measurement the estimators filter: z = q_meas - q_des (rad)."""
    return q_meas - q_des


def _velocity_estimate(s: dict) -> list:
    """Backward difference of the measured positions over one period; zero at the first sample."""
    return [ca.if_else(s["first"] > 0.5, ca.SX.zeros(s["q_meas"].shape), (s["q_meas"] - s["q_prev"]) / s["dt"])]


def _actuate(s: dict) -> list:
    """(applied = tau clipped to +-limit, what the plant sees = applied + noise, 1 if any joint saturated)."""
    applied = ca.fmin(ca.fmax(s["tau"], -s["limit"]), s["limit"])
    return [applied, applied + s["noise"], ca.mmax(ca.fabs(s["tau"]) - s["limit"]) > 0]


def _is_finite(v: ca.SX) -> ca.SX:
    """1 where |v| is at most the largest double (false for inf and NaN), elementwise."""
    return ca.fabs(v) <= _DBL_MAX


_DBL_MAX = 1.7976931348623157e308


def _first_argmax(values: list) -> tuple:
    """(index, value) of the first largest entry, as numpy's argmax picks it."""
    best, top = 0, values[0]
    for j, v in enumerate(values[1:], start=1):
        better = v > top
        best = ca.if_else(better, j, best)
        top = ca.if_else(better, v, top)
    return best, top


def _quadratic(fit: ca.SX, support: ca.SX) -> tuple:
    """(c2, c1) of the least-squares quadratic c2 a^2 + c1 a + c0 through (a_j, support_j): the first two rows
    of ``fit`` (3, K) times the column ``support`` (K)."""
    c2, c1 = ca.vertsplit(ca.mtimes(fit[:2, :], support))
    return c2, c1


def _vertex(c2: ca.SX, c1: ca.SX, lo: ca.SX, hi: ca.SX) -> ca.SX:
    """The maximum of the quadratic on [lo, hi] when it is concave (c2 < 0), else nan-free garbage (masked)."""
    return ca.fmin(ca.fmax(-c1 / (2 * ca.if_else(c2 < 0, c2, -1)), lo), hi)


def _bank_update(s: dict, k: int) -> list:
    """Eqs. 13-15 and the interpolated and windowed estimates, for a bank of K filters.

    Probabilities: log p_j + loglik_j normalised by log-sum-exp, floored at ``floor`` and
    renormalised.  Estimates (K >= 3), chosen by ``interpolate``:

    * 0, the eq.-15 mean;
    * 1, interpolated: the vertex of the least-squares quadratic through (a_j, S_j),
      S_j = memory S_j - r_j' A_j^-1 r_j / 2, clipped to the bank's range (the mean while it is
      not concave); S restarts when the most probable hypothesis changes;
    * 2, windowed: the same sums for W memories, short to long, each giving a vertex a_w and a
      standard deviation 1 / sqrt(-2 c2_w) from its curvature.  The estimate is the vertex of the
      longest window whose interval a_w +- gamma sd_w meets every shorter window's (the
      intersection of confidence intervals rule): after a payload change the long windows
      disagree with the short ones and are skipped, and restarted from the chosen window's sums.
    """
    # elementwise operations, sums and products on whole columns (a call each, not one per hypothesis); the scans
    # over hypotheses on their entries split once (indexing an SX in these loops costs more than the algebra)
    bank = ca.vertsplit(s["bank_kg"])
    lp = s["log_p"] + s["loglik"]
    top = lp[0]
    for v in ca.vertsplit(lp)[1:]:
        top = ca.fmax(top, v)
    e = ca.exp(lp - top)
    p = ca.fmax(e / ca.sum1(e), s["floor"])
    p = p / ca.sum1(p)
    mean = ca.dot(s["bank_kg"], p)
    if k >= 3:
        best, _ = _first_argmax(ca.vertsplit(p))
        lo, hi = bank[0], bank[0]
        for j in range(1, k):
            lo, hi = ca.fmin(lo, bank[j]), ca.fmax(hi, bank[j])
        changed = best != s["best"]
        slow = s["memory"] * ca.if_else(changed, 0, s["support"]) - 0.5 * s["mahalanobis"]
        c2, c1 = _quadratic(s["fit"], slow)
        interpolated = ca.if_else(c2 < 0, _vertex(c2, c1, lo, hi), mean)
        windowed, windows_new, chosen = _windowed(s, mean, lo, hi)
        mode = s["interpolate"]
        estimate = ca.if_else(mode > 1.5, windowed, ca.if_else(mode > 0.5, interpolated, mean))
        use = ca.logic_and(mode > 0.5, mode < 1.5)
        support_new = ca.if_else(use, slow, s["support"])
        best_new = ca.if_else(use, best, s["best"])
        windows_new = ca.if_else(mode > 1.5, windows_new, s["windows"])
        chosen = ca.if_else(mode > 1.5, chosen, -1)
        # a change detected down to one of the `restart` shortest windows restarts the estimate
        restarted = ca.logic_and(mode > 1.5, chosen < s["restart"])
        windows_new = ca.if_else(restarted, ca.SX.zeros(windows_new.shape), windows_new)
    else:
        estimate, support_new, best_new, windows_new, chosen = mean, s["support"], s["best"], s["windows"], -1
        restarted = ca.SX(0)
    valid = _is_finite(ca.sum1(s["loglik"]))
    return [ca.log(p), p, support_new, best_new, windows_new, chosen, estimate, mean, valid, restarted]


def _bank_restart(s: dict) -> list:
    """The state at the new estimate: x_j = x_first + (a_j - a_first) slope when the states are affine in the
    hypothesis, so the state at the estimate is on the line through the first and last filters' states."""
    slope = (s["payload"] - s["payload_first"]) / (s["payload_last"] - s["payload_first"])
    return [s["x_first"] + slope * (s["x_last"] - s["x_first"])]


def restart_states(restart: ca.Function, xs: ca.MX, bank_kg: ca.MX, estimate: ca.MX, restarted: ca.MX,
                   k: int) -> ca.MX:
    """The bank's states after bank_update_k<K>: every filter moved to ``restart``'s state at the estimate where
    it ``restarted`` (K >= 3), else ``xs`` as they are."""
    if k < 3:
        return xs
    at_estimate = restart(xs[:, 0], xs[:, k - 1], bank_kg[0], bank_kg[k - 1], estimate)
    return ca.if_else(restarted, ca.repmat(at_estimate, 1, k), xs)


def _windowed(s: dict, mean: ca.SX, lo: ca.SX, hi: ca.SX) -> tuple:
    """(estimate, updated window sums (K, W), the chosen window's index) of the windowed estimate."""
    # each window's K sums as one column: an elementwise operation on it is one call, not K
    windows, half_maha = s["windows"], 0.5 * s["mahalanobis"]
    cols = [memory * windows[:, w] - half_maha for w, memory in enumerate(ca.vertsplit(s["window_memories"]))]
    gamma = s["window_gamma"]
    low, high = -_DBL_MAX, _DBL_MAX
    consistent = ca.SX(1)
    chosen = ca.SX(0)
    estimate = mean
    for w, col in enumerate(cols):
        c2, c1 = _quadratic(s["fit"], col)
        concave = c2 < 0
        a_w = ca.if_else(concave, _vertex(c2, c1, lo, hi), mean)
        half = gamma / ca.sqrt(ca.if_else(concave, -2 * c2, 1e-12))
        low, high = ca.fmax(low, a_w - half), ca.fmin(high, a_w + half)
        consistent = ca.logic_and(consistent, low <= high)
        if w == 0:
            estimate = a_w
        else:
            estimate = ca.if_else(consistent, a_w, estimate)
            chosen = ca.if_else(consistent, w, chosen)
    # windows longer than the chosen one restart from its sums: their old evidence is of another payload
    at_chosen = cols[0]
    for w in range(1, len(cols)):
        at_chosen = ca.if_else(chosen == w, cols[w], at_chosen)
    return estimate, ca.horzcat(*[ca.if_else(w > chosen, at_chosen, col) for w, col in enumerate(cols)]), chosen


def _covariance_function(n: int) -> ca.Function:
    """:func:`_kalman_covariance` of the 2n-state filters as a Function (SX), shared by the fused bank sizes."""
    phi, q_d, cov = (ca.SX.sym(p, 2 * n, 2 * n) for p in ("phi", "q_d", "P"))
    r_var = ca.SX.sym("r_var", n)
    return ca.Function("kalman_covariance", [phi, q_d, cov, r_var], list(_kalman_covariance(phi, q_d, cov, r_var, n)),
                       ["phi", "q_d", "P", "r_var"], ["P_new", "gain_factor", "a_factor"], {"cse": True})


def _mean_function(n: int) -> ca.Function:
    """:func:`_kalman_mean` of one 2n-state filter as a Function (SX), called by filter_step."""
    phi, gamma, xhat, u, z, gain_factor, a_factor, extra = (ca.SX.sym(p, r, c) for p, r, c in (
        ("phi", 2 * n, 2 * n), ("gamma", 2 * n, n), ("xhat", 2 * n, 1), ("u", n, 1), ("z", n, 1),
        ("gain_factor", n, 2 * n), ("a_factor", n, n), ("extra", 2 * n, 1)))
    return ca.Function("kalman_mean", [phi, gamma, xhat, u, z, gain_factor, a_factor, extra],
                       list(_kalman_mean(phi, xhat, ca.mtimes(gamma, u) + extra, z, gain_factor, a_factor, n)),
                       ["phi", "gamma", "xhat", "u", "z", "gain_factor", "a_factor", "extra"],
                       ["xhat_new", "residual", "whitened", "mahalanobis", "loglik"], {"cse": True})


def _augmented_update(n: int) -> ca.Function:
    """The augmented-state filter's update from the closed loop's (Phi, Qd, Gamma): the payload a random walk of
    strength payload_noise entering through b = Gamma yp (SX, called by augmented_filter_step)."""
    phi, q_d, gamma, pa, xa, z, r_var, yp, payload, noise, dt = (ca.SX.sym(p, r, c) for p, r, c in (
        ("phi", 2 * n, 2 * n), ("q_d", 2 * n, 2 * n), ("gamma", 2 * n, n), ("Pa", 2 * n + 1, 2 * n + 1),
        ("xa", 2 * n + 1, 1), ("z", n, 1), ("r_var", n, 1), ("yp", n, 1), ("payload", 1, 1),
        ("payload_noise", 1, 1), ("dt", 1, 1)))
    b = ca.mtimes(gamma, yp)
    f_aug = ca.vertcat(ca.horzcat(phi, -b), ca.horzcat(ca.SX.zeros(1, 2 * n), ca.SX(1.0)))
    q_aug = ca.diagcat(q_d, noise * dt)
    pa_post, gain_factor, a_factor = _kalman_covariance(f_aug, q_aug, pa, r_var, n)
    xa_post = _kalman_mean(f_aug, xa, ca.vertcat(b * payload, ca.SX(0.0)), z, gain_factor, a_factor, n)[0]
    ports = ["phi", "q_d", "gamma", "Pa", "xa", "z", "r_var", "yp", "payload", "payload_noise", "dt"]
    return ca.Function("augmented_update", [phi, q_d, gamma, pa, xa, z, r_var, yp, payload, noise, dt],
                       [xa_post, pa_post], ports, ["xa_new", "Pa_new"], {"cse": True})


def _filter_step(s: dict, n: int, f: dict[str, ca.Function]) -> list:
    """One Kalman filter of the bank (MX: the transition's, the covariance's and the update's C emitted once):
    predict with the payload forcing Gamma u and update; dz_da = -H Gamma yp."""
    phi, q_d, gamma = f["transition"](s["q"], s["qd"], s["tau"], s["payload"], s["friction_scale"], s["kp"],
                                      s["kv"], s["qw"], s["dt"], s["closed_loop"])
    p_post, gain_factor, a_factor = f["kalman_covariance"](phi, q_d, s["P"], s["r_var"])
    u = _forcing(s["closed_loop"], s["tau"], s["tau_des0"], s["payload_estimate"], s["yp"], s["mismatch"])
    on = (1 - s["closed_loop"]) * s["about_desired"]  # the torque model about the desired motion: its ramp
    d_yp = on * (s["yp_des_next"] - s["yp"])
    w = -on * (s["tau_des0_next"] - s["tau_des0"]) - (s["payload_estimate"] + s["mismatch"]) * d_yp
    x_post, resid, whitened, maha, loglik = f["kalman_mean"](phi, gamma, s["xhat"], u, s["z"], gain_factor, a_factor,
                                                             _ramp(gamma, w, n))
    dz_da = -(ca.mtimes(gamma, s["yp"]) + _ramp(gamma, d_yp, n))[:n]
    return [x_post, p_post, resid, loglik, whitened, dz_da, maha, ca.dot(dz_da, whitened)]


def _augmented_filter_step(s: dict, f: dict[str, ca.Function]) -> list:
    """The augmented-state filter (closed loop, MX): the transition at closed_loop = 1, then augmented_update."""
    phi, q_d, gamma = f["transition"](s["q"], s["qd"], s["tau"], s["payload"], s["friction_scale"], s["kp"],
                                      s["kv"], s["qw"], s["dt"], 1.0)
    return list(f["augmented_update"](phi, q_d, gamma, s["Pa"], s["xa"], s["z"], s["r_var"], s["yp"], s["payload"],
                                      s["payload_noise"], s["dt"]))


_BANK_MEAN_PORTS = (("phi", "2n", "2n"), ("gamma", "2n", "n"), ("bank_xhat", "2n", "K"), ("z", "n", "1"),
                    ("gain_factor", "n", "2n"), ("a_factor", "n", "n"), ("closed_loop", "1", "1"),
                    ("tau_prev", "n", "1"), ("tau_des0_prev", "n", "1"), ("payload", "1", "1"), ("yp", "n", "1"),
                    ("forcing", "1", "1"),
                    ("bank_kg", "K", "1"), ("ramp_0", "2n", "1"), ("ramp_p", "2n", "1"))


def _bank_means(k: int, n: int) -> ca.Function:
    """The K state updates of the fused bank, which shares one covariance and gain (F and G at a_hat): eqs. 8
    and 10 with each hypothesis' forcing (and its ramp, ramp_0 + a_j ramp_p), and each residual's likelihood.
    SX, one per K (the K solves share A's factorisation); called by mmbc_step_k<K>.  The forcing is affine in the
    mismatch, u_j = u(0) - mismatch_j yp, so Gamma u(0) and Gamma yp are formed once."""
    s = {p: ca.SX.sym(p, dim(r, n, k), dim(c, n, k)) for p, r, c in _BANK_MEAN_PORTS}
    u_0 = _forcing(s["closed_loop"], s["tau_prev"], s["tau_des0_prev"], s["payload"], s["yp"], 0.0)
    forced_0, forced_per_kg = ca.mtimes(s["gamma"], u_0) + s["ramp_0"], ca.mtimes(s["gamma"], s["yp"])
    xs, mahas, lls = [], [], []
    for j in range(k):
        mismatch = s["forcing"] * (s["bank_kg"][j] - s["payload"])
        forced = forced_0 - mismatch * forced_per_kg + (s["payload"] + mismatch) * s["ramp_p"]
        x_post, _, _, maha, ll = _kalman_mean(s["phi"], s["bank_xhat"][:, j], forced, s["z"], s["gain_factor"],
                                              s["a_factor"], n)
        xs.append(x_post)
        mahas.append(maha)
        lls.append(ll)
    return ca.Function(f"bank_means_k{k}", [s[p] for p, _, _ in _BANK_MEAN_PORTS],
                       [ca.horzcat(*xs), ca.vertcat(*mahas), ca.vertcat(*lls)],
                       [p for p, _, _ in _BANK_MEAN_PORTS], ["bank_xhat_new", "mahalanobis", "loglik"], {"cse": True})


def _mmbc_step(s: dict, k: int, f: dict[str, ca.Function]) -> list:
    """The controller's side of one MMBC sample after the first (the fused engine's bank: absolute
    reading, F and G at a_hat so the filters share one covariance and gain): velocity_estimate, the
    transition, the shared covariance, bank_means_k<K>, bank_update_k<K>, eq. 18.  MX: each piece's C is
    emitted once."""
    dt, a_hat = s["dt"], s["payload"]
    qd_est = f["velocity_estimate"](s["q_meas"], s["q_prev"], dt, 0)
    z = _position_error(s["q_meas"], s["q_des"])
    yp = s["yp_prev"]  # where each model is linearised: the desired motion (precomputed) or the measured state
    about = ca.logic_and(s["closed_loop"] < 0.5, s["about_desired"] > 0.5)  # F' at the desired motion
    q_lin, qd_lin = ca.if_else(about, s["q_des_prev"], s["q_prev"]), ca.if_else(about, s["qd_des_prev"], s["qd_prev"])
    phi, q_d, gamma = f["transition"](q_lin, qd_lin, s["tau_prev"], a_hat, s["friction_scale"], s["kp"],
                                      s["kv"], s["qw"], dt, s["closed_loop"])
    p_post, gain_factor, a_factor = f["kalman_covariance"](phi, q_d, s["P"], s["r_var"])
    n = s["q_meas"].shape[0]
    on = (1 - s["closed_loop"]) * s["about_desired"]
    ramp_0 = _ramp(gamma, -on * (s["tau_des0"] - s["tau_des0_prev"]), n)  # the payload-free torque's ramp
    ramp_p = _ramp(gamma, -on * (s["yp_des"] - yp), n)  # per kg of the hypothesis
    xs, mahas, lls = f[f"bank_means_k{k}"](phi, gamma, s["bank_xhat"], z, gain_factor, a_factor, s["closed_loop"],
                                           s["tau_prev"], s["tau_des0_prev"], a_hat, yp, s["forcing"], s["bank_kg"],
                                           ramp_0, ramp_p)
    log_p, prob, support, best, windows, _, estimate, _, valid, restarted = f[f"bank_update_k{k}"](
        s["log_p"], lls, mahas, s["support"], s["best"], s["windows"], s["bank_kg"],
        s["fit"], s["floor"], s["memory"], s["window_memories"], s["window_gamma"], s["interpolate"], s["restart"])
    xs_new = restart_states(f["bank_restart"], xs, s["bank_kg"], estimate, restarted, k)
    tau = f["control_law"](s["q_meas"], qd_est, s["q_des"], s["qd_des"], s["qdd_des"], estimate, s["friction_scale"],
                           s["kp"], s["kv"])
    return [xs_new, p_post, log_p, support, windows, best, estimate, prob, qd_est, tau, valid]


def _mmbc_first(s: dict, f: dict[str, ca.Function]) -> list:
    """The first MMBC sample (no history yet): the bank keeps its state, eq. 18 with the given a_hat and
    the first sample's (zero) velocity estimate."""
    qd_est = f["velocity_estimate"](s["q_meas"], s["q_prev"], s["dt"], 1)
    tau = f["control_law"](s["q_meas"], qd_est, s["q_des"], s["qd_des"], s["qdd_des"], s["payload"],
                           s["friction_scale"], s["kp"], s["kv"])
    return [s["bank_xhat"], s["P"], s["log_p"], s["support"], s["windows"], s["best"], s["payload"],
            ca.exp(s["log_p"]), qd_est, tau, ca.MX(1.0)]


def _sample(s: dict, controller: ca.Function, f: dict[str, ca.Function]) -> list:
    """A whole control sample (MX, calling the pieces' kernels): measure, the controller, actuate, plant_step."""
    q_meas, _ = f["measure"](s["x"], s["q_des"], s["quantum"], s["quantize"])
    if controller.name() == "control_law":  # SMBC: eq. 18 with the given a_hat
        qd_est = f["velocity_estimate"](q_meas, s["q_prev"], s["dt"], s["first"])
        tau = controller(q_meas, qd_est, s["q_des"], s["qd_des"], s["qdd_des"], s["payload"], s["friction_scale"],
                         s["kp"], s["kv"])
        bank_out: list = [qd_est]
    else:  # MMBC: the regressor where the filters' model is linearised, the bank, the estimate, eq. 18
        step = KERNELS_BY_NAME[controller.name().replace("_or_first", "")]
        s = {**s, "q_meas": q_meas,
             "yp_prev": f["linearised_regressor"](s["closed_loop"], s["yp_des_prev"], s["q_prev"], s["qd_prev"],
                                                  s["qdd_des_prev"])}
        bank_out = list(controller(s["first"], *[s[p] for p in step.inputs]))
        tau = bank_out.pop([o[0] for o in step.outputs].index("tau"))
    applied, tau_plant, saturated = f["actuate"](tau, s["noise"], s["limit"])
    x_next = f["plant_step"](s["x"], tau_plant, s["payload_true"], s["friction_scale"], s["dt"])
    if controller.name() == "control_law":
        return [x_next, q_meas, bank_out[0], applied, saturated]
    return [*bank_out, x_next, q_meas, applied, saturated]
