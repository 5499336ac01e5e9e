"""``cosim info FMU``: what an FMU declares, and for ours how it steps.

Any FMI 2.0 FMU: its model, FMI type, platforms, generation tool, default experiment,
and one row per variable (name, causality, variability, type, unit, start, min, max,
description), optionally only those matching glob patterns. One of our FMUs also
carries its identity (the digest of the sources it was built from, with its C layer),
the stepping path its binary offers (:func:`fmi_facade.build.stepping_path`) and, from
a two-step probe through fmpy in this interpreter, the one it took: the account its
layer logs at fmi2Terminate (whether each fmi2DoStep ran in C or in Python); and the
interpreter it runs on: in a Python host the running one, elsewhere the first that
qualifies of the candidates its C layer's own search lists with this PATH
(:func:`layer_search`), each with its verdict.
"""
from __future__ import annotations

import fnmatch
import os
import re
import sys
import zipfile
from pathlib import Path
from typing import NamedTuple

COLUMNS = ("name", "causality", "variability", "type", "unit", "start", "min", "max",
           "description")


def variable_rows(description, patterns=()) -> list[tuple[str, ...]]:
    """One row of :data:`COLUMNS` per variable (those matching any of ``patterns``)."""
    from ..results.outputs import literal_indices  # as --outputs: K1[1] names K1[1]
    patterns = [literal_indices(p) for p in patterns]
    rows = []
    for v in description.modelVariables:
        if patterns and not any(fnmatch.fnmatchcase(v.name, p) for p in patterns):
            continue
        rows.append(tuple("" if x is None else str(x) for x in (
            v.name, v.causality, v.variability, v.type, v.unit, v.start, v.min, v.max,
            v.description)))
    return rows


def platforms(path: Path) -> list[str]:
    with zipfile.ZipFile(path) as z:
        return sorted({n.split("/")[1] for n in z.namelist()
                       if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})


def stepping_path(path: Path, description) -> str | None:
    """The layer's account after one step from the default experiment's start (our FMUs
    log it at fmi2Terminate), or None for an FMU that logs none."""
    from .fmu_instance import FmuInstance
    experiment = description.defaultExperiment
    start = float(experiment.startTime or 0.0) if experiment else 0.0
    step = float(experiment.stepSize or 1.0) if experiment and experiment.stepSize else 1.0
    f = FmuInstance(path, "info")
    try:
        f.setup(start)
        f.enter_initialization()
        f.exit_initialization()
        # two steps: the plant's first step of a size is Python's (it factorises the
        # system for that size, plant_fmu/kernel.py), so one step would say nothing
        f.step(start, step)
        f.step(start + step, step)
    finally:
        f.close()
    for message in f.messages:
        found = re.search(r"stepping path (.+?): (\d+) of (\d+) steps ran in C", message)
        if found:
            return f"{found.group(1)} (a probe of two steps: {found.group(2)} of " \
                   f"{found.group(3)} in C)"
    return None


class Search(NamedTuple):
    """The C layer's search for a Python outside a Python host, as it runs with this
    process's PATH: (label, path, verdict) per candidate in the order it tries them
    (label ``build``, ``python`` or ``PATH``), and the index of the one it would start
    (None if none qualifies: fmi2Instantiate would fail)."""
    candidates: list[tuple[str, str, str]]
    picked: int | None


#: the layer's text for 16 candidates of at most 2 * PATH_MAX + 32 bytes each, and more
_SEARCH_TEXT = 1 << 18


def layer_search(path: str | Path, identifier: str) -> Search | str:
    """The interpreter search of the FMU's C layer for this platform (the header of
    fmi_facade/native/cosim_fmi2.c, point 3), from the layer itself: the FMU extracted to
    a temporary folder, its binary loaded with ctypes (RTLD_LOCAL; it links no libpython,
    so loading it starts no Python) and its ``cosim_python_search`` called with the
    extracted resources. Each candidate is probed in a child process, as fmi2Instantiate
    does, after the picked one too; one another user could replace is not run. PATH is
    this process's (``os.environ``: CPython passes its changes to the C library). A
    sentence instead when the FMU has no such layer or its layer predates the function."""
    import ctypes
    import tempfile

    import fmpy
    layer = f"binaries/{fmpy.platform}/{identifier}.so"
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        if layer not in names or f"binaries/{fmpy.platform}/{identifier}_pythonfmu.so" \
                not in names:
            return f"none (this FMU has no C layer for {fmpy.platform}: it loads in a Python " \
                   f"host only)"
        with tempfile.TemporaryDirectory(prefix="cosim_info_") as tmp:
            z.extractall(tmp, [n for n in names if n == layer or n.startswith("resources/")])
            try:
                lib = ctypes.CDLL(str(Path(tmp) / layer), mode=os.RTLD_LOCAL)
            except OSError as exc:
                return f"not listed (its C layer does not load here: {exc})"
            try:
                search = lib.cosim_python_search
            except AttributeError:
                return "not listed (its C layer predates cosim_python_search; rebuild the " \
                       "FMU to see its search)"
            search.restype = ctypes.c_int
            search.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
            text = ctypes.create_string_buffer(_SEARCH_TEXT)
            picked = search(os.fsencode(Path(tmp) / "resources"), text, len(text))
    if picked == -2:
        return "not listed (its C layer ran out of memory)"
    # label, path, verdict[, picked]: a path with a tab or a newline shifts the columns
    rows = [tuple((line.split("\t") + ["", ""])[:3])
            for line in os.fsdecode(text.value).split("\n") if line]
    return Search(rows, picked if picked >= 0 else None)


def interpreter_lines(path: Path, identifier: str, search: bool = True) -> list[str]:
    """The ``interpreter`` section of :func:`info`."""
    here = f"{sys.executable} {sys.version_info[0]}.{sys.version_info[1]}"
    lines = [f"  interpreter    in a Python host (fmpy, cosim run): the running one, {here}"]
    pad = " " * 17
    if not search:
        return lines + [f"{pad}elsewhere: not searched (--no-probe; the search runs each "
                        f"candidate in a child process)"]
    found = layer_search(path, identifier)
    if isinstance(found, str):
        return lines + [f"{pad}elsewhere: {found}"]
    where = "this PATH" if "PATH" in os.environ else "no PATH: the C library's default"
    lines.append(f"{pad}elsewhere, the first that qualifies of ({where}):")
    if not found.candidates:
        return lines + [f"{pad}  none: resources/python.txt names none and no python3 is "
                        f"on PATH; fmi2Instantiate would fail"]
    width = max(len(p) for _, p, _ in found.candidates)
    for i, (label, exe, verdict) in enumerate(found.candidates):
        mark = "  <- picked" if i == found.picked else ""
        lines.append(f"{pad}  {label:<7} {exe:<{width}}  {verdict}{mark}")
    if found.picked is None:
        lines.append(f"{pad}  none qualifies: fmi2Instantiate would fail (cosim retarget "
                     f"FMU --python /path/to/python3 names one)")
    return lines


def info(path: str | Path, patterns=(), probe: bool = True) -> str:
    import fmpy
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such FMU")
    try:
        md = fmpy.read_model_description(str(path))
    except Exception as exc:  # fmpy raises several kinds for a file that is no FMU
        raise ValueError(f"{path}: not an FMU ({exc})") from None
    kinds = [k for k, on in (("Co-Simulation", md.coSimulation),
                             ("Model Exchange", md.modelExchange)) if on]
    identifier = (md.coSimulation or md.modelExchange).modelIdentifier
    lines = [f"{path}",
             f"  model          {md.modelName} ({identifier}), FMI {md.fmiVersion}, "
             f"{' and '.join(kinds)}",
             f"  description    {md.description or '-'}",
             f"  generated by   {md.generationTool or '-'}",
             f"  platforms      {', '.join(platforms(path)) or '-'}"]
    e = md.defaultExperiment
    if e:
        lines.append(f"  experiment     start {e.startTime}, stop {e.stopTime}, step "
                     f"{e.stepSize} s")
    ours = _our_name(identifier)
    if ours:
        from .fmus import fmu_identity
        lines.append(f"  identity       {fmu_identity(path, ours)}")
        from fmi_facade.build import stepping_path as built_path
        lines.append(f"  stepping path  {built_path(path)}")
        if probe and md.coSimulation and md.fmiVersion == "2.0":
            lines.append(f"  probe          {stepping_path(path, md) or 'not logged'}")
        lines += interpreter_lines(path, identifier, probe)
    rows = variable_rows(md, patterns)
    counts = {}
    for v in md.modelVariables:
        counts[v.causality] = counts.get(v.causality, 0) + 1
    lines.append(f"  variables      {len(md.modelVariables)} ("
                 + ", ".join(f"{n} {c}" for c, n in sorted(counts.items())) + ")"
                 + (f"; {len(rows)} match {' '.join(patterns)}" if patterns else ""))
    widths = [max([len(c)] + [len(r[i]) for r in rows]) for i, c in enumerate(COLUMNS[:-1])]
    table = [COLUMNS] + rows
    lines += ["", *("  ".join(cell.ljust(w) for cell, w in zip(row[:-1], widths)) + "  "
                    + row[-1] for row in table)]
    return "\n".join(line.rstrip() for line in lines)


def _our_name(identifier: str) -> str | None:
    """``ReservoirPlant`` or ``SuperTwistingController`` for one of ours (also built for
    another geometry, ``NAME_<digest>``), else None."""
    from .fmus import CLOSED_LOOP
    for name in CLOSED_LOOP:
        if identifier == name or identifier.startswith(name + "_"):
            return name
    return None
