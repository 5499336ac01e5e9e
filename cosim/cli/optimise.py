"""``cosim optimise``: the fewest events any schedule meeting the physical demand can give
(a certified lower bound, the optimal schedule and the gap)."""
from __future__ import annotations

import math

from .common import load, out_folder, say, scenario_options


def cmd_optimise(args) -> int:
    from ..scenarios.durations import parse_duration
    from ..engine.feedforward import optimal_cache_dir
    from ..engine.output_lock import check_writable
    from ..engine.closed_loop import prepare
    from ..engine.optimise import check_can_optimise, optimal_operation, report_lines
    scenario = load(args)
    if scenario.kind == "history":
        raise ValueError(f"{scenario.name}: a history scenario has no demand to meet")
    block = parse_duration(args.block, "--block") / scenario.step
    if abs(block - round(block)) > 1e-9 * block or round(block) < 1:
        raise ValueError(f"--block {args.block}: must be a whole number of steps of "
                         f"{scenario.step:g} s")
    budget = parse_duration(args.budget, "--budget")
    if args.q_max is not None and not (math.isfinite(args.q_max) and args.q_max > 0):
        raise ValueError(f"--q-max must be a positive number of m3/s, got {args.q_max!r}")
    check_can_optimise(scenario, prepare(scenario), args.q_max)  # before any folder is made
    out = out_folder(args, scenario, "-optimal")
    made = not out.exists()
    check_writable(out, parents=not args.out)
    cache = None if args.no_cache else optimal_cache_dir()
    try:
        result = optimal_operation(scenario, args.q_max, int(round(block)),
                                   not args.no_pressure_limits, budget, cache,
                                   None if args.quiet else say)
    except BaseException:
        if made and not any(out.iterdir()):
            out.rmdir()  # the folder was made here for this run's files only
        raise
    result.write(out)
    for line in report_lines(result.summary):
        print(line)
    print(f"  wrote {out}/: schedule.csv, trajectories.csv, optimum.json")
    return 0


def add_to(sub) -> None:
    op = sub.add_parser("optimise", help="the fewest events any schedule meeting the "
                                         "physical demand can give: a certified lower "
                                         "bound, the optimal schedule and the gap")
    scenario_options(op, "scenario-1-feasible")  # its demand is the physical one
    op.add_argument("--q-max", type=float, metavar="Q",
                    help="well-rate limit |Q_i| <= Q [m3/s] (default: none)")
    op.add_argument("--block", default="30d",
                    help="the schedule is constant over blocks of this length, a whole "
                         "number of steps (default 30d)")
    op.add_argument("--no-pressure-limits", action="store_true",
                    help="let u leave [plant.u_lower, plant.u_upper] (default: keep it in)")
    op.add_argument("--budget", default="10min",
                    help="wall-clock budget of the optimisation, e.g. 90s, 10min "
                         "(default 10min)")
    op.add_argument("--out", help="output folder (default: results/SCENARIO-optimal)")
    op.add_argument("--no-cache", action="store_true",
                    help="compute again instead of reusing a cached result")
    op.set_defaults(func=cmd_optimise)
