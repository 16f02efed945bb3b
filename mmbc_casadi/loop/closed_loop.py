"""The closed loop: plant, controller, Delta-MMAE, for each controller of a scenario.

``simulate(scenario)`` runs every controller on the same noise sequence (same seed) and
returns a :class:`Result` holding the time series as arrays and the metrics as a dict.
Errors are desired minus actual position, e = q_des - q (the plant's true position).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.config.scenario import load_scenario
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators.comparators import IMM, AugmentedKF, SlotineLi
from mmbc_casadi.estimators.delta_mmae import CentroidMMAE, DeltaMMAE
from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop import fused
from mmbc_casadi.model import Model, load_model
from mmbc_casadi.sim.controller import ControlLaw, Gains, design_gains
from mmbc_casadi.sim.plant import Plant, draw_torque_noise
from mmbc_casadi.sim.trajectory import Trajectory

LOCK_TOLERANCE_KG = 0.3
"""An estimate within this of the true payload counts as locked (the paper's figure-2 claim)."""

MAX_JOINT_SPEED = 50.0
"""rad/s; beyond it the simulation is declared diverged."""

MAX_TRACKING_ERROR = math.radians(45.0)
"""rad; a tracking error beyond it means the loop is unstable: the run stops with an error."""


@dataclass
class Run:
    """Time series of one controller, one row per control sample."""

    controller: str
    t: np.ndarray  # s
    q: np.ndarray  # rad, true position
    q_des: np.ndarray  # rad
    tau: np.ndarray  # N m, applied (after saturation, before noise)
    payload_true: np.ndarray  # kg
    payload_estimate: np.ndarray  # kg, the a_hat used by the controller
    probabilities: np.ndarray | None = None  # (samples, K), MMBC only
    saturated: int = 0  # samples with a saturated joint torque
    offset_estimate: np.ndarray | None = None  # m, the centre-of-mass offset the controller used

    @property
    def error(self) -> np.ndarray:
        """e = q_des - q (rad)."""
        return self.q_des - self.q

    def metrics(self, events: list[dict]) -> dict[str, Any]:
        e = np.degrees(self.error)
        joints = [{"peak_abs_error_deg": float(np.max(np.abs(e[:, i]))),
                   "rms_error_deg": float(np.sqrt(np.mean(e[:, i] ** 2))),
                   "final_error_deg": float(e[-1, i])} for i in range(e.shape[1])]
        miss = np.abs(self.payload_estimate - self.payload_true) > LOCK_TOLERANCE_KG
        ev_out = []
        for i, ev in enumerate(events):
            t0 = ev["time_s"]
            t1 = events[i + 1]["time_s"] if i + 1 < len(events) else math.inf
            window = (self.t >= t0) & (self.t < t1)
            settle = _settle_time(self.t[window], miss[window])
            ev_out.append({**ev, "recovery_time_s": None if settle is None else settle - t0})
        return {
            "joints": joints,
            "payload_estimate_kg": {"final": float(self.payload_estimate[-1]),
                                    "lock_time_s": _settle_time(self.t, miss)},
            "events": ev_out,
            "saturated_samples": int(self.saturated),
            **({"offset_estimate_m": {"final": float(self.offset_estimate[-1])}}
               if self.offset_estimate is not None else {}),
        }


def _settle_time(t: np.ndarray, miss: np.ndarray) -> float | None:
    """First time after which ``miss`` stays False to the end of ``t``; None if it never does."""
    if len(t) == 0 or miss[-1]:
        return None
    bad = np.flatnonzero(miss)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


@dataclass
class Result:
    scenario: dict[str, Any]
    gains: Gains
    runs: dict[str, Run] = field(default_factory=dict)

    def metrics(self) -> dict[str, Any]:
        events = self.scenario["payload"]["events"]
        return {"scenario": self.scenario,
                "gains": {"kp_nm_rad": self.gains.kp.tolist(), "kv_nm_s_rad": self.gains.kv.tolist(),
                          "j_min_kg_m2": self.gains.j_min.tolist()},
                "controllers": {name: run.metrics(events) for name, run in self.runs.items()}}

    def timeseries_csv(self) -> str:
        n = next(iter(self.runs.values())).q.shape[1]
        k = len(self.scenario["estimator"]["bank_kg"])
        header = (["t_s", "controller"] + [f"q{i + 1}_deg" for i in range(n)] + [f"e{i + 1}_deg" for i in range(n)]
                  + [f"tau{i + 1}_nm" for i in range(n)] + ["payload_true_kg", "payload_estimate_kg"]
                  + [f"p{j + 1}" for j in range(k)])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for name, run in self.runs.items():
            qd, ed = np.degrees(run.q), np.degrees(run.error)
            for i in range(len(run.t)):
                probs = [f"{p:.6g}" for p in run.probabilities[i]] if run.probabilities is not None else [""] * k
                w.writerow([f"{run.t[i]:.6f}", name, *(f"{v:.9g}" for v in qd[i]), *(f"{v:.9g}" for v in ed[i]),
                            *(f"{v:.9g}" for v in run.tau[i]), f"{run.payload_true[i]:.6g}",
                            f"{run.payload_estimate[i]:.9g}", *probs])
        return buf.getvalue()

    def write(self, out: Path) -> list[Path]:
        """Write ``metrics.json`` and ``timeseries.csv`` into ``out`` (each atomically)."""
        out = Path(out)
        files = {out / "metrics.json": (json.dumps(self.metrics(), indent=2) + "\n").encode(),
                 out / "timeseries.csv": self.timeseries_csv().encode()}
        for path, data in files.items():
            write_atomic(path, data)
        return list(files)


def payload_schedule(scenario: Mapping[str, Any], t: np.ndarray) -> np.ndarray:
    """True payload (kg) at each time of ``t``: ``mass_kg`` then each event from its time on."""
    mass = np.full(len(t), scenario["payload"]["mass_kg"], dtype=float)
    for ev in scenario["payload"]["events"]:
        mass[t >= ev["time_s"] - 1e-12] = ev["mass_kg"]
    return mass


def check_torque_feasible(model: Model, scenario: Mapping[str, Any], t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                          qdd: np.ndarray) -> None:
    """Reject a trajectory whose inverse dynamics exceed a joint's torque limit (heaviest payload)."""
    a = max([scenario["payload"]["mass_kg"]] + [e["mass_kg"] for e in scenario["payload"]["events"]])
    limit = model.params.array("torque_limit_nm")
    (tau,) = model.along("inverse_dynamics", q=q, qdot=qd, qddot=qdd, payload=a,
                         friction=scenario["simulation"]["friction"])
    over = np.argwhere(np.abs(tau) > limit)
    if len(over):
        k, i = (int(v) for v in over[0])
        raise ValidationError("trajectory", f"joint {i + 1} needs {abs(tau[k, i]):.1f} N m at t = {t[k]:.3f} s with "
                              f"{a:g} kg, above its limit of {limit[i]:g} N m; slow the move or lighten the payload")


ENGINES = ("auto", "python", "fused")


def simulate(scenario: Mapping[str, Any] | str | Path | None = None, model: Model | None = None,
             engine: str = "auto", **overrides: Any) -> Result:
    """Run every controller of ``scenario`` (path, dict or None for the defaults).

    ``engine``: ``"python"`` (a kernel per part, the bank's filters one by one, any
    estimator configuration), ``"fused"`` (each whole control sample one compiled call;
    the default estimator configuration and 10 RK4 sub-steps; the same numbers to
    rounding), or ``"auto"``: fused where it applies, else python.  Keyword arguments are
    dotted-name overrides with ``__`` for the dot, e.g. ``simulate(payload__mass_kg=3.0)``.
    """
    if engine not in ENGINES:
        raise ValidationError("engine", f"got {engine!r}; allowed: {', '.join(ENGINES)}")
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    sc = load_scenario(scenario, overrides=dotted) if not (isinstance(scenario, dict) and _is_resolved(scenario)
                                                           and not dotted) else scenario
    model = model or load_model(sc["model"])
    sim, ctl = sc["simulation"], sc["controller"]
    dt = 1.0 / sim["sample_rate_hz"]
    steps = round(sim["duration_s"] * sim["sample_rate_hz"])
    t = np.arange(steps + 1) * dt
    traj = Trajectory(np.radians(sc["trajectory"]["start_deg"]), np.radians(sc["trajectory"]["end_deg"]),
                      sc["trajectory"]["duration_s"], sc["trajectory"]["profile"])
    q_des, qd_des, qdd_des = traj.table(t)
    check_torque_feasible(model, sc, t, q_des, qd_des, qdd_des)
    if engine == "auto":
        engine = "python" if fused.unsupported(sc) else "fused"
    elif engine == "fused":
        fused.check(sc)
    gains = design_gains(model, q_des, ctl["natural_frequency_rad_s"], ctl["damping_ratio"])
    truth = payload_schedule(sc, t)
    result = Result(sc, gains)
    for name in ctl["controllers"]:
        result.runs[name] = _run_one(name, model, sc, gains, t, q_des, qd_des, qdd_des, truth, dt, engine)
    return result


def check_diverged(name: str, t: np.ndarray, x: np.ndarray, q_des: np.ndarray) -> None:
    """Raise a SimulationError naming the first time and the cause where a run ran away.

    ``x`` is the (samples, 2n) plant state and ``q_des`` the desired angles.  Checked once,
    on the whole run, before anything is written: a diverged run's numbers never reach a file.
    """
    n = q_des.shape[1]
    speed = np.abs(x[:, n:]).max(axis=1)
    err = np.abs(q_des - x[:, :n])
    bad = ~np.isfinite(x).all(axis=1) | (speed >= MAX_JOINT_SPEED) | (err.max(axis=1) >= MAX_TRACKING_ERROR)
    if not bad.any():
        return
    k = int(np.argmax(bad))
    if not np.isfinite(x[k]).all():
        cause = "the state is not finite"
    elif speed[k] >= MAX_JOINT_SPEED:
        cause = f"joint {int(np.argmax(np.abs(x[k, n:]))) + 1} reached {speed[k]:.3g} rad/s"
    else:
        cause = f"the tracking error of joint {int(np.argmax(err[k])) + 1} reached {math.degrees(err[k].max()):.1f} deg"
    raise SimulationError(f"{name}: the simulation diverged at t = {t[k]:.4f} s ({cause}); "
                          "check the gains and the sample rate")


def _is_resolved(s: Mapping[str, Any]) -> bool:
    return all(k in s for k in ("trajectory", "payload", "simulation", "controller", "estimator"))


def _run_one(name: str, model: Model, sc: Mapping[str, Any], gains: Gains, t: np.ndarray, q_des: np.ndarray,
             qd_des: np.ndarray, qdd_des: np.ndarray, truth: np.ndarray, dt: float, engine: str) -> Run:
    """One controller over the whole run, by the Python loop or the fused engine."""
    sim, est = sc["simulation"], sc["estimator"]
    n, steps = model.n, len(t) - 1
    x_log, tau_log, a_log = np.zeros((steps + 1, 2 * n)), np.zeros((steps + 1, n)), np.zeros(steps + 1)
    p_log = np.zeros((steps + 1, len(est["bank_kg"]))) if name in ("mmbc", "imm") else None
    offsets = np.zeros(steps + 1) if name in ("mmbc-centroid", "smbc-informed") else None
    saturated = [0]

    def on_sample(k: int, x: np.ndarray, a_hat: float, tau: np.ndarray, probabilities: np.ndarray | None,
                  sat: bool, c_hat: float = 0.0) -> None:
        x_log[k] = x
        if offsets is not None:
            offsets[k] = c_hat
        a_log[k] = a_hat
        tau_log[k] = tau
        if p_log is not None:
            p_log[k] = probabilities
        saturated[0] += sat

    rng = np.random.default_rng(sim["seed"])
    if engine == "fused":
        noise = draw_torque_noise(rng, steps, n, sim["torque_noise"], dt)
        noise = np.zeros((steps, n)) if noise is None else noise
        logs = fused.run_controller(name, model, sc, gains, q_des, qd_des, qdd_des, truth, noise, dt)
        x_log, a_log, tau_log, p_log = logs["x"], logs["a_hat"], logs["tau"], logs["p"]
        saturated[0] = logs["saturated"]
    else:
        plant = Plant(model, q_des[0], dt, sim["substeps"], sim["friction"], sim["torque_noise"],
                      sim["quantization"], rng, steps, sc["payload"]["offset_m"])
        _python_loop(name, model, sc, gains, t, q_des, qd_des, qdd_des, truth, dt, plant, on_sample)
    check_diverged(name, t, x_log, q_des)
    return Run(name, t, x_log[:, :n], q_des, tau_log, truth, a_log, p_log, saturated[0], offsets)


def _python_loop(name: str, model: Model, sc: Mapping[str, Any], gains: Gains, t: np.ndarray, q_des: np.ndarray,
                 qd_des: np.ndarray, qdd_des: np.ndarray, truth: np.ndarray, dt: float, plant: Plant,
                 on_sample: Any) -> None:
    """The loop in Python, one kernel per part; allocates almost nothing (buffers are swapped)."""
    sim, ctl, est = sc["simulation"], sc["controller"], sc["estimator"]
    n, steps = model.n, len(t) - 1
    offset_true = sc["payload"]["offset_m"]
    knows_offset = name in ("smbc-informed", "mmbc-centroid")
    law = ControlLaw(model, gains, sim["friction"], with_offset=knows_offset)
    c_hat = offset_true if name == "smbc-informed" else 0.0
    cmp_, a0 = sc["comparators"], ctl["initial_estimate_kg"]
    bank: Any = None  # anything with update(...) -> a_hat, fed to eq. 18
    adaptive = None  # Slotine-Li: its own control law
    if name == "mmbc":
        bank = DeltaMMAE(model, gains, est["bank_kg"], est["probability_floor"], est["reading"], est["direction"],
                         est["forcing"], est["process_noise"], dt, sim["friction"], a0,
                         est["model_payload"], est["estimate"], est["likelihood_memory_s"], est["measured_joints"])
    elif name == "imm":
        bank = IMM(model, gains, est["bank_kg"], cmp_["imm_stay_probability"], est["process_noise"], dt,
                   sim["friction"], a0, est["measured_joints"])
    elif name == "akf":
        bank = AugmentedKF(model, gains, est["process_noise"], cmp_["akf_payload_noise"], cmp_["akf_prior_sd_kg"], dt,
                           sim["friction"], a0, est["measured_joints"])
    elif name == "mmbc-centroid":
        bank = CentroidMMAE(model, gains, est["centroid_bank_kg"], est["centroid_bank_m"], est["probability_floor"],
                            est["process_noise"], dt, sim["friction"], a0, est["measured_joints"])
    elif name == "slotine-li":
        adaptive = SlotineLi(model, gains, cmp_["slotine_li_gain"], sim["friction"], a0, dt)
    probabilities = getattr(bank, "probabilities", None)
    limit_arr = model.params.array("torque_limit_nm")
    limit = limit_arr.tolist()
    q_meas, q_prev = np.zeros(n), plant.measure()
    qd_est, qd_new = np.zeros(n), np.zeros(n)
    z = np.zeros(n)
    tau_prev = np.zeros(n)
    applied = np.zeros(n)
    a_hat = a0 if name not in ("smbc", "smbc-informed") else ctl["fixed_estimate_kg"]
    informed = name == "smbc-informed"
    for k in range(steps + 1):
        plant.measure(q_meas)
        if k > 0:
            np.subtract(q_meas, q_prev, out=qd_new)
            qd_new /= dt
            if isinstance(bank, (DeltaMMAE, CentroidMMAE)):
                np.subtract(q_meas, q_des[k], out=z)
                a_hat = bank.update(t[k], z, q_prev, qd_est, tau_prev, qdd_des[k - 1])
                c_hat = getattr(bank, "offset_estimate", 0.0)
            elif bank is not None:
                np.subtract(q_meas, q_des[k], out=z)
                a_hat = bank.update(z, q_prev, qd_est, tau_prev, qdd_des[k - 1])
                probabilities = getattr(bank, "probabilities", None)
            qd_est, qd_new = qd_new, qd_est
        if informed:
            a_hat = truth[k]
        x = plant.x.copy()
        if adaptive is not None:
            a_hat = adaptive.estimate
            tau = adaptive(q_meas, qd_est, q_des[k], qd_des[k], qdd_des[k])
        else:
            tau = law(q_meas, qd_est, q_des[k], qd_des[k], qdd_des[k], a_hat, c_hat)
        sat = any(abs(v) > lim for v, lim in zip(tau.tolist(), limit))
        if k == steps:
            np.clip(tau, -limit_arr, limit_arr, out=applied)
            on_sample(k, x, a_hat, applied, probabilities, sat, c_hat)
            break
        plant.step(tau, truth[k])
        on_sample(k, x, a_hat, plant.applied, probabilities, sat, c_hat)
        q_prev, q_meas = q_meas, q_prev
        tau_prev[:] = plant.applied
