"""Loss curves of a training run as a PNG: what people look at before they read numbers."""

from __future__ import annotations

from pathlib import Path


def plot_history(history: list[dict], path: Path, panels: list[tuple[str, str, bool]]) -> None:
    """One subplot per (key, y label, log scale); rows are dicts with `split` ('train'/'val'),
    `step`, keys.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.5), squeeze=False)
    for ax, (key, label, log) in zip(axes[0], panels):
        for split, style in (("train", "-"), ("val", "o-")):
            rows = [h for h in history if h["split"] == split and key in h]
            if rows:
                ax.plot(
                    [h["step"] for h in rows],
                    [h[key] for h in rows],
                    style,
                    label=f"{split} {key}",
                )
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
