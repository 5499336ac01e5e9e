"""``cosim reference``: the built FMUs against their reference results."""
from __future__ import annotations

from pathlib import Path

from .common import DEFAULT_FMU_DIR


def cmd_reference(args) -> int:
    from ..studies import reference
    return reference.main((["--update"] if args.update else [])
                          + (["--scenarios"] if args.scenarios else [])
                          + ["--fmus", str(args.fmus)])


def add_to(sub) -> None:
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
