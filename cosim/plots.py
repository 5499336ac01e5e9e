"""The paper's figures from a results folder (PNG, matplotlib with the Agg backend).

Closed loop (section 4.2-4.4):
  * ``outputs.png``: the five pressure outputs against their references, and the SR of
    the seismicity region against R* (fig:output1, fig:output2);
  * ``wells.png``: the well rates and the demand rows, with the total rate
    (fig:Q1, fig:Q2);
  * ``error_norm.png``: ||sigma(t)|| on a log scale (fig:enormT, top);
  * ``events.png``: cumulative events against the uncontrolled plant over the same
    years and against the no-intervention line R* t (fig:enormT, bottom).
History (section 4.1): ``history.png``, the mean and regional pressures, the SR and the
cumulative events (fig:uvalidation, fig:validation).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from reservoir.units import SECONDS_PER_DAY, SECONDS_PER_YEAR

from .results import read_results

MPA = 1e6


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class _Columns:
    def __init__(self, path: Path):
        self.names, self.units, self.rows = read_results(path)
        self.index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.rows[:, self.index[name]]

    def matching(self, prefix: str) -> list[str]:
        return [n for n in self.names if n.startswith(prefix + "[")]


def plot_results(out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    try:
        summary = json.loads((out_dir / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{out_dir / 'summary.json'}: cannot read a run summary ({exc})") \
            from None
    data = _Columns(out_dir / "results.csv")
    start_year = 1963 + summary["start_time_s"] / SECONDS_PER_YEAR
    year = start_year + data["time"] / SECONDS_PER_YEAR
    if summary.get("kind") == "history":
        return [_history(out_dir, data, year)]
    baseline = _Columns(out_dir / "baseline.csv")
    base_year = start_year + baseline["time"] / SECONDS_PER_YEAR
    return [_outputs(out_dir, data, year), _wells(out_dir, data, year),
            _error_norm(out_dir, data, year, summary),
            _events(out_dir, data, year, baseline, base_year, summary)]


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path


def _outputs(out_dir, data, year) -> Path:
    plt = _pyplot()
    fig, (ax_u, ax_r) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for i, name in enumerate(data.matching("plant.y_u")):
        line, = ax_u.plot(year, data[name] / MPA, label=f"y_u[{i + 1}]")
        ax_u.plot(year, data[f"controller.r_u[{i + 1}]"] / MPA, "--", color=line.get_color())
    ax_u.set_ylabel("region pressure [MPa]")
    ax_u.set_title("pressure outputs (solid) and references (dashed)")
    ax_u.legend(ncol=5, fontsize=8)
    ax_r.plot(year, data["plant.y_R[1]"] * SECONDS_PER_YEAR, label="y_R")
    ax_r.plot(year, data["controller.r_R[1]"] * SECONDS_PER_YEAR, "--", label="r_R = R*")
    ax_r.set_ylabel("seismicity rate [events/yr]")
    ax_r.set_xlabel("year")
    ax_r.legend()
    return _save(fig, out_dir / "outputs.png")


def _wells(out_dir, data, year) -> Path:
    plt = _pyplot()
    fig, (ax_q, ax_d) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    wells = data.matching("controller.Q")
    Q = np.column_stack([data[w] for w in wells]) * SECONDS_PER_DAY
    ax_q.plot(year, Q, lw=0.6)
    ax_q.set_ylabel("well rate Q_j [m3/d] (> 0 injects)")
    ax_q.set_title(f"{len(wells)} well rates")
    for name in data.matching("controller.D"):
        D = data[name]
        if np.any(D):
            ax_d.plot(year, D * SECONDS_PER_DAY, label=name.split(".", 1)[1])
    ax_d.plot(year, Q.sum(axis=1), "k:", lw=0.8, label="sum_j Q_j")
    ax_d.set_ylabel("demand [m3/d]")
    ax_d.set_xlabel("year")
    ax_d.legend()
    return _save(fig, out_dir / "wells.png")


def _error_norm(out_dir, data, year, summary) -> Path:
    plt = _pyplot()
    m_u = len(data.matching("plant.y_u"))
    e_u = np.column_stack([data[f"plant.y_u[{i + 1}]"] - data[f"controller.r_u[{i + 1}]"]
                           for i in range(m_u)])
    sigma_R = data["controller.sigma[%d]" % (m_u + 1)]  # the controller's scaled SR error
    norm = np.sqrt(np.sum(e_u**2, axis=1) + sigma_R**2) / MPA
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(year, np.maximum(norm, 1e-12))
    ax.set_ylabel("||sigma|| [MPa]")
    ax.set_xlabel("year")
    ax.set_title(f"error norm, H = {summary['step_s'] / 3600:g} h, {summary['ordering']}")
    return _save(fig, out_dir / "error_norm.png")


def _events(out_dir, data, year, baseline, base_year, summary) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    events = data["plant.events"] - data["plant.events"][0]
    ax.plot(year, events, label=f"controlled ({events[-1]:.0f})")
    base = baseline["baseline.events"] - baseline["baseline.events"][0]
    ax.plot(base_year, base, label=f"uncontrolled history ({base[-1]:.0f})")
    R_star = summary["background_rate_events_per_yr"] / SECONDS_PER_YEAR
    ax.plot(year, R_star * data["time"], "--", label=f"no intervention R* t "
                                                     f"({summary['events_background']:.0f})")
    ax.set_ylabel("cumulative events")
    ax.set_xlabel("year")
    ax.legend()
    return _save(fig, out_dir / "events.png")


def _history(out_dir, data, year) -> Path:
    plt = _pyplot()
    fig, (ax_u, ax_r, ax_n) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    ax_u.plot(year, data["plant.u_mean"] / MPA, "k", label="reservoir mean")
    for name in data.matching("plant.y_u"):
        ax_u.plot(year, data[name] / MPA, lw=0.7, label=name.split(".", 1)[1])
    ax_u.set_ylabel("pressure [MPa]")
    ax_u.legend(ncol=3, fontsize=8)
    ax_r.plot(year, data["plant.R_mean"] * SECONDS_PER_YEAR, label="reservoir mean")
    ax_r.plot(year, data["plant.y_R[1]"] * SECONDS_PER_YEAR, label="seismicity region")
    ax_r.set_ylabel("seismicity rate [events/yr]")
    ax_r.legend()
    ax_n.plot(year, data["plant.events"])
    ax_n.set_ylabel("cumulative events")
    ax_n.set_xlabel("year")
    return _save(fig, out_dir / "history.png")
