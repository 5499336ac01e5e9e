"""What the subcommands share: reading a scenario with the command line's options, the
results folder, the messages and the progress bar, the FMUs made ready, the options
themselves."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..messages import log, shows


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
    from ..scenarios.durations import parse_duration
    from ..scenarios.reader import load_scenario
    scenario = load_scenario(args.scenario)
    if getattr(args, "start_values", None):
        from ..scenarios.start_values import read_start_values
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
        from ..scenarios.durations import shown_duration
        log.warning(f"{run.n_steps} steps of {shown_duration(run.step)} run to "
                    f"{shown_duration(run.n_steps * run.step)}, "
                    f"{shown_duration(run.overshoot)} beyond the duration")
    return run


def _step_warning(step: float, scenario_step: float) -> None:
    from ..scenarios.durations import shown_duration
    ratio = step / scenario_step
    if ratio > 10 or ratio < 0.1:
        log.warning(f"--step {shown_duration(step)} is {ratio:.3g} times the scenario's "
                    f"step ({shown_duration(scenario_step)}): "
                    + ("the sampled law chatters with a band that grows with the step"
                       if ratio > 1 else f"the run takes {1 / ratio:.3g} times as many steps"))


def out_folder(args, scenario, suffix: str = "") -> Path:
    """``--out``, or by default results/NAME[suffix]: never outside results/ (a scenario
    file's name is checked when it is read; this also holds for one made in Python)."""
    if args.out:
        return Path(args.out)
    from ..scenarios.scenario import ScenarioError, folder_name_problem
    problem = folder_name_problem(scenario.name)
    if problem:
        raise ScenarioError(f"{scenario.source}: name: {problem} (it names the folder "
                            f"results/NAME)")
    return Path("results") / f"{scenario.name}{suffix}"


def say(text: str) -> None:
    log.info(text)


def progress_bar(args) -> bool:
    """A progress bar: on a terminal unless --quiet, or asked for with --progress; never
    below --log-level info."""
    return shows("info") and (not getattr(args, "quiet", False) and sys.stderr.isatty()
                              or getattr(args, "progress", False))


def fmus_ready(args, names=None, geometry=None) -> None:
    """Build what is stale before anything runs, and say so: the first build takes
    seconds, and a silent terminal looks hung. ``geometry``: the scenario's, if it names
    one (its FMUs are built and cached per geometry)."""
    from ..engine.fmus import CLOSED_LOOP, locate_fmus
    locate_fmus(args.fmus, not args.no_build, names or CLOSED_LOOP, announce=say,
                geometry=geometry)


def spin_up_cache(args):
    if getattr(args, "no_cache", False):
        return None
    from ..engine.cache import SpinUpCache, default_cache_dir
    return SpinUpCache(default_cache_dir())


def checked(scenario) -> None:
    """Every scenario error before any FMU is built or loaded."""
    from ..engine import closed_loop
    if scenario.kind == "history":
        closed_loop.check_geometry(scenario)
        closed_loop.check_no_controller(scenario)
    else:
        setup = closed_loop.prepare(scenario)
        if scenario.kind == "closed-loop":
            from ..engine.simulation import check_fmus_not_ours, check_outputs
            check_outputs(setup)
            check_fmus_not_ours(setup)  # before ours are built: that takes seconds


def needs_dask(command: str, scheduler: str | None = None) -> None:
    """Refused before any work without dask.distributed, where the command needs it: on
    a named scheduler, or where the system cannot fork its local workers
    (:mod:`cosim.studies.pool`)."""
    from ..forked import can_fork
    if scheduler is None and can_fork():
        return
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ValueError(f"cosim {command} needs dask.distributed: pip install "
                         "'induced-seismicity-cosim[sweep]'") from None


def seconds(text: str) -> float:
    from ..scenarios.durations import parse_duration
    return parse_duration(text)


def number_or_dash(value) -> str:
    """A number for a table, or '-' where none was measured (a run shorter than its
    transient has no pressure error after it)."""
    return "-" if value is None else f"{value:.3g}"


def levels(text: str) -> list[int]:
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


def fmu_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR,
                   help="FMU folder, built when missing or stale (default: fmus)")
    p.add_argument("--no-build", action="store_true",
                   help="use the FMUs in --fmus as they are (never rebuild them)")


def cluster_options(p: argparse.ArgumentParser, out_default: str) -> None:
    """The options of a study on the sweep machinery."""
    p.add_argument("--scheduler", help="address of a dask scheduler (default: local worker "
                                       "processes)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per "
                                               "core)")
    p.add_argument("--out", help=f"output folder (default {out_default})")
    fmu_options(p)
    p.add_argument("--progress", action="store_true", help="progress bar even when not a tty")


def scenario_options(p: argparse.ArgumentParser, default: str | None = None) -> None:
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


def fmi_log_option(p) -> None:
    p.add_argument("--fmi-log", metavar="FILE", type=Path,
                   help="write every FMI call (arguments and status) and every FMU message "
                        "to FILE, as fmpy's call logger; outside the results folder, which "
                        "a failed run removes")


LOG_LEVEL_HELP = ("our messages on stderr: errors only, warnings too, what the tool does "
                   "(info, the default), how it does it and the FMUs' own logs (debug)")
