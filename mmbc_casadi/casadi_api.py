"""The arm's model for CasADi users: ``casadi_model("ur5")``, symbols, expressions and Functions.

The same symbolic model the kernels are generated from (:mod:`mmbc_casadi.arm.symbolic`,
:func:`mmbc_casadi.kernels.expressions.linearization`), handed over as CasADi SX so that it can
go into an optimal-control problem, another code generator or a user's own estimator::

    import casadi as ca
    from mmbc_casadi import casadi_model

    arm = casadi_model("ur5")
    qdd = arm.forward_dynamics(q, qd, tau, 1.5)      # any SX, MX or DM arguments, e.g. in casadi.Opti
    arm.expressions["M"]                             # SX of arm.q and arm.payload

Conventions: angles in rad (the paper's convention for the PUMA-560, the URDF's for a URDF
arm), torques at the link in N m, the payload a point mass in kg at the arm file's payload
point; gravity along -z of the base frame; friction (viscous and smoothed Coulomb, link side)
is in ``inverse_dynamics`` and ``forward_dynamics`` unless ``casadi_model(..., friction=False)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from mmbc_casadi.arm.params import ArmParams, load_params
from mmbc_casadi.arm.symbolic import build
from mmbc_casadi.kernels.expressions import linearization
from mmbc_casadi.validate import arm_source, boolean, optional_text


@dataclass(frozen=True)
class CasadiModel:
    """An arm's dynamics as CasADi symbols, SX expressions and Functions.

    Attributes
    ----------
    params : ArmParams
        The arm's parameters.
    q, qd, qdd, tau : casadi.SX
        Symbols (n x 1): joint angles (rad), velocities (rad/s), accelerations (rad/s^2), torques (N m).
    payload : casadi.SX
        Symbol (1 x 1): the payload's mass (kg).
    kp, kv, qw, dt : casadi.SX
        Symbols of the filters' model: PD gains (n; N m/rad, N m s/rad), torque-noise strength (n;
        N^2 m^2 s) and the sample period (1; s).
    expressions : dict of str to casadi.SX
        ``M``, ``bias`` (C(q, qd) qd + g(q)), ``gravity``, ``friction``, ``inverse_dynamics``,
        ``forward_dynamics``, ``payload_regressor``, ``Fp`` (F'), ``G``, ``Phi``, ``Qd``, ``Gamma``, in the
        symbols above.
    mass_matrix : casadi.Function
        ``(q, payload) -> M`` (n x n, kg m^2), rotor inertia included.
    bias : casadi.Function
        ``(q, qd, payload) -> C(q, qd) qd + g(q)`` (n, N m), no friction.
    gravity : casadi.Function
        ``(q, payload) -> g`` (n, N m).
    friction : casadi.Function
        ``(qd) -> f`` (n, N m): viscous plus smoothed Coulomb friction (zero with ``friction=False``).
    inverse_dynamics : casadi.Function
        ``(q, qd, qdd, payload) -> tau = M qdd + C qd + g + f`` (n, N m).
    forward_dynamics : casadi.Function
        ``(q, qd, tau, payload) -> qdd = M^-1 (tau - C qd - g - f)`` (n, rad/s^2).
    payload_regressor : casadi.Function
        ``(q, qd, qdd) -> Y_p = d tau / d payload`` (n, N m/kg): tau is affine in the payload.
    perturbation_jacobian : casadi.Function
        ``(q, qd, tau, payload) -> F' = d[qd; qdd] / d[q; qd]`` at fixed tau (2n x 2n).
    noise_input : casadi.Function
        ``(q, payload) -> G = [0; M^-1]`` (2n x n, eq. 20).
    transition : casadi.Function
        ``(q, qd, tau, payload, kp, kv, qw, dt) -> (Phi, Qd, Gamma)``: the closed loop's discrete model
        about the state (eqs. 19-23): F = F' - G [diag(kp) diag(kv)], Phi = I + F dt + F^2 dt^2 / 2,
        Qd = G diag(qw) G' dt, Gamma = (I dt + F dt^2 / 2) G.
    """

    params: ArmParams
    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    tau: ca.SX
    payload: ca.SX
    kp: ca.SX
    kv: ca.SX
    qw: ca.SX
    dt: ca.SX
    expressions: dict[str, ca.SX]
    mass_matrix: ca.Function
    bias: ca.Function
    gravity: ca.Function
    friction: ca.Function
    inverse_dynamics: ca.Function
    forward_dynamics: ca.Function
    payload_regressor: ca.Function
    perturbation_jacobian: ca.Function
    noise_input: ca.Function
    transition: ca.Function

    @property
    def n(self) -> int:
        """The number of joints."""
        return self.params.dof


def casadi_model(arm: str | Path | ArmParams = "puma560", *, tip: str | None = None,
                 friction: bool = True) -> CasadiModel:
    """The symbolic model of an arm as CasADi SX expressions and Functions.

    Parameters
    ----------
    arm : str, Path or ArmParams
        A built-in arm (``"puma560"``, ``"ur5"``, ``"panda"``), an arm file or URDF path (as
        :func:`mmbc_casadi.load_model` takes), or parameters already loaded.
    tip : str, optional
        A URDF arm's last link.
    friction : bool
        Include the arm's friction in the dynamics (default True).

    Returns
    -------
    CasadiModel

    Raises
    ------
    ValidationError
        An unknown arm or a bad arm file.
    """
    params = arm if isinstance(arm, ArmParams) else load_params(arm_source("arm", arm), tip=optional_text("tip", tip))
    friction = boolean("friction", friction)
    sym = build(params)
    n = params.dof
    kp, kv, qw = (ca.SX.sym(name, n) for name in ("kp", "kv", "qw"))
    dt = ca.SX.sym("dt")
    fixed = {sym.payload_offset: 0.0, sym.friction_scale: 1.0 if friction else 0.0}

    def fixed_terms(e: ca.SX) -> ca.SX:
        return ca.substitute(e, ca.vertcat(*fixed), ca.DM(list(fixed.values())))

    lin = linearization(sym, kp, kv, qw, dt, ca.SX(1.0))
    ex = {"M": sym.mass_matrix, "bias": sym.coriolis + sym.gravity, "gravity": sym.gravity, "friction": sym.friction,
          "inverse_dynamics": sym.inverse_dynamics(), "forward_dynamics": sym.forward_dynamics(),
          "payload_regressor": sym.payload_regressor(), **{k: lin[k] for k in ("Fp", "G", "Phi", "Qd", "Gamma")}}
    ex = {k: fixed_terms(v) for k, v in ex.items()}
    q, qd, qdd, tau, a = sym.q, sym.qd, sym.qdd, sym.tau, sym.payload

    def fn(name: str, ins: dict[str, ca.SX], outs: dict[str, ca.SX]) -> ca.Function:
        return ca.Function(name, list(ins.values()), list(outs.values()), list(ins), list(outs))

    return CasadiModel(
        params=params, q=q, qd=qd, qdd=qdd, tau=tau, payload=a, kp=kp, kv=kv, qw=qw, dt=dt, expressions=ex,
        mass_matrix=fn("mass_matrix", {"q": q, "payload": a}, {"M": ex["M"]}),
        bias=fn("bias", {"q": q, "qd": qd, "payload": a}, {"bias": ex["bias"]}),
        gravity=fn("gravity", {"q": q, "payload": a}, {"g": ex["gravity"]}),
        friction=fn("friction", {"qd": qd}, {"f": ex["friction"]}),
        inverse_dynamics=fn("inverse_dynamics", {"q": q, "qd": qd, "qdd": qdd, "payload": a},
                            {"tau": ex["inverse_dynamics"]}),
        forward_dynamics=fn("forward_dynamics", {"q": q, "qd": qd, "tau": tau, "payload": a},
                            {"qdd": ex["forward_dynamics"]}),
        payload_regressor=fn("payload_regressor", {"q": q, "qd": qd, "qdd": qdd}, {"yp": ex["payload_regressor"]}),
        perturbation_jacobian=fn("perturbation_jacobian", {"q": q, "qd": qd, "tau": tau, "payload": a},
                                 {"Fp": ex["Fp"]}),
        noise_input=fn("noise_input", {"q": q, "payload": a}, {"G": ex["G"]}),
        transition=fn("transition", {"q": q, "qd": qd, "tau": tau, "payload": a, "kp": kp, "kv": kv, "qw": qw,
                                     "dt": dt}, {"Phi": ex["Phi"], "Qd": ex["Qd"], "Gamma": ex["Gamma"]}),
    )
