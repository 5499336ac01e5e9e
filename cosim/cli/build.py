"""``cosim build``: the plant and controller FMUs, the ones a user drops into a tool."""
from __future__ import annotations

from pathlib import Path

from .common import DEFAULT_FMU_DIR, say


def cmd_build(args) -> int:
    # The plant and the controller: the FMUs a user drops into a tool. ScenarioSignals is
    # only meaningful with a scenario's table, so `cosim ssp` builds it into the SSP.
    from ..engine.fmus import CLOSED_LOOP, build_fmus
    for path in build_fmus(args.out, force=args.force, names=CLOSED_LOOP, announce=say):
        print(path)
    return 0


def add_to(sub) -> None:
    b = sub.add_parser("build", help="write ReservoirPlant.fmu and SuperTwistingController.fmu "
                                     "(cosim ssp builds ScenarioSignals.fmu)")
    b.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR, help="folder (default: fmus)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_build)
