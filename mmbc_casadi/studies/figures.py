"""Figures of the paper's studies, drawn with matplotlib (Agg backend, no display needed).

Line styles follow the paper's legends: informed SMBC solid, SMBC without payload
information dotted, MMBC dashed.  Errors in degrees, time in seconds, 0-2 s.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop.closed_loop import Result

STYLE = {
    "smbc-informed": {"color": "black", "linestyle": "-", "linewidth": 1.6},
    "smbc": {"color": "tab:red", "linestyle": ":", "linewidth": 1.8},
    "mmbc": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.6},
}


def label(controller: str, scenario: dict) -> str:
    if controller == "smbc-informed":
        return "SMBC with full payload information"
    if controller == "smbc":
        a = scenario.controller.fixed_estimate_kg
        return "SMBC w/o payload information (â = 0)" if a == 0 else f"SMBC with fixed â = {a:g} kg"
    return "MMBC (Δ-MMAE estimate)"


def save(fig: plt.Figure, stem: Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` atomically; close the figure."""
    out = []
    for ext in ("png", "svg"):
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=130, bbox_inches="tight")
        path = stem.with_suffix(f".{ext}")
        write_atomic(path, buf.getvalue())
        out.append(path)
    plt.close(fig)
    return out


def _time_axis(ax: plt.Axes, t_end: float) -> None:
    ax.set_xlim(0.0, t_end)
    ax.grid(True, alpha=0.3)


def _events(ax: plt.Axes, scenario: dict) -> None:
    for ev in scenario.payload.events:
        ax.axvline(ev.time_s, color="0.5", linewidth=0.8)


def tracking_figure(result: Result, title: str, stem: Path, joint: int = 1, probabilities: bool = True) -> list[Path]:
    """Joint error vs time for each controller, the payload estimate, and the bank's probabilities."""
    sc = result.scenario
    rows = 3 if probabilities and "mmbc" in result.runs else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows + 0.6), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1, 1][:rows]})
    t_end = sc.simulation.duration_s
    ax = axes[0]
    for name, run in result.runs.items():
        ax.plot(run.t, np.degrees(run.error[:, joint]), label=label(name, sc), **STYLE[name])
    ax.set_ylabel(f"joint {joint + 1} error e = q_d − q (deg)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    _events(ax, sc)
    _time_axis(ax, t_end)
    ax = axes[1]
    any_run = next(iter(result.runs.values()))
    ax.plot(any_run.t, any_run.payload_true, color="0.4", linewidth=3, alpha=0.5, label="true payload")
    for name, run in result.runs.items():
        ax.plot(run.t, run.payload_estimate, label=f"â, {label(name, sc)}", **STYLE[name])
    ax.set_ylabel("payload (kg)")
    ax.legend(loc="best", fontsize=7)
    _events(ax, sc)
    _time_axis(ax, t_end)
    if rows == 3:
        ax = axes[2]
        mm = result.runs["mmbc"]
        for j, a in enumerate(sc.estimator.bank_kg):
            ax.plot(mm.t, mm.probabilities[:, j], label=f"p({a:g} kg)")  # type: ignore[index]
        ax.set_ylabel("hypothesis\nprobability")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(loc="center right", fontsize=7, ncol=min(5, len(sc.estimator.bank_kg)))
        _events(ax, sc)
        _time_axis(ax, t_end)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return save(fig, stem)


def ensemble_figure(t: np.ndarray, informed: np.ndarray, mmbc: np.ndarray, title: str, stem: Path,
                    joint: int = 1) -> list[Path]:
    """Mean joint error of informed SMBC and MMBC over an ensemble, with the MMBC +-1 sigma band.

    ``informed`` and ``mmbc`` are (runs, samples) arrays of the joint's error in degrees.
    """
    fig, ax = plt.subplots(figsize=(8, 4))
    mi, mm, sm = informed.mean(axis=0), mmbc.mean(axis=0), mmbc.std(axis=0)
    ax.plot(t, mi, label="Mean SMBC with full payload information", **STYLE["smbc-informed"])
    ax.plot(t, mm, label="Mean MMBC", color="tab:blue", linestyle=":", linewidth=1.8)
    ax.plot(t, mm + sm, color="tab:blue", linestyle="--", linewidth=1.0, label="Mean MMBC ± one σ")
    ax.plot(t, mm - sm, color="tab:blue", linestyle="--", linewidth=1.0)
    ax.fill_between(t, mm - sm, mm + sm, color="tab:blue", alpha=0.12)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"joint {joint + 1} error (deg)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    _time_axis(ax, float(t[-1]))
    fig.tight_layout()
    return save(fig, stem)


def bar_figure(groups: list[str], series: dict[str, list[float]], ylabel: str, title: str, stem: Path) -> list[Path]:
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / len(series)
    x = np.arange(len(groups))
    colors = {"mmbc": "tab:blue", "smbc-informed": "black", "smbc": "tab:red"}
    for i, (name, values) in enumerate(series.items()):
        ax.bar(x + (i - (len(series) - 1) / 2) * width, values, width, label=name, color=colors.get(name.split()[0]))
    ax.set_xticks(x, groups, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, stem)


def axis_figure(rows: list[dict], axis: str, stem: Path) -> list[Path]:
    """Joint-2 RMS error (mean +- sigma) of each controller against the values of one sweep axis."""
    mine = [r for r in rows if r["axis"] == axis]
    numeric = all(isinstance(r["value"], (int, float)) and not isinstance(r["value"], bool) for r in mine)
    x = [r["value"] for r in mine] if numeric else list(range(len(mine)))
    fig, ax = plt.subplots(figsize=(7, 4))
    names = {"smbc-informed": "SMBC with full payload information", "smbc": "SMBC without payload information",
             "mmbc": "MMBC"}
    for name, text in names.items():
        key = f"{name}_rms_mean_deg"
        if not all(key in r for r in mine):
            continue
        mean = np.array([r[key] for r in mine])
        std = np.array([r[f"{name}_rms_std_deg"] for r in mine])
        style = {k: v for k, v in STYLE[name].items() if k != "linewidth"}
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=text, **style)
    ax.set_xlabel(axis if numeric else f"{axis} (case index)")
    if not numeric:
        ax.set_xticks(x)
    ax.set_ylabel("joint-2 RMS error (deg), mean ± σ")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, stem)


COMPARE_STYLE = {"mmbc": ("tab:blue", "--", "MMBC (Δ-MMAE)"), "slotine-li": ("tab:orange", "-.", "Slotine-Li adaptive"),
                 "akf": ("tab:green", ":", "augmented-state Kalman filter"), "imm": ("tab:purple", "--", "IMM"),
                 "smbc-informed": ("black", "-", "SMBC with full payload information")}


def compare_figure(fig2: Result, fig4: Result, names: tuple[str, ...], stem: Path, joint: int = 1) -> list[Path]:
    """Joint error and payload estimate of every controller on figures 2 and 4."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, (res, title) in enumerate(((fig2, "figure 2: 2.3 kg"), (fig4, "figure 4: 2.3 kg dropped at 0.6 s"))):
        for name in names:
            color, ls, text = COMPARE_STYLE[name]
            run = res.runs[name]
            axes[0, col].plot(run.t, np.degrees(run.error[:, joint]), color=color, linestyle=ls, label=text)
            axes[1, col].plot(run.t, run.payload_estimate, color=color, linestyle=ls, label=text)
        axes[0, col].set_title(title)
        axes[0, col].set_ylabel(f"joint {joint + 1} error (deg)")
        axes[1, col].set_ylabel("payload estimate (kg)")
        axes[1, col].set_xlabel("time (s)")
        for ax in axes[:, col]:
            _events(ax, res.scenario)
            _time_axis(ax, res.scenario.simulation.duration_s)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return save(fig, stem)
