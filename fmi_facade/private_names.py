"""The FMU's Python code under a package name of its own.

pythonfmu puts an FMU's ``resources/`` first on ``sys.path`` of the process that loads it.
Shipped there under their own names, the FMU's copies of ``reservoir``, ``fmi_facade``
and ``pythonfmu`` shadowed the host's installed packages for the rest of the process (a
Python host that imported ``cosim`` after loading an FMU got the FMU's trimmed copies),
and a host that had imported its own ``reservoir`` first made the FMU run that one. So
an FMU ships its packages as subpackages of one private package, ``resources/<private>/``,
and its code's absolute imports of them are rewritten to that name at build time. Only
the statements change; line numbers stay, so tracebacks point at the sources' lines.
"""
from __future__ import annotations

import ast
import re


def private_name(identifier: str, fingerprint: str) -> str:
    """One name per FMU build: two FMUs in one process never share their modules, and two
    instances of one FMU do (their code is the same)."""
    return f"_cosim_{re.sub(r'[^0-9A-Za-z_]', '_', identifier)}_{fingerprint[:12]}"


def rewrite_imports(source: str, tops: set[str], prefix: str) -> str:
    """``source`` with every absolute import of a package in ``tops`` made one of
    ``prefix.<package>``, binding the same names as before."""
    tree = ast.parse(source)
    edits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and _top(node.module) in tops:
            names = ", ".join(a.name + (f" as {a.asname}" if a.asname else "")
                              for a in node.names)
            edits.append((node, f"from {prefix}.{node.module} import {names}"))
        elif isinstance(node, ast.Import) and any(_top(a.name) in tops for a in node.names):
            edits.append((node, "; ".join(_import(a, tops, prefix) for a in node.names)))
    if not edits:
        return source
    # ast's columns count UTF-8 bytes
    lines = [line.encode() for line in source.splitlines(keepends=True)]
    # from the end, so that earlier positions stay valid
    for node, text in sorted(edits, key=lambda e: (e[0].lineno, e[0].col_offset),
                             reverse=True):
        first, last = node.lineno - 1, node.end_lineno - 1
        head, tail = lines[first][:node.col_offset], lines[last][node.end_col_offset:]
        # a statement over several lines keeps its line count
        lines[first:last + 1] = [head + text.encode() + b"\n" * (last - first) + tail]
    return b"".join(lines).decode()


def _top(module: str | None) -> str:
    return (module or "").split(".")[0]


def _import(alias: ast.alias, tops: set[str], prefix: str) -> str:
    """``import a.b`` binds ``a``; ``import a.b as c`` binds ``c``: the same under the
    prefix."""
    name = alias.name
    if _top(name) not in tops:
        return f"import {name}" + (f" as {alias.asname}" if alias.asname else "")
    if alias.asname:
        return f"import {prefix}.{name} as {alias.asname}"
    top = _top(name)
    loaded = f"import {prefix}.{name}; " if name != top else ""
    return f"{loaded}from {prefix} import {top}"
