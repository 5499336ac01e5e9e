"""``cosim``: build the FMUs, run scenarios through them, plot, list, validate, and study
mesh convergence.

Exit codes: 0 on success; 1 for an error, printed as one line on stderr naming what was
wrong (``--debug`` shows the traceback instead); 2 for a command line that argparse
cannot parse (the Unix convention, with the usage text); 130 on Ctrl-C.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import zipfile
from pathlib import Path

from .messages import LEVELS, configure, log, shows  # light: logging only
from .progress import Progress  # light: sys and time only

DEFAULT_FMU_DIR = Path("fmus")


def _set_overrides(items: list[str]) -> dict[str, dict]:
    """``--set plant.refinement=2`` -> {"plant": {"refinement": 2}}; an array's
    elements all at once, ``--set controller.K1=1e-2,2e-2,...`` -> a tuple."""
    out: dict[str, dict] = {}
    for item in items or ():
        key, eq, value = item.partition("=")
        section, dot, name = key.partition(".")
        if not eq or not dot or section not in ("plant", "controller") or not name:
            raise ValueError(f"--set {item!r}: expected plant.NAME=VALUE or "
                             f"controller.NAME=VALUE (an array: NAME=V1,V2,...)")
        numbers = tuple(_number(v.strip()) for v in value.split(","))
        if not all(math.isfinite(n) for n in numbers):
            raise ValueError(f"--set {item!r}: {value!r} is not a finite number"
                             + (" in each place" if len(numbers) > 1 else ""))
        out.setdefault(section, {})[name] = numbers if len(numbers) > 1 else numbers[0]
    return out


def _number(text: str) -> float:
    """``text`` as a number, NaN if it is none; an integer stays one, so that an error
    repeats what was typed."""
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return float("nan")


def load(args):
    from .durations import parse_duration
    from .scenario import load_scenario
    scenario = load_scenario(args.scenario)
    if getattr(args, "start_values", None):
        from .start_values import read_start_values
        scenario = scenario.with_options(overrides=read_start_values(args.start_values),
                                         origin=f"--start-values {args.start_values}")
    run = scenario.with_options(
        step=parse_duration(args.step, "--step") if args.step else None,
        duration=parse_duration(args.stop, "--stop") if args.stop else None,
        ordering={"gs": "gauss-seidel", "jacobi": "jacobi"}.get(args.ordering, args.ordering),
        record_every=args.record_every, overrides=_set_overrides(args.set),
        outputs=getattr(args, "outputs", None))
    if args.step:  # once the step is accepted: a refusal is one line
        _step_warning(run.step, scenario.step)
    if run.overshoot > 0.01 * run.duration:  # accepted up to GRID_OVERSHOOT, but said
        from .durations import shown_duration
        log.warning(f"{run.n_steps} steps of {shown_duration(run.step)} run to "
                    f"{shown_duration(run.n_steps * run.step)}, "
                    f"{shown_duration(run.overshoot)} beyond the duration")
    return run


def _step_warning(step: float, scenario_step: float) -> None:
    from .durations import shown_duration
    ratio = step / scenario_step
    if ratio > 10 or ratio < 0.1:
        log.warning(f"--step {shown_duration(step)} is {ratio:.3g} times the scenario's "
                    f"step ({shown_duration(scenario_step)}): "
                    + ("the sampled law chatters with a band that grows with the step"
                       if ratio > 1 else f"the run takes {1 / ratio:.3g} times as many steps"))


def _out(args, scenario, suffix: str = "") -> Path:
    """``--out``, or by default results/NAME[suffix]: never outside results/ (a scenario
    file's name is checked when it is read; this also holds for one made in Python)."""
    if args.out:
        return Path(args.out)
    from .scenario import ScenarioError, folder_name_problem
    problem = folder_name_problem(scenario.name)
    if problem:
        raise ScenarioError(f"{scenario.source}: name: {problem} (it names the folder "
                            f"results/NAME)")
    return Path("results") / f"{scenario.name}{suffix}"


def _say(text: str) -> None:
    log.info(text)


def _bar(args) -> bool:
    """A progress bar: on a terminal unless --quiet, or asked for with --progress; never
    below --log-level info."""
    return shows("info") and (not getattr(args, "quiet", False) and sys.stderr.isatty()
                              or getattr(args, "progress", False))


def _fmus_ready(args, names=None, geometry=None) -> None:
    """Build what is stale before anything runs, and say so: the first build takes
    seconds, and a silent terminal looks hung. ``geometry``: the scenario's, if it names
    one (its FMUs are built and cached per geometry)."""
    from .fmus import CLOSED_LOOP, locate_fmus
    locate_fmus(args.fmus, not args.no_build, names or CLOSED_LOOP, announce=_say,
                geometry=geometry)


def _cache(args):
    if getattr(args, "no_cache", False):
        return None
    from .cache import SpinUpCache, default_cache_dir
    return SpinUpCache(default_cache_dir())


def _checked(scenario) -> None:
    """Every scenario error before any FMU is built or loaded."""
    from . import closed_loop
    if scenario.kind == "history":
        closed_loop.check_geometry(scenario)
        closed_loop.check_no_controller(scenario)
    else:
        setup = closed_loop.prepare(scenario)
        if scenario.kind == "closed-loop":
            from .simulation import check_outputs
            check_outputs(setup)


def cmd_build(args) -> int:
    # The plant and the controller: the FMUs a user drops into a tool. ScenarioSignals is
    # only meaningful with a scenario's table, so `cosim ssp` builds it into the SSP.
    from .fmus import CLOSED_LOOP, build_fmus
    for path in build_fmus(args.out, force=args.force, names=CLOSED_LOOP, announce=_say):
        print(path)
    return 0


def cmd_run(args) -> int:
    from .output_lock import check_writable
    # the named files before the scenario is read (which imports numpy) and before the
    # scientific stack: refusing a name takes a moment
    if args.fmi_log:
        from .fmi_log import check_path
        check_path(args.fmi_log)
    out = check_writable(Path(args.out)) if args.out else None
    scenario = load(args)
    out = out or check_writable(_out(args, scenario), parents=True)
    from .figure_workers import FigureWorkers
    from .folder import run_into  # the scientific stack: the figure workers inherit it
    with FigureWorkers(enabled=not args.no_plots) as figures:  # warm while the run steps
        result = _run(args, scenario, out, run_into)
        _report(result.summary)
        if not args.no_plots:
            figures.draw(result, out)
    print(f"results in {out}/")
    return 0


def _run(args, scenario, out: Path, run_into):
    from .fmi_log import fmi_calls_to
    from .observers import ProgressObserver
    every = None
    if args.checkpoint_every:
        from .durations import parse_duration
        if scenario.kind != "closed-loop":
            raise ValueError("--checkpoint-every: only closed-loop scenarios are checkpointed")
        every = parse_duration(args.checkpoint_every, "--checkpoint-every")
    cache = _cache(args)
    if cache:
        cache.load_weights()  # before the first W search: _checked prepares the scenario
    _checked(scenario)
    if (out / "results.csv").exists():  # once the scenario is known to run
        _say(f"the results of an earlier run in {out}/ are replaced when this one completes")
    names = ("ReservoirPlant",) if scenario.kind != "closed-loop" else None
    _fmus_ready(args, names, scenario.geometry)
    progress = Progress(scenario.name, _bar(args))
    with fmi_calls_to(args.fmi_log):
        result = run_into(scenario, out, args.fmus, False, [ProgressObserver(progress)],
                          every, cache=cache)
    if cache:
        cache.save_weights()
        if cache.failure:
            log.warning(f"the spin-up cache was not kept ({cache.failure}); the next run "
                        f"spins up again (XDG_CACHE_HOME moves the cache, --no-cache skips it)")
    return result


def cmd_resume(args) -> int:
    from .fmi_log import check_path, fmi_calls_to
    from .folder import resume
    from .observers import ProgressObserver
    from .output_lock import acquire
    if args.fmi_log:
        check_path(args.fmi_log)
    out = Path(args.results)
    if out.is_dir():  # held to the end, over the plots too, as cosim run's
        acquire(out, "")
    progress = Progress(out.name, _bar(args))
    with fmi_calls_to(args.fmi_log):
        result = resume(out, [ProgressObserver(progress)], fmus=args.fmus,
                        build=not args.no_build)
    _report(result.summary)
    return _plots(args, result, out)


def _plots(args, result, out: Path) -> int:
    if not args.no_plots:
        result.plot(out, processes=2)  # both cores: the figures took as long as the loop
    print(f"results in {out}/")
    return 0


def _report(s: dict) -> None:
    from .metrics import limits_warning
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


def cmd_optimise(args) -> int:
    from .durations import parse_duration
    from .feedforward import optimal_cache_dir
    from .output_lock import check_writable
    from .closed_loop import prepare
    from .optimise import check_can_optimise, optimal_operation, report_lines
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
    out = _out(args, scenario, "-optimal")
    made = not out.exists()
    check_writable(out, parents=not args.out)
    cache = None if args.no_cache else optimal_cache_dir()
    try:
        result = optimal_operation(scenario, args.q_max, int(round(block)),
                                   not args.no_pressure_limits, budget, cache,
                                   None if args.quiet else _say)
    except BaseException:
        if made and not any(out.iterdir()):
            out.rmdir()  # the folder was made here for this run's files only
        raise
    result.write(out)
    for line in report_lines(result.summary):
        print(line)
    print(f"  wrote {out}/: schedule.csv, trajectories.csv, optimum.json")
    return 0


def cmd_ssp(args) -> int:
    from .ssp import start_values, write_ssp
    if not args.out and not args.ssv:
        raise ValueError("cosim ssp: give --out FILE.ssp, --ssv FILE.ssv or both")
    if args.ssv and Path(args.ssv).suffix != ".ssv":
        raise ValueError(f"--ssv {args.ssv}: expected a file name ending in .ssv")
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios make an SSP")
    _checked(scenario)
    _fmus_ready(args, None, scenario.geometry)  # the plant and controller for it
    if args.ssv:  # first: it takes a moment, the SSP a spin-up
        from .start_values import write_ssv
        values = start_values(scenario, args.fmus, build=False)
        write_ssv(args.ssv, values, name=scenario.name)
        print(f"{args.ssv}: {scenario.name}, the start values of "
              f"{sum(map(len, values.values()))} parameters (cosim run --start-values "
              f"{args.ssv})")
    if not args.out:
        return 0
    _fmus_ready(args, ("ScenarioSignals",))  # which knows no geometry
    exp = write_ssp(scenario, Path(args.out), args.fmus, build=False)
    print(f"{args.out}: {scenario.name}, {exp['steps']} steps of {exp['step']:g} s")
    print(f"  run it: {_ecos_command()}simulate --path {args.out} --stopTime "
          f"{exp['stop']!r} --stepSize {exp['step']!r} --parameterSet initialValues")
    return 0


def _ecos_command() -> str:
    """How to start ecos here: ``ecos`` on PATH, else the binary inside the ecospy wheel,
    which installs none on PATH and ships it without its executable bit."""
    import os
    import shutil
    if shutil.which("ecos"):
        return "ecos "
    try:
        import ecospy
    except ImportError:
        return "ecos "  # not installed here: pip install ecospy (needs Debian's libtbb12)
    except OSError:  # installed, but its library does not load (libtbb.so.12 missing)
        return "ecos (pip install ecospy; it needs libtbb12: apt install libtbb12) "
    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not binary.is_file():
        return "ecos "
    return f"{binary} " if os.access(binary, os.X_OK) else f"chmod +x {binary} && {binary} "


def _needs_dask(command: str) -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ValueError(f"cosim {command} needs dask.distributed: pip install "
                         "'induced-seismicity-cosim[sweep]'") from None


def cmd_sweep(args) -> int:
    _needs_dask("sweep")
    from .output_lock import check_writable
    from .sweep import summarise, sweep
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios are swept")
    if args.samples < 1:
        raise ValueError(f"--samples must be at least 1, got {args.samples}")
    out = check_writable(_out(args, scenario, "-sweep"), parents=not args.out)
    _checked(scenario)
    _fmus_ready(args, None, scenario.geometry)
    progress = Progress("sweep", _bar(args))
    result = sweep(scenario, args.samples, args.seed, out, args.fmus, args.scheduler,
                   args.workers, progress, build=False)
    s = summarise(result["records"])
    print(f"{scenario.name}: {result['samples']} samples ({result['computed']} computed now "
          f"in {result['wall_time_s']:.1f} s, {result['failed']} failed); proof conditions "
          f"held in {s['conditions_held']}")
    for key in ("events", "pressure_error_max_after_transient_MPa",
                "sr_deviation_mean_after_transient_events_per_yr"):
        if key in s:
            v = s[key]
            print(f"  {key}: median {v['median']:.3g}, 95 % {v['p95']:.3g}, "
                  f"range {v['min']:.3g} .. {v['max']:.3g}")
    print(f"results in {out}/")
    return 0


def cmd_study(args) -> int:
    _needs_dask("study")
    from .output_lock import check_writable
    from .study import DEFAULT_LIMITS, rate_limit_study
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios are studied")
    limits = [float(x) for x in args.limits.split(",")] if args.limits else DEFAULT_LIMITS
    if any(not q > 0 for q in limits):
        raise ValueError(f"--limits {args.limits!r}: every Q_max must be positive")
    out = check_writable(_out(args, scenario, "-rate-limit"), parents=not args.out)
    _checked(scenario)
    _fmus_ready(args, None, scenario.geometry)
    if args.reference:  # the paper-literal run may use another geometry
        from .scenario import load_scenario
        _fmus_ready(args, None, load_scenario(args.reference).geometry)
    progress = Progress("rate-limit", _bar(args))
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
                  f" {_g(p['pressure_error_max_MPa']):>12} {p['well_rate_max_m3_per_s']:8.3g}")
    ref = st.get("reference")
    if ref:  # the paper-literal run the figure draws as its dash-dotted line
        told = f"failed: {ref['error']}" if ref.get("error") else (
            f"{ref['events']:8.1f} events, e max {_g(ref['pressure_error_max_MPa'])} MPa")
        print(f"  reference, {ref['scenario']} without a limit: {told}")
    print(f"results in {out}/ (study.json, rate-limit.png)")
    return 0


def cmd_robustness(args) -> int:
    _needs_dask("study robustness")
    from .output_lock import check_writable
    from .robustness import robustness_study
    scenario = load(args)
    if scenario.kind != "closed-loop" or not scenario.feedforward.on:
        raise ValueError(f"{scenario.name}: the robustness study needs a closed-loop scenario "
                         f"with a [feedforward] schedule (e.g. scenario-1-optimal)")
    if args.samples < 1 or args.own_optima < 0:
        raise ValueError("--samples must be at least 1 and --own-optima at least 0")
    out = check_writable(_out(args, scenario, "-robustness"), parents=not args.out)
    _checked(scenario)
    _fmus_ready(args, None, scenario.geometry)
    progress = Progress("robustness", _bar(args))
    st = robustness_study(scenario, args.samples, args.seed, out, args.fmus,
                          min(args.own_optima, args.samples), _seconds(args.bound_budget),
                          _seconds(args.optimum_budget), args.workers, args.scheduler,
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
    _needs_dask("study frontier")
    from .output_lock import check_writable
    from .frontier import DEFAULT_LIMITS, DEFAULT_PAIRS, frontier_markdown, frontier_study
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
        _checked(s)
        _checked(current)
        _fmus_ready(args, None, s.geometry)
        _fmus_ready(args, None, current.geometry)
    progress = Progress("frontier", _bar(args))
    st = frontier_study(pairs, limits, out, args.fmus,
                        _seconds(args.budget) if args.budget else None,
                        _seconds(args.bound_budget), args.workers, args.scheduler, progress,
                        build=False)
    for line in frontier_markdown(st):
        print(line)
    print(f"results in {out}/ (frontier.json, frontier.csv, frontier.png)")
    return 0


def _seconds(text: str) -> float:
    from .durations import parse_duration
    return parse_duration(text)


def _g(value) -> str:
    """A number for a table, or '-' where none was measured (a run shorter than its
    transient has no pressure error after it)."""
    return "-" if value is None else f"{value:.3g}"


def cmd_report(args) -> int:
    _needs_dask("report")  # its studies run on dask: refused before minutes of work
    from .output_lock import check_writable
    from .report import report
    out = check_writable(Path(args.out or "results/report"), parents=not args.out)
    from .fmus import CLOSED_LOOP, locate_fmus
    from .scenario import load_scenario
    for name in ("scenario-1", "scenario-1-feasible"):
        locate_fmus(args.fmus, not args.no_build, CLOSED_LOOP, announce=_say,
                    geometry=load_scenario(name).geometry)
    optimal = sorted(p.parent for p in Path("results").glob("*-optimal*/optimum.json")) \
        if args.optimal is None else [Path(f) for f in args.optimal]
    frontier = args.frontier
    if frontier is None and (Path("results") / "frontier" / "frontier.json").is_file():
        frontier = Path("results") / "frontier"
    robustness = sorted(p.parent for p in Path("results").glob("*-robustness/robustness.json")) \
        if args.robustness is None else [Path(f) for f in args.robustness]
    # refused now, not after the report's minutes of work
    checks = [(f, "robustness.json", "--robustness") for f in robustness]
    if frontier:
        checks.append((frontier, "frontier.json", "--frontier"))
    for folder, name, option in checks:
        if not (Path(folder) / name).is_file():
            raise ValueError(f"{option} {folder}: no {name} there (cosim study "
                             f"{option[2:]} writes it)")
    n = report(out, args.fmus, _levels(args.levels), not args.no_study,
               workers=args.workers, progress=_bar(args),
               optimal=optimal, frontier=frontier, robustness=robustness)
    total = sum(n["costs_s"].values())
    print(f"report in {out}/report.md ({total:.0f} s; figures beside it)")
    return 0


def cmd_plot(args) -> int:
    folder = Path(args.results)
    from .sweep import HEADER
    if (folder / HEADER).is_file():  # a sweep's folder
        if args.map:
            raise ValueError(f"{folder} is a sweep: map its samples' runs one at a time "
                             f"(cosim run ... then cosim plot --map FOLDER)")
        from .sweep import replot
        paths = replot(folder)
    elif args.map:
        from .result import Result
        paths = [Result.load(folder).plot_map(folder / "map.png")]
    else:
        from .result import Result
        paths = Result.load(folder).plot(folder)
    for path in paths:
        print(path)
    return 0


def cmd_reference(args) -> int:
    from . import reference
    return reference.main((["--update"] if args.update else [])
                          + (["--scenarios"] if args.scenarios else [])
                          + ["--fmus", str(args.fmus)])


def cmd_list(args) -> int:
    import tomllib

    from .scenario import DEFAULT_SCENARIO, builtin_scenarios
    builtins = builtin_scenarios()
    width = max(map(len, builtins))
    for name, path in builtins.items():
        # the description alone: loading a scenario meshes its geometry (the shipped
        # files are checked by the tests), and imports scipy and scikit-fem for it
        description = tomllib.loads(Path(path).read_text()).get("description", "")
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:{width}s}  {description}{mark}")
    return 0


def cmd_cache(args) -> int:
    """The spin-up and optimal-schedule caches: list them, or clear them."""
    import shutil

    from .cache import default_cache_dir
    from .feedforward import optimal_cache_dir
    folders = {"spin-up": default_cache_dir(), "optimal": optimal_cache_dir()}
    total_n = total_bytes = 0
    for kind, folder in folders.items():
        entries = sorted(folder.iterdir()) if folder.is_dir() else []
        sizes = [sum(f.stat().st_size for f in e.rglob("*") if f.is_file()) if e.is_dir()
                 else e.stat().st_size for e in entries]
        total_n, total_bytes = total_n + len(entries), total_bytes + sum(sizes)
        if args.action == "list":
            print(f"{kind}: {folder} ({len(entries)} entries, {sum(sizes) / 1e6:.1f} MB)")
            for e, size in zip(entries, sizes):
                when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.stat().st_mtime))
                print(f"  {e.name[:40]:40s} {size / 1e6:8.2f} MB  {when}")
        else:
            for e in entries:
                shutil.rmtree(e) if e.is_dir() else e.unlink()
    if args.action == "clear":
        print(f"removed {total_n} entries ({total_bytes / 1e6:.1f} MB); the next run spins "
              f"up again")
    return 0


def cmd_show(args) -> int:
    sys.stdout.write(builtin_text(args.name))
    return 0


def cmd_info(args) -> int:
    from .fmu_info import info
    path = Path(args.fmu)
    if args.fmu in ("plant", "controller") and not path.exists():
        from .fmus import locate_fmus
        plant, controller = locate_fmus(args.fmus, not args.no_build, announce=_say)
        path = plant if args.fmu == "plant" else controller
    print(info(path, args.patterns, probe=not args.no_probe))
    return 0


def builtin_text(name: str) -> str:
    """The TOML of the built-in scenario ``name``; an unknown name is refused with the
    closest and the list."""
    from .scenario import builtin_scenarios
    builtins = builtin_scenarios()
    if name not in builtins:
        import difflib
        close = difflib.get_close_matches(name, list(builtins), n=1)
        hint = f"did you mean {close[0]}? " if close else ""
        raise ValueError(f"{name!r} is not a built-in scenario; {hint}(cosim list "
                         f"names them: {', '.join(builtins)})")
    return builtins[name].read_text()


def cmd_validate(args) -> int:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from fmi_facade.build import stepping_path
    problems = 0
    for fmu in args.fmus:
        if not Path(fmu).is_file():
            raise FileNotFoundError(f"{fmu}: no such FMU")
        if not zipfile.is_zipfile(fmu):
            raise ValueError(f"{fmu}: not an FMU (an FMU is a zip archive; build ours with "
                             f"'cosim build')")
        found = validate_fmu(str(fmu))
        for p in found:
            print(f"{fmu}: {p}")
        if not found:
            print(f"{fmu}: no problems")
        identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
        if identifier.startswith(("ReservoirPlant", "SuperTwistingController")):
            print(f"{fmu}: stepping: {stepping_path(Path(fmu))}")
        else:
            print(f"{fmu}: stepping: Python (this model has no C kernel)")
        if identifier.startswith("SuperTwistingController"):
            print(f"{fmu}: (a law with rate limits on demand rows that share wells steps in "
                  f"Python: scipy's bounded least squares)")
        problems += len(found)
    return min(problems, 255)


def cmd_convergence(args) -> int:
    from .convergence import mesh_convergence
    scenario = load(args)
    _, table = mesh_convergence(scenario, _levels(args.levels),
                                progress=None if args.quiet else print)
    print(table)
    return 0


def _levels(text: str) -> list[int]:
    """``0-3`` or ``0,2,4`` -> a sorted list of at least two distinct levels."""
    try:
        if "-" in text:
            first, last = (int(x) for x in text.split("-"))
            levels = list(range(first, last + 1))
        else:
            levels = sorted({int(x) for x in text.split(",")})
    except ValueError:
        levels = []
    from reservoir.parameters import MAX_REFINEMENT
    if len(levels) < 2 or levels[0] < 0 or levels[-1] > MAX_REFINEMENT:
        raise ValueError(f"--levels {text!r}: expected two or more levels in "
                         f"0..{MAX_REFINEMENT} (the plant's refinement), e.g. 0-3 or 0,1,2")
    return levels


def _fmu_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR,
                   help="FMU folder, built when missing or stale (default: fmus)")
    p.add_argument("--no-build", action="store_true",
                   help="use the FMUs in --fmus as they are (never rebuild them)")


def _cluster_options(p: argparse.ArgumentParser, out_default: str) -> None:
    """The options of a study on the Dask machinery."""
    p.add_argument("--scheduler", help="address of a dask scheduler (default: local cluster)")
    p.add_argument("--workers", type=int, help="local cluster size (default: one per core)")
    p.add_argument("--out", help=f"output folder (default {out_default})")
    _fmu_options(p)
    p.add_argument("--progress", action="store_true", help="progress bar even when not a tty")


def _scenario_options(p: argparse.ArgumentParser, default: str | None = None) -> None:
    p.add_argument("scenario", nargs="?", default=default,
                   help=f"built-in name (cosim list) or TOML file; default "
                        f"{default or 'scenario-1'}")
    p.add_argument("--step", help="communication step H, e.g. 6h, 1d (default: the "
                                  "scenario's)")
    p.add_argument("--stop", help="duration from the scenario's start, e.g. 5y, 6mo")
    p.add_argument("--ordering", choices=["gs", "gauss-seidel", "jacobi"],
                   help="Gauss-Seidel (default) or Jacobi")
    p.add_argument("--record-every", type=int, help="write every k-th communication point")
    p.add_argument("--set", action="append", metavar="SECTION.NAME=VALUE",
                   help="override an FMU parameter, e.g. plant.refinement=1, an array as "
                        "controller.K1=V1,V2,... (repeatable; over --start-values)")
    p.add_argument("--outputs", nargs="+", metavar="PATTERN",
                   help="record only these columns: names or glob patterns, e.g. "
                        "'plant.y_u*' 'controller.Q*' (time always; default: all but the "
                        "unused demand rows)")
    p.add_argument("--start-values", metavar="FILE",
                   help="FMU parameters from a TOML file ([plant], [controller] tables) or "
                        "an SSP parameter-values file (.ssv, names plant.NAME)")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def _fmi_log_option(p) -> None:
    p.add_argument("--fmi-log", metavar="FILE", type=Path,
                   help="write every FMI call (arguments and status) and every FMU message "
                        "to FILE, as fmpy's call logger; outside the results folder, which "
                        "a failed run removes")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument("--log-level", choices=LEVELS, default="info", help=_LOG_LEVEL_HELP)
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="write ReservoirPlant.fmu and SuperTwistingController.fmu "
                                     "(cosim ssp builds ScenarioSignals.fmu)")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help="folder (default: fmus)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_build)

    r = sub.add_parser("run", help="run a scenario through the FMUs; write results, "
                                   "summary and plots")
    _scenario_options(r)
    r.add_argument("--out", help="output folder (default: results/SCENARIO)")
    _fmu_options(r)
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    r.add_argument("--no-cache", action="store_true",
                   help="spin up and search W again instead of reusing the cached "
                        "spin-up, baseline and W")
    r.add_argument("--checkpoint-every", metavar="DURATION",
                   help="write a checkpoint every DURATION of simulated time, e.g. 5y; "
                        "continue an interrupted run with cosim resume")
    _fmi_log_option(r)
    r.set_defaults(func=cmd_run)

    rs = sub.add_parser("resume", help="continue a checkpointed run from its last checkpoint")
    rs.add_argument("results", help="output folder of a run started with --checkpoint-every")
    rs.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rs.add_argument("--quiet", action="store_true", help="no progress output")
    _fmu_options(rs)  # the user's own FMUs of the run's identity, never the folder's
    _fmi_log_option(rs)
    rs.set_defaults(func=cmd_resume)

    sp = sub.add_parser("ssp", help="write the closed loop of a scenario as an SSP 1.0 "
                                    "package (plant, controller, signals FMUs)")
    _scenario_options(sp)
    sp.add_argument("--out", help="the .ssp file to write")
    sp.add_argument("--ssv", help="also (or only) write every FMU parameter as the scenario "
                                  "runs it to this SSP parameter-values file, which "
                                  "--start-values reads back")
    _fmu_options(sp)
    sp.set_defaults(func=cmd_ssp)

    op = sub.add_parser("optimise", help="the fewest events any schedule meeting the "
                                         "physical demand can give: a certified lower "
                                         "bound, the optimal schedule and the gap")
    _scenario_options(op, "scenario-1-feasible")  # its demand is the physical one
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

    sw = sub.add_parser("sweep", help="Monte Carlo over the uncertain plant parameters on "
                                      "Dask (local cluster unless --scheduler)")
    _scenario_options(sw)
    sw.add_argument("--samples", type=int, required=True, help="number of samples")
    sw.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sw.add_argument("--scheduler", help="address of a dask scheduler, e.g. tcp://host:8786 "
                                        "(default: a local cluster)")
    sw.add_argument("--workers", type=int, help="local cluster size (default: one per core)")
    sw.add_argument("--out", help="output folder (default results/SCENARIO-sweep)")
    _fmu_options(sw)
    sw.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    sw.set_defaults(func=cmd_sweep)

    pl = sub.add_parser("plot", help="redraw the plots of a results folder")
    pl.add_argument("results", help="folder written by cosim run")
    pl.add_argument("--map", action="store_true",
                    help="draw map.png instead: the regions, wells and mesh, and where the "
                         "run's events fell against the fitted density d(x)")
    pl.set_defaults(func=cmd_plot)

    ls = sub.add_parser("list", help="list the built-in scenarios")
    ls.set_defaults(func=cmd_list)

    ca = sub.add_parser("cache", help="list or clear the spin-up and optimal-schedule caches")
    ca.add_argument("action", choices=["list", "clear"], nargs="?", default="list")
    ca.set_defaults(func=cmd_cache)

    sh = sub.add_parser("show", help="print a built-in scenario's TOML (to copy and edit)")
    sh.add_argument("name", help="a name from cosim list")
    sh.set_defaults(func=cmd_show)

    inf = sub.add_parser("info", help="list an FMU's variables (any FMI 2.0 FMU) and, for "
                                      "ours, its identity, stepping path and interpreter")
    inf.add_argument("fmu", help="an .fmu file, or plant / controller: ours (built if stale)")
    inf.add_argument("patterns", nargs="*", metavar="PATTERN",
                     help="only the variables matching these glob patterns, e.g. 'K1*' y_u*")
    inf.add_argument("--no-probe", action="store_true",
                     help="do not step the FMU once to read its stepping path, nor probe "
                          "the interpreters its C layer would try outside a Python host")
    _fmu_options(inf)
    inf.set_defaults(func=cmd_info)

    rf = sub.add_parser("reference", help="compare the built FMUs with their reference "
                                          "results (the regression guard of each FMU folder)")
    rf.add_argument("--update", action="store_true",
                    help="rewrite the reference CSVs from the FMUs as built now (read the "
                         "diff, and explain it in the commit)")
    rf.add_argument("--scenarios", action="store_true",
                    help="also the pinned 31-year summaries of scenario-1 and scenario-2")
    rf.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR,
                    help="FMU folder, built when missing or stale (default: fmus)")
    rf.set_defaults(func=cmd_reference)

    v = sub.add_parser("validate", help="fmpy validation; exit code = number of problems")
    v.add_argument("fmus", nargs="+", help="FMU files")
    v.set_defaults(func=cmd_validate)

    c = sub.add_parser("convergence", help="mesh convergence of ||u||_L2 and ||sigma||_L2 "
                                           "(paper fig:convergence), in-process")
    _scenario_options(c)
    c.add_argument("--levels", default="0-3", help="refinement levels, e.g. 0-3 or 0,1,2")
    c.set_defaults(func=cmd_convergence)

    st = sub.add_parser("study", help="trade-off studies on the Dask sweep machinery")
    studies = st.add_subparsers(dest="study", required=True)
    rl = studies.add_parser("rate-limit", help="events and pressure error against the "
                                               "well-rate limit Q_max (rate_limit on)")
    _scenario_options(rl)
    rl.add_argument("--limits", help="comma-separated Q_max values [m3/s] (default "
                                     "0.1,0.3,1,3,10,30,100)")
    rl.add_argument("--reference", default="scenario-1",
                    help="the paper-literal reference run (default scenario-1; '' for none)")
    _cluster_options(rl, "results/SCENARIO-rate-limit")
    rl.set_defaults(func=cmd_study)
    rb = studies.add_parser("robustness", help="the optimal feedforward alone and with "
                                               "tracking on Monte Carlo plants, against each "
                                               "plant's own lower bound")
    _scenario_options(rb, "scenario-1-optimal")
    rb.add_argument("--samples", type=int, default=50, help="plants (default 50)")
    rb.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    rb.add_argument("--own-optima", type=int, default=10,
                    help="plants that also get their own optimum (default 10)")
    rb.add_argument("--bound-budget", default="15s",
                    help="time for each plant's lower bound (default 15s)")
    rb.add_argument("--optimum-budget", default="90s",
                    help="time for each plant's own optimum (default 90s)")
    _cluster_options(rb, "results/SCENARIO-robustness")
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
    _cluster_options(fr, "results/frontier")
    fr.set_defaults(func=cmd_frontier, ordering=None, record_every=None, set=None,
                    scenario=None)

    rp = sub.add_parser("report", help="redraw the paper's section-4 figures and write "
                                       "report.md (paper against ours)")
    rp.add_argument("--out", help="folder (default results/report)")
    rp.add_argument("--levels", default="0-2", help="mesh levels of fig:convergence "
                                                    "(default 0-2)")
    rp.add_argument("--no-study", action="store_true", help="skip the rate-limit study")
    rp.add_argument("--workers", type=int, help="workers of the rate-limit study")
    rp.add_argument("--quiet", action="store_true", help="no progress bar")
    rp.add_argument("--frontier", type=Path, metavar="DIR",
                    help="a cosim study frontier folder to draw and tabulate (default: "
                         "results/frontier if it exists)")
    rp.add_argument("--robustness", nargs="*", metavar="DIR",
                    help="cosim study robustness folders to tabulate (default: "
                         "results/*-robustness)")
    rp.add_argument("--optimal", nargs="*", metavar="DIR",
                    help="cosim optimise folders to tabulate (default: results/*-optimal*)")
    _fmu_options(rp)
    rp.set_defaults(func=cmd_report)

    rt = sub.add_parser("retarget", help="point built FMUs at another Python for hosts that "
                                         "are not Python programs (resources/python.txt)")
    rt.add_argument("fmus", nargs="+", type=Path, help="FMU files")
    rt.add_argument("--python", required=True, type=Path,
                    help="the interpreter; it must be the build's Python version and import "
                         "numpy, scipy, scikit-fem and pythonfmu")
    rt.set_defaults(func=cmd_retarget)
    for command in sub.choices.values():  # also after the command: cosim run --log-level debug
        command.add_argument("--log-level", choices=LEVELS, default=argparse.SUPPRESS,
                             help=_LOG_LEVEL_HELP)
    return p


_LOG_LEVEL_HELP = ("our messages on stderr: errors only, warnings too, what the tool does "
                   "(info, the default), how it does it and the FMUs' own logs (debug)")


def cmd_retarget(args) -> int:
    from fmi_facade.build import retarget
    for fmu in args.fmus:
        retarget(fmu, args.python)
        print(f"{fmu}: runs on {args.python} in hosts that are not Python programs")
    return 0


def main(argv: list[str] | None = None, exiting: bool = False) -> int:
    """The command line; ``exiting``: the process ends when this returns (see entry)."""
    import signal

    from .interrupt import install
    args = None
    guard = install()
    guard.ignore_after = exiting
    try:
        with guard:  # Ctrl-C and SIGTERM: see cosim.interrupt
            args = parser().parse_args(argv)
            configure(args.log_level)
            _warnings_as_messages()
            return args.func(args)
    except KeyboardInterrupt as exc:
        return _interrupted(guard, args, getattr(exc, "signum", signal.SIGINT))
    except BrokenPipeError:  # stdout closed by its reader (cosim cache | head): not an error
        import os  # to say, and the interpreter's last flush would fail on it too
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as exc:
        if guard.raised:
            # the signal's Interrupted, turned into another exception on its way out: a
            # C extension being imported (pybind11's "initialization failed") does that
            return _interrupted(guard, args, guard.pending)
        if args is not None and args.debug:
            raise
        _remove_made_folders()
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"cosim: error: {message}", file=sys.stderr)
        return 1


def _interrupted(guard, args, signum: int) -> int:
    """Ctrl-C or SIGTERM: the partial files and made folders removed, one line, 130/143."""
    import signal

    from .interrupt import Interrupted
    # an explicit checkpoint keeps its partial results; nothing else stays half-written
    checkpointed = getattr(args, "func", None) is cmd_resume \
        or bool(getattr(args, "checkpoint_every", None))
    guard.remove_partials(keep_names=["results.csv.partial"] if checkpointed else ())
    _remove_made_folders()
    print(f"cosim: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
    return Interrupted(signum).exit_code


def _warnings_as_messages() -> None:
    """Python warnings (a library's, numpy's) as our warning lines, under --log-level."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        log.warning(str(message))
    warnings.showwarning = show


def _remove_made_folders() -> None:
    from .output_lock import remove_made_folders
    remove_made_folders()


def entry() -> None:
    """The ``cosim`` command. Once main has returned, every file is complete and the
    summary printed: a Ctrl-C during the interpreter's shutdown then changes nothing, and
    the exit status stays main's (it was -2, killed by SIGINT, when one came there)."""
    sys.exit(main(exiting=True))


if __name__ == "__main__":
    entry()
