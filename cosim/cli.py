"""``cosim``: build the FMUs, run the uncontrolled history, validate FMUs.

Errors are printed as one line on stderr with a non-zero exit code; ``--debug`` shows the
traceback instead.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

DEFAULT_FMU_DIR = Path("fmus")


def _progress(done: int, total: int, _start=[None]) -> None:
    now = time.perf_counter()
    if _start[0] is None or done <= 1:
        _start[0] = now
    elapsed = now - _start[0]
    eta = elapsed / done * (total - done) if done else 0.0
    width = 30
    filled = int(width * done / total)
    print(f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * done / total:5.1f}% "
          f"ETA {eta:5.1f} s", end="", file=sys.stderr, flush=True)
    if done >= total:
        print(file=sys.stderr)


def cmd_build(args) -> int:
    from controller_fmu.build import build_controller_fmu
    from plant_fmu.build import build_plant_fmu
    for build in (build_plant_fmu, build_controller_fmu):
        path = build(args.out, force=args.force)
        print(path)
    return 0


def cmd_history(args) -> int:
    from plant_fmu.build import build_plant_fmu

    from .durations import parse_duration
    from .history_run import run_history_fmu
    step = parse_duration(args.step)
    stop = parse_duration(args.stop) if args.stop else None
    fmu = build_plant_fmu(args.fmus)
    summary = run_history_fmu(fmu, Path(args.out), step, stop,
                              progress=None if args.quiet else _progress)
    if not args.quiet:
        _progress(1, 1)
    print(f"cumulative events Dec 1991 - Jan 2023: {summary['events_dec1991_jan2023']:.1f} "
          f"(observed {summary['events_observed']}); mean pressure "
          f"{summary['u_mean_start_MPa']:.1f} -> {summary['u_mean_end_MPa']:.1f} MPa; "
          f"results in {args.out}/")
    return 0


def cmd_validate(args) -> int:
    from fmpy.validation import validate_fmu
    problems = 0
    for fmu in args.fmus:
        if not Path(fmu).is_file():
            raise FileNotFoundError(f"{fmu}: no such FMU")
        found = validate_fmu(str(fmu))
        for p in found:
            print(f"{fmu}: {p}")
        if not found:
            print(f"{fmu}: no problems")
        problems += len(found)
    return min(problems, 255)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="write ReservoirPlant.fmu and SuperTwistingController.fmu")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help="folder (default: fmus)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_build)

    h = sub.add_parser("history", help="the plant FMU alone under the historical extraction")
    h.add_argument("--step", default="1d", help="communication step, e.g. 6h, 1d (default 1d)")
    h.add_argument("--stop", help="duration from the start of the data (default: to Jan 2023)")
    h.add_argument("--out", default="results/history", help="output folder")
    h.add_argument("--fmus", type=Path, default=DEFAULT_FMU_DIR, help="FMU folder")
    h.add_argument("--quiet", action="store_true", help="no progress bar")
    h.set_defaults(func=cmd_history)

    v = sub.add_parser("validate", help="fmpy validation; exit code = number of problems")
    v.add_argument("fmus", nargs="+", help="FMU files")
    v.set_defaults(func=cmd_validate)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            raise
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
