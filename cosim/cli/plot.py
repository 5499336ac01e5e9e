"""``cosim plot``: the figures of a results or sweep folder, drawn again."""
from __future__ import annotations

from pathlib import Path


def cmd_plot(args) -> int:
    folder = Path(args.results)
    from ..studies.sweep import HEADER
    if (folder / HEADER).is_file():  # a sweep's folder
        if args.map:
            raise ValueError(f"{folder} is a sweep: map its samples' runs one at a time "
                             f"(cosim run ... then cosim plot --map FOLDER)")
        from ..studies.sweep import replot
        paths = replot(folder)
    elif args.map:
        from ..results.result import Result
        paths = [Result.load(folder).plot_map(folder / "map.png")]
    else:
        from ..results.result import Result
        paths = Result.load(folder).plot(folder)
    for path in paths:
        print(path)
    return 0


def add_to(sub) -> None:
    pl = sub.add_parser("plot", help="redraw the plots of a results folder")
    pl.add_argument("results", help="folder written by cosim run")
    pl.add_argument("--map", action="store_true",
                    help="draw map.png instead: the regions, wells and mesh, and where the "
                         "run's events fell against the fitted density d(x)")
    pl.set_defaults(func=cmd_plot)
