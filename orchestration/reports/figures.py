"""The report's figures (PNG, matplotlib's Agg backend): learning curves per object, data
efficiency per object, planning figures per task."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from orchestration.reports.analysis import mean_share, share_label

os.environ.setdefault("MPLBACKEND", "Agg")


def _plt():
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


def _save(plt, fig, path: Path) -> Path:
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


def plot_planning(psum: pd.DataFrame, out: Path) -> list[Path]:
    if psum.empty:
        return []
    plt = _plt()
    paths = []
    panels = (("success_rate", "success rate"), ("tracking_error_push", "tracking error (authors': per-push ΔT)"),
              ("tracking_error_state", "tracking error (ours: state deviation)"))
    for task, g in psum.groupby("task"):
        fig, axes = plt.subplots(1, 3, figsize=(14, 4))
        for (loop, protocol, sampler, method), gm in g.groupby(["loop", "protocol", "sampler", "method"]):
            gm = gm.sort_values("data_size")
            ls = "-" if sampler == "active" else "--"
            for ax, (m, _) in zip(axes, panels):
                ax.errorbar(gm["data_size"], gm[m], yerr=gm[f"{m}_std"], ls=ls, marker="o" if loop == "open" else "s",
                            ms=3, capsize=2, label=f"{method} / {sampler} / {loop} / {protocol}")
        for ax, (_, label) in zip(axes, panels):
            ax.set(xlabel="training pushes", ylabel=label, title=f"{task}: {label}")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        axes[0].set_ylim(-0.05, 1.05)
        paths.append(_save(plt, fig, out / f"planning_{task}.png"))
    return paths
