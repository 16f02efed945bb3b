"""The arm's equations of motion written symbolically in CasADi SX.

Everything the estimator and the simulator need is derived from this one model, built by
the recursive Newton-Euler algorithm on a serial standard-DH arm (Luh, Walker & Paul),
evaluated on symbols: its expressions are several times smaller than the Lagrangian
form's (the tests check both agree).  Conventions: ``q`` are the paper's joint angles
(rad); the DH angles are ``q_dh = paper_sign * q + paper_offset`` and joint torques map back
with ``paper_sign``.  The payload is a point mass ``a`` (kg) fixed at
``ArmParams.payload_offset_m`` in the payload link's DH frame.  Eq. (1) of the paper::

    tau = M(q; a) qdd + c(q, qdot; a) + g(q; a) + friction(qdot)

with ``M`` including the reflected motor inertia N^2 M = Jm G^2 and ``c`` the
Coriolis/centripetal vector C(q, qdot) qdot.  ``M`` and ``c + g`` are affine in ``a``.
Gravity acts along -z of the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from mmbc_casadi.arm.linalg import cholesky, cholesky_solve
from mmbc_casadi.arm.params import ArmParams, DHPlacement, OriginPlacement


def _dh(theta: ca.SX, d: float, a: float, alpha: float) -> ca.SX:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = ca.cos(theta), ca.sin(theta)
    ca_, sa = float(ca.cos(alpha)), float(ca.sin(alpha))
    ca_ = 0.0 if abs(ca_) < 1e-15 else ca_  # exact zeros for alpha = +-90 deg: sparser expressions
    sa = 0.0 if abs(sa) < 1e-15 else sa
    return ca.vertcat(
        ca.horzcat(ct, -st * ca_, st * sa, a * ct),
        ca.horzcat(st, ct * ca_, -ct * sa, a * st),
        ca.horzcat(0, sa, ca_, d),
        ca.horzcat(0, 0, 0, 1),
    )


def _axis_rotation(axis: tuple[float, float, float], theta: ca.SX) -> ca.SX:
    """Rotation by ``theta`` about the unit ``axis``: explicit about a coordinate axis (sparse), else Rodrigues."""
    ct, st = ca.cos(theta), ca.sin(theta)
    k = [i for i, a in enumerate(axis) if a != 0.0]
    if len(k) == 1:
        i = k[0]
        s = st if axis[i] > 0 else -st
        j, m = (i + 1) % 3, (i + 2) % 3
        entries = {(i, i): 1.0, (j, j): ct, (m, m): ct, (m, j): s, (j, m): -s}
        return ca.vertcat(*(ca.horzcat(*(entries.get((r, c), 0.0) for c in range(3))) for r in range(3)))
    u = ca.DM(axis)
    cross = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ct * ca.DM.eye(3) + st * cross + (1 - ct) * ca.mtimes(u, u.T)


def _origin(placement: OriginPlacement, theta: ca.SX) -> ca.SX:
    """A URDF joint's transform T(origin) Rot(axis, theta) (4x4)."""
    rot = ca.mtimes(ca.DM(placement.rotation), _axis_rotation(placement.axis, theta))
    return ca.vertcat(ca.horzcat(rot, ca.DM(placement.translation)), ca.DM([[0, 0, 0, 1]]))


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
    payload_offset: ca.SX  # m, the payload's centre of mass moved along the payload link's z axis
    friction_scale: ca.SX
    frames: list[ca.SX]  # base -> DH frame i, i = 1..n (4x4)
    payload_position: ca.SX  # base frame (m)
    _rot: list[ca.SX]  # rotation of frame i in frame i-1
    _pstar: list[ca.SX]  # the recursion's origin i from origin i-1, in frame i (see build)
    _axis: list[ca.DM]  # joint i's axis in frame i-1
    _shift: list[ca.DM | None]  # the recursion's origin i from frame i's origin, in frame i (None: the same)
    friction: ca.SX  # of qd, scaled by friction_scale

    @property
    def n(self) -> int:
        return self.params.dof

    def rne(self, qd: ca.SX, qdd: ca.SX, gravity: bool) -> ca.SX:
        """Link torques (paper convention) of the rigid bodies and payload, no motors, no friction."""
        p, n = self.params, self.n
        sign = ca.DM(p.paper_sign)
        thd, thdd = sign * qd, sign * qdd
        bodies = [[(j.mass_kg, self._shifted(i, ca.DM(j.com_m)), _inertia(j.inertia_kg_m2))]
                  for i, j in enumerate(p.joints)]
        bodies[p.payload_link - 1].append((self.payload, self._shifted(p.payload_link - 1, self._payload_r), None))
        w, wd = ca.DM.zeros(3), ca.DM.zeros(3)
        vd = ca.DM([0.0, 0.0, p.gravity_m_s2 if gravity else 0.0])  # base acceleration standing in for gravity
        forces, moments = [], []
        for i in range(n):
            rt = self._rot[i].T
            z0 = self._axis[i]
            wd = ca.mtimes(rt, wd + z0 * thdd[i] + ca.cross(w, z0 * thd[i]))
            w = ca.mtimes(rt, w + z0 * thd[i])
            vd = ca.mtimes(rt, vd) + ca.cross(wd, self._pstar[i]) + ca.cross(w, ca.cross(w, self._pstar[i]))
            f_tot, n_tot = 0, 0
            for mass, r, inertia in bodies[i]:
                f = mass * (vd + ca.cross(wd, r) + ca.cross(w, ca.cross(w, r)))
                f_tot = f_tot + f
                n_tot = n_tot + ca.cross(self._pstar[i] + r, f)
                if inertia is not None:
                    n_tot = n_tot + ca.mtimes(inertia, wd) + ca.cross(w, ca.mtimes(inertia, w))
            forces.append(f_tot)
            moments.append(n_tot)  # about the origin of frame i-1, in frame i
        tau = []
        f_next, n_next = ca.DM.zeros(3), ca.DM.zeros(3)
        for i in reversed(range(n)):
            r_next = self._rot[i + 1] if i + 1 < n else ca.DM.eye(3)
            fi = forces[i] + ca.mtimes(r_next, f_next)
            ni = moments[i] + ca.mtimes(r_next, n_next) + ca.cross(self._pstar[i], ca.mtimes(r_next, f_next))
            tau.insert(0, ca.dot(ni, ca.mtimes(self._rot[i].T, self._axis[i])))
            f_next, n_next = fi, ni
        return sign * ca.vertcat(*tau)

    def _shifted(self, i: int, r: ca.SX) -> ca.SX:
        """A point of body i, given from frame i's origin, from the recursion's origin i instead."""
        return r if self._shift[i] is None else r - self._shift[i]

    @property
    def _payload_r(self) -> ca.SX:
        """The payload's position in its link's frame: the file's offset plus payload_offset along payload_axis."""
        return ca.DM(self.params.payload_offset_m) + self.payload_offset * ca.DM(self.params.payload_axis)

    def payload_torque(self) -> ca.SX:
        """Joint torque that the payload alone needs at (q, qd, qdd): ID(a, offset) - ID(0)."""
        with_payload = self.rne(self.qd, self.qdd, gravity=True)
        return with_payload - self.at_payload(with_payload, 0.0)

    @property
    def reflected_inertia(self) -> ca.DM:
        return ca.DM(self.params.array("reflected_inertia"))

    @property
    def mass_matrix(self) -> ca.SX:
        zero = ca.DM.zeros(self.n)
        cols = [self.rne(zero, ca.DM(e), gravity=False) for e in ca.DM.eye(self.n).full()]
        return ca.horzcat(*cols) + ca.diag(self.reflected_inertia)

    @property
    def coriolis(self) -> ca.SX:
        return self.rne(self.qd, ca.DM.zeros(self.n), gravity=False)

    @property
    def gravity(self) -> ca.SX:
        zero = ca.DM.zeros(self.n)
        return self.rne(zero, zero, gravity=True)

    def at_payload(self, expr: ca.SX, value: float) -> ca.SX:
        return ca.substitute(expr, self.payload, type(self.payload)(value))

    def split(self, expr: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(expr at a = 0, d expr / d a): exact, since everything is affine in the payload."""
        return self.at_payload(expr, 0.0), self.at_payload(expr, 1.0) - self.at_payload(expr, 0.0)

    def inverse_dynamics(self, qdd: ca.SX | None = None) -> ca.SX:
        qdd = self.qdd if qdd is None else qdd
        return self.rne(self.qd, qdd, gravity=True) + self.reflected_inertia * qdd + self.friction

    def forward_dynamics(self) -> ca.SX:
        bias = self.rne(self.qd, ca.DM.zeros(self.n), gravity=True) + self.friction
        return cholesky_solve(cholesky(self.mass_matrix), self.tau - bias)  # M is positive definite

    def payload_regressor(self) -> ca.SX:
        """Y_p(q, qdot, qdd) = d tau / d a: torque per kg of payload (N m / kg)."""
        return ca.jacobian(self.inverse_dynamics(), self.payload)

    def energy(self) -> tuple[ca.SX, ca.SX]:
        """(kinetic, potential) energy in J; potential zero at the base, gravity along -z."""
        grav = self.params.gravity_m_s2
        potential = self.payload * grav * self.payload_position[2]
        for frame, joint in zip(self.frames, self.params.joints):
            com = frame[:3, 3] + ca.mtimes(frame[:3, :3], ca.DM(joint.com_m))
            potential += joint.mass_kg * grav * com[2]
        return 0.5 * ca.bilin(self.mass_matrix, self.qd, self.qd), potential

    def coriolis_matrix(self) -> ca.SX:
        """C(q, qdot) from the Christoffel symbols of M, so that Mdot - 2C is skew."""
        m, q, qd, n = self.mass_matrix, self.q, self.qd, self.n
        dm = [ca.jacobian(m[:, k], q) for k in range(n)]  # dm[k][i, j] = dM_ik / dq_j
        c = ca.SX.zeros(n, n)
        for k in range(n):
            for j in range(n):
                c[k, j] = sum(0.5 * (dm[j][k, i] + dm[i][k, j] - dm[j][i, k]) * qd[i] for i in range(n))
        return c


def build(params: ArmParams, symbol: type = ca.SX) -> SymbolicArm:
    """The symbolic model of ``params``.

    Parameters
    ----------
    params : ArmParams
        The arm.
    symbol : {casadi.SX, casadi.MX}
        The symbols' type.  SX (the default, what the kernels are made of) expands every operation;
        MX keeps the recursion's graph unexpanded, for CasADi's algorithmic differentiation of it
        (``mmbc bench linearization``).  ``coriolis_matrix`` is SX only.
    """
    n = params.dof
    q, qd, qdd, tau = (symbol.sym(s, n) for s in ("q", "qd", "qdd", "tau"))
    payload = symbol.sym("payload")
    payload_offset = symbol.sym("payload_offset")
    friction_scale = symbol.sym("friction_scale")
    q_dh = ca.DM(params.paper_sign) * q + ca.DM(params.paper_offset)

    # The recursion needs each joint axis through the origin of the frame before it.  A DH frame i-1
    # has joint i's axis through its origin; a URDF frame i has joint i's axis through its origin, so
    # there the recursion's origin i is moved to joint i+1's (frame i's own orientation kept): p*_i is
    # then the constant joint i+1 origin in frame i, and body i's points are shifted by it.
    frames, rot, pstar, axis, shift = [], [], [], [], []
    t = ca.DM.eye(4)
    for i, joint in enumerate(params.joints):
        placement = joint.placement
        if isinstance(placement, DHPlacement):
            a_i = _dh(q_dh[i], placement.d_m, placement.a_m, placement.alpha_rad)
            rot.append(a_i[:3, :3])
            pstar.append(ca.mtimes(a_i[:3, :3].T, a_i[:3, 3]))
            axis.append(ca.DM([0.0, 0.0, 1.0]))
            shift.append(None)
        else:
            a_i = _origin(placement, q_dh[i])
            rot.append(a_i[:3, :3])
            after = params.joints[i + 1].placement if i + 1 < n else None
            offset = ca.DM(after.translation) if isinstance(after, OriginPlacement) else ca.DM.zeros(3)
            pstar.append(offset)
            axis.append(ca.mtimes(ca.DM(placement.rotation), ca.DM(placement.axis)))
            shift.append(offset)
        t = ca.mtimes(t, a_i)
        frames.append(t)
    link = params.payload_link - 1
    r_pay = ca.DM(params.payload_offset_m) + payload_offset * ca.DM(params.payload_axis)
    p_pay = frames[link][:3, 3] + ca.mtimes(frames[link][:3, :3], r_pay)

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

    return SymbolicArm(
        params=params, q=q, qd=qd, qdd=qdd, tau=tau, payload=payload, payload_offset=payload_offset,
        friction_scale=friction_scale,
        frames=frames, payload_position=p_pay, _rot=rot, _pstar=pstar, _axis=axis, _shift=shift,
        friction=friction_scale * ca.vertcat(*fr),
    )
