"""``cosim study robustness``: does feedback keep the optimal schedule's promise on plants
the model got wrong?

A scenario with an optimal feedforward (``scenario-1-optimal``) is designed on its
nominal plant. Its plants are drawn as ``cosim sweep`` draws them
(:func:`cosim.studies.sweep.factors`: each uncertain parameter times a factor uniform in
[1 - r, 1 + r], r = 0.3), and on each plant, all on the Dask machinery:

  * **feedforward alone**: the nominal schedule replayed open loop (``kind = "open-loop"``);
  * **feedforward plus tracking**: the closed loop of the scenario, whose references are
    the schedule's nominal trajectories;
  * **the plant's own lower bound** within the physical limits (u_lower <= u <= u_upper of
    the plant, 0 and 35 MPa): no schedule that meets the demand on that plant and stays
    physical gives fewer events (:func:`cosim.engine.optimise.lower_bound`, a short budget,
    still a valid bound);
  * **its own optimum**, for the first few plants: what knowing the plant would give,
    warm-started from the nominal schedule.

Each gives the events, the demand met (max_k |W Q - D| / max |D|), how far the field
leaves the pressure limits [MPa] and the largest |Q|. ``robustness.json`` holds every
plant and the medians, ``robustness.csv`` one row a plant, ``robustness.png`` the events
of each against the plant's bound.
"""
from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..files import atomic_write, replacing
from ..scenarios.scenario import Scenario, scenario_from_json

COLUMNS = ("feedforward", "closed_loop", "own_optimum")


def violation_MPa(s: dict) -> float:
    """How far a run's field left [u_lower, u_upper] [MPa] (0 inside)."""
    return max(0.0, s["u_lower_MPa"] - s["u_min_MPa"], s["u_max_MPa"] - s["u_upper_MPa"])


def plant_bound(scenario_json: dict, budget_s: float) -> dict:
    """On a worker: the lower bound of the plant of a sample scenario."""
    from ..engine.optimise import lower_bound
    start = time.perf_counter()
    try:
        return {**lower_bound(scenario_from_json(scenario_json), budget_s),
                "wall_time_s": time.perf_counter() - start}
    except Exception as exc:  # reported, not lost
        return {"error": f"{type(exc).__name__}: {exc}"}


def plant_optimum(scenario_json: dict, block_steps: int, budget_s: float,
                  start: list) -> dict:
    """On a worker: the optimum of the plant of a sample scenario in the design's blocks,
    from ``start`` (the nominal schedule, (K, n))."""
    from ..engine.optimise import optimal_operation
    try:
        s = optimal_operation(scenario_from_json(scenario_json), None, block_steps, True,
                              budget_s, start_schedule=np.asarray(start)).summary
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"events": s["optimum"], "bound": s["bound"], "u_min_MPa": s["u_min_MPa"],
            "u_max_MPa": s["u_max_MPa"], "u_lower_MPa": s["u_lower_MPa"],
            "u_upper_MPa": s["u_upper_MPa"],
            "demand_residual_max_relative": s["demand_residual_max_relative"],
            "well_rate_max_m3_per_s": s["well_rate_max_m3_per_s"],
            "wall_time_s": s["wall_time_s"]}


def robustness_study(scenario: Scenario, samples: int, seed: int, out: Path, fmu_dir: Path,
                     own_optima: int = 10, bound_budget_s: float = 15.0,
                     optimum_budget_s: float = 90.0, workers: int | None = None,
                     scheduler: str | None = None, progress=None, build: bool = True) -> dict:
    from ..engine.feedforward import own_design, schedule_of
    from .sweep import factors, run_scenario_cases, run_tasks, sample_scenario
    wall = time.perf_counter()
    if not scenario.feedforward.on:
        raise ValueError(f"{scenario.name}: the robustness study needs a scenario with a "
                         f"[feedforward] schedule (e.g. scenario-1-optimal)")
    nominal = schedule_of(scenario)  # computed here once, then read from the cache
    draws = [factors(scenario, seed, i) for i in range(samples)]
    plants = [sample_scenario(scenario, f) for f in draws]
    open_loop = [replace(p, kind="open-loop") for p in plants]
    say = progress or (lambda n, total: None)
    runs = run_scenario_cases([(p, {}) for p in plants] + [(p, {}) for p in open_loop],
                              fmu_dir, scheduler, workers, say, build)
    closed, alone = runs[:samples], runs[samples:]
    own = [own_design(p) for p in plants]
    bounds = run_tasks(plant_bound, [(o.to_json(), bound_budget_s) for o in own], scheduler,
                       workers, say)
    block = scenario.feedforward.block_steps(scenario.step)
    optima = run_tasks(plant_optimum, [(o.to_json(), block, optimum_budget_s,
                                        nominal.Q.tolist()) for o in own[:own_optima]],
                       scheduler, workers, say)
    rows = []
    for i in range(samples):
        row = {"sample": i, "factors": draws[i], "bound": bounds[i].get("value"),
               "bound_kind": bounds[i].get("kind"), "bound_error": bounds[i].get("error")}
        for name, r in (("feedforward", alone[i]), ("closed_loop", closed[i]),
                        ("own_optimum", optima[i] if i < len(optima) else None)):
            if r is None:
                continue
            if r.get("error"):
                row[name] = {"error": r["error"]}
                continue
            row[name] = {"events": r["events"],
                         "demand_residual_max_relative": r["demand_residual_max_relative"],
                         "violation_MPa": violation_MPa(r), "u_min_MPa": r["u_min_MPa"],
                         "u_max_MPa": r["u_max_MPa"],
                         "well_rate_max_m3_per_s": r["well_rate_max_m3_per_s"]}
            if row["bound"]:
                row[name]["ratio_to_bound"] = r["events"] / row["bound"]
        rows.append(row)
    study = {"scenario": scenario.name, "samples": samples, "seed": seed,
             "ranges": scenario.sweep, "design": nominal.summary and {
                 k: nominal.summary[k] for k in ("optimum", "bound", "u_min_MPa", "u_max_MPa",
                                                 "u_lower_MPa", "u_upper_MPa")},
             "bound_budget_s": bound_budget_s, "optimum_budget_s": optimum_budget_s,
             "medians": medians(rows), "plants": rows,
             "wall_time_s": time.perf_counter() - wall}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "robustness.json", json.dumps(study, indent=1) + "\n")
    atomic_write(out / "robustness.csv", _csv(rows))
    plot_robustness(study, out / "robustness.png")
    return study


def medians(rows: list[dict]) -> dict:
    """The comparison the study is for, over every plant and over those whose closed
    loop stayed within the pressure limits."""
    def med(values):
        v = [x for x in values if x is not None]
        return float(np.median(v)) if v else None
    ok = [r for r in rows if all("events" in r.get(c, {}) for c in COLUMNS[:2])
          and r["bound"]]
    physical = [r for r in ok if r["closed_loop"]["violation_MPa"] <= 1e-3]
    out = {"plants": len(rows), "compared": len(ok), "closed_loop_physical": len(physical),
           # a plant with no bound has no schedule within the limits: it says why
           "without_bound": {str(r["sample"]): r.get("bound_error") for r in rows
                             if not r["bound"]}}
    for label, group in (("all", ok), ("physical", physical)):
        out[label] = {
            **{f"{c}_ratio_to_bound": med(r[c].get("ratio_to_bound") for r in group
                                         if c in r and "events" in r[c]) for c in COLUMNS},
            **{f"{c}_events": med(r[c]["events"] for r in group if c in r and "events" in r[c])
               for c in COLUMNS},
            "bound": med(r["bound"] for r in group),
            "closed_loop_fewer_than_feedforward": sum(
                r["closed_loop"]["events"] < r["feedforward"]["events"] for r in group),
            "closed_loop_over_feedforward": med(
                r["closed_loop"]["events"] / r["feedforward"]["events"] for r in group),
            "demand_residual_max_relative": max(
                [r[c]["demand_residual_max_relative"] for r in group for c in COLUMNS[:2]],
                default=None),
            "violation_max_MPa": {c: max([r[c]["violation_MPa"] for r in group
                                          if c in r and "events" in r[c]], default=None)
                                  for c in COLUMNS},
            "well_rate_max_m3_per_s": {c: max([r[c]["well_rate_max_m3_per_s"] for r in group
                                               if c in r and "events" in r[c]], default=None)
                                       for c in COLUMNS}}
    return out


def _csv(rows: list[dict]) -> str:
    names = sorted(rows[0]["factors"]) if rows else []
    head = ["sample", *names, "bound"] + [f"{c}_{k}" for c in COLUMNS for k in
                                          ("events", "violation_MPa", "well_rate_max_m3_per_s",
                                           "demand_residual_max_relative")]
    lines = [",".join(head)]
    for r in rows:
        cells = [r["sample"], *(r["factors"][n] for n in names), r["bound"]]
        for c in COLUMNS:
            d = r.get(c) or {}
            cells += [d.get(k) for k in ("events", "violation_MPa", "well_rate_max_m3_per_s",
                                         "demand_residual_max_relative")]
        lines.append(",".join("" if x is None else repr(x) for x in cells))
    return "\n".join(lines) + "\n"


def plot_robustness(study: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5))
    rows = [r for r in study["plants"] if r["bound"]]
    b = np.array([r["bound"] for r in rows])
    for c, marker, label in (("feedforward", "o", "feedforward alone"),
                             ("closed_loop", "s", "feedforward + tracking"),
                             ("own_optimum", "^", "the plant's own optimum")):
        pts = [(r["bound"], r[c]["events"], r[c]["violation_MPa"] > 1e-3)
               for r in rows if "events" in (r.get(c) or {})]
        if not pts:
            continue
        x, y, bad = (np.array(v) for v in zip(*pts))
        ax.scatter(x[~bad], y[~bad], marker=marker, s=22, label=label)
        if bad.any():
            ax.scatter(x[bad], y[bad], marker=marker, s=22, facecolors="none",
                       edgecolors="k", label=f"{label}, outside the pressure limits")
    if b.size:
        line = np.array([b.min(), b.max()])
        ax.plot(line, line, "k-", lw=0.8, label="= the plant's lower bound")
        ax.plot(line, 1.3 * line, "k:", lw=0.8, label="1.3 x the bound")
    ax.set(xlabel="the plant's own lower bound (0 <= u <= 35 MPa) [events]",
           ylabel="events over the run",
           title=f"{study['scenario']}: {study['samples']} plants, ±30 % on the uncertain "
                 f"parameters")
    ax.legend(fontsize=7)
    fig.tight_layout()
    with replacing(path, keep_suffix=True) as partial:
        fig.savefig(partial, dpi=120)
    plt.close(fig)
    return path
