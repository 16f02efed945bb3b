"""MMBC on the package's plant against MuJoCo (issue 28): ``python docs/mujoco_check.py [--seeds 10]``.

Runs ur5-fig2, ur5-fig4 and panda-fig2 (MMBC and the informed SMBC) on three plants, over the same seeds:
the package's own (``plant = "package"``), MuJoCo with the package's smooth friction law, and
MuJoCo with its own dry friction (``frictionloss``, which can hold a joint still).  Prints one
Markdown row per scenario and plant: the lock time (the estimate within LOCK_TOLERANCE_KG to the
end), the first time back in that band after the last payload change (t = 0 without one), the hold
phase's mean |a_hat - a|, the RMS tracking error over every joint and sample, and MMBC's RMS over the
informed SMBC's; each the median over the seeds, with the range.  The estimator is unchanged.
"""

from __future__ import annotations

import argparse

import numpy as np

import mmbc_casadi
from mmbc_casadi.loop.results import LOCK_TOLERANCE_KG, Run

PLANTS = {"package plant": {"simulation.plant": "package"},
          "MuJoCo, package friction": {"simulation.plant": "mujoco", "simulation.mujoco_friction": "package"},
          "MuJoCo, its dry friction": {"simulation.plant": "mujoco", "simulation.mujoco_friction": "dry"}}
SCENARIOS = ("ur5-fig2", "ur5-fig4", "panda-fig2")


def rms_deg(run: Run) -> float:
    """The RMS of the tracking error over every joint and sample (deg)."""
    return float(np.degrees(np.sqrt(np.mean(run.error ** 2))))


def first_in_band(run: Run, since_s: float) -> float:
    """The first time at or after ``since_s`` (s) with the estimate within LOCK_TOLERANCE_KG, as s after it
    (NaN if never)."""
    ok = (run.t >= since_s) & (np.abs(run.payload_estimate - run.payload_true) <= LOCK_TOLERANCE_KG)
    return float(run.t[np.argmax(ok)] - since_s) if ok.any() else float("nan")


def measure(name: str, plant: dict[str, str], seed: int) -> dict[str, float]:
    """One seed of one scenario on one plant: the numbers of a row."""
    sc = mmbc_casadi.parse_scenario(name, {**plant, "simulation.seed": seed,
                                           "controller.controllers": ["mmbc", "smbc-informed"]})
    result = mmbc_casadi.simulate(sc)
    mmbc, informed = result.runs["mmbc"], result.runs["smbc-informed"]
    est = result.metrics()["controllers"]["mmbc"]["payload_estimate_kg"]
    since = max([0.0] + [e.time_s for e in sc.payload.events])
    lock = est["lock_time_s"]
    return {"lock": float("nan") if lock is None else lock, "back": first_in_band(mmbc, since),
            "hold": est["hold_abs_error_kg"], "rms": rms_deg(mmbc), "ratio": rms_deg(mmbc) / rms_deg(informed)}


def cell(values: list[float], fmt: str) -> str:
    """Median (min-max) of ``values``."""
    v = np.array(values)
    return f"{np.nanmedian(v):{fmt}} ({np.nanmin(v):{fmt}}-{np.nanmax(v):{fmt}})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1 of the torque noise (default 10)")
    args = parser.parse_args()
    print(f"median (range) over seeds 0-{args.seeds - 1}; band +-{LOCK_TOLERANCE_KG} kg\n")
    print("| scenario | plant | lock (s) | first back in band (s) | hold mean abs error (kg) | RMS error (deg) "
          "| MMBC / informed RMS |")
    print("|---|---|---|---|---|---|---|")
    for name in SCENARIOS:
        for label, plant in PLANTS.items():
            rows = [measure(name, plant, seed) for seed in range(args.seeds)]
            col = {k: [r[k] for r in rows] for k in rows[0]}
            print(f"| {name} | {label} | {cell(col['lock'], '.2f')} | {cell(col['back'], '.2f')} | "
                  f"{cell(col['hold'], '.3f')} | {cell(col['rms'], '.3f')} | {cell(col['ratio'], '.3f')} |")


if __name__ == "__main__":
    main()
