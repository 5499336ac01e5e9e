"""The sections of a scenario file, one function each, of a :class:`~.reader.Reader`:
``[feedforward]``, ``[sweep]``, the files (``geometry``, ``production``, ``[fmus]``,
``[connections]``), ``outputs``, ``[[demand]]`` and its wells, ``[weights]`` and the
references (``[references.pressure]``, ``[references.seismicity]``). Each checks its
fields and raises the reader's error, which names the file and the field."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from reservoir.production import DEFAULT_PRODUCTION, load_production

from .durations import parse_duration
from .scenario import (
    SWEEP_DEFAULTS,
    TARGETS,
    DemandRow,
    Feedforward,
    PressureReference,
    SeismicityReference,
)

if TYPE_CHECKING:
    from .reader import Reader


def feedforward(r: Reader, plant: dict, required: bool = False) -> Feedforward:
    where = "feedforward"
    table = r.table(where, ("schedule", "block", "u_lower", "u_upper", "q_max",
                            "budget"))
    schedule = r.get(table, "schedule", f"{where}.schedule", str, "none")
    if schedule not in ("none", "optimal"):
        path = (r.path.parent / schedule).resolve()
        if not path.exists():
            raise r.error(f"{where}.schedule", f"expected \"optimal\", \"none\" or a "
                                               f"file or folder, got {schedule!r} (looked "
                                               f"for {path})")
        schedule = str(path)
    if required and schedule == "none":
        raise r.error(f"{where}.schedule", "missing: an open-loop scenario replays a "
                                           "schedule (\"optimal\" or a file)")
    ff = Feedforward(
        schedule=schedule, block=r.duration(table, "block", f"{where}.block", "30d"),
        u_lower=r.get(table, "u_lower", f"{where}.u_lower", float, 2e6),
        u_upper=r.get(table, "u_upper", f"{where}.u_upper", float, 35e6),
        q_max=r.get(table, "q_max", f"{where}.q_max", float, None),
        budget=r.duration(table, "budget", f"{where}.budget", "5min"),
        plant=dict(plant))
    if not ff.u_lower < ff.u_upper:
        raise r.error(f"{where}.u_lower", f"must be below u_upper ({ff.u_upper:g} Pa), "
                                          f"got {ff.u_lower:g}")
    if ff.q_max is not None and not ff.q_max > 0:
        raise r.error(f"{where}.q_max", f"must be positive, got {ff.q_max:g}")
    if not ff.budget > 0 or not ff.block > 0:
        raise r.error(where, "block and budget must be positive")
    return ff


def sweep(r: Reader) -> dict:
    ranges = dict(SWEEP_DEFAULTS)
    table = r.table("sweep", ("ranges",))
    given = table.get("ranges", {})
    if not isinstance(given, dict):
        raise r.error("sweep.ranges", "expected a table of parameter = half-width")
    for name, value in given.items():
        where = f"sweep.ranges.{name}"
        if name not in SWEEP_DEFAULTS:
            raise r.error(where, f"not an uncertain parameter (known: "
                                 f"{', '.join(SWEEP_DEFAULTS)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0 <= value < 1:
            raise r.error(where, f"expected a relative half-width in [0, 1), got "
                                 f"{value!r}")
        ranges[name] = float(value)
    return ranges


def path_field(r: Reader, key: str, shipped: dict[str, Path] | None = None) -> str | None:
    """A file named in the scenario, relative to the scenario file's folder, or by
    one of the ``shipped`` names (a file of this package)."""
    value = r.get(r.data, key, key, str, None)
    if value is None:
        return None
    if shipped and value in shipped:
        return str(shipped[value].resolve())
    path = (r.path.parent / value).resolve()
    if not path.is_file():
        names = f"; or one of the shipped: {', '.join(shipped)}" if shipped else ""
        raise r.error(key, f"no such file {value!r} (looked for {path}){names}")
    return str(path)


def geometry(r: Reader) -> str | None:
    """The geometry file, read and meshed (level 0) now: its errors, the mesh's
    included, then name this field and the entry."""
    from reservoir.geometry import shipped_geometries
    path = path_field(r, "geometry", shipped_geometries())
    if path is not None:
        from reservoir.geometry import load_geometry
        from reservoir.mesh import build_mesh
        try:
            geometry = load_geometry(path)
        except ValueError as exc:
            raise r.error("geometry", str(exc)) from None
        try:
            build_mesh(geometry)
        except ValueError as exc:  # the mesh's checks know no file
            raise r.error("geometry", f"{path}: {exc}") from None
    return path


def outputs(r: Reader, d: dict) -> tuple[str, ...]:
    """``outputs = ["plant.y_u*", ...]``: the recorded columns (:mod:`cosim.results.outputs`)."""
    patterns = r.get(d, "outputs", "outputs", list, [])
    bad = [p for p in patterns if not isinstance(p, str) or not p]
    if bad:
        raise r.error("outputs", f"expected names or glob patterns, got {bad[0]!r}")
    return tuple(patterns)


def fmus(r: Reader) -> dict:
    """``[fmus]``: ``plant`` and ``controller``, each the path of an FMU (relative to
    the scenario's folder) to run in place of ours, or ``"builtin"``, ours (built
    for the scenario's geometry), as without the key."""
    table, out = r.table("fmus", ("plant", "controller")), {}
    for key, value in table.items():
        if not isinstance(value, str):
            raise r.error(f"fmus.{key}", f"expected the path of an .fmu file or "
                                         f"\"builtin\", got {value!r}")
        if value == "builtin":
            continue
        path = (r.path.parent / value).resolve()
        if not path.is_file():
            raise r.error(f"fmus.{key}", f"no such file {value!r} (looked for {path})")
        out[key] = str(path)
    return out


def connections(r: Reader) -> dict:
    """``[connections]``: ``"controller.Q[1]" = "u[1]"``, our port name to the
    variable of the FMU that takes its place."""
    table, out = r.table("connections"), {}
    for key, value in table.items():
        section, dot, name = key.partition(".")
        if section not in ("plant", "controller") or not dot or not name:
            raise r.error(f"connections.{key}", "expected plant.PORT or "
                                                "controller.PORT, our port's name")
        if not isinstance(value, str) or not value:
            raise r.error(f"connections.{key}", f"expected the name of that FMU's "
                                                f"variable, got {value!r}")
        out[key] = value
    return out


def production(r: Reader) -> str | None:
    """The production file, read now so that its errors name this field."""
    path = path_field(r, "production")
    try:
        r.production_data = load_production(path or DEFAULT_PRODUCTION)
    except ValueError as exc:
        raise r.error("production", str(exc)) from None
    return path


def demand_rows(r: Reader) -> tuple[DemandRow, ...]:
    rows = r.data.get("demand", [])
    if not isinstance(rows, list):
        raise r.error("demand", "expected an array of tables ([[demand]])")
    out = []
    for i, row in enumerate(rows, start=1):
        where = f"demand[{i}]"
        if not isinstance(row, dict):
            raise r.error(where, "expected a table")
        r.only(row, where, ("signal", "scale", "wells", "value", "times", "values"))
        signal = r.get(row, "signal", f"{where}.signal", str,
                       choices=("history", "constant", "series"))
        times, values = series(r, row, where, scalar=True) if signal == "series" \
            else ((), ())
        out.append(DemandRow(
            signal=signal, scale=r.get(row, "scale", f"{where}.scale", float, 1.0),
            wells=wells(r, row.get("wells", "all"), f"{where}.wells"),
            value=r.get(row, "value", f"{where}.value", float, 0.0),
            times=times, values=values))
    return tuple(out)


def wells(r: Reader, spec, where: str) -> tuple[int, ...]:
    if spec == "all":
        return ()
    if isinstance(spec, str):
        try:
            first, last = (int(x) for x in spec.split("-"))
        except ValueError:
            raise r.error(where, f"expected \"all\", \"first-last\" or a list of well "
                                 f"numbers, got {spec!r}") from None
        spec = list(range(first, last + 1))
    if not isinstance(spec, list) or not spec or not all(
            isinstance(j, int) and not isinstance(j, bool) for j in spec):
        raise r.error(where, f"expected \"all\", \"first-last\" or a list of well "
                             f"numbers, got {spec!r}")
    if len(set(spec)) != len(spec):
        raise r.error(where, "a well is listed twice")
    return tuple(j - 1 for j in spec)


def weights(r: Reader) -> dict:
    w = r.table("weights", ("method", "values"))
    method = r.get(w, "method", "weights.method", str, "optimised",
                   ("optimised", "ones", "given"))
    values = ()
    if method == "given":
        raw = r.get(w, "values", "weights.values", list)
        try:
            values = tuple(tuple(float(x) for x in row) for row in raw)
        except (TypeError, ValueError):
            raise r.error("weights.values", "expected one list of numbers per demand "
                                            "row") from None
        if not all(math.isfinite(x) for x in _flat(values)):
            raise r.error("weights.values", "must be finite")
    return {"weights": method, "weight_values": values}


def series(r: Reader, table: dict, where: str, scalar: bool):
    times = r.get(table, "times", f"{where}.times", list)
    values = r.get(table, "values", f"{where}.values", list)
    try:
        t = tuple(parse_duration(x) if isinstance(x, str) else float(x) for x in times)
        v = tuple(float(x) for x in values) if scalar else \
            tuple(tuple(float(y) for y in x) for x in values)
    except (TypeError, ValueError) as exc:
        raise r.error(where, f"times and values must be numbers or durations ({exc})") \
            from None
    if not all(math.isfinite(x) for x in t + tuple(_flat(v))):
        raise r.error(where, "times and values must be finite")
    if len(t) != len(v) or not t:
        raise r.error(where, f"times and values must have the same non-zero length, "
                             f"got {len(t)} and {len(v)}")
    if any(b <= a for a, b in zip(t, t[1:])):
        raise r.error(f"{where}.times", "must increase strictly")
    return t, v


def pressure(r: Reader, table: dict) -> PressureReference:
    where = "references.pressure"
    if not isinstance(table, dict):
        raise r.error(where, "expected a table")
    r.only(table, where, ("profile", "duration", "target", "steepness", "value",
                          "times", "values", "smoothing"))
    profile = r.get(table, "profile", f"{where}.profile", str, "sigmoid",
                    ("sigmoid", "constant", "series", "demand-mean", "feedforward"))
    target = r.get(table, "target", f"{where}.target", (str, float), "mass-balance")
    if isinstance(target, str) and target not in TARGETS:
        raise r.error(f"{where}.target", f"expected one of {', '.join(TARGETS)} or a "
                                         f"pressure in Pa, got {target!r}")
    times, values = series(r, table, where, scalar=False) if profile == "series" \
        else ((), ())
    return PressureReference(
        profile=profile, duration=r.duration(table, "duration", f"{where}.duration",
                                             "15y"),
        target=target, steepness=r.get(table, "steepness", f"{where}.steepness",
                                       float, 10.0),
        value=r.get(table, "value", f"{where}.value", float, 0.0),
        times=times, values=values,
        smoothing=r.duration(table, "smoothing", f"{where}.smoothing", "1y"))


def seismicity(r: Reader, table: dict) -> SeismicityReference:
    where = "references.seismicity"
    if not isinstance(table, dict):
        raise r.error(where, "expected a table")
    r.only(table, where, ("profile", "value", "times", "values"))
    profile = r.get(table, "profile", f"{where}.profile", str, "constant",
                    ("constant", "series", "feedforward"))
    value = r.get(table, "value", f"{where}.value", (str, float), "background")
    if isinstance(value, str) and value != "background":
        raise r.error(f"{where}.value", f"expected \"background\" or a rate in "
                                        f"events/s, got {value!r}")
    times, values = series(r, table, where, scalar=True) if profile == "series" \
        else ((), ())
    return SeismicityReference(profile=profile, value=value, times=times, values=values)


def _flat(values):
    for v in values:
        yield from (_flat(v) if isinstance(v, tuple) else (v,))
