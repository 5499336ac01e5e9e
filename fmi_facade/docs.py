"""Variable tables of the FMUs as Markdown, for their readmes.

:func:`variable_table_markdown` renders a :class:`~fmi_facade.variables.VariableTable`
with the columns name, causality, variability, type, unit, start, min, max and
description. Each FMU readme holds its table between the markers

    <!-- variables:begin -->
    <!-- variables:end -->

and ``python -m cosim.engine.fmu_docs --update`` (:mod:`cosim.engine.fmu_docs`, which knows the
three FMUs) rewrites those blocks in place; ``tests/test_fmu_docs.py`` checks them.
"""
from __future__ import annotations

import difflib
import re
from itertools import groupby, product

from .variables import Var, VariableTable

BEGIN, END = "<!-- variables:begin -->", "<!-- variables:end -->"
COLUMNS = ("name", "causality", "variability", "type", "unit", "start", "min", "max",
           "description")
GAP = "…"  # stands for the part of a description that varies along a collapsed run
_INDEXED = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<index>\d+(?:,\d+)*)\]$")


# ----- one row per variable, or per collapsed run -----------------------------------------

def _number(x: float | None, type_: str) -> str:
    if x is None:
        return ""
    return str(int(x)) if type_ != "Real" else f"{float(x):.6g}"


def _start(v: Var) -> float | None:
    """The start value the model description declares (none for calculated ones)."""
    return None if v.initial == "calculated" else v.start


def _split(name: str) -> tuple[str, tuple[int, ...]] | None:
    m = _INDEXED.match(name)
    return (m["base"], tuple(int(i) for i in m["index"].split(","))) if m else None


def _key(v: Var):
    """What the elements of a collapsed run must share (description and start may vary)."""
    split = _split(v.name)
    if split is None:
        return (v.name,)
    base, index = split
    return (base, len(index), v.causality, v.variability, v.type, v.unit, v.display_unit,
            v.min, v.max)


def _is_rectangle(indices: list[tuple[int, ...]]) -> bool:
    """The indices are all of [1..n1] x [1..n2] x ... in row-major order."""
    shape = tuple(max(i[d] for i in indices) for d in range(len(indices[0])))
    return indices == list(product(*(range(1, n + 1) for n in shape)))


_TOKENS = re.compile(r"\w+|\s+|[^\w\s]")


def _template(descriptions: list[str]) -> list[str]:
    """The tokens (words, spaces, single punctuation marks) every description shares, in
    order, with :data:`GAP` where they differ."""
    tokens = _TOKENS.findall(descriptions[0])
    for other in descriptions[1:]:
        theirs = _TOKENS.findall(other)
        merged: list[str] = []
        for op, i1, i2, _, _ in difflib.SequenceMatcher(None, tokens, theirs,
                                                        autojunk=False).get_opcodes():
            if op == "equal":
                merged += tokens[i1:i2]
            elif not merged or merged[-1] != GAP:
                merged.append(GAP)
        tokens = merged
    return tokens


def _gap_values(values: list[str]) -> str:
    distinct = list(dict.fromkeys(values))
    if all(v.isdigit() for v in distinct) or len(distinct) > 6:
        return f"{distinct[0]}{GAP}{distinct[-1]}"
    return "{" + ", ".join(distinct) + "}"


def collapse_descriptions(descriptions: list[str]) -> str:
    """One description for a run: the shared text, and at each place where the elements
    differ the values found there, as ``first…last`` (numbers, or more than six
    values) or ``{a, b, c}``."""
    if len(set(descriptions)) == 1:
        return descriptions[0]
    tokens = _template(descriptions)
    pattern = re.compile("".join("(.*?)" if t == GAP else re.escape(t) for t in tokens))
    matches = [pattern.fullmatch(d) for d in descriptions]
    if not all(matches):  # a template built from them always matches; stay honest
        return f"{descriptions[0]} {GAP} {descriptions[-1]}"
    slots = iter([_gap_values(list(values)) for values in zip(*(m.groups() for m in matches))])
    return "".join(next(slots) if t == GAP else t for t in tokens)


def _collapse_starts(starts: list[float | None], type_: str) -> str:
    distinct = sorted(set(starts), key=lambda s: (s is None, s))
    if len(distinct) == 1:
        return _number(distinct[0], type_)
    if None in distinct:
        return "varies"
    if len(distinct) == 2:
        return " or ".join(_number(s, type_) for s in distinct)
    return f"{_number(distinct[0], type_)} to {_number(distinct[-1], type_)}"


def _cell(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*")


def _row(name: str, v: Var, start: str, description: str) -> str:
    unit = "" if v.type != "Real" else v.unit + (f" ({v.display_unit})" if v.display_unit
                                                 else "")
    cells = [f"`{name}`", v.causality, v.variability, v.type, unit, start,
             _number(v.min, v.type), _number(v.max, v.type), _cell(description)]
    return "| " + " | ".join(cells) + " |"


def table_rows(table: VariableTable) -> list[str]:
    """The Markdown body rows, in value-reference order."""
    lines = []
    for _, group in groupby(table.rows, key=_key):
        group = list(group)
        indices = [_split(v.name)[1] for v in group] if _split(group[0].name) else []
        if len(group) == 1 or not _is_rectangle(indices):
            lines += [_row(v.name, v, _number(_start(v), v.type), v.description)
                      for v in group]
            continue
        first, last = group[0], group[-1]
        lines.append(_row(f"{first.name}..{last.name}", first,
                          _collapse_starts([_start(v) for v in group], first.type),
                          collapse_descriptions([v.description for v in group])))
    return lines


def variable_table_markdown(table: VariableTable) -> str:
    """The variables of ``table`` as a Markdown table, in value-reference order.

    Columns: name, causality, variability, type, unit, start, min, max, description.
    ``unit`` is the declared SI unit with the display unit in parentheses, empty for
    Integer variables (the model description gives them none); ``start`` is the start
    value the model description declares (none for outputs, which are calculated).
    Numbers are printed with six significant digits.

    Runs are collapsed. Consecutive variables ``x[1]``, ``x[2]``, ... (or ``x[1,1]`` ...
    ``x[2,29]``, row-major) that share causality, variability, type, unit, display unit,
    min and max, and whose indices fill the whole range from 1, become one row named
    ``x[1]..x[29]`` (or ``x[1,1]..x[2,29]``). Its description keeps the words the
    elements share and shows, where they differ, the values found there
    (:func:`collapse_descriptions`, e.g. ``well W01…W29 in demand row 1…2``); its start
    is the common start, ``a or b`` for two values, or ``lo to hi``. A run with a gap or
    an attribute that differs is listed one row per variable, so nothing is hidden.
    """
    header = "| " + " | ".join(COLUMNS) + " |"
    rule = "|" + "|".join(" --- " for _ in COLUMNS) + "|"
    return "\n".join([header, rule] + table_rows(table)) + "\n"
