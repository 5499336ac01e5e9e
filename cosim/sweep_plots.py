"""Plots of a sweep: the distribution of each metric, and the envelope of the outputs."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reservoir.units import SECONDS_PER_YEAR

from .plots import _pyplot, _save


def plot_sweep(out: Path, records: list[dict], scenario, metrics) -> list[Path]:
    ok = [r for r in records if "error" not in r]
    if not ok:
        return []
    plt = _pyplot()
    shown = [m for m in metrics if any(r.get(m) is not None for r in ok)]
    cols = 3
    fig, axes = plt.subplots((len(shown) + cols - 1) // cols, cols, figsize=(11, 8))
    for ax, m in zip(np.ravel(axes), shown):
        ax.hist([r[m] for r in ok if r.get(m) is not None], bins=20)
        ax.set_title(m, fontsize=8)
    for ax in np.ravel(axes)[len(shown):]:
        ax.axis("off")
    fig.suptitle(f"{scenario.name}: {len(ok)} samples ({len(records) - len(ok)} failed)")
    paths = [_save(fig, Path(out) / "distributions.png")]

    n = min(len(r["series"]) for r in ok)
    series = np.array([np.array(r["series"])[:n] for r in ok])  # (samples, time, columns)
    year = series[0, :, 0] / SECONDS_PER_YEAR
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    panels = [(1, 1e-6, "y_u[1] [MPa]"), (series.shape[2] - 2, SECONDS_PER_YEAR,
                                          "y_R [events/yr]"),
              (series.shape[2] - 1, 1.0, "cumulative events")]
    for ax, (c, scale, label) in zip(axes, panels):
        v = series[:, :, c] * scale
        ax.fill_between(year, v.min(0), v.max(0), alpha=0.2, label="min-max")
        ax.fill_between(year, *np.percentile(v, [5, 95], axis=0), alpha=0.4, label="5-95 %")
        ax.plot(year, np.median(v, 0), "k", lw=1, label="median")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("years since the start")
    paths.append(_save(fig, Path(out) / "envelope.png"))
    return paths
