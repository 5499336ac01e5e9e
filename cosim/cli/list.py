"""``cosim list``: the built-in scenarios and their descriptions."""
from __future__ import annotations

from pathlib import Path


def cmd_list(args) -> int:
    import tomllib

    from ..scenarios.scenario import DEFAULT_SCENARIO
    from ..scenarios.reader import builtin_scenarios
    builtins = builtin_scenarios()
    width = max(map(len, builtins))
    for name, path in builtins.items():
        # the description alone: loading a scenario meshes its geometry (the shipped
        # files are checked by the tests), and imports scipy and scikit-fem for it
        description = tomllib.loads(Path(path).read_text()).get("description", "")
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:{width}s}  {description}{mark}")
    return 0


def add_to(sub) -> None:
    ls = sub.add_parser("list", help="list the built-in scenarios")
    ls.set_defaults(func=cmd_list)
