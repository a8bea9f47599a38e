"""Training curves: one CSV per stage and a PNG of its columns (matplotlib, Agg)."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path


def write_csv(path: str | Path, header: Sequence[str], rows: Sequence[Sequence[float]]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def plot_png(
    path: str | Path, x_label: str, x: Sequence[float], series: dict[str, Sequence[float]], title: str
) -> Path:
    """One panel per series (NaN points, e.g. no finished episode in an iteration, are left out)."""
    from matplotlib.figure import Figure  # heavy optional: matplotlib (Agg, no pyplot), only when a curve is written

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(6, 2.4 * len(series)))
    axes = fig.subplots(len(series), 1, squeeze=False, sharex=True)
    for ax, (name, ys) in zip(axes[:, 0], series.items(), strict=True):
        pts = [(a, b) for a, b in zip(x, ys, strict=True) if not (isinstance(b, float) and math.isnan(b))]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="." if len(pts) < 50 else None)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(x_label)
    axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path
