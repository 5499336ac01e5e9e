"""``cosim convergence``: mesh convergence of the fields (the paper's fig:convergence)."""
from __future__ import annotations

from .common import levels, load, scenario_options


def cmd_convergence(args) -> int:
    from ..studies.convergence import mesh_convergence
    scenario = load(args)
    _, table = mesh_convergence(scenario, levels(args.levels),
                                progress=None if args.quiet else print)
    print(table)
    return 0


def add_to(sub) -> None:
    c = sub.add_parser("convergence", help="mesh convergence of ||u||_L2 and ||sigma||_L2 "
                                           "(paper fig:convergence), in-process")
    scenario_options(c)
    c.add_argument("--levels", default="0-3", help="refinement levels, e.g. 0-3 or 0,1,2")
    c.set_defaults(func=cmd_convergence)
