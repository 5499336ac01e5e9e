"""``cosim info``: an FMU's variables (any FMI 2.0 FMU) and, for ours, its identity,
stepping path and interpreter."""
from __future__ import annotations

from pathlib import Path

from .common import fmu_options, say


def cmd_info(args) -> int:
    from ..engine.fmu_info import info
    path = Path(args.fmu)
    if args.fmu in ("plant", "controller") and not path.exists():
        from ..engine.fmus import locate_fmus
        plant, controller = locate_fmus(args.fmus, not args.no_build, announce=say)
        path = plant if args.fmu == "plant" else controller
    print(info(path, args.patterns, probe=not args.no_probe))
    return 0


def add_to(sub) -> None:
    inf = sub.add_parser("info", help="list an FMU's variables (any FMI 2.0 FMU) and, for "
                                      "ours, its identity, stepping path and interpreter")
    inf.add_argument("fmu", help="an .fmu file, or plant / controller: ours (built if stale)")
    inf.add_argument("patterns", nargs="*", metavar="PATTERN",
                     help="only the variables matching these glob patterns, e.g. 'K1*' y_u*")
    inf.add_argument("--no-probe", action="store_true",
                     help="do not step the FMU once to read its stepping path, nor probe "
                          "the interpreters its C layer would try outside a Python host")
    fmu_options(inf)
    inf.set_defaults(func=cmd_info)
