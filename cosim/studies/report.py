"""``cosim report``: run what the paper's section 4 needs and write, in one folder, its
figures for the paper-literal scenarios and for our feasible ones, and ``report.md``,
a table of every number the paper states against ours, with the cost of each part.

Parts (each timed; the progress bar counts them):
  * ``history``: the plant FMU alone under the historical extraction, the seismicity
    clock from December 1991 (fig:uvalidation, fig:validation, and the map of where its
    events fell, ``map-history.png``); the old reading (the SR ODE from 1963) on the
    pure model, for its events before 1991;
  * ``scenario-1``, ``scenario-2`` (paper-literal, R = R* at the start), their
    ``history``-start variants (numbers only), ``scenario-1-feasible`` and
    ``scenario-2-feasible`` (ours): the FMU co-simulation, figures fig:output, fig:Q,
    fig:enormT and each run's ``map.png`` (:mod:`cosim.results.map_figure`); the measured
    ||dPsibar/dt|| of each (:mod:`cosim.studies.perturbation`);
  * ``convergence``: the closed loop of scenario 1 over mesh levels (fig:convergence);
  * ``rate-limit``: the study of :mod:`cosim.studies.study` on scenario-1-feasible.
"""

# Over 300 lines, for a reason: the report is one document: its runs, its figures and the
# markdown that tabulates them against the paper.

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from reservoir.units import MPA, SECONDS_PER_YEAR

from ..files import replacing
from ..results.plots import _pyplot, observed_total, stamp_unphysical

LITERAL = ("scenario-1", "scenario-2")
FEASIBLE = ("scenario-1-feasible", "scenario-2-feasible")


class _Bar:
    """A one-line bar on stderr: parts done, the part running, the cost of the last."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.done, self.enabled = total, 0, enabled
        self.costs: dict[str, float] = {}

    def run(self, label: str, f):
        self._show(f"{label} ...")
        wall = time.perf_counter()
        value = f()
        self.costs[label] = time.perf_counter() - wall
        self.done += 1
        self._show(f"{label} {self.costs[label]:.1f} s", newline=True)
        return value

    def _show(self, text: str, newline: bool = False) -> None:
        if not self.enabled:
            return
        filled = int(30 * self.done / self.total)
        print(f"\rreport [{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total} "
              f"{text:<48}", end="\n" if newline else "", file=sys.stderr, flush=True)


def report(out: Path, fmus: Path, levels=(0, 1, 2), study: bool = True,
           limits=None, workers: int | None = None, progress: bool = True,
           optimal=(), frontier=None, robustness=()) -> dict:
    """``optimal``: folders written by ``cosim optimise``, read (never recomputed) into
    the report's optimal-operation table; ``frontier``: a folder of ``cosim study
    frontier``, whose figure the report draws again and whose table it writes;
    ``robustness``: folders of ``cosim study robustness``, tabulated."""
    import cosim
    from .perturbation import perturbation_rate
    from ..scenarios.reader import load_scenario
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bar = _Bar(2 + len(LITERAL) * 2 + len(FEASIBLE) + 1 + int(study), progress)
    numbers: dict = {}

    hist = bar.run("history", lambda: _history(out, fmus))
    numbers["history"] = hist
    runs = {}
    for name in LITERAL + FEASIBLE:
        def one(name=name):
            r = cosim.simulate(name, fmus=fmus)
            r.plot(out / name)
            r.plot_map(out / name / "map.png")
            return r
        runs[name] = bar.run(name, one)
    for name in LITERAL:
        s = dataclasses.replace(load_scenario(name), seismicity_start="history",
                                name=f"{name} (history start)")
        runs[f"{name}-history-start"] = bar.run(
            f"{name}-history-start", lambda s=s: cosim.simulate(s, fmus=fmus))
    bar.run("perturbation", lambda: numbers.update(perturbation={
        n: perturbation_rate(r) for n, r in runs.items()}))
    numbers["runs"] = {n: _kept(r.summary) for n, r in runs.items()}
    _enorm_figure(out / "fig-enormT.png", [runs[n] for n in LITERAL], "paper-literal")
    _enorm_figure(out / "fig-enormT-feasible.png", [runs[n] for n in FEASIBLE],
                  "feasible (ours)")
    numbers["convergence"] = bar.run("convergence", lambda: _convergence(out, levels))
    if study:
        from .study import DEFAULT_LIMITS, rate_limit_study
        numbers["rate_limit"] = bar.run("rate-limit", lambda: rate_limit_study(
            load_scenario("scenario-1-feasible"), limits or DEFAULT_LIMITS, out / "rate-limit",
            fmus, workers=workers))
    numbers["optimal"] = [optimal_row(Path(f)) for f in optimal]
    if frontier is not None:
        from .frontier import plot_frontier
        numbers["frontier"] = json.loads((Path(frontier) / "frontier.json").read_text())
        plot_frontier(numbers["frontier"], out / "frontier.png")
    numbers["robustness"] = [robustness_row(Path(f)) for f in robustness]
    numbers["costs_s"] = bar.costs
    (out / "numbers.json").write_text(json.dumps(numbers, indent=2, default=float) + "\n")
    (out / "report.md").write_text(markdown(numbers))
    return numbers


def optimal_row(folder: Path) -> dict:
    """The figures of one ``cosim optimise`` folder's optimum.json."""
    s = json.loads((folder / "optimum.json").read_text())
    keys = ("scenario", "q_max_m3_per_s", "pressure_limits_MPa", "block_steps", "bound",
            "bound_kind", "optimum", "gap_relative", "u_min_MPa", "u_max_MPa",
            "pressure_violation_MPa", "stopped_by_budget")
    return {"folder": str(folder), **{k: s[k] for k in keys}}


def robustness_row(folder: Path) -> dict:
    """The medians of one ``cosim study robustness`` folder."""
    s = json.loads((folder / "robustness.json").read_text())
    return {"folder": str(folder), **{k: s[k] for k in ("scenario", "samples", "seed",
                                                          "design", "medians")}}


def _kept(s: dict) -> dict:
    keys = ("events", "events_by_region", "sr_region_rate_times_time_events",
            "events_uncontrolled", "events_background",
            "pressure_error_max_after_transient_MPa",
            "pressure_error_mean_after_transient_MPa",
            "sr_deviation_max_after_transient_events_per_yr",
            "sr_deviation_mean_after_transient_events_per_yr", "sr_max_events_per_yr",
            "demand_residual_max_relative", "well_rate_max_m3_per_s", "demand_volume_Mm3",
            "physical_total_Mm3", "balance_gap_Mm3", "net_injection_share_while_extracting",
            "error_norm_max_final_year_MPa", "u_mean_start_MPa", "u_mean_end_MPa",
            "seismicity_start", "weights", "wall_time_s")
    return {k: s[k] for k in keys if k in s}


# ----- the history (fig:uvalidation, fig:validation) ------------------------------------

def _history(out: Path, fmus: Path) -> dict:
    import cosim
    from plant_fmu.calibration import events_for_width
    from reservoir.geometry import load_geometry
    from reservoir.production import WINDOW
    r = cosim.simulate("history", fmus=fmus)
    r.plot_map(out / "map-history.png")
    g = load_geometry()
    before = (0.0, WINDOW[0])
    old = {"width_km": 3.57,
           "events_before_dec1991": events_for_width(g, 3.57, seismicity_start=None,
                                                     between=before),
           "events_window": events_for_width(g, 3.57, seismicity_start=None)}
    at_shipped = {"width_km": g.density.width_km,
                  "events_before_dec1991": events_for_width(g, g.density.width_km,
                                                            seismicity_start=None,
                                                            between=before),
                  "events_window": events_for_width(g, g.density.width_km,
                                                    seismicity_start=None)}
    plt = _pyplot()
    year = r.years
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(year, r["plant.u_mean"] / MPA, "k")
    ax.set(xlabel="year", ylabel="mean pressure [MPa]",
           title="fig:uvalidation: reservoir-mean pressure, historical extraction")
    _save(fig, out / "fig-uvalidation.png")
    t_sr = r.summary["seismicity_start_time_s"]
    k = int(np.searchsorted(r["time"] + r.summary["start_time_s"], t_sr - 1.0))
    y = year[k:]
    ev = r["plant.events"][k:] - r["plant.events"][k]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    # row k is the state just before R = R* is set there
    a.plot(year[k + 1:], r["plant.R_mean"][k + 1:] * SECONDS_PER_YEAR,
           label="model, whole reservoir")
    a.axhline(0.99, color="k", ls=":", label="R* = 0.99 events/yr (background)")
    a.set(ylabel="events/yr, whole reservoir",
          title="fig:validation: seismicity from R = R* in Dec 1991")
    a.legend(fontsize=8)
    b.plot(y, ev, label=f"model ({r.summary['events_dec1991_jan2023']:.0f} to Jan 2023)")
    observed_total(b)
    b.set(xlabel="year", ylabel="cumulative events since Dec 1991")
    b.legend(fontsize=8, loc="upper left")
    _save(fig, out / "fig-validation.png")
    s = r.summary
    return {"events_dec1991_jan2023": s["events_dec1991_jan2023"],
            "events_observed": s["events_observed"], "u_mean_start_MPa": s["u_mean_start_MPa"],
            "u_mean_end_MPa": s["u_mean_end_MPa"], "width_km": g.density.width_km,
            "old_reading": old, "old_reading_at_shipped_width": at_shipped}


# ----- fig:enormT and fig:convergence ---------------------------------------------------

def _enorm_figure(path: Path, results, label: str) -> None:
    plt = _pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    floor = np.inf
    for r in results:
        m_u = len(r.table.matching("plant.y_u"))
        e_u = np.column_stack([r[f"plant.y_u[{i + 1}]"] - r[f"controller.r_u[{i + 1}]"]
                               for i in range(m_u)])
        norm = np.sqrt(np.sum(e_u**2, axis=1) + r[f"controller.sigma[{m_u + 1}]"] ** 2) / MPA
        a.semilogy(r.years, np.maximum(norm, 1e-9), lw=0.8, label=r.summary["scenario"])
        after = norm[1:][norm[1:] > 0]
        floor = min(floor, float(after.min())) if after.size else floor
        ev = r["plant.events"] - r["plant.events"][0]
        b.plot(r.years, ev, label=f"{r.summary['scenario']} ({ev[-1]:.0f})")
    r = results[0]
    R = r.summary["background_rate_events_per_yr"]
    b.plot(r.years, R * (r.years - r.years[0]), "k--",
           label=f"no interventions, R* t ({r.summary['events_background']:.0f})")
    if np.isfinite(floor):  # from the errors after t0, as error_norm.png (t0 is exact)
        a.set_ylim(bottom=0.5 * floor)
    a.set(ylabel="||sigma|| [MPa]", title=f"fig:enormT, {label}: error norm (top),\n"
                                           f"cumulative events, whole reservoir (bottom)")
    a.legend(fontsize=8)
    b.set(xlabel="year", ylabel="cumulative events")
    b.set_ylim(bottom=0)  # linear: a symlog axis bent every curve where it crossed 10
    b.legend(fontsize=8)
    _save(fig, path, summary=next((r.summary for r in results
                                   if not r.summary.get("physical", True)), None))


def _convergence(out: Path, levels) -> dict:
    from .convergence import mesh_convergence
    from ..scenarios.reader import load_scenario
    rows, table = mesh_convergence(load_scenario("scenario-1").with_options(
        duration=2 * SECONDS_PER_YEAR), list(levels))
    fine, h0 = rows[-1], rows[0]["edge"]
    h = [r["edge"] / h0 for r in rows]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(h, [r["u"] / fine["u"] for r in rows], "o-", label="||u||_L2 / finest")
    ax.plot(h, [r["sigma"] / fine["sigma"] for r in rows], "s-", label="||sigma||_L2 / finest")
    ax.set(xlabel="mean edge length h / h0", ylabel="normalised norm",
           title="fig:convergence: scenario 1, 2 years, levels " +
                 ", ".join(str(r["level"]) for r in rows))
    ax.legend(fontsize=8)
    _save(fig, out / "fig-convergence.png")
    (out / "convergence.txt").write_text(table + "\n")
    return {"table": table, "elements": [r["elements"] for r in rows],
            "u_ratio": [r["u"] / fine["u"] for r in rows],
            "sigma_ratio": [r["sigma"] / fine["sigma"] for r in rows]}


def _save(fig, path: Path, summary: dict | None = None) -> None:
    """As the run's figures: drawn to a partial file and renamed, so an interrupted
    report leaves no half figure; a run beyond a pressure limit stamped so."""
    fig.tight_layout()
    stamp_unphysical(fig, summary)
    try:
        with replacing(path, keep_suffix=True) as partial:
            fig.savefig(partial, dpi=110)
    finally:
        _pyplot().close(fig)


# ----- report.md -----------------------------------------------------------------------------

def _f(x, digits=3) -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    return f"{x:.{digits}g}"


def markdown(n: dict) -> str:
    h, runs, pert = n["history"], n["runs"], n.get("perturbation", {})
    s1, s2 = runs["scenario-1"], runs["scenario-2"]
    f1, f2 = runs["scenario-1-feasible"], runs["scenario-2-feasible"]
    h1, h2 = runs["scenario-1-history-start"], runs["scenario-2-history-start"]

    def sr(s):
        return s["events_by_region"][list(s["events_by_region"])[5]]

    def qtot(s):
        return f"{_f(s['physical_total_Mm3'], 4)} vs {_f(s['demand_volume_Mm3'], 4)}"

    rows = [
        ("events Dec 1991 – Jan 2023, uncontrolled (history)", "712 observed, model matches",
         f"{h['events_dec1991_jan2023']:.1f} (d(x) width {h['width_km']} km, R = R* in "
         f"Dec 1991)", "–", "–"),
        ("mean pressure 1963 → 2023 (fig:uvalidation)", "as Candela et al. Fig. 1",
         f"{h['u_mean_start_MPa']:.1f} → {h['u_mean_end_MPa']:.1f} MPa", "–", "–"),
        ("mesh", "446 triangles", f"{n['convergence']['elements'][0]} at level 0", "–", "–"),
        ("c_hy, beta, gamma1^M, gamma2, R*", "4.4e-2 km²/h, 5.7e-4 1/MPa, 4.7 1/MPa, "
         "1.08e-2, 0.99 events/yr", "the same (defaults of the plant FMU)", "–", "–"),
        ("gains l, K1, K2 (MPa, day)", "-1, 1.5e-2, 1.1e-4 (C = 1e-4 MPa/d²)",
         "the same", "-1, 4.74e-2, 1.1e-3 (C = 1e-3)", ""),
        ("measured ‖dΨ̄/dt‖ (30-day slope), MPa/d²", "≤ C (assumed, eq:Psi2bound)",
         f"{_f(pert.get('scenario-1', {}).get('bound_MPa_per_d2'))} / "
         f"{_f(pert.get('scenario-2', {}).get('bound_MPa_per_d2'))}",
         f"{_f(pert.get('scenario-1-feasible', {}).get('bound_MPa_per_d2'))} / "
         f"{_f(pert.get('scenario-2-feasible', {}).get('bound_MPa_per_d2'))}", ""),
        ("W", "entries in [0.8, 1.2], optimised", "optimised in [0.8, 1.2]", "W = 1", ""),
        ("cumulative events over ≈31 years, whole reservoir", "≈ 31 (= R* t) in both",
         f"{s1['events']:.1f} / {s2['events']:.1f}", f"{f1['events']:.1f} / {f2['events']:.1f}",
         f"history start: {h1['events']:.1f} / {h2['events']:.1f}"),
        ("  SR region's share (A_R/A) ∫ y_R dt", "–", f"{sr(s1):.1f} / {sr(s2):.1f}",
         f"{sr(f1):.1f} / {sr(f2):.1f}", ""),
        ("  SR-region rate × time ∫ y_R dt", "≈ R* t", f"{s1['sr_region_rate_times_time_events']:.1f}"
         f" / {s2['sr_region_rate_times_time_events']:.1f}",
         f"{f1['sr_region_rate_times_time_events']:.1f} / "
         f"{f2['sr_region_rate_times_time_events']:.1f}", f"R* t = {s1['events_background']:.1f}"),
        ("uncontrolled over the same years / R* t", "712 / 31",
         f"{s1['events_uncontrolled']:.1f} / {s1['events_background']:.1f}", "same", ""),
        ("max / mean pressure error after year 1 [MPa]", "\"drives all the pressure outputs "
         "to their references\"", f"{_f(s1['pressure_error_max_after_transient_MPa'])} / "
         f"{_f(s1['pressure_error_mean_after_transient_MPa'])}; "
         f"{_f(s2['pressure_error_max_after_transient_MPa'])} / "
         f"{_f(s2['pressure_error_mean_after_transient_MPa'])}",
         f"{_f(f1['pressure_error_max_after_transient_MPa'])} / "
         f"{_f(f1['pressure_error_mean_after_transient_MPa'])}; "
         f"{_f(f2['pressure_error_max_after_transient_MPa'])} / "
         f"{_f(f2['pressure_error_mean_after_transient_MPa'])}",
         f"history start: {_f(h1['pressure_error_max_after_transient_MPa'])}; "
         f"{_f(h2['pressure_error_max_after_transient_MPa'])}"),
        ("SR deviation after year 1, max / mean [events/yr]", "\"close to R*\"; scenario 2 "
         "closer", f"{_f(s1['sr_deviation_max_after_transient_events_per_yr'])} / "
         f"{_f(s1['sr_deviation_mean_after_transient_events_per_yr'])}; "
         f"{_f(s2['sr_deviation_max_after_transient_events_per_yr'])} / "
         f"{_f(s2['sr_deviation_mean_after_transient_events_per_yr'])}",
         f"{_f(f1['sr_deviation_max_after_transient_events_per_yr'])} / "
         f"{_f(f1['sr_deviation_mean_after_transient_events_per_yr'])}; "
         f"{_f(f2['sr_deviation_max_after_transient_events_per_yr'])} / "
         f"{_f(f2['sr_deviation_mean_after_transient_events_per_yr'])}", ""),
        ("demand row residual ‖WQ − D‖ / max‖D‖", "met at each time step",
         f"{_f(s1['demand_residual_max_relative'], 2)} / {_f(s2['demand_residual_max_relative'], 2)}",
         f"{_f(f1['demand_residual_max_relative'], 2)} / {_f(f2['demand_residual_max_relative'], 2)}",
         ""),
        ("Σ Q against D over the run [Mm³]", "(not stated; W Q = D)",
         f"{qtot(s1)}; {qtot(s2)}", f"{qtot(f1)}; {qtot(f2)}",
         f"history start: {qtot(h1)}; {qtot(h2)}"),
        ("largest \\|Q\\| [m³/s]", "\"acceptable saturation\"; scenario 2 lower",
         f"{_f(s1['well_rate_max_m3_per_s'])} / {_f(s2['well_rate_max_m3_per_s'])}",
         f"{_f(f1['well_rate_max_m3_per_s'])} / {_f(f2['well_rate_max_m3_per_s'])}",
         f"history start: {_f(h1['well_rate_max_m3_per_s'])} / "
         f"{_f(h2['well_rate_max_m3_per_s'])}"),
        ("‖σ‖ max in the final year [MPa]", "stabilised in finite time, same precision",
         f"{_f(s1['error_norm_max_final_year_MPa'])} / {_f(s2['error_norm_max_final_year_MPa'])}",
         f"{_f(f1['error_norm_max_final_year_MPa'])} / {_f(f2['error_norm_max_final_year_MPa'])}",
         ""),
    ]
    old = h["old_reading"]
    lines = ["# cosim report: the paper's section 4, reproduced", "",
             "Paper-literal: scenario-1 / scenario-2 as the paper states them, seismicity from "
             "R = R* in Dec 1991. Ours: scenario-1-feasible / scenario-2-feasible (W = 1, the "
             "Loppersum core as SR region, free wells, demand-mean references, C = 1e-3). "
             "Numbers are scenario 1 / scenario 2.", "",
             "| quantity | paper | paper-literal (ours) | feasible (ours) | note |",
             "| --- | --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {d} | {e} |" for a, b, c, d, e in rows]
    lines += ["", f"The old reading (the SR ODE from 1963, d(x) width {old['width_km']} km) "
              f"counted {old['events_before_dec1991']:.0f} events before Dec 1991 and "
              f"{old['events_window']:.0f} in the window; at the shipped width "
              f"{h['old_reading_at_shipped_width']['width_km']} km it would count "
              f"{h['old_reading_at_shipped_width']['events_before_dec1991']:.0f} and "
              f"{h['old_reading_at_shipped_width']['events_window']:.0f}.", ""]
    lines += ["## Events by region", "", "| run | " + " | ".join(
        list(f1["events_by_region"])) + " | whole |", "|" + " --- |" * 9]
    for name, s in runs.items():
        by = s["events_by_region"]
        cells = [f"{by[k]:.1f}" if k in by else "–" for k in f1["events_by_region"]]
        if "Complement" in by:
            cells[5] = f"{by['Complement']:.1f} (complement)"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {s['events']:.1f} |")
    if "rate_limit" in n:
        st = n["rate_limit"]
        lines += ["", "## Rate-limit study (scenario-1-feasible)", "",
                  "| Q_max [m³/s] | events | SR-region share | max / mean pressure error [MPa] "
                  "| largest \\|Q\\| |", "| --- | --- | --- | --- | --- |"]
        for p in st["points"]:
            if p.get("error"):
                lines.append(f"| {p['Q_max_m3_per_s']:g} | failed: {p['error'][:60]} | | | |")
            else:
                lines.append(f"| {p['Q_max_m3_per_s']:g} | {p['events']:.1f} | "
                             f"{p['events_sr_region']:.2f} | {_f(p['pressure_error_max_MPa'])} / "
                             f"{_f(p['pressure_error_mean_MPa'])} | "
                             f"{_f(p['well_rate_max_m3_per_s'])} |")
        lines.append(f"\nUncontrolled {st['uncontrolled_events']:.1f}, R* t "
                     f"{st['background_events']:.1f}, no limit {st['unlimited'].get('events', 0):.1f}"
                     f", paper-literal scenario-1 {(st['reference'] or {}).get('events', 0):.1f}.")
    if n.get("optimal"):
        lines += ["", "## Optimal operation (read from cosim optimise)", "",
                  "| scenario | Q_max [m³/s] | pressure limits [MPa] | lower bound | optimum | "
                  "gap | u min..max [MPa] |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for o in n["optimal"]:
            lim = o["pressure_limits_MPa"]
            lines.append(
                f"| {o['scenario']} | {o['q_max_m3_per_s'] or 'none'} | "
                f"{f'{lim[0]:g}..{lim[1]:g}' if lim else 'none'} | {o['bound']:.1f} "
                f"({o['bound_kind']}) | {o['optimum']:.1f} | {100 * o['gap_relative']:.1f} % | "
                f"{o['u_min_MPa']:.1f}..{o['u_max_MPa']:.1f} |")
    if n.get("frontier"):
        from .frontier import frontier_markdown
        lines += ["", "## Events against the well-rate limit (read from cosim study "
                      "frontier; figure frontier.png)", ""]
        lines += frontier_markdown(n["frontier"])
    for r in n.get("robustness", []):
        lines += ["", f"## Robustness of {r['scenario']} (read from cosim study robustness, "
                      f"{r['samples']} plants)", "",
                  "| plants | median events / own bound: feedforward alone | with tracking | "
                  "own optimum | tracking fewer than alone | demand residual max |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for label in ("all", "physical"):
            g = r["medians"][label]
            lines.append(f"| {label} ({r['medians']['compared' if label == 'all' else 'closed_loop_physical']}) | "
                         f"{_f(g['feedforward_ratio_to_bound'])} | "
                         f"{_f(g['closed_loop_ratio_to_bound'])} | "
                         f"{_f(g['own_optimum_ratio_to_bound'])} | "
                         f"{g['closed_loop_fewer_than_feedforward']} | "
                         f"{_f(g['demand_residual_max_relative'])} |")
    lines += ["", "## Cost of each part", "", "| part | wall time [s] |", "| --- | --- |"]
    lines += [f"| {k} | {v:.1f} |" for k, v in n["costs_s"].items()]
    lines += ["", "Figures: fig-uvalidation.png, fig-validation.png, SCENARIO/outputs.png "
              "(fig:output), SCENARIO/wells.png (fig:Q), SCENARIO/events.png, fig-enormT.png, "
              "fig-enormT-feasible.png, fig-convergence.png, rate-limit/rate-limit.png.", ""]
    return "\n".join(lines)
