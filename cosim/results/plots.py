"""The paper's figures from a :class:`~cosim.results.result.Result` (PNG, matplotlib, Agg).

Closed loop (section 4.2-4.4):
  * ``outputs.png``: the five town pressures against their references, and the SR of
    the seismicity region against R* (fig:output1, fig:output2);
  * ``wells.png``: the well rates [m3/s], coloured by the region each well lies in, and
    the demand rows with the total rate (fig:Q1, fig:Q2);
  * ``error_norm.png``: ||sigma(t)|| on a log scale (fig:enormT, top);
  * ``events.png``: cumulative events of the whole reservoir, controlled, against the
    uncontrolled plant over the same years and against the background rate alone,
    R* t (fig:enormT, bottom).
History (section 4.1): ``history.png``, the mean pressure, each region's deviation from
it, the SR and the cumulative events (fig:uvalidation, fig:validation).

Curves are drawn at no more points than the figure has pixels across, each column kept
as its minimum and maximum over every run of rows one pixel column wide (:func:`minmax`):
plain subsampling hid the chattering band of the super-twisting law and its extremes.
"""

# Over 300 lines, for a reason: the four figures of a run share the min/max decimation, the
# view of the table, the stamp of a non-physical run and the saving; each figure is one
# function.

from __future__ import annotations

from pathlib import Path

import numpy as np

from reservoir.production import EPOCH_YEAR, OBSERVED_EVENTS, WINDOW
from reservoir.regions import output_regions
from reservoir.units import MPA, SECONDS_PER_YEAR

from ..files import replacing
from ..forked import split

MAX_POINTS = 1200  # the figures are 8 in at 120 dpi: ~960 pixels across
#: the regions' shares in events.png: none of the three curves' colours (C0-C2), and no
#: grey or brown, which two thin dashed lines made indistinguishable
REGION_COLOURS = ["tab:red", "tab:purple", "tab:pink", "tab:olive", "tab:cyan", "navy",
                  "darkorange", "black"]


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _regions(summary: dict):
    """The output regions of the run's geometry (the installed one for older results)."""
    return output_regions(summary["geometry"]) if summary.get("geometry") else output_regions()


def runs(n: int, points: int = MAX_POINTS) -> np.ndarray | None:
    """The edges of ``points // 2`` runs of consecutive rows out of ``n`` (None: n rows
    fit as they are)."""
    if n <= points:
        return None
    return np.linspace(0, n, points // 2 + 1).round().astype(np.intp)


def minmax(y: np.ndarray, edges: np.ndarray | None) -> np.ndarray:
    """``y`` as its minimum and maximum over each run between ``edges``, in the order they
    occur in the run: two points a run, and every extreme of ``y`` among them."""
    if edges is None:
        return y
    starts, ends = edges[:-1], edges[1:]
    index = np.minimum(starts[:, None] + np.arange((ends - starts).max()), ends[:, None] - 1)
    rows = y[index]  # a run's last row repeated to the longest run's length
    low, high = rows.argmin(axis=1), rows.argmax(axis=1)
    picked = np.arange(len(starts))
    first = np.where(low <= high, rows[picked, low], rows[picked, high])
    second = np.where(low <= high, rows[picked, high], rows[picked, low])
    return np.column_stack([first, second]).ravel()


def run_ends(x: np.ndarray, edges: np.ndarray | None) -> np.ndarray:
    """The abscissa of :func:`minmax`'s points: each run's first and last ``x``."""
    if edges is None:
        return x
    return np.column_stack([x[edges[:-1]], x[edges[1:] - 1]]).ravel()


def plot_result(result, out_dir: Path, processes: int = 1) -> list[Path]:
    """The figures of ``result`` in ``out_dir``; ``processes=2`` draws half of them in a
    forked child (:mod:`cosim.forked`). ``cosim run`` asks a child it forked before its
    loop to do this (:mod:`cosim.results.figure_workers`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = result.summary
    data = _View(result.table)
    year = data.x(result.years)
    name = s.get("scenario", "")
    t = result.table
    m_u = output_regions().m - 1 if s.get("kind") == "history" else _regions(s).m - 1
    y_u = [f"plant.y_u[{i + 1}]" for i in range(m_u)]
    if s.get("kind") == "history":
        needs = y_u + ["plant.u_mean", "plant.R_mean", "plant.y_R[1]", "plant.events"]
        return [_history(out_dir, data, year, name, s)] if _has(t, needs) else []
    base = base_year = None
    if result.baseline is not None:  # a plant not ours has none (cosim.engine.foreign)
        base = _View(result.baseline)
        base_year = result.years[0] + base.x(result.baseline["time"]) / SECONDS_PER_YEAR
    regions = _regions(s)
    r_u = [f"controller.r_u[{i + 1}]" for i in range(m_u)]
    commands = "controller" if "controller.Q[1]" in t else "plant"  # closed or open loop
    wells = [f"{commands}.Q[{j + 1}]" for j in range(regions.n)]
    # each figure where the run recorded what it draws (--outputs may keep less); an open
    # loop has no controller, a controller not ours may give no sigma, a plant not ours
    # may count no events
    figures = [("outputs", y_u + ["plant.y_R[1]"] + (r_u if "controller.r_R[1]" in t else []),
                lambda: _outputs(out_dir, data, year, name, regions, s)),
               ("wells", wells, lambda: _wells(out_dir, data, year, name, regions, s)),
               ("error_norm", y_u + r_u + [f"controller.sigma[{m_u + 1}]"],
                lambda: _error_norm(out_dir, data, year, s)),
               ("events", ["plant.events"],
                lambda: _events(out_dir, data, year, base, base_year, s))]
    jobs = [(figure, job) for figure, needs, job in figures if _has(t, needs)]
    if processes < 2:
        return [job() for _, job in jobs]
    _pyplot()  # imported once, before the fork
    # split() draws every other job in the child; in this order the outputs and the
    # events (0.20 and 0.22 s here) in one process, the wells and the error norm (0.25
    # and 0.10 s) in the other: the most even of the three pairings
    paired = sorted(jobs, key=lambda j: _PAIRING.index(j[0]))
    drawn = dict(zip([figure for figure, _ in paired], split([job for _, job in paired])))
    return [drawn[figure] for figure, _ in jobs]


_PAIRING = ("outputs", "wells", "events", "error_norm")


def _has(table, names) -> bool:
    return all(n in table for n in names)


def warm() -> None:
    """matplotlib imported and one small figure drawn (fonts found and loaded, the text
    layout's caches filled): what a figure worker does while the run steps. (A log
    axis's tick labels are mathtext, parsed again for each figure: the parse is kept
    per renderer, which each figure makes anew.)"""
    import io
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [0, 1], label="warm")
    ax.set_title("warm")
    ax.set_xlabel("year")
    ax.legend(fontsize=8)
    fig.savefig(io.BytesIO(), dpi=40)
    plt.close(fig)


class _View:
    """A table's columns as drawn (:func:`minmax`); :meth:`full` for a quantity derived
    from several columns, which is decimated after it is formed."""

    def __init__(self, table):
        self.table, self.edges = table, runs(len(table))

    def __getitem__(self, name: str) -> np.ndarray:
        return minmax(self.table[name], self.edges)

    def full(self, name: str) -> np.ndarray:
        return self.table[name]

    def drawn(self, y: np.ndarray) -> np.ndarray:
        return minmax(y, self.edges)

    def x(self, x: np.ndarray) -> np.ndarray:
        return run_ends(x, self.edges)

    def matching(self, prefix: str) -> list[str]:
        return self.table.matching(prefix)


#: the margins around the axes [in]: room for the tick labels and the axis label on the
#: left, the year axis below, a title above. Fixed, not tight_layout's, which draws the
#: whole figure once more to measure it (a third of a figure's time, measured here)
MARGINS_IN = dict(left=0.85, right=0.2, bottom=0.55, top=0.35)


def stamp_unphysical(fig, summary: dict | None) -> None:
    """A run that crossed a pressure limit is not a result: its figures say so across
    the panels, with how far it went (:func:`cosim.results.metrics.limits_warning`)."""
    from .metrics import limits_warning
    warning = limits_warning(summary) if summary else None
    if warning is None:
        return
    fig.text(0.5, 0.55, "NOT PHYSICAL", ha="center", va="center", rotation=20, fontsize=60,
             color="red", alpha=0.2, zorder=10)
    name = summary.get("scenario")
    fig.text(0.5, 0.40, (f"{name}: " if name else "") + warning.split("; ")[0], ha="center",
             va="center", fontsize=9, color="red", zorder=10,
             bbox=dict(facecolor="white", edgecolor="red", alpha=0.8))


def _decades(ax) -> None:
    """A log axis labelled 10⁻³ ... in plain text, without minor ticks. The default
    labels are mathtext, parsed anew for each figure (the 11 labels of a run's two log
    axes: 0.08 s under cProfile); the minor ticks, eight a decade, each cost about a
    millisecond to make and draw."""
    from matplotlib.ticker import FuncFormatter, NullLocator
    ax.yaxis.set_major_formatter(FuncFormatter(_decade))
    ax.yaxis.set_minor_locator(NullLocator())


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _decade(value: float, _position=None) -> str:
    """10 to the power of ``value``'s exponent, where ``value`` is a power of ten."""
    if not value > 0:
        return ""
    exponent = round(np.log10(value))
    if not np.isclose(value, 10.0 ** exponent, rtol=1e-9):
        return f"{value:g}"
    return "10" + str(exponent).translate(_SUPERSCRIPT)


def _save(fig, path: Path, layout: bool = True, summary: dict | None = None) -> Path:
    """Drawn to ``path.partial.png`` and renamed: an interrupted plot leaves no half file.
    ``layout``: the fixed margins of a column of panels (False: the caller's).
    ``summary``: the run's, whose crossing of a pressure limit is stamped on the figure."""
    stamp_unphysical(fig, summary)
    w, h = fig.get_size_inches()
    m = MARGINS_IN
    # the panels share the year axis: between them only the upper panel's legend, none
    # of its tick labels
    if layout:
        fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w,
                            bottom=m["bottom"] / h, top=1 - m["top"] / h, hspace=0.08)
    try:
        with replacing(path, keep_suffix=True) as partial:
            # zlib's fastest level: the default 6 took a tenth of the drawing's time
            # (cProfile), for files that differ by under 20 % either way
            fig.savefig(partial, dpi=120, pil_kwargs={"compress_level": 1})
    finally:
        _pyplot().close(fig)
    return path


def _outputs(out_dir, data, year, name, regions=None, summary=None) -> Path:
    plt = _pyplot()
    regions = regions or output_regions()
    fig, (ax_u, ax_r) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    controlled = "controller.r_R[1]" in data.table  # an open-loop run has no references
    m_u = len(data.matching("plant.y_u"))
    refs = np.column_stack([data[f"controller.r_u[{i + 1}]"] for i in range(m_u)]) \
        if controlled else None
    # one black dashed line where the towns' references differ by under 1 % of their
    # range: five coloured dashes on one path hid under the curve that tracks them
    spread = float(np.max(refs.max(axis=1) - refs.min(axis=1))) if controlled else 0.0
    shared = controlled and spread <= 0.01 * float(np.ptp(refs))
    lines = [ax_u.plot(year, data[col] / MPA, lw=1.6, label=regions.names[i])[0]
             for i, col in enumerate(data.matching("plant.y_u"))]
    # the references after every curve, on top of them: drawn beside each curve they lay
    # under the next town's, and a town far from its reference could not be read off
    if controlled and not shared:
        for i, line in enumerate(lines):
            ax_u.plot(year, refs[:, i] / MPA, ls=(0, (4, 2)), lw=1.1, color=line.get_color(),
                      zorder=3)
    if shared:
        within = f", within {spread / MPA:.2g} MPa" if spread else ""
        ax_u.plot(year, refs[:, 0] / MPA, "k--", lw=1.2, zorder=3,
                  label=f"reference (every town{within})")
    ax_u.set_ylabel("region pressure [MPa]")
    ax_u.set_title(f"{name}: town pressures (solid) and their references (dashed)"
                   if controlled else f"{name}: town pressures, open loop")
    _headroom(ax_u, 0.28)
    ax_u.legend(ncol=3, fontsize=8, loc="upper center")
    ax_r.plot(year, data["plant.y_R[1]"] * SECONDS_PER_YEAR,
              label=f"SR of region {regions.names[-1]}")
    if controlled:
        ax_r.plot(year, data["controller.r_R[1]"] * SECONDS_PER_YEAR, "--", label="reference")
    ax_r.set_ylabel("seismicity rate [events/yr]")
    ax_r.set_xlabel("year")
    ax_r.legend()
    return _save(fig, out_dir / "outputs.png", summary=summary)


def _headroom(ax, share: float) -> None:
    """The y range widened by ``share`` above the data: a band for the legend there,
    which otherwise covered the curves' peaks."""
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + share * (high - low))


def _wells(out_dir, data, year, name, regions=None, summary=None) -> Path:
    plt = _pyplot()
    regions = regions or output_regions()
    # a well in no output region (a free well, zero column of B0) is drawn grey
    region_of = np.where(regions.incidence.any(axis=0), regions.incidence.argmax(axis=0), -1)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, (ax_q, ax_d) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    wells = data.matching("controller.Q") or data.matching("plant.Q")  # closed or open loop
    Q = np.column_stack([data[w] for w in wells])
    from matplotlib.collections import LineCollection

    def draw(columns, colour, label):
        # one collection a region: the figure in 0.41 s, where a line per well took
        # 0.59-0.77 s here
        if columns.size:
            ax_q.add_collection(LineCollection(
                [np.column_stack([year, Q[:, j]]) for j in columns], colors=colour,
                linewidths=0.6, label=f"{label} ({columns.size} wells)"))
    for i, region in enumerate(regions.names):
        draw(np.flatnonzero(region_of == i), colours[i % len(colours)], region)
    draw(np.flatnonzero(region_of < 0), "0.6", "free, in no output region")
    ax_q.autoscale_view()
    ax_q.set_ylabel("well rate Q_j [m³/s] (> 0 injects)")
    ax_q.set_title(f"{name}: {len(wells)} well rates, by the region each lies in")
    # in a band above the curves: wherever "best" put it, rates that grow over the run
    # (the feasible designs' 74 m3/s) ran under it
    _headroom(ax_q, 0.3)
    ax_q.legend(ncol=3, fontsize=8, loc="upper center")
    ax_q.ticklabel_format(axis="y", useOffset=False)
    for col in data.matching("controller.D"):
        D = data[col]
        if np.any(D):
            ax_d.plot(year, D, label=f"demand {col.split('.', 1)[1]}")
    total = data.drawn(np.sum([data.full(w) for w in wells], axis=0))
    ax_d.plot(year, total, "k:", lw=0.8, label="sum_j Q_j")
    ax_d.set_ylabel("rate [m³/s]")
    ax_d.set_xlabel("year")
    ax_d.ticklabel_format(axis="y", useOffset=False)
    ax_d.legend()
    return _save(fig, out_dir / "wells.png", summary=summary)


def _error_norm(out_dir, data, year, summary) -> Path:
    plt = _pyplot()
    m_u = len(data.matching("plant.y_u"))
    e_u = np.column_stack([data.full(f"plant.y_u[{i + 1}]")
                           - data.full(f"controller.r_u[{i + 1}]") for i in range(m_u)])
    sigma_R = data.full(f"controller.sigma[{m_u + 1}]")  # the controller's scaled SR error
    full = np.sqrt(np.sum(e_u**2, axis=1) + sigma_R**2) / MPA
    norm = data.drawn(full)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(year, np.maximum(norm, 1e-12))
    _decades(ax)
    # the axis from the run after its first point: the start is tracked exactly (sigma =
    # 0 at t0), and its floor stretched the axis by 8-10 decades below the error band
    after = full[1:][full[1:] > 0]
    if after.size:
        ax.set_ylim(bottom=0.5 * float(after.min()))
    ax.set_ylabel("||sigma|| [MPa]")
    ax.set_xlabel("year")
    ax.set_title(f"{summary['scenario']}: error norm, H = {summary['step_s'] / 3600:g} h, "
                 f"{summary['ordering']}")
    return _save(fig, out_dir / "error_norm.png", summary=summary)


def _events(out_dir, data, year, baseline, base_year, summary) -> Path:
    """Linear counts above (a symlog axis bent every curve, the straight R* t too, where
    it crossed 1 event); the regions' shares, which span decades, on a log axis below."""
    plt = _pyplot()
    fig, (ax, ax_log) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                     height_ratios=(3, 2))
    events = data.drawn(data.full("plant.events") - data.full("plant.events")[0])
    how = "open loop" if summary.get("kind") == "open-loop" else "controlled"
    ax.plot(year, events, label=f"{how}, whole reservoir ({summary['events']:.0f})")
    if baseline is not None:
        base = baseline.drawn(baseline.full("baseline.events")
                              - baseline.full("baseline.events")[0])
        ax.plot(base_year, base, label=f"uncontrolled: historical extraction "
                                       f"({summary['events_uncontrolled']:.0f})")
    if summary["events_background"] is not None:  # our plant's R* (not another plant's)
        R_star = summary["background_rate_events_per_yr"] / SECONDS_PER_YEAR
        ax.plot(year, R_star * data.x(data.full("time")), "--",
                label=f"background rate alone, R* t ({summary['events_background']:.0f})")
    ax.set_ylim(bottom=0)
    ax.set_ylabel("cumulative events")
    ax.set_title(f"{summary['scenario']}: cumulative events, whole reservoir (linear) and "
                 f"each region's share (log)")
    _headroom(ax, 0.35)
    ax.legend(fontsize=7, loc="upper left")
    ax_log.plot(year, events, color="C0", lw=1.5, label="whole reservoir")
    by_region = summary.get("events_by_region") or {}
    for i, (region, n) in enumerate(by_region.items()):
        col = f"plant.events_region[{i + 1}]"
        if col in data.table.names:
            ax_log.plot(year, data.drawn(data.full(col) - data.full(col)[0]), lw=1.0,
                        ls=(0, (4, 1 + i % 3)), color=REGION_COLOURS[i % len(REGION_COLOURS)],
                        label=f"{region} ({n:.1f})")
    ax_log.set_yscale("log")
    _decades(ax_log)
    positive = events[events > 0]
    if positive.size:  # from a hundredth of the run's first count: not the first row's 0
        low, high = ax_log.get_ylim()
        ax_log.set_ylim(max(low, 1e-2 * float(positive.min())), high * 30)
    ax_log.set_ylabel("cumulative events (log)")
    ax_log.set_xlabel("year")
    ax_log.legend(fontsize=7, ncol=4, loc="upper center")
    return _save(fig, out_dir / "events.png", summary=summary)


def observed_total(ax) -> None:
    """The observed count as the one value the repository has: a marker at the end of
    the catalogue's window, and a note that its time series is not included (a line
    through two points read as data)."""
    end = EPOCH_YEAR + WINDOW[1] / SECONDS_PER_YEAR
    ax.plot([end], [OBSERVED_EVENTS], "D", color="k", ms=6, zorder=5,
            label=f"observed total, Dec 1991 - Jan 2023: {OBSERVED_EVENTS}")
    ax.text(0.99, 0.03, "the catalogue's time series is not in this repository: "
            "only its total", transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
            color="0.3")


def _clock_reset(axes, summary: dict) -> None:
    """A vertical line where the seismicity clock restarts (R = R*): the rate's fall
    there is the reset, not a change of the reservoir."""
    t = summary.get("seismicity_start_time_s")
    if t is None or t <= summary["start_time_s"]:
        return
    year = EPOCH_YEAR + t / SECONDS_PER_YEAR
    for i, ax in enumerate(axes):
        ax.axvline(year, color="0.4", ls=":", lw=1.0,
                   label="seismicity clock reset: R = R* (Dec 1991)" if i == 0 else None)


def _history(out_dir, data, year, name, summary) -> Path:
    plt = _pyplot()
    regions = output_regions()
    fig, (ax_u, ax_d, ax_r, ax_n) = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    mean = data["plant.u_mean"]
    ax_u.plot(year, mean / MPA, "k")
    ax_u.set_ylabel("mean pressure [MPa]")
    ax_u.set_title(f"{name}: the plant under the historical extraction")
    for i, col in enumerate(data.matching("plant.y_u")):
        deviation = data.drawn(data.full(col) - data.full("plant.u_mean"))
        ax_d.plot(year, deviation / 1e3, lw=0.8, label=regions.names[i])
    ax_d.set_ylabel("region - mean [kPa]")
    ax_d.legend(ncol=5, fontsize=7, loc="upper right")
    ax_r.plot(year, data["plant.R_mean"] * SECONDS_PER_YEAR, label="reservoir mean")
    ax_r.plot(year, data["plant.y_R[1]"] * SECONDS_PER_YEAR,
              label=f"region {regions.names[-1]}")
    ax_r.set_ylabel("seismicity rate [events/yr]")
    _clock_reset((ax_r, ax_n), summary)
    _headroom(ax_r, 0.3)
    ax_r.legend(fontsize=8, loc="upper left")
    # the catalogue (and the seismicity clock, R = R*) starts in December 1991: count
    # from there, against the observed total, as the paper's fig:validation does (time
    # and the events only grow: their runs' extremes are the runs' ends)
    t = data["time"]
    start = int(np.searchsorted(t, WINDOW[0]))
    if start < len(t):
        ax_n.plot(year[start:], data["plant.events"][start:] - data["plant.events"][start],
                  label="model, since Dec 1991")
        observed_total(ax_n)
        ax_n.legend(fontsize=8, loc="upper left")
    ax_n.set_ylabel("cumulative events")
    ax_n.set_xlabel("year")
    ax_n.set_xlim(year[0], year[-1] + 0.015 * (year[-1] - year[0]))  # the marker at the end
    return _save(fig, out_dir / "history.png", summary=summary)
