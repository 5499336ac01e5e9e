"""TOML parse errors in words that quote none of the file.

A file named in a scenario may be any file the user can read (``geometry =
"/etc/shadow"``); an error about it is printed, logged and pasted into bug reports, so
it says where the file stops being TOML, never what is there. tomllib's messages quote
the file in a few cases (a key declared twice, an invalid character): those are cut to
their fixed words.
"""
from __future__ import annotations

import re
import tomllib

# tomllib 3.11's messages that end with text taken from the file, and what they say
_QUOTING = {"Found invalid character": "Found an invalid character",
            "Illegal character": "Illegal character",
            "Cannot declare": "Cannot declare a table twice",
            "Cannot mutate immutable namespace": "Cannot change an inline table or array",
            "Cannot redefine namespace": "Cannot redefine a table",
            "Duplicate inline table key": "Duplicate inline table key"}
_WHERE = re.compile(r"\s*\((at line \d+, column \d+|at end of document)\)\s*$")


def describe(exc: tomllib.TOMLDecodeError) -> str:
    """``exc``'s reason and position, e.g. "Invalid statement (at line 1, column 5)"."""
    text = str(exc)
    where = _WHERE.search(text)
    reason = text[:where.start()] if where else text
    for prefix, words in _QUOTING.items():
        if reason.startswith(prefix):
            reason = words
    return f"{reason} ({where.group(1)})" if where else reason
