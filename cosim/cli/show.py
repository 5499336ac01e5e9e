"""``cosim show``: a built-in scenario's TOML, to copy and edit."""
from __future__ import annotations

import sys


def cmd_show(args) -> int:
    sys.stdout.write(builtin_text(args.name))
    return 0


def builtin_text(name: str) -> str:
    """The TOML of the built-in scenario ``name``; an unknown name is refused with the
    closest and the list."""
    from ..scenarios.reader import builtin_scenarios
    builtins = builtin_scenarios()
    if name not in builtins:
        import difflib
        close = difflib.get_close_matches(name, list(builtins), n=1)
        hint = f"did you mean {close[0]}? " if close else ""
        raise ValueError(f"{name!r} is not a built-in scenario; {hint}(cosim list "
                         f"names them: {', '.join(builtins)})")
    return builtins[name].read_text()


def add_to(sub) -> None:
    sh = sub.add_parser("show", help="print a built-in scenario's TOML (to copy and edit)")
    sh.add_argument("name", help="a name from cosim list")
    sh.set_defaults(func=cmd_show)
