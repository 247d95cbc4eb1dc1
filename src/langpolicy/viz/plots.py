"""Plots of an episode: attention per object, predicted vs executed joint trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from langpolicy.viz.video import SubtaskTrace

JOINT_LABELS = ("pan", "lift", "elbow", "wrist 1", "wrist 2", "wrist 3", "gripper")


def plot_attention(traces: dict[str, SubtaskTrace], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(traces), figsize=(5.5 * len(traces), 3.2), squeeze=False)
    for ax, (name, tr) in zip(axes[0], traces.items(), strict=True):
        order = np.argsort(tr.attention)[::-1]
        ax.barh(
            [tr.candidate_ids[i] for i in order],
            [tr.attention[i] for i in order],
            color="tab:orange",
        )
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.set_title(f"{name}: attention over the candidates")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trajectories(traces: dict[str, SubtaskTrace], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        7, len(traces), figsize=(5.5 * len(traces), 10), squeeze=False, sharex="col"
    )
    for col, (name, tr) in enumerate(traces.items()):
        executed = np.array(tr.executed)  # (T, 7)
        t_exec = np.linspace(0, 1, len(executed))
        plan = tr.first_plan if tr.first_plan is not None else np.zeros((0, 7))
        t_plan = np.linspace(0, 1, len(plan))
        for d in range(7):
            ax = axes[d, col]
            ax.plot(t_exec, executed[:, d], label="executed", color="tab:blue")
            if len(plan):
                ax.plot(t_plan, plan[:, d], "--", label="predicted at the start", color="tab:red")
            ax.set_ylabel(JOINT_LABELS[d], fontsize=8)
        axes[0, col].set_title(f"{name}: predicted vs executed")
        axes[-1, col].set_xlabel("normalized time")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
