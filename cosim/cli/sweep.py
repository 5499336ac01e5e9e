"""``cosim sweep``: Monte Carlo over the uncertain plant parameters."""
from __future__ import annotations

from ..engine.progress import Progress  # light: sys and time only
from .common import (
    checked,
    fmu_options,
    fmus_ready,
    load,
    needs_dask,
    out_folder,
    progress_bar,
    scenario_options,
    spin_up_cache,
)


def cmd_sweep(args) -> int:
    needs_dask("sweep", args.scheduler)
    from ..results.figure_workers import FigureWorkers
    with FigureWorkers() as figures:  # matplotlib imported on the core this start leaves idle
        return _sweep(args, figures)


def _sweep(args, figures) -> int:
    from ..engine.output_lock import check_writable
    from ..studies.sweep import summarise, sweep
    scenario = load(args)
    if scenario.kind != "closed-loop":
        raise ValueError(f"{scenario.name}: only closed-loop scenarios are swept")
    if args.samples < 1:
        raise ValueError(f"--samples must be at least 1, got {args.samples}")
    out = check_writable(out_folder(args, scenario, "-sweep"), parents=not args.out)
    cache = spin_up_cache(args)  # its W searches: the one the samples share, kept
    if cache:
        cache.load_weights()
    checked(scenario)
    fmus_ready(args, None, scenario.geometry)
    progress = Progress("sweep", progress_bar(args))
    result = sweep(scenario, args.samples, args.seed, out, args.fmus, args.scheduler,
                   args.workers, progress, build=False, figures=figures)
    if cache:
        cache.save_weights()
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


def add_to(sub) -> None:
    sw = sub.add_parser("sweep", help="Monte Carlo over the uncertain plant parameters on "
                                      "local worker processes, or on Dask with --scheduler")
    scenario_options(sw)
    sw.add_argument("--samples", type=int, required=True, help="number of samples")
    sw.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sw.add_argument("--scheduler", help="address of a dask scheduler, e.g. tcp://host:8786 "
                                        "(default: local worker processes)")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per "
                                                "core)")
    sw.add_argument("--out", help="output folder (default results/SCENARIO-sweep)")
    fmu_options(sw)
    sw.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    sw.set_defaults(func=cmd_sweep)
