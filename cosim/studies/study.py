"""``cosim study rate-limit``: how much can control suppress seismicity with realistic
wells? The scenario (a feasible design, W = 1) is run with the controller's rate limit
on (|Q_i| <= Q_max, W Q = D kept exactly, :mod:`controller_fmu.saturation`) for each
Q_max of a list, as cases on the Dask sweep machinery (:func:`cosim.studies.sweep.run_cases`).

Each point gives the whole-reservoir events (int R_mean dt), the seismicity region's
share ((A_R/A) int y_R dt) and the pressure error after the transient. The reference
lines are the uncontrolled plant over the same years (the run's baseline), R* t, and the
paper-literal scenario (``reference``, default ``scenario-1``) without a limit.

A limit below max|D| / n (the demand spread over all wells) leaves no feasible Q; such
points are reported as failed, not dropped.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..files import atomic_write, replacing
from ..scenarios.scenario import Scenario

DEFAULT_LIMITS = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)


def rate_limit_study(scenario: Scenario, limits, out: Path, fmu_dir: Path,
                     reference: str | None = "scenario-1", workers: int | None = None,
                     scheduler: str | None = None, progress=None, build: bool = True) -> dict:
    from .sweep import run_cases
    wall = time.perf_counter()
    limits = [float(q) for q in limits]
    cases = [{}] + [{"controller.rate_limit": 1.0, "controller.Q_max": q} for q in limits]
    runs = run_cases(scenario, cases, fmu_dir, scheduler, workers, progress, build)
    ref = None
    if reference:
        from ..scenarios.reader import load_scenario
        ref = run_cases(load_scenario(reference).with_options(duration=scenario.duration),
                        [{}], fmu_dir, scheduler, 1, None, build)[0]
    sr_name = _sr_name(scenario)
    points = []
    for q, r in zip([None] + limits, runs):
        point = {"Q_max_m3_per_s": q, "error": r.get("error")}
        if "error" not in r:
            point.update(events=r["events"], events_sr_region=r["events_by_region"][sr_name],
                         pressure_error_max_MPa=r["pressure_error_max_after_transient_MPa"],
                         pressure_error_mean_MPa=r["pressure_error_mean_after_transient_MPa"],
                         well_rate_max_m3_per_s=r["well_rate_max_m3_per_s"],
                         balance_gap_Mm3=r["balance_gap_Mm3"])
        points.append(point)
    first = next((r for r in runs if "error" not in r), {})
    study = {"scenario": scenario.name, "sr_region": sr_name, "unlimited": points[0],
             "points": points[1:],
             "uncontrolled_events": first.get("events_uncontrolled"),
             "background_events": first.get("events_background"),
             "reference": None if ref is None else {
                 "scenario": reference, "events": ref.get("events"),
                 "pressure_error_max_MPa": ref.get("pressure_error_max_after_transient_MPa"),
                 "error": ref.get("error")},
             "wall_time_s": time.perf_counter() - wall}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "study.json", json.dumps(study, indent=2) + "\n")
    plot_rate_limit(study, out / "rate-limit.png")
    return study


def _sr_name(scenario: Scenario) -> str:
    from ..engine import closed_loop
    from reservoir.regions import output_regions
    return output_regions(closed_loop.geometry_file(scenario)).names[-1]


def plot_rate_limit(study: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [p for p in study["points"] if not p.get("error")]
    q = np.array([p["Q_max_m3_per_s"] for p in ok])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    a.loglog(q, [p["events"] for p in ok], "o-", label="whole reservoir")
    a.loglog(q, [p["events_sr_region"] for p in ok], "s-",
             label=f"{study['sr_region']} (SR region's share)")
    for value, style, label in (
            (study["uncontrolled_events"], "k--", "uncontrolled"),
            (study["background_events"], "k:", "R* t (background rate alone)"),
            ((study["reference"] or {}).get("events"), "r-.",
             f"paper-literal {(study['reference'] or {}).get('scenario', '')}")):
        if value is not None:
            a.axhline(value, ls=style[1:], color=style[0], label=label)
    if not study["unlimited"].get("error"):
        a.axhline(study["unlimited"]["events"], color="C0", ls=(0, (1, 3)),
                  label="no rate limit")
    a.set(xlabel="Q_max [m³/s]", ylabel="events over the run",
          title=f"{study['scenario']}: events against the well-rate limit")
    a.legend(fontsize=7)
    def floor(v):  # None: the run is shorter than its transient, no error measured
        return np.nan if v is None else max(v, 1e-6)
    b.loglog(q, [floor(p["pressure_error_max_MPa"]) for p in ok], "o-", label="max")
    b.loglog(q, [floor(p["pressure_error_mean_MPa"]) for p in ok], "s-", label="mean")
    ref = study["reference"] or {}
    if ref.get("pressure_error_max_MPa") is not None:
        b.axhline(ref["pressure_error_max_MPa"], color="r", ls="-.",
                  label=f"paper-literal {ref['scenario']} (max)")
    b.set(xlabel="Q_max [m³/s]", ylabel="pressure error after year 1 [MPa]",
          title="pressure error against the well-rate limit")
    b.legend(fontsize=7)
    fig.tight_layout()
    with replacing(path, keep_suffix=True) as partial:  # never a truncated PNG
        fig.savefig(partial, dpi=120)
    plt.close(fig)
    return path
