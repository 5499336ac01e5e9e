"""``cosim study rate-limit | robustness | frontier``: the trade-off studies on the sweep
machinery (local worker processes, or Dask)."""
from __future__ import annotations

from pathlib import Path

from ..engine.progress import Progress  # light: sys and time only
from .common import (
    checked,
    cluster_options,
    fmus_ready,
    load,
    needs_dask,
    number_or_dash,
    out_folder,
    progress_bar,
    scenario_options,
    seconds,
)


def cmd_study(args) -> int:
    needs_dask("study", args.scheduler)
    from ..engine.output_lock import check_writable
    from ..studies.study import DEFAULT_LIMITS, rate_limit_study
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios are studied")
    limits = [float(x) for x in args.limits.split(",")] if args.limits else DEFAULT_LIMITS
    if any(not q > 0 for q in limits):
        raise ValueError(f"--limits {args.limits!r}: every Q_max must be positive")
    out = check_writable(out_folder(args, scenario, "-rate-limit"), parents=not args.out)
    checked(scenario)
    fmus_ready(args, None, scenario.geometry)
    if args.reference:  # the paper-literal run may use another geometry
        from ..scenarios.reader import load_scenario
        fmus_ready(args, None, load_scenario(args.reference).geometry)
    progress = Progress("rate-limit", progress_bar(args))
    st = rate_limit_study(scenario, limits, out, args.fmus, args.reference or None,
                          args.workers, args.scheduler, progress, build=False)
    print(f"{scenario.name}: {len(limits)} limits in {st['wall_time_s']:.1f} s "
          f"(uncontrolled {st['uncontrolled_events']:.1f} events, R* t "
          f"{st['background_events']:.1f})")
    print(f"  {'Q_max [m3/s]':>12} {'events':>8} {st['sr_region'] + ' share':>22} "
          f"{'e max [MPa]':>12} {'|Q| max':>8}")
    for p in [dict(st["unlimited"], Q_max_m3_per_s=float("inf"))] + st["points"]:
        if p.get("error"):
            print(f"  {p['Q_max_m3_per_s']:12g} failed: {p['error']}")
        else:
            print(f"  {p['Q_max_m3_per_s']:12g} {p['events']:8.1f} {p['events_sr_region']:22.2f}"
                  f" {number_or_dash(p['pressure_error_max_MPa']):>12}"
                  f" {p['well_rate_max_m3_per_s']:8.3g}")
    ref = st.get("reference")
    if ref:  # the paper-literal run the figure draws as its dash-dotted line
        told = f"failed: {ref['error']}" if ref.get("error") else (
            f"{ref['events']:8.1f} events, e max "
            f"{number_or_dash(ref['pressure_error_max_MPa'])} MPa")
        print(f"  reference, {ref['scenario']} without a limit: {told}")
    print(f"results in {out}/ (study.json, rate-limit.png)")
    return 0


def cmd_robustness(args) -> int:
    needs_dask("study robustness", args.scheduler)
    from ..engine.output_lock import check_writable
    from ..studies.robustness import robustness_study
    scenario = load(args)
    if scenario.kind != "closed-loop" or not scenario.feedforward.on:
        raise ValueError(f"{scenario.name}: the robustness study needs a closed-loop scenario "
                         f"with a [feedforward] schedule (e.g. scenario-1-optimal)")
    if args.samples < 1 or args.own_optima < 0:
        raise ValueError("--samples must be at least 1 and --own-optima at least 0")
    out = check_writable(out_folder(args, scenario, "-robustness"), parents=not args.out)
    checked(scenario)
    fmus_ready(args, None, scenario.geometry)
    progress = Progress("robustness", progress_bar(args))
    st = robustness_study(scenario, args.samples, args.seed, out, args.fmus,
                          min(args.own_optima, args.samples), seconds(args.bound_budget),
                          seconds(args.optimum_budget), args.workers, args.scheduler,
                          progress, build=False)
    for line in robustness_lines(st):
        print(line)
    print(f"results in {out}/ (robustness.json, robustness.csv, robustness.png)")
    return 0


def robustness_lines(st: dict) -> list[str]:
    m = st["medians"]
    lines = [f"{st['scenario']}: {m['plants']} plants in {st['wall_time_s']:.0f} s; "
             f"{m['compared']} compared, {m['closed_loop_physical']} with the closed loop "
             f"within the pressure limits"]
    for label in ("all", "physical"):
        g = m[label]
        if g["bound"] is None:
            continue
        f = lambda x: "-" if x is None else f"{x:.3g}"
        lines.append(
            f"  {label}: median events / the plant's bound: feedforward alone "
            f"{f(g['feedforward_ratio_to_bound'])}, with tracking "
            f"{f(g['closed_loop_ratio_to_bound'])}, own optimum "
            f"{f(g['own_optimum_ratio_to_bound'])}; tracking beats feedforward alone on "
            f"{g['closed_loop_fewer_than_feedforward']} plants (median ratio "
            f"{f(g['closed_loop_over_feedforward'])}); demand residual max "
            f"{f(g['demand_residual_max_relative'])}")
    return lines


def cmd_frontier(args) -> int:
    needs_dask("study frontier", args.scheduler)
    from ..engine.output_lock import check_writable
    from ..studies.frontier import DEFAULT_LIMITS, DEFAULT_PAIRS, frontier_markdown, frontier_study
    names = [tuple(x.split(":", 1)) if ":" in x else (x, x.replace("-optimal", "-feasible"))
             for x in args.scenarios] or list(DEFAULT_PAIRS)
    limits = DEFAULT_LIMITS if not args.limits else tuple(
        None if x.strip() == "none" else float(x) for x in args.limits.split(","))
    if any(q is not None and not q > 0 for q in limits):
        raise ValueError(f"--limits {args.limits!r}: every Q_max must be positive or 'none'")
    pairs = []
    for optimal, current in names:
        args.scenario = optimal
        s = load(args)
        if s.kind != "closed-loop" or not s.feedforward.on:
            raise ValueError(f"{s.name}: the frontier needs closed-loop scenarios with a "
                             f"[feedforward] schedule (e.g. scenario-1-optimal)")
        args.scenario = current
        pairs.append((s, load(args)))
    out = check_writable(Path(args.out or Path("results") / "frontier"), parents=not args.out)
    for s, current in pairs:
        checked(s)
        checked(current)
        fmus_ready(args, None, s.geometry)
        fmus_ready(args, None, current.geometry)
    progress = Progress("frontier", progress_bar(args))
    st = frontier_study(pairs, limits, out, args.fmus,
                        seconds(args.budget) if args.budget else None,
                        seconds(args.bound_budget), args.workers, args.scheduler, progress,
                        build=False)
    for line in frontier_markdown(st):
        print(line)
    print(f"results in {out}/ (frontier.json, frontier.csv, frontier.png)")
    return 0


def add_to(sub) -> None:
    st = sub.add_parser("study", help="trade-off studies on the sweep machinery")
    studies = st.add_subparsers(dest="study", required=True)
    rl = studies.add_parser("rate-limit", help="events and pressure error against the "
                                               "well-rate limit Q_max (rate_limit on)")
    scenario_options(rl)
    rl.add_argument("--limits", help="comma-separated Q_max values [m3/s] (default "
                                     "0.1,0.3,1,3,10,30,100)")
    rl.add_argument("--reference", default="scenario-1",
                    help="the paper-literal reference run (default scenario-1; '' for none)")
    cluster_options(rl, "results/SCENARIO-rate-limit")
    rl.set_defaults(func=cmd_study)
    rb = studies.add_parser("robustness", help="the optimal feedforward alone and with "
                                               "tracking on Monte Carlo plants, against each "
                                               "plant's own lower bound")
    scenario_options(rb, "scenario-1-optimal")
    rb.add_argument("--samples", type=int, default=50, help="plants (default 50)")
    rb.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    rb.add_argument("--own-optima", type=int, default=10,
                    help="plants that also get their own optimum (default 10)")
    rb.add_argument("--bound-budget", default="15s",
                    help="time for each plant's lower bound (default 15s)")
    rb.add_argument("--optimum-budget", default="90s",
                    help="time for each plant's own optimum (default 90s)")
    cluster_options(rb, "results/SCENARIO-robustness")
    rb.set_defaults(func=cmd_robustness)
    fr = studies.add_parser("frontier", help="events against Q_max: uncontrolled, current "
                                             "controller, optimal schedule, the closed loop "
                                             "tracking it, lower bounds")
    fr.add_argument("scenarios", nargs="*", metavar="OPTIMAL[:CURRENT]",
                    help="scenarios with an optimal feedforward, each with the scenario of "
                         "the current controller (default scenario-1-optimal:scenario-1-"
                         "feasible scenario-2-optimal:scenario-2-feasible)")
    fr.add_argument("--limits", help="comma-separated Q_max [m3/s] or 'none' (default "
                                     "none,30,10,3,1)")
    fr.add_argument("--budget", help="optimisation time per point (default: the scenario's "
                                     "[feedforward] budget)")
    fr.add_argument("--bound-budget", default="30s",
                    help="time for the physical-limit bound (default 30s)")
    for name, text in (("--step", "communication step H (default: the scenario's)"),
                       ("--stop", "duration from the scenarios' start, e.g. 5y")):
        fr.add_argument(name, help=text)
    fr.add_argument("--quiet", action="store_true", help="no progress output")
    cluster_options(fr, "results/frontier")
    fr.set_defaults(func=cmd_frontier, ordering=None, record_every=None, set=None,
                    scenario=None)
