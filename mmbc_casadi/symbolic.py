"""The arm's equations of motion written symbolically in CasADi SX.

Everything the estimator and the simulator need is derived from this one model.
Conventions: ``q`` are the paper's joint angles (rad); the DH angles are
``q_dh = paper_sign * q + paper_offset`` and generalised forces map back with
``paper_sign`` (the map is its own inverse for signs of +-1).  The payload is a
point mass ``a`` (kg) fixed at ``ArmParams.payload_offset_m`` in the payload link's
DH frame.  Equation (1) of the paper in these names::

    tau = M(q; a) qdd + c(q, qdot; a) + g(q; a) + friction(qdot)

with ``M`` including the reflected motor inertia N^2 M = Jm G^2 and ``c`` the
Coriolis/centripetal vector C(q, qdot) qdot.  ``M`` and ``c + g`` are affine in ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .params import ArmParams


def _dh(theta: ca.SX, d: float, a: float, alpha: float) -> ca.SX:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = ca.cos(theta), ca.sin(theta)
    ca_, sa = float(ca.cos(alpha)), float(ca.sin(alpha))
    # Round exact zeros so that alpha = +-90 deg gives a sparse, exact transform.
    ca_ = 0.0 if abs(ca_) < 1e-15 else ca_
    sa = 0.0 if abs(sa) < 1e-15 else sa
    return ca.vertcat(
        ca.horzcat(ct, -st * ca_, st * sa, a * ct),
        ca.horzcat(st, ct * ca_, -ct * sa, a * st),
        ca.horzcat(0, sa, ca_, d),
        ca.horzcat(0, 0, 0, 1),
    )


def _inertia(v: tuple[float, ...]) -> ca.DM:
    xx, yy, zz, xy, yz, xz = v
    return ca.DM([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@dataclass
class SymbolicArm:
    """SX expressions of one arm; build with :func:`build`."""

    params: ArmParams
    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    tau: ca.SX
    payload: ca.SX
    friction_scale: ca.SX
    frames: list[ca.SX]  # base -> DH frame i, i = 1..n (4x4)
    payload_position: ca.SX  # base frame (m)
    mass_matrix0: ca.SX  # without payload, with motor inertia
    mass_matrix_p: ca.SX  # per kg of payload
    coriolis0: ca.SX
    coriolis_p: ca.SX
    gravity0: ca.SX
    gravity_p: ca.SX
    friction: ca.SX  # of qd, scaled by friction_scale

    @property
    def n(self) -> int:
        return self.params.dof

    @property
    def mass_matrix(self) -> ca.SX:
        return self.mass_matrix0 + self.payload * self.mass_matrix_p

    @property
    def coriolis(self) -> ca.SX:
        return self.coriolis0 + self.payload * self.coriolis_p

    @property
    def gravity(self) -> ca.SX:
        return self.gravity0 + self.payload * self.gravity_p

    def inverse_dynamics(self, qdd: ca.SX | None = None) -> ca.SX:
        qdd = self.qdd if qdd is None else qdd
        return ca.mtimes(self.mass_matrix, qdd) + self.coriolis + self.gravity + self.friction

    def forward_dynamics(self) -> ca.SX:
        rhs = self.tau - self.coriolis - self.gravity - self.friction
        return ca.solve(self.mass_matrix, rhs)

    def payload_regressor(self) -> ca.SX:
        """Y_p(q, qdot, qdd) = d tau / d a: torque per kg of payload (N m / kg)."""
        return ca.mtimes(self.mass_matrix_p, self.qdd) + self.coriolis_p + self.gravity_p

    def coriolis_matrix(self) -> ca.SX:
        """C(q, qdot) from the Christoffel symbols of M, so that Mdot - 2C is skew."""
        m, q, qd, n = self.mass_matrix, self.q, self.qd, self.n
        dm = [ca.jacobian(m[:, k], q) for k in range(n)]  # dm[k][i, j] = dM_ik / dq_j
        c = ca.SX.zeros(n, n)
        for k in range(n):
            for j in range(n):
                expr = 0
                for i in range(n):
                    gamma = 0.5 * (dm[j][k, i] + dm[i][k, j] - dm[j][i, k])
                    expr += gamma * qd[i]
                c[k, j] = expr
        return c


def _velocity_terms(m: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """Coriolis/centripetal vector Mdot qdot - 1/2 d(qdot' M qdot)/dq."""
    return ca.jtimes(ca.mtimes(m, qd), q, qd) - 0.5 * ca.gradient(ca.bilin(m, qd, qd), q)


def build(params: ArmParams) -> SymbolicArm:
    """Write the Lagrangian equations of motion of ``params`` in CasADi SX."""
    n = params.dof
    q, qd, qdd, tau = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd", "tau"))
    payload = ca.SX.sym("payload")
    friction_scale = ca.SX.sym("friction_scale")
    sign = ca.DM(params.paper_sign)
    q_dh = sign * q + ca.DM(params.paper_offset)
    grav = ca.DM([0.0, 0.0, -params.gravity_m_s2])

    frames: list[ca.SX] = []
    t = ca.SX.eye(4)
    for i, joint in enumerate(params.joints):
        t = ca.mtimes(t, _dh(q_dh[i], joint.d_m, joint.a_m, joint.alpha_rad))
        frames.append(t)

    def z_axis(i: int) -> ca.SX:  # joint i+1 rotates about z of frame i (base = frame 0)
        return ca.DM([0, 0, 1]) if i == 0 else frames[i - 1][:3, 2]

    m0 = ca.SX.zeros(n, n)
    g0 = ca.SX.zeros(n, 1)
    for i, joint in enumerate(params.joints):
        rot, org = frames[i][:3, :3], frames[i][:3, 3]
        p_com = org + ca.mtimes(rot, ca.DM(joint.com_m))
        jv = ca.jacobian(p_com, q)
        jw = ca.horzcat(*[z_axis(k) * params.paper_sign[k] if k <= i else ca.SX.zeros(3, 1) for k in range(n)])
        inertia_base = ca.mtimes([rot, _inertia(joint.inertia_kg_m2), rot.T])
        m0 += joint.mass_kg * ca.mtimes(jv.T, jv) + ca.mtimes([jw.T, inertia_base, jw])
        g0 -= joint.mass_kg * ca.mtimes(jv.T, grav)  # torque that holds the arm against gravity
    m0 += ca.diag(ca.DM(params.array("reflected_inertia")))

    link = params.payload_link - 1
    p_pay = frames[link][:3, 3] + ca.mtimes(frames[link][:3, :3], ca.DM(params.payload_offset_m))
    jp = ca.jacobian(p_pay, q)
    mp = ca.mtimes(jp.T, jp)
    gp = -ca.mtimes(jp.T, grav)

    # Friction in the DH direction, mapped to the paper's joints: f = s * f_dh(s * qd).
    fr = []
    for i, joint in enumerate(params.joints):
        s = params.paper_sign[i]
        v = s * qd[i]
        pos, neg = joint.coulomb_link
        eps = params.coulomb_smoothing_rad_s
        sig = ca.tanh(v / eps) if eps > 0 else ca.sign(v)
        coulomb = ca.if_else(v > 0, pos * sig, -neg * sig)  # pos for qdot > 0, neg (< 0) for qdot < 0
        fr.append(s * (joint.viscous_link * v + coulomb))
    friction = friction_scale * ca.vertcat(*fr)

    return SymbolicArm(
        params=params, q=q, qd=qd, qdd=qdd, tau=tau, payload=payload,
        friction_scale=friction_scale, frames=frames, payload_position=p_pay,
        mass_matrix0=m0, mass_matrix_p=mp,
        coriolis0=_velocity_terms(m0, q, qd), coriolis_p=_velocity_terms(mp, q, qd),
        gravity0=g0, gravity_p=gp, friction=friction,
    )
