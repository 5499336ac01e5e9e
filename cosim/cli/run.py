"""``cosim run``: a scenario through the FMUs into a results folder, with its summary on
stdout and its figures."""
from __future__ import annotations

from pathlib import Path

from ..messages import log
from ..engine.progress import Progress  # light: sys and time only
from .common import (
    checked,
    fmi_log_option,
    fmu_options,
    fmus_ready,
    load,
    out_folder,
    progress_bar,
    say,
    scenario_options,
    spin_up_cache,
)


def cmd_run(args) -> int:
    from ..engine.output_lock import check_writable
    # the named files before the scenario is read (which imports numpy) and before the
    # scientific stack: refusing a name takes a moment
    if args.fmi_log:
        from ..engine.fmi_log import check_path
        check_path(args.fmi_log)
    out = check_writable(Path(args.out)) if args.out else None
    scenario = load(args)
    out = out or check_writable(out_folder(args, scenario), parents=True)
    from ..results.figure_workers import FigureWorkers
    from ..engine.folder import run_into  # the scientific stack: the figure workers inherit it
    with FigureWorkers(enabled=not args.no_plots) as figures:  # warm while the run steps
        result = _run(args, scenario, out, run_into)
        report_summary(result.summary)
        if not args.no_plots:
            figures.draw(result, out)
    print(f"results in {out}/")
    return 0


def _run(args, scenario, out: Path, run_into):
    from ..engine.fmi_log import fmi_calls_to
    from ..results.observers import ProgressObserver
    every = None
    if args.checkpoint_every:
        from ..scenarios.durations import parse_duration
        if scenario.kind != "closed-loop":
            raise ValueError("--checkpoint-every: only closed-loop scenarios are checkpointed")
        every = parse_duration(args.checkpoint_every, "--checkpoint-every")
    cache = spin_up_cache(args)
    if cache:
        cache.load_weights()  # before the first W search: checked prepares the scenario
    checked(scenario)
    if (out / "results.csv").exists():  # once the scenario is known to run
        say(f"the results of an earlier run in {out}/ are replaced when this one completes")
    names = ("ReservoirPlant",) if scenario.kind != "closed-loop" else None
    fmus_ready(args, names, scenario.geometry)
    progress = Progress(scenario.name, progress_bar(args))
    with fmi_calls_to(args.fmi_log):
        result = run_into(scenario, out, args.fmus, False, [ProgressObserver(progress)],
                          every, cache=cache)
    if cache:
        cache.save_weights()
        if cache.failure:
            log.warning(f"the spin-up cache was not kept ({cache.failure}); the next run "
                        f"spins up again (XDG_CACHE_HOME moves the cache, --no-cache skips it)")
    return result


def report_summary(s: dict) -> None:
    from ..results.metrics import limits_warning
    warning = limits_warning(s)  # a pressure limit crossed (summary "physical": false)
    if warning:
        log.warning(warning)
    if s["kind"] == "history":
        events = s["events_dec1991_jan2023"]
        counted = f"{events:.1f} (observed {s['events_observed']})" if events is not None \
            else "not compared, the run does not cover the whole window"
        print(f"{s['scenario']}: cumulative events Dec 1991 - Jan 2023: {counted};"
              f" mean pressure {s['u_mean_start_MPa']:.1f} -> {s['u_mean_end_MPa']:.1f} MPa")
        return
    design = s.get("feedforward_design")
    if s["kind"] == "open-loop":
        print(f"{s['scenario']}: the schedule replayed open loop, {s['steps']} steps of "
              f"{s['step_s']:g} s in {s['wall_time_loop_s']:.2f} s")
        print(f"  events, whole reservoir: {s['events']:.1f} (uncontrolled "
              f"{s['events_uncontrolled']:.1f}; background rate alone, R* t, "
              f"{s['events_background']:.1f})")
        print(f"  demand residual max {s['demand_residual_max_relative']:.2g} (relative); "
              f"largest |Q| {s['well_rate_max_m3_per_s']:.3g} m3/s")
    else:
        _closed_loop_report(s)
    if design:
        print(f"  the schedule's design (nominal plant, {design['u_lower_MPa']:g} <= u <= "
              f"{design['u_upper_MPa']:g} MPa): optimum {design['optimum']:.1f} events, lower "
              f"bound {design['bound']:.1f} ({design['bound_kind']})")


def _closed_loop_report(s: dict) -> None:
    print(f"{s['scenario']}: {s['steps']} steps of {s['step_s']:g} s ({s['ordering']}) in "
          f"{s['wall_time_loop_s']:.2f} s (+ {s['wall_time_spin_up_s']:.2f} s spin-up)")
    if s.get("fmus_not_ours"):
        left_out = s.get("left_out") or ()
        print("  not ours: " + ", ".join(f"the {k} {Path(v).name}"
                                         for k, v in s["fmus_not_ours"].items())
              + (f"; left out: {', '.join(left_out)}" if left_out else ""))
    if s["events"] is not None:
        print(f"  events, whole reservoir: {s['events']:.1f} (uncontrolled "
              f"{_shown(s['events_uncontrolled'])}; background rate alone, R* t, "
              f"{_shown(s['events_background'])}; seismicity from the "
              f"{s['seismicity_start']})")
    if s.get("events_by_region"):
        print("  events by region: " + ", ".join(
            f"{name} {n:.1f}" for name, n in s["events_by_region"].items())
            + f"; SR-region rate x time {s['sr_region_rate_times_time_events']:.1f}")
    if s["pressure_error_max_after_transient_MPa"] is not None:
        print(f"  max pressure error after the transient "
              f"{s['pressure_error_max_after_transient_MPa']:.3g} MPa; SR deviation "
              f"max {s['sr_deviation_max_after_transient_events_per_yr']:.3g}, mean "
              f"{s['sr_deviation_mean_after_transient_events_per_yr']:.3g} events/yr")
    print(f"  demand residual max {s['demand_residual_max_relative']:.2g} (relative);"
          f" sum Q - sum D over the run {s['balance_gap_Mm3']:.4g} Mm3; largest |Q| "
          f"{s['well_rate_max_m3_per_s']:.3g} m3/s")
    _balance_warning(s)


def _shown(x, digits: int = 1) -> str:
    """A summary figure, or "absent" where the run has none (an FMU not ours)."""
    return "absent" if x is None else f"{x:.{digits}f}"


def _balance_warning(s: dict) -> None:
    """Warn on stderr when the wells' total differs from the demand by more than 10 %."""
    demand, total = s["demand_volume_Mm3"], s.get("physical_total_Mm3")
    if total is None:
        return
    print(f"  sum Q over the run {total:.4g} Mm3 against the demand {demand:.4g} Mm3; net "
          f"injection while the demand extracts on "
          f"{100 * s['net_injection_share_while_extracting']:.0f} % of the steps")
    if abs(total - demand) > 0.1 * abs(demand):
        log.warning(f"the wells moved {total:.4g} Mm3 where the demand asks {demand:.4g} Mm3 "
                    f"(W is not all ones, so W Q = D leaves sum Q free); the physical demand "
                    f"is not met")


def add_to(sub) -> None:
    r = sub.add_parser("run", help="run a scenario through the FMUs; write results, "
                                   "summary and plots")
    scenario_options(r)
    r.add_argument("--out", help="output folder (default: results/SCENARIO)")
    fmu_options(r)
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    r.add_argument("--no-cache", action="store_true",
                   help="spin up and search W again instead of reusing the cached "
                        "spin-up, baseline and W")
    r.add_argument("--checkpoint-every", metavar="DURATION",
                   help="write a checkpoint every DURATION of simulated time, e.g. 5y; "
                        "continue an interrupted run with cosim resume")
    fmi_log_option(r)
    r.set_defaults(func=cmd_run)
