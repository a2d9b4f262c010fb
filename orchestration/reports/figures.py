"""The report's figures (PNG, matplotlib's Agg backend): learning curves per object, data
efficiency per object, a planning figure per metric (a panel per task × protocol × loop, a line
per configuration with its band), and the paper's closed-loop figure beside HACMan (a panel
per task)."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from orchestration.reports import paper
from orchestration.reports.analysis import mean_share, share_label

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

os.environ.setdefault("MPLBACKEND", "Agg")


def _plt() -> Any:  # matplotlib.pyplot, imported (with its backend) only when a figure is drawn
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curves(summary: pd.DataFrame, baseline: pd.DataFrame, out: Path) -> list[Path]:
    plt = _plt()
    paths = []
    for obj, g in summary.groupby("object"):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for method, gm in g.groupby("method"):
            gm = gm.sort_values("n_labelled")
            ax.plot(gm["n_labelled"], gm["mean"], marker="o", ms=3, label=method)
            ax.fill_between(gm["n_labelled"], gm["mean"] - gm["std"], gm["mean"] + gm["std"], alpha=0.2)
        b = baseline[baseline["object"] == obj]
        if not b.empty:
            ax.axhline(float(b["test_se2"].iloc[0]), color="k", ls="--", lw=1, label="pure physics")
        ax.set(xlabel="labelled pushes", ylabel="test SE(2) error", title=f"{obj}: learning curves (mean ± std)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(_save(plt, fig, out / f"learning_curve_{obj}.png"))
    return paths


def _save(plt: Any, fig: Figure, path: Path, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_data_efficiency(eff: pd.DataFrame, out: Path) -> list[Path]:
    """Bars: the first measured share per object ('not reached' drawn at 100 %, hatched and
    labelled > 100 %); dots: the interpolated share."""
    if eff.empty:
        return []
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    shares = eff["share"].to_numpy(float)
    labels = list(eff["object"])
    vals = np.where(np.isnan(shares), 100.0, shares * 100)
    bars = ax.bar(labels, vals, color=["lightgray" if math.isnan(v) else "tab:green" for v in shares],
                  hatch=None, label="first measured size")
    for b, v in zip(bars, shares):
        if math.isnan(v):
            b.set_hatch("//")
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1, share_label(v).replace(" (not reached)", ""),
                ha="center", fontsize=8)
    ax.plot(labels, eff["share_interpolated"].to_numpy(float) * 100, "kD", ms=4, label="interpolated")
    m, _, _, missing = mean_share(eff)
    if math.isfinite(m):
        ax.axhline(100 * m, color="k", ls="--", lw=1, label=f"mean {'≥ ' if missing else ''}{100 * m:.0f}%")
    ax.legend(fontsize=7)
    ax.set(ylabel="% of MLP-random's budget", ylim=(0, 120),
           title="residual-BAIT pushes needed to reach\nMLP-random's final error")
    return [_save(plt, fig, out / "data_efficiency.png")]


# the paper's three configurations keep their colours in every figure; others take the rest
CONFIG_COLOURS = {"mlp-random/uniform": "tab:blue", "residual-bait/uniform": "tab:orange",
                  "residual-bait/active": "tab:green"}
SPARE_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:red", "tab:gray")
HACMAN_COLOUR = "black"
DODGE = 0.015  # configurations drawn this fraction of x apart
PLANNING_FIGURES = {"success": "success rate", "path_length": "path length, SE(2) (exact plans)",
                    "planned_pushes": "planned pushes (exact plans)",
                    "tracking_error_push": "tracking error, authors' per-push ΔT",
                    "tracking_error_state": "tracking error, our state deviation"}


def config_colours(configs: Iterable[str]) -> dict[str, str]:
    """A distinct colour per configuration: the paper's three fixed, any other from the spares."""
    spare = iter(SPARE_COLOURS)
    return {c: CONFIG_COLOURS.get(c) or next(spare, "tab:gray") for c in sorted(set(configs), key=_config_order)}


def _config_order(config: str) -> tuple[int, str]:
    order = list(CONFIG_COLOURS)
    return (order.index(config), config) if config in order else (len(order), config)


def _panels(curves: pd.DataFrame) -> list[tuple[str, str]]:
    """(protocol, loop) columns: per protocol the open loop first, then its closed loops."""
    keys = curves[["protocol", "loop"]].drop_duplicates()
    return sorted(map(tuple, keys.to_numpy()), key=lambda k: (k[0], not str(k[1]).startswith("open"), k[1]))


@dataclass(frozen=True)
class Line:
    """How a configuration's line is drawn: its colour, its marker and its line style (the
    closed-loop figure tells its loops apart by marker and style, keeping each configuration's colour)."""

    colour: str
    marker: str = "o"
    ls: str = "-"


def _band(ax: Axes, x: ArrayLike, mean: ArrayLike, lo: ArrayLike, hi: ArrayLike, line: Line, dodge: float = 0.0
          ) -> None:
    """A line with its band, and error bars, so that a configuration measured at one size still
    shows its interval; `dodge` shifts it by that fraction of x, so that lines measured at the
    same sizes do not hide each other's bars."""
    at, m, low, high = (np.asarray(v, dtype=float) for v in (x, mean, lo, hi))
    at = at * (1.0 + dodge)
    ax.fill_between(at, low, high, color=line.colour, alpha=0.18, lw=0)
    ax.errorbar(at, m, yerr=[np.clip(m - low, 0, None), np.clip(high - m, 0, None)], color=line.colour,
                marker=line.marker, ms=4, capsize=2, lw=1.6, ls=line.ls)


def _configs(ax: Axes, panel: pd.DataFrame, colours: dict[str, str]) -> None:
    """Each configuration of one panel's curves, in its colour, dodged apart."""
    for k, (config, colour) in enumerate(colours.items()):
        c = panel[panel["config"] == config].sort_values("data_size")
        if not c.empty:
            _band(ax, c["data_size"], c["mean"], c["lo"], c["hi"], Line(colour),
                  dodge=DODGE * (k - (len(colours) - 1) / 2))


def plot_planning(curves: pd.DataFrame, metric: str, out: Path, band: str = "95 % CI over problems") -> list[Path]:
    """One figure for `metric` (`analysis.planning_curves`): a panel per task × protocol × loop,
    a line per configuration with its band, the legend above the panels, outside the data."""
    if curves.empty:
        return []
    plt = _plt()
    tasks, panels = sorted(curves["task"].unique()), _panels(curves)
    colours = config_colours(curves["config"])
    # a panel measured at one size (closed loop, often) is drawn narrow, around that size
    sizes = {k: sorted(curves[(curves["protocol"] == k[0]) & (curves["loop"] == k[1])]["data_size"].unique())
             for k in panels}
    widths = [1.0 if len(sizes[k]) > 1 else 0.5 for k in panels]
    lo_x, hi_x = float(curves["data_size"].min()), float(curves["data_size"].max())
    pad = 0.06 * (hi_x - lo_x) if hi_x > lo_x else 0.1 * hi_x
    fig, axes = plt.subplots(len(tasks), len(panels), figsize=(3.4 * sum(widths) + 0.8, 2.8 * len(tasks) + 0.8),
                             squeeze=False, sharey="row", width_ratios=widths, layout="constrained")
    for i, task in enumerate(tasks):
        for j, (protocol, loop) in enumerate(panels):
            ax = axes[i][j]
            if len(sizes[(protocol, loop)]) > 1:
                ax.set_xlim(lo_x - pad, hi_x + pad)
            else:
                only = float(sizes[(protocol, loop)][0])
                ax.set_xlim(only - pad, only + pad)
                ax.set_xticks([only])
            _configs(ax, curves[(curves["task"] == task) & (curves["protocol"] == protocol)
                                & (curves["loop"] == loop)], colours)
            narrow = len(sizes[(protocol, loop)]) == 1
            ax.set_title(f"{task}\n{protocol}\n{loop}" if narrow else f"{task} · {protocol}\n{loop}", fontsize=7.5)
            ax.grid(alpha=0.3)
            if i == len(tasks) - 1:
                ax.set_xlabel("labelled pushes")
            else:
                ax.tick_params(labelbottom=False)
            if j == 0:
                ax.set_ylabel(PLANNING_FIGURES.get(metric, metric), fontsize=8)
            if metric == "success":
                ax.set_ylim(-0.03, 1.03)
    handles = [plt.Line2D([], [], color=c, marker="o", lw=1.6) for c in colours.values()]
    fig.legend(handles, list(colours), loc="outside upper center", ncol=len(colours), fontsize=8,
               title=f"{PLANNING_FIGURES.get(metric, metric)}: mean, band {band}", title_fontsize=8)
    return [_save(plt, fig, out / f"planning_{metric}.png", tight=False)]




# the closed loops' line styles in the closed-loop figure (marker, line), a configuration keeping its colour
LOOP_STYLES = {"closed, replan every push": ("o", "-"), "closed, authors' replan once": ("^", "--")}
OTHER_LOOP_STYLE = ("D", ":")
CLOSED_DODGE = 0.12  # on the log axis a few per cent hide one point behind another


def plot_closed_loop(curves: pd.DataFrame, hacman: pd.DataFrame | None, out: Path,
                     band: str = "95 % CI over problems") -> list[Path]:
    """The paper's closed-loop figure: success against data on a log axis, a panel per task:
    each of ActivePusher's closed-loop configurations (configuration × closed loop, with the
    protocol it ran under) against labelled pushes (`analysis.planning_curves` of success,
    closed loops only) and HACMan against environment interactions (`hacman.pooled`), each with
    its exact (Clopper-Pearson) 95 % interval as band and error bars (a configuration measured
    at one size is a point with its bar); "no HACMan curves" when absent."""
    closed = curves[~curves["loop"].str.startswith("open")] if not curves.empty else curves
    if closed.empty:
        return []
    plt = _plt()
    tasks = sorted(set(closed["task"]) | (set(hacman["task"]) if hacman is not None else set()))
    colours = config_colours(closed["config"])
    series = sorted(closed[["config", "loop", "protocol"]].drop_duplicates().itertuples(index=False, name=None),
                    key=lambda k: (_config_order(k[0]), k[1], k[2]))
    right = max(paper.HACMAN_INTERACTIONS, float(hacman["interactions"].max()) if hacman is not None and len(hacman) else 0.0)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.4 * len(tasks) + 0.6, 3.6), squeeze=False, sharey=True,
                             layout="constrained")
    for j, task in enumerate(tasks):
        ax = axes[0][j]
        for k, (config, loop, protocol) in enumerate(series):
            c = closed[(closed["task"] == task) & (closed["config"] == config) & (closed["loop"] == loop)
                       & (closed["protocol"] == protocol)].sort_values("data_size")
            if not c.empty:
                marker, ls = LOOP_STYLES.get(loop, OTHER_LOOP_STYLE)
                _band(ax, c["data_size"], c["mean"], c["lo"], c["hi"], Line(colours[config], marker, ls),
                      dodge=CLOSED_DODGE * (k - (len(series) - 1) / 2))
        h = hacman[hacman["task"] == task] if hacman is not None else None
        if h is not None and not h.empty:
            h = h.sort_values("interactions")
            _band(ax, h["interactions"], h["rate"], h["lo"], h["hi"], Line(HACMAN_COLOUR, marker="s"))
        else:
            ax.text(0.97, 0.05, "no HACMan curves", transform=ax.transAxes, ha="right", fontsize=8, color="0.4")
        ax.set_xscale("log")
        ax.set_xlim(0.5 * float(closed["data_size"].min()), 2.0 * right)
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3, which="both")
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("labelled pushes (ActivePusher) / interactions (HACMan)", fontsize=8)
        if j == 0:
            ax.set_ylabel("closed-loop success", fontsize=8)
    handles = [plt.Line2D([], [], color=colours[config], marker=LOOP_STYLES.get(loop, OTHER_LOOP_STYLE)[0],
                          ls=LOOP_STYLES.get(loop, OTHER_LOOP_STYLE)[1], lw=1.6) for config, loop, _ in series]
    labels = [f"ActivePusher {config}, {loop} ({protocol})" for config, loop, protocol in series]
    if hacman is not None and not hacman.empty:
        handles.append(plt.Line2D([], [], color=HACMAN_COLOUR, marker="s", lw=1.4))
        seeds = int(hacman["seeds"].max()) if "seeds" in hacman else 0
        labels.append(f"HACMan ({seeds} seed{'s' if seeds != 1 else ''}, pooled)" if seeds else "HACMan")
    fig.legend(handles, labels, loc="outside upper center", ncol=min(2, len(labels)), fontsize=7.5,
               title=f"closed-loop success: mean, band {band}", title_fontsize=8)
    return [_save(plt, fig, out / "closed_loop.png", tight=False)]
