"""The friction gate against friction the model does not have (issue 28 items 2-3): ``python docs/stiction_check.py``.

Random UR5 draws of the generalization study (:func:`~mmbc_casadi.studies.generalization.draw_scenarios`,
a third static, a third drops, a third pick-ups) on three plants: the package's own with its smooth law,
the package's own with stiction (``simulation.friction_model = "stiction"``) and MuJoCo with its dry
friction.  For each ``estimator.friction_gate_kg`` (0 = off) it prints one Markdown row per plant: static
lock within 0.4 s, changes followed within 0.3 s, the median first time back in band after the last change,
the median hold-phase |a_hat - a| and the median MMBC / informed-SMBC RMS.  ``--seed 1`` is the training
draw (choose there), ``--seed 2`` the test draw (report there).
"""

from __future__ import annotations

import argparse

import numpy as np

import mmbc_casadi
from mmbc_casadi.loop.results import LOCK_TOLERANCE_KG, Run
from mmbc_casadi.studies.generalization import draw_scenarios

PLANTS = {"package, smooth": {"simulation.plant": "package"},
          "package, stiction": {"simulation.plant": "package", "simulation.friction_model": "stiction"},
          "MuJoCo, dry": {"simulation.plant": "mujoco", "simulation.mujoco_friction": "dry"}}
LOCK_LIMIT_S, FOLLOW_LIMIT_S = 0.4, 0.3


def rms(run: Run) -> float:
    """The RMS tracking error over every joint and sample (rad)."""
    return float(np.sqrt(np.mean(run.error ** 2)))


def settle(run: Run, since_s: float) -> tuple[float, float]:
    """(the time after ``since_s`` from which the estimate stays within the band to the end, the first time back in
    it), each in s after ``since_s`` (inf if never)."""
    after = run.t >= since_s
    ok = np.abs(run.payload_estimate - run.payload_true) <= LOCK_TOLERANCE_KG
    t, ok = run.t[after] - since_s, ok[after]
    first = float(t[np.argmax(ok)]) if ok.any() else np.inf
    bad = np.flatnonzero(~ok)
    stays = 0.0 if not len(bad) else (float(t[bad[-1] + 1]) if bad[-1] + 1 < len(t) else np.inf)
    return stays, first


def measure(draw: dict, plant: dict, gate: float) -> dict[str, float]:
    """One draw on one plant with one gate."""
    sc = mmbc_casadi.parse_scenario(None, {**draw, **plant, "model": "ur5", "estimator.friction_gate_kg": gate,
                                           "controller.controllers": ["mmbc", "smbc-informed"]})
    result = mmbc_casadi.simulate(sc, engine="python")
    mmbc, informed = result.runs["mmbc"], result.runs["smbc-informed"]
    since = max([0.0] + [e.time_s for e in sc.payload.events])
    stays, first = settle(mmbc, since)
    est = result.metrics()["controllers"]["mmbc"]["payload_estimate_kg"]
    return {"static": not sc.payload.events, "stays": stays, "first": first, "hold": est["hold_abs_error_kg"],
            "ratio": rms(mmbc) / rms(informed)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="the draw (1 training, 2 test)")
    parser.add_argument("--cases", type=int, default=12)
    parser.add_argument("--gates", type=float, nargs="+", default=[0.0, 0.1, 0.3])
    args = parser.parse_args()
    draws = draw_scenarios(args.seed, args.cases, mmbc_casadi.load_model("ur5"))
    print(f"UR5, {args.cases} draws of seed {args.seed}; band +-{LOCK_TOLERANCE_KG} kg\n")
    print("| gate (kg) | plant | static lock <= 0.4 s | followed <= 0.3 s | first back in band (s) | "
          "hold abs error (kg) | MMBC / informed RMS |")
    print("|---|---|---|---|---|---|---|")
    for gate in args.gates:
        for label, plant in PLANTS.items():
            rows = [measure(d, plant, gate) for d in draws]
            static = [r for r in rows if r["static"]]
            moved = [r for r in rows if not r["static"]]
            lock = sum(r["stays"] <= LOCK_LIMIT_S for r in static)
            follow = sum(r["stays"] <= FOLLOW_LIMIT_S for r in moved)
            med = {k: float(np.median([r[k] for r in rows])) for k in ("first", "hold", "ratio")}
            print(f"| {gate:g} | {label} | {lock}/{len(static)} | {follow}/{len(moved)} | {med['first']:.2f} | "
                  f"{med['hold']:.3f} | {med['ratio']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
