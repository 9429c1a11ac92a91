"""The downstream report's figures: learning curves per task and the success at the budget."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

__all__ = ["curve_file", "draw_figures", "short_name"]


def short_name(task_id: str) -> str:
    """``skilllib/CartPolePositionSchedule-v0`` -> ``CartPolePositionSchedule`` (a user's
    ``my_pkg.tasks:MyTask-v0`` -> ``MyTask``)."""
    return re.sub(r"-v0$", "", task_id.rpartition(":")[2].split("/")[-1])  # -v1 kept


def curve_file(task_id: str) -> str:
    return "curves_" + short_name(task_id) + ".png"


def draw_figures(report: dict, out: Path) -> list[str]:
    """Learning curves per task (mean over seeds, the seeds' range shaded; a baseline a dashed
    line) and a bar chart of the success at the budget with its 95 % interval; returns the
    file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for task_id, task in report["tasks"].items():
        fig, ax = plt.subplots(figsize=(6.4, 4))
        for name, m in task["methods"].items():
            steps = np.asarray(m["curve"]["steps"]) / 1000
            values = np.asarray(m["curve"]["success"], dtype=np.float64)
            if len(steps) == 1:  # a baseline: no training, its success at every step count
                ax.axhline(values.mean(), ls="--", lw=1, label=name)
                continue
            ax.plot(steps, values.mean(axis=1), marker="o", label=name)
            ax.fill_between(steps, values.min(axis=1), values.max(axis=1), alpha=0.15)
        ax.axvline(task["budget_steps"] / 1000, color="grey", lw=0.8, ls=":")
        ax.set(xlabel="base env steps (thousands)", ylabel="held-out success", ylim=(-0.02, 1.02),
               title=task_id)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / curve_file(task_id), dpi=110)
        plt.close(fig)
        files.append(curve_file(task_id))
    tasks = list(report["tasks"])
    methods = sorted({m for t in report["tasks"].values() for m in t["methods"]})
    fig, ax = plt.subplots(figsize=(max(6.4, 1.3 * len(tasks)), 4))
    width = 0.8 / max(1, len(methods))
    for k, name in enumerate(methods):
        xs, ys, errs = [], [], [[], []]
        for t, task_id in enumerate(tasks):
            m = report["tasks"][task_id]["methods"].get(name)
            if m is None:
                continue
            low, high = m["success_interval95"]
            xs.append(t + (k - (len(methods) - 1) / 2) * width)
            ys.append(m["success_mean"])
            errs[0].append(m["success_mean"] - low)
            errs[1].append(high - m["success_mean"])
        ax.bar(xs, ys, width, yerr=errs, capsize=2, label=name)
    ax.set_xticks(range(len(tasks)))
    ax.set_xticklabels([short_name(t) for t in tasks], rotation=20,
                       ha="right", fontsize=7)
    ax.set(ylabel="held-out success at the budget", ylim=(0, 1.05))
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "final_success.png", dpi=110)
    plt.close(fig)
    return [*files, "final_success.png"]
