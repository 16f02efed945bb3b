"""The one declaration of every kernel: its name, inputs and outputs.

The code generator, the runtime loader, the VM fallback and the equivalence tests all
read :data:`KERNELS`.  Shapes are written in terms of ``n`` (the arm's joints) and, for the
fused bank kernels, ``K`` (the bank's hypotheses).  Every
input is a dense column vector or matrix in SI units, angles in the paper's convention.
"""

from __future__ import annotations

from dataclasses import dataclass

FUSED_BANK_SIZES = (1, 3, 5, 9, 17)
"""Bank sizes K for which the fused MMBC step ``mmbc_step_k<K>`` is generated."""

PLANT_SUBSTEPS = 10
"""RK4 sub-steps per control period fused into the ``plant_step`` kernel."""

MAX_BANK_SIZE = 32
"""The largest bank (hypotheses K) of the Python engine: ``bank_update_k<K>`` exists for K = 1..32."""

WINDOWS = 5
"""Memories of the windowed estimate (the ``W`` of the bank kernels' shapes)."""

BANK_SIZES = tuple(range(1, MAX_BANK_SIZE + 1))
"""Bank sizes K for which ``bank_update_k<K>`` (probabilities and estimate) exists."""

SHIPPED_BANK_SIZES = FUSED_BANK_SIZES
"""Bank sizes whose ``bank_update_k<K>`` is in each arm's generated C (the fused steps call them anyway); the
others are generated and compiled on first use into the kernel cache (``runtime.loader``), once for every arm:
the bank update does not depend on the arm."""

# Every input port, its shape and meaning.  Shapes: "n" joints, "2n" state, "1" scalar.
INPUTS: dict[str, tuple[str, str, str]] = {
    "q": ("n", "1", "joint angles, paper convention (rad)"),
    "qd": ("n", "1", "joint velocities (rad/s)"),
    "qdd": ("n", "1", "joint accelerations (rad/s^2)"),
    "tau": ("n", "1", "joint torques, link side (N m)"),
    "payload": ("1", "1", "point-mass payload at the wrist centre (kg)"),
    "payload_offset": ("1", "1", "the payload's centre of mass beyond the wrist centre, along the forearm (m)"),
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
    "closed_loop": ("1", "1", "the filters' model: 1 = the paper's closed loop F = F' - G K (eqs. 19-23), 0 = the arm"
                              " F' driven by the torque actually applied"),
    "tau_des0": ("n", "1", "the torque the desired motion needs without payload, ID(q_des, qd_des, qdd_des; 0)"
                           " (N m); ID is affine in the payload, so with yp at the desired motion the torque it"
                           " needs with a_hat is tau_des0 + a_hat yp"),
    "payload_estimate": ("1", "1", "the controller's payload estimate a_hat (kg)"),
    "restart": ("1", "1", "R: a change the windowed estimate detects, its chosen window one of the R shortest (a"
                          " longer one's interval misses a shorter one's), restarts it: every window's sums cleared,"
                          " and the filters' states, affine in the hypothesis when F and G are at a_hat, moved to the"
                          " state at the new estimate; 0 = never"),
    "about_desired": ("1", "1", "the torque model (closed_loop = 0) about the desired motion: 1 = F' at the"
                                " desired motion (q_des_prev, qd_des_prev; filter_step: q, qd given there) and the"
                                " desired torque ramped linearly to the next sample's over the period (a first-order"
                                " hold), 0 = F' at the measured state and the desired torque held"),
    "q_des_prev": ("n", "1", "desired angles at the previous sample (rad)"),
    "qd_des_prev": ("n", "1", "desired velocities at the previous sample (rad/s)"),
    "yp_des_next": ("n", "1", "payload regressor at the desired motion of the sample the filters predict (N m/kg)"),
    "tau_des0_next": ("n", "1", "tau_des0 at the sample the filters predict (N m)"),
    "yp_des": ("n", "1", "payload regressor at this sample's desired motion, from desired_terms (N m/kg)"),
    "yp_prev": ("n", "1", "payload regressor of the previous sample where the filters' model is linearised: at the"
                          " desired motion (yp_des_prev; torque model) or at the measured state (closed loop)"
                          " (N m/kg)"),
    "yp_des_prev": ("n", "1", "payload regressor at the previous sample's desired motion, Y_p(q_des, qd_des, qdd_des)"
                              " (N m/kg), from desired_terms"),
    "tau_des0_prev": ("n", "1", "tau_des0 of the previous sample, from desired_terms (N m)"),
    "xa": ("2n+1", "1", "augmented filter state [q - q_des; qd - qd_des; payload] estimate"),
    "Pa": ("2n+1", "2n+1", "augmented filter covariance"),
    "payload_noise": ("1", "1", "random-walk strength of the payload (kg^2/s)"),
    # the fused MMBC step (one control sample of the default estimator and eq. 18)
    "q_meas": ("n", "1", "measured (quantized) joint angles now (rad)"),
    "q_prev": ("n", "1", "measured joint angles at the previous sample (rad)"),
    "qd_prev": ("n", "1", "velocity estimate at the previous sample (rad/s)"),
    "tau_prev": ("n", "1", "torque applied over the last period (N m)"),
    "qdd_des_prev": ("n", "1", "desired acceleration at the previous sample (rad/s^2)"),
    "bank_xhat": ("2n", "K", "the K filter states, one per column"),
    "x_first": ("2n", "1", "the state of the filter of the bank's first hypothesis"),
    "x_last": ("2n", "1", "the state of the filter of the bank's last hypothesis"),
    "payload_first": ("1", "1", "the bank's first hypothesis (kg)"),
    "payload_last": ("1", "1", "the bank's last hypothesis (kg), not payload_first"),
    "log_p": ("K", "1", "log hypothesis probabilities"),
    "support": ("K", "1", "the interpolated estimate's log-likelihood sums"),
    "best": ("1", "1", "index of the most probable hypothesis at the previous sample (-1: none yet)"),
    "bank_kg": ("K", "1", "the hypotheses (kg)"),
    "fit": ("3", "K", "least-squares quadratic fit through the hypotheses: coefficients = fit @ support"),
    "floor": ("1", "1", "probability floor"),
    "memory": ("1", "1", "exp(-dt / likelihood memory)"),
    "windows": ("K", "W", "the windowed estimate's log-likelihood sums, one column per memory (short to long)"),
    "window_memories": ("W", "1", "exp(-dt / each window's memory), short to long"),
    "window_gamma": ("1", "1", "half-width of the windows' confidence intervals, in standard deviations"),
    "forcing": ("1", "1", "1 = the filters include their payload forcing, 0 = not"),
    "interpolate": ("1", "1", "how a_hat is formed: 0 = eq. 15 mean, 1 = interpolated, 2 = windowed"),
    "loglik": ("K", "1", "each filter's Gaussian log-likelihood of this sample's residual"),
    "mahalanobis": ("K", "1", "each filter's r' A^-1 r of this sample"),
    # whole control samples: measurement, controller, saturation, noise and plant period
    "first": ("1", "1", "1 at the first sample (no velocity estimate, no bank update yet), else 0"),
    "payload_true": ("1", "1", "the plant's payload over this period (kg)"),
    "noise": ("n", "1", "torque noise added over this period (N m)"),
    "quantum": ("n", "1", "encoder resolution (rad)"),
    "quantize": ("1", "1", "1 = quantize the measured positions, 0 = exact"),
    "limit": ("n", "1", "torque limits (N m)"),
}


@dataclass(frozen=True)
class Kernel:
    """One generated C function: name, ordered inputs, (name, rows, cols) outputs."""

    name: str
    doc: str
    inputs: tuple[str, ...]
    outputs: tuple[tuple[str, str, str], ...]
    bank_size: int | None = None  # K, for the ports whose shapes say "K"


def _bank_update(k: int) -> Kernel:
    """The kernel ``bank_update_k<k>``."""
    return Kernel(
        f"bank_update_k{k}",
        f"the bank's probabilities and estimate, K = {k}: eq. 14 in logarithms (log-sum-exp), floor and"
        " renormalisation; the interpolated estimate (vertex of the quadratic through the decaying"
        " log-likelihood sums, restarted when the most probable hypothesis changes), the windowed estimate"
        " (the same vertex for W memories, the longest whose confidence interval meets all shorter ones'"
        " chosen, the longer ones restarted from it; a change detected with one of the restart shortest windows"
        " chosen restarts the whole estimate: every window cleared, and restarted = 1, upon which the filters'"
        " states are moved to the state at the new estimate, bank_restart) or the"
        " eq.-15 mean; valid = 0 where a likelihood is not finite",
        ("log_p", "loglik", "mahalanobis", "support", "best", "windows", "bank_kg", "fit", "floor", "memory",
         "window_memories", "window_gamma", "interpolate", "restart"),
        (("log_p_new", "K", "1"), ("probabilities", "K", "1"), ("support_new", "K", "1"), ("best_new", "1", "1"),
         ("windows_new", "K", "W"), ("window", "1", "1"),
         ("payload_new", "1", "1"), ("mean", "1", "1"), ("valid", "1", "1"), ("restarted", "1", "1")),
        bank_size=k,
    )


BANK_KERNELS: dict[int, Kernel] = {k: _bank_update(k) for k in BANK_SIZES}
"""``bank_update_k<K>`` for every K: no port depends on the arm."""


_DECLARED: tuple[Kernel, ...] = (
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
        "desired_terms", "what a control sample needs of the desired motion alone, evaluated for every sample"
        " before the run: the payload regressor Y_p(q_des, qd_des, qdd_des) and the payload-free torque"
        " tau_des0 = ID(q_des, qd_des, qdd_des; 0), so that ID(desired; a) = tau_des0 + a yp_des",
        ("q_des", "qd_des", "qdd_des", "friction_scale"), (("yp_des", "n", "1"), ("tau_des0", "n", "1")),
    ),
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
        "transition", "Phi (eq. 22), Qd (eq. 23) and the input matrix Gamma = (I dt + F dt^2/2) G; F = F' - G K"
        " (closed_loop = 1) or F'",
        ("q", "qd", "tau", "payload", "friction_scale", "kp", "kv", "qw", "dt", "closed_loop"),
        (("Phi", "2n", "2n"), ("Qd", "2n", "2n"), ("Gamma", "2n", "n")),
    ),
    Kernel(
        "filter_step",
        "one Kalman filter of the bank: predict (eqs. 8-9 with the payload forcing Gamma u,"
        " u = -mismatch yp, plus tau - (tau_des0 + payload_estimate yp) when closed_loop = 0) and update"
        " (eqs. 10-12, P formed symmetric);"
        " Gaussian log-likelihood of"
        " the residual and its whitened form A^-1 r; dz_da = -H Gamma yp, the measurement's sensitivity"
        " to the payload (rad/kg); r' A^-1 r; the score dz_da' A^-1 r",
        ("xhat", "P", "z", "q", "qd", "tau", "payload", "friction_scale", "kp", "kv", "qw", "dt",
         "r_var", "yp", "mismatch", "closed_loop", "tau_des0", "payload_estimate", "about_desired", "yp_des_next",
         "tau_des0_next"),
        (("xhat_new", "2n", "1"), ("P_new", "2n", "2n"), ("residual", "n", "1"), ("loglik", "1", "1"),
         ("whitened", "n", "1"), ("dz_da", "n", "1"), ("mahalanobis", "1", "1"), ("score", "1", "1")),
    ),
    Kernel(
        "augmented_filter_step",
        "the augmented-state Kalman filter (comparator): x = [tracking error; payload], the payload a random walk"
        " of strength payload_noise entering through Gamma yp; predict and update as filter_step",
        ("xa", "Pa", "z", "q", "qd", "tau", "payload", "friction_scale", "kp", "kv", "qw", "dt", "r_var", "yp",
         "payload_noise"),
        (("xa_new", "2n+1", "1"), ("Pa_new", "2n+1", "2n+1")),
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
    Kernel("payload_torque", "the joint torque the payload alone needs, ID(a, offset) - ID(0), N m",
           ("q", "qd", "qdd", "payload", "payload_offset"), (("tau_p", "n", "1"),)),
    Kernel("control_law_offset", "eq. 18 with a payload of estimated mass and centre-of-mass offset",
           ("q", "qd", "q_des", "qd_des", "qdd_des", "payload", "payload_offset", "friction_scale", "kp", "kv"),
           (("tau", "n", "1"),)),
    Kernel("rk4_substep_offset", "rk4_substep with the payload's centre of mass offset",
           ("x", "tau", "payload", "payload_offset", "friction_scale", "h"), (("x_next", "2n", "1"),)),
    Kernel("plant_step_offset", f"plant_step with the payload's centre of mass offset ({PLANT_SUBSTEPS} RK4 sub-steps)",
           ("x", "tau", "payload", "payload_offset", "friction_scale", "dt"), (("x_next", "2n", "1"),)),
    Kernel("rk4_substep_stiction", "rk4_substep with dry friction that can hold a joint still: the Coulomb torque"
           " found implicitly at the step's start and held (friction_model 'stiction')",
           ("x", "tau", "payload", "friction_scale", "h"), (("x_next", "2n", "1"),)),
    Kernel("plant_step_stiction", f"plant_step with rk4_substep_stiction ({PLANT_SUBSTEPS} sub-steps)",
           ("x", "tau", "payload", "friction_scale", "dt"), (("x_next", "2n", "1"),)),
    Kernel("rk4_substep_stiction_offset", "rk4_substep_stiction with the payload's centre of mass offset",
           ("x", "tau", "payload", "payload_offset", "friction_scale", "h"), (("x_next", "2n", "1"),)),
    Kernel("plant_step_stiction_offset", "plant_step_stiction with the payload's centre of mass offset"
           f" ({PLANT_SUBSTEPS} sub-steps)",
           ("x", "tau", "payload", "payload_offset", "friction_scale", "dt"), (("x_next", "2n", "1"),)),
    Kernel("energy", "kinetic and potential energy, J (motor inertia included; potential zero at the base)",
           ("q", "qd", "payload"), (("kinetic", "1", "1"), ("potential", "1", "1"))),
    Kernel("measure", "encoder reading: q rounded to whole counts, floor(q / quantum + 1/2) quantum, or q exactly;"
           " and the measured position error z = q_meas - q_des",
           ("x", "q_des", "quantum", "quantize"), (("q_meas", "n", "1"), ("z", "n", "1"))),
    Kernel("velocity_estimate", "backward difference (q_meas - q_prev) / dt; 0 at the first sample",
           ("q_meas", "q_prev", "dt", "first"), (("qd_est", "n", "1"),)),
    Kernel("actuate", "saturation at the torque limits, then the period's torque noise: the torque the plant sees",
           ("tau", "noise", "limit"), (("tau_applied", "n", "1"), ("tau_plant", "n", "1"), ("saturated", "1", "1"))),
    Kernel("bank_restart", "the state at the new estimate of filters whose states are affine in the hypothesis (F and"
           " G at a_hat): x_first + (payload - payload_first) / (payload_last - payload_first) (x_last - x_first),"
           " where bank_update_k<K> restarted",
           ("x_first", "x_last", "payload_first", "payload_last", "payload"), (("x_restart", "2n", "1"),)),
    *(BANK_KERNELS[k] for k in SHIPPED_BANK_SIZES),
    *(Kernel(
        f"mmbc_step_k{k}",
        f"the controller's side of one MMBC sample after the first, K = {k}: velocity_estimate, the bank"
        f" (absolute reading, F and G at a_hat, shared covariance), bank_update_k{k} and the eq.-18 torque;"
        " what depends on the desired motion alone comes in precomputed (yp_prev, tau_des0_prev)",
        ("q_meas", "q_prev", "qd_prev", "tau_prev", "q_des", "qd_des", "qdd_des", "bank_xhat", "P",
         "log_p", "support", "best", "windows", "payload", "bank_kg", "fit", "kp", "kv", "qw", "dt", "r_var",
         "friction_scale", "floor", "memory", "window_memories", "window_gamma", "forcing", "interpolate",
         "closed_loop", "yp_prev", "tau_des0_prev", "about_desired", "yp_des", "tau_des0", "q_des_prev",
         "qd_des_prev", "restart"),
        (("bank_xhat_new", "2n", "K"), ("P_new", "2n", "2n"), ("log_p_new", "K", "1"), ("support_new", "K", "1"),
         ("windows_new", "K", "W"),
         ("best_new", "1", "1"), ("payload_new", "1", "1"), ("probabilities", "K", "1"), ("qd_est", "n", "1"),
         ("tau", "n", "1"), ("valid", "1", "1")),
        bank_size=k,
    ) for k in FUSED_BANK_SIZES),
    Kernel(
        "sample_smbc",
        "one control sample of an SMBC: measure, velocity_estimate, eq. 18 with a fixed a_hat, actuate"
        " (saturation, torque noise), then plant_step over the period",
        ("x", "q_prev", "first", "q_des", "qd_des", "qdd_des", "payload", "payload_true", "noise", "kp", "kv",
         "friction_scale", "dt", "quantum", "quantize", "limit"),
        (("x_next", "2n", "1"), ("q_meas", "n", "1"), ("qd_est", "n", "1"), ("tau_applied", "n", "1"),
         ("saturated", "1", "1")),
    ),
    *(Kernel(
        f"sample_mmbc_k{k}",
        f"one control sample of MMBC, K = {k}: measure, then mmbc_step_k{k} (at the first sample instead: the"
        " bank keeps its state and eq. 18 uses the given a_hat with no velocity estimate), actuate and plant_step;"
        " the regressor is yp_des_prev (torque model) or payload_regressor at the measured state (closed loop)",
        ("x", "q_prev", "qd_prev", "tau_prev", "qdd_des_prev", "q_des", "qd_des", "qdd_des", "bank_xhat", "P",
         "log_p", "support", "best", "windows", "payload", "bank_kg", "fit", "kp", "kv", "qw", "dt", "r_var",
         "friction_scale", "floor", "memory", "window_memories", "window_gamma", "forcing", "interpolate",
         "closed_loop", "yp_des_prev", "tau_des0_prev", "about_desired", "yp_des", "tau_des0", "q_des_prev",
         "qd_des_prev", "restart", "first",
         "payload_true", "noise", "quantum", "quantize", "limit"),
        (("bank_xhat_new", "2n", "K"), ("P_new", "2n", "2n"), ("log_p_new", "K", "1"), ("support_new", "K", "1"),
         ("windows_new", "K", "W"),
         ("best_new", "1", "1"), ("payload_new", "1", "1"), ("probabilities", "K", "1"), ("qd_est", "n", "1"),
         ("valid", "1", "1"), ("x_next", "2n", "1"), ("q_meas", "n", "1"), ("tau_applied", "n", "1"),
         ("saturated", "1", "1")),
        bank_size=k,
    ) for k in FUSED_BANK_SIZES),
)


ANALYSIS_NAMES = ("coriolis", "payload_split", "forward_dynamics", "perturbation_jacobian", "noise_input",
                  "closed_loop_matrix", "payload_position", "energy", "rk4_substep_offset", "plant_step_offset",
                  "rk4_substep_stiction", "plant_step_stiction", "rk4_substep_stiction_offset",
                  "plant_step_stiction_offset")
"""The kernels of each arm's analysis library: the model API's analysis kernels, which no closed loop calls, and the
plants that only some scenarios' Python engine calls: with the payload's centre of mass offset (``payload.offset_m``)
and with dry friction (``simulation.friction_model = "stiction"``).  They are outside the arm's generated C:
generated into the kernel cache and compiled there when first used (``runtime.loader.analysis_library``)."""

ANALYSIS_SUFFIX = "_analysis"
"""The analysis library's C file stem: the arm's (``mmbc_<arm>``) and this suffix."""

KERNELS: tuple[Kernel, ...] = tuple(k for k in _DECLARED if k.name not in ANALYSIS_NAMES)
"""The kernels of each arm's generated C (``generated/mmbc_<arm>.c``): what the closed loops call."""

ANALYSIS_KERNELS: tuple[Kernel, ...] = tuple(k for k in _DECLARED if k.name in ANALYSIS_NAMES)
"""The kernels of each arm's analysis library (:data:`ANALYSIS_NAMES`), in their declared order."""

ON_DEMAND_PREFIX = "mmbc_common_"
"""The exported symbols' prefix of the on-demand kernels' C (one library per kernel, the same for every arm)."""

ON_DEMAND: tuple[Kernel, ...] = tuple(BANK_KERNELS[k] for k in BANK_SIZES if k not in SHIPPED_BANK_SIZES)
"""Kernels outside the arms' generated C, generated and compiled when first used (the loader)."""

KERNELS_BY_NAME: dict[str, Kernel] = {k.name: k for k in (*_DECLARED, *ON_DEMAND)}


def dim(expr: str, n: int, bank_size: int | None = None) -> int:
    """Evaluate a shape string of the declaration ("n", "2n", "2n+1", "K", "1", "3")."""
    if expr == "K":
        if bank_size is None:
            raise ValueError("shape 'K' outside a bank kernel")
        return bank_size
    if expr == "W":
        return WINDOWS
    return {"2n": 2 * n, "2n+1": 2 * n + 1, "n": n}.get(expr) or int(expr)


def input_shape(port: str, n: int, bank_size: int | None = None) -> tuple[int, int]:
    rows, cols, _ = INPUTS[port]
    return dim(rows, n, bank_size), dim(cols, n, bank_size)
