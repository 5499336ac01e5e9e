"""``cosim retarget``: built FMUs pointed at another Python, for hosts that are not
Python programs."""
from __future__ import annotations

from pathlib import Path


def cmd_retarget(args) -> int:
    from fmi_facade.build import retarget
    for fmu in args.fmus:
        retarget(fmu, args.python)
        print(f"{fmu}: runs on {args.python} in hosts that are not Python programs")
    return 0


def add_to(sub) -> None:
    rt = sub.add_parser("retarget", help="point built FMUs at another Python for hosts that "
                                         "are not Python programs (resources/python.txt)")
    rt.add_argument("fmus", nargs="+", type=Path, help="FMU files")
    rt.add_argument("--python", required=True, type=Path,
                    help="the interpreter; it must be the build's Python version and import "
                         "numpy, scipy, scikit-fem and pythonfmu")
    rt.set_defaults(func=cmd_retarget)
