"""How every figure draws a controller, and the plot of one run (:meth:`Result.plot`, ``mmbc simulate --plot``).

:data:`STYLE` is the one table of colours and line styles: every figure of the package (this
module's and :mod:`mmbc_casadi.studies.figures`) draws a controller with its entry, so a
controller looks the same everywhere.  The paper's own legends set three of them: the informed
SMBC solid black, the SMBC without payload information dotted, the MMBC dashed.  matplotlib is
imported only when a figure is drawn.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mmbc_casadi.files import write_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mmbc_casadi.loop.results import Result

STYLE: dict[str, dict[str, Any]] = {
    "smbc-informed": {"color": "black", "linestyle": "-", "linewidth": 1.6},
    "smbc": {"color": "tab:red", "linestyle": ":", "linewidth": 1.9},
    "mmbc": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.6},
    "mmbc-centroid": {"color": "tab:cyan", "linestyle": (0, (2, 1)), "linewidth": 1.6},
    "slotine-li": {"color": "tab:orange", "linestyle": "-.", "linewidth": 1.5},
    "akf": {"color": "tab:green", "linestyle": (0, (3, 1, 1, 1, 1, 1)), "linewidth": 1.5},
    "imm": {"color": "tab:purple", "linestyle": (0, (9, 3)), "linewidth": 1.4},
}
"""Colour, line style and width of each built-in controller, in every figure."""

NAMES: dict[str, str] = {
    "smbc-informed": "SMBC with full payload information",
    "mmbc": "MMBC (Δ-MMAE estimate)",
    "mmbc-centroid": "MMBC over mass and centroid",
    "slotine-li": "Slotine-Li adaptive",
    "akf": "augmented-state Kalman filter",
    "imm": "IMM",
}
"""Legend text of each built-in controller (the SMBC's depends on its fixed estimate: :func:`label`)."""

TRUE_PAYLOAD_STYLE: dict[str, Any] = {"color": "0.55", "linewidth": 5.0, "alpha": 0.45, "solid_capstyle": "butt"}
"""The true payload: a wide grey band under the estimates, so an estimate on it stays visible."""

DPI = 130
"""Dots per inch of every PNG the package writes."""

_OTHERS = ("tab:brown", "tab:pink", "tab:olive", "tab:gray")


def style(controller: str) -> dict[str, Any]:
    """The matplotlib line keywords of ``controller`` (a controller of the user's gets a colour of its own)."""
    if controller in STYLE:
        return dict(STYLE[controller])
    return {"color": _OTHERS[sum(map(ord, controller)) % len(_OTHERS)], "linestyle": "-", "linewidth": 1.2}


def label(controller: str, scenario: Any) -> str:
    """Legend text of ``controller`` in a run of ``scenario`` (a :class:`Scenario`)."""
    if controller == "smbc":
        a = scenario.controller.fixed_estimate_kg
        return "SMBC w/o payload information (â = 0)" if a == 0 else f"SMBC with fixed â = {a:g} kg"
    return NAMES.get(controller, controller)


def hypothesis_labels(controller: str, k: int, scenario: Any) -> list[str]:
    """Names of a multiple-model controller's ``k`` hypotheses, in the order of its probabilities."""
    est = scenario.estimator
    if controller == "mmbc-centroid" and k == len(est.centroid_bank_kg) * len(est.centroid_bank_m):
        return [f"{a:g} kg at {c:g} m" for a in est.centroid_bank_kg for c in est.centroid_bank_m]
    if k == len(est.bank_kg):
        return [f"{a:g} kg" for a in est.bank_kg]
    return [f"hypothesis {j + 1}" for j in range(k)]


def mark_events(ax: Any, scenario: Any, text: bool = False) -> None:
    """A vertical line at each payload event; with ``text``, labelled with the new payload."""
    for ev in scenario.payload.events:
        ax.axvline(ev.time_s, color="0.35", linewidth=0.9, linestyle=(0, (4, 2)), zorder=1)
        if text:
            ax.annotate(f"payload → {ev.mass_kg:g} kg at {ev.time_s:g} s", xy=(ev.time_s, 1.0),
                        xycoords=("data", "axes fraction"), xytext=(4, -4), textcoords="offset points",
                        ha="left", va="top", fontsize=8, color="0.25")


def save_figure(fig: Figure, *paths: Path) -> list[Path]:
    """Write ``fig`` to each of ``paths`` (format from the suffix, PNG without one) atomically, at :data:`DPI`,
    cropped to what is drawn, as ``bbox_inches="tight"`` crops; return ``paths``.

    The layout (the figure's layout engine, if any) and the crop are worked out once, at :data:`DPI`, for every
    file: ``savefig`` would lay the figure out again for each file, and "tight" measure it again.  The engine is
    run by itself: savefig's first pass draws the whole figure, without output, to run it.
    """
    import matplotlib
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    bbox: Any = "tight"
    engine = fig.get_layout_engine()  # after fig.tight_layout(), a placeholder that lays out nothing
    if hasattr(fig.canvas, "get_renderer"):  # an Agg canvas; any other is laid out and measured per file
        dpi, fig.dpi = fig.dpi, DPI
        try:
            if engine is not None and not isinstance(engine, PlaceHolderLayoutEngine):
                engine.execute(fig)  # what savefig's first pass (a draw without output) is for
            bbox = fig.get_tightbbox(fig.canvas.get_renderer()).padded(matplotlib.rcParams["savefig.pad_inches"])
        finally:
            fig.dpi = dpi
        fig.set_layout_engine(None)  # laid out: savefig then draws each file once
    try:
        for path in paths:
            buf = io.BytesIO()
            fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=DPI, bbox_inches=bbox)
            write_atomic(path, buf.getvalue())
    finally:
        if engine is not None and fig.get_layout_engine() is None:
            fig.set_layout_engine(engine)
    return list(paths)


def run_figure(result: Result) -> Figure:
    """Every controller of one run: each joint's error and torque, the payload estimates, the probabilities.

    Rows: the tracking error e = q_d − q of each joint (deg); the applied torque of each joint (N m);
    each controller's payload estimate over the true payload (kg); and one row per controller that
    has hypothesis probabilities (MMBC, IMM, mmbc-centroid, ...).
    """
    import matplotlib.pyplot as plt

    sc, runs = result.scenario, result.runs
    first = next(iter(runs.values()))
    n = first.q.shape[1]
    banks = [name for name, run in runs.items() if run.probabilities is not None]
    rows = 3 + len(banks)
    fig = plt.figure(figsize=(4.2 * n, 2.3 * rows + 1.0), layout="constrained")
    grid = fig.add_gridspec(rows, n)
    t_end = float(first.t[-1])
    axes = []
    for j in range(n):
        for r, (what, unit) in enumerate((("error e = q_d − q", "deg"), ("torque τ", "N m"))):
            ax = fig.add_subplot(grid[r, j], sharex=axes[0] if axes else None)
            for name, run in runs.items():
                y = np.degrees(run.error[:, j]) if r == 0 else run.tau[:, j]
                ax.plot(run.t, y, label=label(name, sc), **style(name))
            ax.set_title(f"joint {j + 1}: {what}", fontsize=9)
            ax.set_ylabel(unit)
            axes.append(ax)
    ax = fig.add_subplot(grid[2, :], sharex=axes[0])
    informed = "smbc-informed" in runs  # its â is the true payload: drawn as the band, not over it
    ax.plot(first.t, first.payload_true, label="true payload" + (" (= â of the informed SMBC)" if informed else ""),
            **TRUE_PAYLOAD_STYLE)
    for name, run in runs.items():
        if name == "smbc-informed":
            continue
        ax.plot(run.t, run.payload_estimate, label=f"â, {label(name, sc)}", zorder=3, **style(name))
    ax.set_ylabel("payload (kg)")
    ax.set_title("payload: true and each controller's estimate â", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes.append(ax)
    for r, name in enumerate(banks, start=3):
        ax = fig.add_subplot(grid[r, :], sharex=axes[0])
        p = runs[name].probabilities
        assert p is not None
        names = hypothesis_labels(name, p.shape[1], sc)
        shown = 0
        top = set(np.argsort(-p.max(axis=0))[:6])  # a big bank: name only the six that come highest
        for j in range(p.shape[1]):
            if p.shape[1] <= 9 or j in top:
                ax.plot(runs[name].t, p[:, j], linewidth=1.3, label=f"p({names[j]})")
                shown += 1
            else:
                ax.plot(runs[name].t, p[:, j], color="0.75", linewidth=0.6)
        if shown < p.shape[1]:
            ax.plot([], [], color="0.75", linewidth=0.6, label=f"the {p.shape[1] - shown} others")
        ax.set_ylim(-0.03, 1.03)
        ax.set_ylabel("probability")
        ax.set_title(f"{label(name, sc)}: hypothesis probabilities", fontsize=9)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), ncol=1 + shown // 12)
        axes.append(ax)
    for ax in axes:
        mark_events(ax, sc)
        ax.set_xlim(0.0, t_end)
        ax.grid(True, alpha=0.3)
    for ax in axes[-(1 + len(banks)):]:
        ax.set_xlabel("time (s)")
    handles, texts = axes[0].get_legend_handles_labels()
    fig.legend(handles, texts, loc="outside upper center", ncol=min(4, len(texts)), fontsize=8, frameon=False,
               title=f"{sc.description or 'scenario'} (seed {sc.simulation.seed})", title_fontsize=11)
    return fig


def estimate_figure(estimates: Any, estimator: str) -> Figure:
    """The estimate and the hypothesis probabilities over a recorded run (``mmbc estimate``).

    Parameters
    ----------
    estimates : Estimates
        :func:`mmbc_casadi.loop.replay.estimate_log`'s result.
    estimator : str
        The estimator's name (its style and legend).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    rows = 1 if estimates.probabilities is None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, 2.6 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.plot(estimates.t, estimates.payload_estimate, label=NAMES.get(estimator, estimator), **style(estimator))
    ax.set_ylabel("payload estimate (kg)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    if estimates.probabilities is not None:
        ax = axes[1, 0]
        k = estimates.probabilities.shape[1]
        colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, k))
        for j in range(k):
            bank = estimates.bank_kg
            name = f"p({bank[j]:g} kg)" if bank is not None else f"p{j + 1}"
            ax.plot(estimates.t, estimates.probabilities[:, j], color=colours[j], linewidth=1.2, label=name)
        ax.set_ylabel("probability")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("payload estimate over a recorded run", fontsize="medium")
    return fig
