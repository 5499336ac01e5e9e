"""``cosim report``: the paper's section-4 figures redrawn and report.md written."""
from __future__ import annotations

from pathlib import Path

from .common import fmu_options, levels, needs_dask, progress_bar, say


def cmd_report(args) -> int:
    needs_dask("report")  # refused before minutes of work, where it needs dask
    from ..engine.output_lock import check_writable
    from ..studies.report import report
    out = check_writable(Path(args.out or "results/report"), parents=not args.out)
    from ..engine.fmus import CLOSED_LOOP, locate_fmus
    from ..scenarios.reader import load_scenario
    for name in ("scenario-1", "scenario-1-feasible"):
        locate_fmus(args.fmus, not args.no_build, CLOSED_LOOP, announce=say,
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
    n = report(out, args.fmus, levels(args.levels), not args.no_study,
               workers=args.workers, progress=progress_bar(args),
               optimal=optimal, frontier=frontier, robustness=robustness)
    total = sum(n["costs_s"].values())
    print(f"report in {out}/report.md ({total:.0f} s; figures beside it)")
    return 0


def add_to(sub) -> None:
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
    fmu_options(rp)
    rp.set_defaults(func=cmd_report)
