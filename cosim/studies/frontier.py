"""``cosim study frontier``: events against the well-rate limit Q_max, for each scenario
with an optimal feedforward, five ways:

  * **uncontrolled**: the historical extraction spread over the wells (the baseline);
  * **current controller**: the scenario's feasible design without feedforward
    (``scenario-N-feasible``), with the controller's rate limit at Q_max;
  * **optimal schedule**: ``cosim optimise`` with |Q_i| <= Q_max on the nominal plant,
    within the design's pressure limits (2 to 35 MPa), replayed open loop;
  * **closed loop tracking it**: the scenario (feedforward plus super-twisting) with the
    rate limit at Q_max;
  * **lower bounds**: the design's certified bound (every schedule with |Q_i| <= Q_max
    and 2 <= u <= 35 MPa that meets the demand), and the plant's bound within its
    physical limits 0 <= u <= 35 MPa and no rate limit, which holds for every Q_max.

The optima are computed on the Dask machinery and kept in the cache of ``cosim optimise``
(a second study, or ``cosim run`` of the same design, reads them). ``frontier.json``
holds the points, ``frontier.csv`` the table, ``frontier.png`` the figure; ``cosim report
--frontier DIR`` puts them in the report.
"""
from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..files import atomic_write, replacing
from ..scenarios.scenario import Scenario, scenario_from_json

DEFAULT_PAIRS = (("scenario-1-optimal", "scenario-1-feasible"),
                 ("scenario-2-optimal", "scenario-2-feasible"))
DEFAULT_LIMITS = (None, 30.0, 10.0, 3.0, 1.0)
CURVES = ("uncontrolled", "current", "optimal", "closed_loop", "bound", "bound_physical")


def design_point(scenario_json: dict) -> dict:
    """On a worker: the scenario's optimal schedule (computed, or read from the cache)."""
    from ..engine.feedforward import schedule_of
    try:
        s = schedule_of(scenario_from_json(scenario_json), say=lambda text: None).summary
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {k: s[k] for k in ("optimum", "bound", "bound_kind", "bound_covers", "gap_relative",
                              "u_min_MPa", "u_max_MPa", "well_rate_max_m3_per_s",
                              "stopped_by_budget", "wall_time_s")}


def with_limit(s: Scenario, q_max: float | None, budget_s: float | None) -> Scenario:
    ff = replace(s.feedforward, q_max=q_max,
                 budget=s.feedforward.budget if budget_s is None else budget_s)
    return replace(s, feedforward=ff)


def rate_limit(q_max: float | None) -> dict:
    return {} if q_max is None else {"controller.rate_limit": 1.0, "controller.Q_max": q_max}


def frontier_study(pairs: list[tuple[Scenario, Scenario]], limits, out: Path, fmu_dir: Path,
                   budget_s: float | None = None, bound_budget_s: float = 30.0,
                   workers: int | None = None, scheduler: str | None = None, progress=None,
                   build: bool = True) -> dict:
    from ..engine.feedforward import own_design
    from .robustness import plant_bound
    from .sweep import run_scenario_cases, run_tasks
    wall = time.perf_counter()
    say = progress or (lambda n, total: None)
    designs = [(i, q, with_limit(s, q, budget_s)) for i, (s, _) in enumerate(pairs)
               for q in limits]
    optima = run_tasks(design_point, [(d.to_json(),) for _, _, d in designs], scheduler,
                       workers, say)
    runs = []
    for _, q, d in designs:
        runs += [(d, rate_limit(q)), (replace(d, kind="open-loop"), {})]
    runs += [(current, rate_limit(q)) for _, current in pairs for q in limits]
    results = run_scenario_cases(runs, fmu_dir, scheduler, workers, say, build)
    physical = run_tasks(plant_bound, [(own_design(s).to_json(), bound_budget_s)
                                       for s, _ in pairs], scheduler, workers, say)
    n = len(designs)
    tables = []
    for i, (s, current) in enumerate(pairs):
        points = []
        for j, q in enumerate(limits):
            k = i * len(limits) + j
            opt, closed, alone = optima[k], results[2 * k], results[2 * k + 1]
            cur = results[2 * n + k]
            points.append({
                "Q_max_m3_per_s": q,
                "uncontrolled": next((r["events_uncontrolled"] for r in (closed, alone, cur)
                                      if "events_uncontrolled" in r), None),
                "current": _events(cur), "optimal": _events(alone),
                "optimal_designed": opt.get("optimum"), "closed_loop": _events(closed),
                "bound": opt.get("bound"), "bound_kind": opt.get("bound_kind"),
                "bound_physical": physical[i].get("value"),
                "physical": {"current": cur.get("physical"), "optimal": alone.get("physical"),
                             "closed_loop": closed.get("physical")},
                "u_min_MPa": {"current": cur.get("u_min_MPa"),
                              "optimal": alone.get("u_min_MPa"),
                              "closed_loop": closed.get("u_min_MPa")},
                "well_rate_max_m3_per_s": {"current": cur.get("well_rate_max_m3_per_s"),
                                           "optimal": alone.get("well_rate_max_m3_per_s"),
                                           "closed_loop": closed.get("well_rate_max_m3_per_s")},
                "errors": {name: r["error"] for name, r in (("optimal", opt), ("run", closed),
                                                             ("open_loop", alone),
                                                             ("current", cur))
                           if r.get("error")}})
        tables.append({"scenario": s.name, "current_scenario": current.name,
                       "physical_bound_kind": physical[i].get("kind"), "points": points})
    study = {"scenarios": tables, "budget_s": budget_s, "bound_budget_s": bound_budget_s,
             "wall_time_s": time.perf_counter() - wall}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "frontier.json", json.dumps(study, indent=1) + "\n")
    atomic_write(out / "frontier.csv", frontier_csv(study))
    plot_frontier(study, out / "frontier.png")
    return study


def _events(r: dict) -> float | None:
    return None if r.get("error") else r.get("events")


def _q(q) -> str:
    return "none" if q is None else f"{q:g}"


def frontier_csv(study: dict) -> str:
    lines = ["scenario,Q_max_m3_per_s," + ",".join(CURVES)]
    for t in study["scenarios"]:
        for p in t["points"]:
            lines.append(",".join([t["scenario"], _q(p["Q_max_m3_per_s"])]
                                  + ["" if p[c] is None else repr(p[c]) for c in CURVES]))
    return "\n".join(lines) + "\n"


def frontier_markdown(study: dict) -> list[str]:
    """The table of the frontier, one line a (scenario, Q_max)."""
    lines = ["| scenario | Q_max [m³/s] | uncontrolled | current controller | optimal schedule "
             "(open loop) | closed loop tracking it | lower bound, 2–35 MPa and Q_max | "
             "lower bound, 0–35 MPa |", "|" + " --- |" * 8]
    f = lambda x: "–" if x is None else f"{x:.1f}"
    for t in study["scenarios"]:
        for p in t["points"]:
            phys = p["physical"]
            mark = lambda name: "" if phys.get(name) in (True, None) else " (not physical)"
            lines.append(f"| {t['scenario']} | {_q(p['Q_max_m3_per_s'])} | "
                         f"{f(p['uncontrolled'])} | {f(p['current'])}{mark('current')} | "
                         f"{f(p['optimal'])}{mark('optimal')} | "
                         f"{f(p['closed_loop'])}{mark('closed_loop')} | {f(p['bound'])} | "
                         f"{f(p['bound_physical'])} |")
    return lines


def plot_frontier(study: dict, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tables = study["scenarios"]
    fig, axes = plt.subplots(1, len(tables), figsize=(5.5 * len(tables), 4.5), squeeze=False)
    # the optimum drawn hollow and larger: the closed loop tracking it lies on top of it
    curves = {"current": dict(marker="o", label="current controller"),
              "optimal": dict(marker="^", ms=10, mfc="none", label="optimal schedule, open loop"),
              "closed_loop": dict(marker="s", ms=4, label="closed loop tracking it"),
              "bound": dict(marker="v", ls=":", label="lower bound (2–35 MPa, |Q| ≤ Q_max)")}
    for ax, t in zip(axes[0], tables):
        limited = [p for p in t["points"] if p["Q_max_m3_per_s"] is not None]
        free = [p for p in t["points"] if p["Q_max_m3_per_s"] is None]
        # no limit drawn at the right edge, 3x beyond the largest limit
        top = 3 * max([p["Q_max_m3_per_s"] for p in limited], default=1.0)
        pts = sorted(limited, key=lambda p: p["Q_max_m3_per_s"]) + free
        q = np.array([p["Q_max_m3_per_s"] or top for p in pts])
        shown = []
        for c, style in curves.items():
            y = np.array([np.nan if p[c] is None else p[c] for p in pts], float)
            line, = ax.plot(q, y, **style)
            shown.append(y)
            bad = np.array([p["physical"].get(c) is False for p in pts])
            if bad.any():  # a number outside the pressure limits is not a result
                ax.plot(q[bad], y[bad], "x", color="k", ms=9,
                        label=f"{style['label']}: not physical (u outside 0–35 MPa)")
        physical = next((p["bound_physical"] for p in pts if p["bound_physical"]), None)
        if physical is not None:
            ax.axhline(physical, color="k", ls=":", lw=1,
                       label="lower bound (0–35 MPa, any Q)")
            shown.append(np.array([physical]))
        uncontrolled = next((p["uncontrolled"] for p in pts if p["uncontrolled"]), None)
        high = np.nanmax(np.concatenate(shown))
        if uncontrolled is not None and uncontrolled <= 2 * high:
            ax.axhline(uncontrolled, color="k", ls="--", lw=1, label="uncontrolled")
        elif uncontrolled is not None:
            ax.plot([], [], " ", label=f"uncontrolled: {uncontrolled:.0f} (off the scale)")
        ax.set_xscale("log")
        ticks = sorted(set(q))
        ax.set_xticks(ticks, [("none" if v == top and free else f"{v:g}") for v in ticks])
        ax.set(xlabel="well-rate limit Q_max [m³/s]", ylabel="events over the run",
               title=t["scenario"])
        ax.legend(fontsize=7)
    fig.tight_layout()
    with replacing(path, keep_suffix=True) as partial:
        fig.savefig(partial, dpi=120)
    plt.close(fig)
    return path
