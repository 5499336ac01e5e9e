"""Plots of a sweep: the distribution of each metric (``distributions.png``), and the
envelope of the outputs over the samples (``envelope.png``): every town's pressure, the
SR of the seismicity region and the cumulative events, each as its median, its 5-95 %
band and its min-max band. ``cosim plot SWEEP_FOLDER`` draws them again from
``samples.jsonl`` and ``sweep.json``. The two are drawn at once, one in a forked child
(:func:`cosim.forked.split`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reservoir.regions import output_regions
from reservoir.units import SECONDS_PER_YEAR

from ..forked import split
from ..results.plots import _pyplot, _save

#: what is timed, not computed: shown in the title, not as a distribution
NOT_METRICS = ("wall_time_s",)


def plot_sweep(out: Path, records: list[dict], scenario, metrics) -> list[Path]:
    ok = [r for r in records if "error" not in r]
    if not ok:
        return []
    _pyplot()  # imported once, before the fork
    return split([lambda: _distributions(out, ok, len(records), scenario, metrics),
                  lambda: _envelope(out, ok, scenario)])


def _distributions(out: Path, ok: list[dict], n_records: int, scenario, metrics) -> Path:
    plt = _pyplot()
    shown = [m for m in metrics if m not in NOT_METRICS
             and any(r.get(m) is not None for r in ok)]
    cols = 3
    rows = (len(shown) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.6 * rows + 0.8), squeeze=False)
    for ax, m in zip(np.ravel(axes), shown):
        ax.hist([r[m] for r in ok if r.get(m) is not None], bins=20)
        ax.set_xlabel(m, fontsize=8)
        ax.set_ylabel("samples", fontsize=8)
        ax.locator_params(axis="x", nbins=4)  # long tick labels overlapped at the default
        ax.tick_params(labelsize=7)
    for ax in np.ravel(axes)[len(shown):]:
        ax.axis("off")
    wall = [r["wall_time_s"] for r in ok if r.get("wall_time_s") is not None]
    timed = f"; median {np.median(wall):.1f} s a sample" if wall else ""
    fig.suptitle(f"{scenario.name}: {len(ok)} samples ({n_records - len(ok)} failed)"
                 f"{timed}", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, top=1 - 0.5 / fig.get_figheight(),
                        bottom=0.5 / fig.get_figheight(), hspace=0.55, wspace=0.3)
    return _save(fig, Path(out) / "distributions.png", layout=False)


def _envelope(out: Path, ok: list[dict], scenario) -> Path:
    plt = _pyplot()
    n = min(len(r["series"]) for r in ok)
    series = np.array([np.array(r["series"])[:n] for r in ok])  # (samples, time, columns)
    year = series[0, :, 0] / SECONDS_PER_YEAR
    regions = output_regions(scenario.geometry) if scenario.geometry else output_regions()
    m_u = series.shape[2] - 3
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for j in range(m_u):  # each town in its colour; five min-max bands hid each other
        _band(axes[0], year, series[:, :, 1 + j] / 1e6, f"C{j}", regions.names[j],
              extremes=False)
    axes[0].set_ylabel("town pressure [MPa]")
    _band(axes[1], year, series[:, :, -2] * SECONDS_PER_YEAR, "C0",
          f"SR of region {regions.names[-1]}")
    axes[1].set_ylabel("seismicity rate [events/yr]")
    _band(axes[2], year, series[:, :, -1], "C0", "events, whole reservoir")
    axes[2].set_ylabel("cumulative events")
    axes[2].set_xlabel("years since the start")
    for ax in axes:
        low, high = ax.get_ylim()
        ax.set_ylim(low, high + 0.3 * (high - low))  # the legend's band, clear of the data
        ax.legend(fontsize=7, ncol=3, loc="upper left")
    axes[0].set_title(f"{scenario.name}: {len(ok)} samples, median (line), 5-95 % (dark) and "
                      f"min-max (light; the towns without it)", fontsize=10)
    return _save(fig, Path(out) / "envelope.png")


def _band(ax, x, v, colour, label, extremes: bool = True) -> None:
    if extremes:
        ax.fill_between(x, v.min(0), v.max(0), color=colour, alpha=0.15, lw=0)
    ax.fill_between(x, *np.percentile(v, [5, 95], axis=0), color=colour,
                    alpha=0.35 if extremes else 0.2, lw=0)
    ax.plot(x, np.median(v, 0), color=colour, lw=1.5, label=label, zorder=3)
