"""Figures of the paper's studies, drawn with matplotlib (Agg backend, no display needed).

Every controller is drawn with its entry of :data:`mmbc_casadi.loop.plotting.STYLE`, the one
table of colours and line styles (the paper's legends: informed SMBC solid black, SMBC without
payload information dotted, MMBC dashed), in every figure.  Errors in degrees, time in seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mmbc_casadi.loop.plotting import (
    STYLE,
    TRUE_PAYLOAD_STYLE,
    hypothesis_labels,
    label,
    mark_events,
    save_figure,
    style,
)
from mmbc_casadi.loop.results import Result

__all__ = ["STYLE", "axis_figure", "axis_name", "bar_figure", "compare_figure", "ensemble_figure", "label",
           "save", "tracking_figure", "variants_figure"]


def save(fig: plt.Figure, stem: Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` atomically; close the figure."""
    out = save_figure(fig, stem.with_suffix(".png"), stem.with_suffix(".svg"))
    plt.close(fig)
    return out


def _time_axis(ax: plt.Axes, t_end: float) -> None:
    ax.set_xlim(0.0, t_end)
    ax.grid(True, alpha=0.3)


def tracking_figure(result: Result, title: str, stem: Path, joint: int = 1, probabilities: bool = True,
                    zoom: tuple[str, ...] = ()) -> list[Path]:
    """Joint error of each controller, the payload estimates over the true payload, the bank's probabilities.

    Parameters
    ----------
    result : Result
        The run (figure 2 or 4).
    title : str
        The figure's title.
    stem : Path
        Written as ``stem.png`` and ``stem.svg``.
    joint : int
        The joint shown (0-based; the paper's figures show joint 2).
    probabilities : bool
        Add the MMBC bank's probabilities.
    zoom : tuple of str
        Controllers drawn again in a panel of their own, at their own scale (figure 2: MMBC and the
        informed SMBC, whose comparison the SMBC(â = 0)'s large error would flatten).
    """
    sc = result.scenario
    rows = ["error", *(["zoom"] if zoom else []), "payload", *(["p"] if probabilities and "mmbc" in result.runs
                                                              else [])]
    ratios = {"error": 2.0, "zoom": 1.6, "payload": 1.2, "p": 1.0}
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.9 * sum(ratios[r] for r in rows) + 0.8), sharex=True,
                             gridspec_kw={"height_ratios": [ratios[r] for r in rows]})
    t_end = sc.simulation.duration_s
    panels = dict(zip(rows, axes))
    ax = panels["error"]
    for name, run in result.runs.items():
        ax.plot(run.t, np.degrees(run.error[:, joint]), label=label(name, sc), **style(name))
    ax.set_ylabel(f"joint {joint + 1} error\ne = q_d − q (deg)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    if zoom:
        ax = panels["zoom"]
        for name in zoom:
            run = result.runs[name]
            ax.plot(run.t, np.degrees(run.error[:, joint]), label=label(name, sc), **style(name))
        ax.set_ylabel(f"joint {joint + 1} error (deg)\n{len(zoom)} controllers only")
        ax.set_title("the same, at the scale of " + " and ".join(label(n, sc) for n in zoom), fontsize=9)
        ax.legend(loc="best", fontsize=8)
    ax = panels["payload"]
    any_run = next(iter(result.runs.values()))
    informed = "smbc-informed" in result.runs
    ax.plot(any_run.t, any_run.payload_true, label="true payload" + (" (= â of the informed SMBC)" if informed else ""),
            **TRUE_PAYLOAD_STYLE)
    for name, run in result.runs.items():
        if name != "smbc-informed":
            ax.plot(run.t, run.payload_estimate, label=f"â, {label(name, sc)}", zorder=3, **style(name))
    top = max(float(np.max(r.payload_estimate)) for r in result.runs.values())
    ax.set_ylim(-0.25, max(top, float(np.max(any_run.payload_true))) * 1.12 + 0.1)  # an estimate at 0 stays in view
    ax.set_ylabel("payload (kg)")
    ax.legend(loc="best", fontsize=7)
    if "p" in panels:
        ax = panels["p"]
        mm = result.runs["mmbc"]
        names = hypothesis_labels("mmbc", mm.probabilities.shape[1], sc)  # type: ignore[union-attr]
        for j, text in enumerate(names):
            ax.plot(mm.t, mm.probabilities[:, j], label=f"p({text})")  # type: ignore[index]
        ax.set_ylabel("MMBC hypothesis\nprobability")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(loc="center right", fontsize=7, ncol=min(5, len(names)))
    for i, ax in enumerate(axes):
        mark_events(ax, sc, text=i == 0)
        _time_axis(ax, t_end)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return save(fig, stem)


def ensemble_figure(t: np.ndarray, informed: np.ndarray, mmbc: np.ndarray, title: str, stem: Path,
                    joint: int = 1, sigma_over: str = "the runs") -> list[Path]:
    """Mean joint error of the informed SMBC and the MMBC over an ensemble, with the MMBC's ±1 σ band.

    ``informed`` and ``mmbc`` are (runs, samples) arrays of the joint's error in degrees; ``sigma_over``
    says what the runs are (e.g. "5 payloads × 5 seeds"): σ is taken over all of them at each sample.
    """
    fig, ax = plt.subplots(figsize=(8, 4.2))
    mi, mm, sm = informed.mean(axis=0), mmbc.mean(axis=0), mmbc.std(axis=0)
    ax.fill_between(t, mm - sm, mm + sm, color=STYLE["mmbc"]["color"], alpha=0.18, linewidth=0,
                    label=f"MMBC mean ± one σ (σ over {sigma_over}, at each sample)")
    ax.plot(t, mi, label="Mean SMBC with full payload information", **STYLE["smbc-informed"])
    ax.plot(t, mm, label="Mean MMBC", **STYLE["mmbc"])
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"joint {joint + 1} error e = q_d − q (deg)")
    ax.set_title(title)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, ncol=2, frameon=False)
    _time_axis(ax, float(t[-1]))
    fig.tight_layout()
    return save(fig, stem)


def bar_figure(groups: list[str], series: dict[str, tuple[list[float], list[float]]], ylabel: str, title: str,
               stem: Path, scenario: Any, log: bool = False) -> list[Path]:
    """Grouped bars, one per controller (its colour from :data:`STYLE`), each with an error bar.

    ``series``: controller -> (values, their σ), one per group; ``scenario`` gives the legend texts.
    """
    fig, ax = plt.subplots(figsize=(10, 4.8))
    width = 0.8 / len(series)
    x = np.arange(len(groups))
    for i, (name, (values, sigma)) in enumerate(series.items()):
        ax.bar(x + (i - (len(series) - 1) / 2) * width, values, width, yerr=sigma, capsize=3,
               label=label(name, scenario), color=STYLE[name]["color"], edgecolor="black", linewidth=0.5,
               error_kw={"elinewidth": 0.9, "ecolor": "0.3"})
    ax.set_xticks(x, groups, fontsize=8)
    ax.set_xlabel("move: the joints it turns, start → end pose (paper angles, deg), duration", fontsize=8)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=len(series), frameon=False)
    fig.tight_layout()
    return save(fig, stem)


UNITS = {"kg": "kg", "s": "s", "deg": "deg", "hz": "Hz", "m": "m", "rad_s": "rad/s"}


def axis_name(axis: str) -> str:
    """A readable name of a sweep axis: ``payload.mass_kg`` -> ``payload mass (kg)``."""
    table, _, field = axis.rpartition(".")
    for suffix in sorted(UNITS, key=len, reverse=True):
        if field.endswith(f"_{suffix}"):
            words = field.removesuffix(f"_{suffix}").replace("_", " ")
            return f"{table} {words} ({UNITS[suffix]})".strip() if table else f"{words} ({UNITS[suffix]})"
    return f"{table} {field.replace('_', ' ')}".strip()


def axis_figure(rows: list[dict], axis: str, stem: Path, title: str | None = None) -> list[Path]:
    """Joint-2 RMS error (mean ± σ over the seeds) of each controller against the values of one sweep axis."""
    mine = [r for r in rows if r["axis"] == axis]
    numeric = all(isinstance(r["value"], (int, float)) and not isinstance(r["value"], bool) for r in mine)
    x = [r["value"] for r in mine] if numeric else list(range(len(mine)))
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    names = [n.removesuffix("_rms_mean_deg") for n in mine[0] if n.endswith("_rms_mean_deg")] if mine else []
    for name in names:
        key = f"{name}_rms_mean_deg"
        if not all(key in r for r in mine):
            continue
        mean = np.array([r[key] for r in mine])
        std = np.array([r[f"{name}_rms_std_deg"] for r in mine])
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=NAMES_FOR_AXES.get(name, name), **style(name))
    readable = axis_name(axis)
    ax.set_xlabel(readable)
    if not numeric:
        ax.set_xticks(x, [value_text(r["value"]) for r in mine], fontsize=7, rotation=20, ha="right")
    ax.set_ylabel("joint-2 RMS error (deg):\nmean ± σ over its cases")
    ax.set_yscale("log")
    ax.set_title(title or f"Joint-2 RMS tracking error against the {readable}")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    return save(fig, stem)


def value_text(value: Any) -> str:
    """A sweep axis value as a tick label: a trajectory as ``(0, -135, 135) → (90, -90, 45), 1.5 s``."""
    if isinstance(value, dict) and {"start_deg", "end_deg"} <= set(value):
        text = (f"{tuple(int(v) for v in value['start_deg'])} →\n{tuple(int(v) for v in value['end_deg'])}")
        return text + (f", {value['duration_s']:g} s" if "duration_s" in value else "")
    if isinstance(value, dict):
        return ", ".join(f"{k}={v}" for k, v in value.items())
    if isinstance(value, list):
        return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return str(value)


NAMES_FOR_AXES = {"smbc-informed": "SMBC with full payload information", "smbc": "SMBC with a fixed â",
                  "mmbc": "MMBC (Δ-MMAE estimate)"}


def compare_figure(fig2: Result, fig4: Result, names: tuple[str, ...], stem: Path, joint: int = 1) -> list[Path]:
    """Joint error and payload estimate of every controller on figures 2 and 4 (legend below the panels)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.2), sharex=True)
    for col, res in enumerate((fig2, fig4)):
        sc = res.scenario
        drop = sc.payload.events[0] if sc.payload.events else None
        title = (f"figure 2: {sc.payload.mass_kg:g} kg" if drop is None else
                 f"figure 4: {sc.payload.mass_kg:g} kg, {drop.mass_kg:g} kg from {drop.time_s:g} s")
        axes[1, col].plot(res.runs[names[0]].t, res.runs[names[0]].payload_true, label="true payload",
                          **TRUE_PAYLOAD_STYLE)
        for name in names:
            run = res.runs[name]
            axes[0, col].plot(run.t, np.degrees(run.error[:, joint]), label=label(name, sc), **style(name))
            if name != "smbc-informed":
                axes[1, col].plot(run.t, run.payload_estimate, zorder=3, **style(name))
        axes[0, col].set_title(f"{title} (seed {sc.simulation.seed})")
        axes[0, col].set_ylabel(f"joint {joint + 1} error e = q_d − q (deg)")
        axes[1, col].set_ylabel("payload estimate â (kg)")
        axes[1, col].set_xlabel("time (s)")
        for row, ax in enumerate(axes[:, col]):
            mark_events(ax, sc, text=row == 0)
            _time_axis(ax, sc.simulation.duration_s)
    handles, texts = axes[0, 0].get_legend_handles_labels()
    h2, t2 = axes[1, 0].get_legend_handles_labels()
    fig.legend(handles + h2, [*texts, *t2], loc="lower center", ncol=3, fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, -0.01))
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    return save(fig, stem)


def variants_figure(rows: dict[str, dict[str, Any]], title: str, stem: Path, xlabel: str) -> list[Path]:
    """One horizontal bar per variant: its ensemble-mean ratio of MMBC's joint-2 RMS error to the informed SMBC's,
    with a whisker to the worst run; ``rows``: variant -> {"ratio", "worst", ...}."""
    names = list(rows)
    fig, ax = plt.subplots(figsize=(9, 0.55 * len(names) + 1.6))
    y = np.arange(len(names))[::-1]
    mean = np.array([rows[n]["ratio"] for n in names])
    worst = np.array([rows[n]["worst"] for n in names])
    ax.barh(y, mean, color=STYLE["mmbc"]["color"], alpha=0.75, edgecolor="black", linewidth=0.5,
            label="ensemble mean")
    ax.errorbar(mean, y, xerr=[np.zeros_like(mean), worst - mean], fmt="none", ecolor="0.25", capsize=3,
                label="worst run")
    ax.axvline(1.0, **STYLE["smbc-informed"], label="the informed SMBC (ratio 1)")
    ax.set_yticks(y, names, fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return save(fig, stem)
