"""``cosim resume``: a checkpointed run continued from its last checkpoint."""
from __future__ import annotations

from pathlib import Path

from ..engine.progress import Progress  # light: sys and time only
from .common import fmi_log_option, fmu_options, progress_bar
from .run import report_summary


def cmd_resume(args) -> int:
    from ..engine.fmi_log import check_path, fmi_calls_to
    from ..engine.folder import resume
    from ..results.observers import ProgressObserver
    from ..engine.output_lock import acquire
    if args.fmi_log:
        check_path(args.fmi_log)
    out = Path(args.results)
    if out.is_dir():  # held to the end, over the plots too, as cosim run's
        acquire(out, "")
    progress = Progress(out.name, progress_bar(args))
    with fmi_calls_to(args.fmi_log):
        result = resume(out, [ProgressObserver(progress)], fmus=args.fmus,
                        build=not args.no_build)
    report_summary(result.summary)
    return _plots(args, result, out)


def _plots(args, result, out: Path) -> int:
    if not args.no_plots:
        result.plot(out, processes=2)  # both cores: the figures took as long as the loop
    print(f"results in {out}/")
    return 0


def add_to(sub) -> None:
    rs = sub.add_parser("resume", help="continue a checkpointed run from its last checkpoint")
    rs.add_argument("results", help="output folder of a run started with --checkpoint-every")
    rs.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rs.add_argument("--quiet", action="store_true", help="no progress output")
    fmu_options(rs)  # the user's own FMUs of the run's identity, never the folder's
    fmi_log_option(rs)
    rs.set_defaults(func=cmd_resume)
