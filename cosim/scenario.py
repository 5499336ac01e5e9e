"""Scenarios: user-editable TOML files that say what to run, read into a checked
:class:`Scenario`.

Built-in scenarios live in ``cosim/scenarios`` (``cosim list``). A scenario is named by
its built-in name or by the path of a TOML file. Every mistake is a
:class:`ScenarioError` naming the file and the field, e.g.
``my.toml: demand[2].wells: well 31 does not exist (the geometry has 29)``.

Times: ``start`` is a TOML date on the production data's calendar (decimal years of
365.25 days, 1 January 1963 = 0 s; a month is 1/12 year). Durations are strings such
as ``"1d"``, ``"6h"`` or ``"31y"`` (:mod:`cosim.durations`). FMU parameter overrides in
``[plant]`` and ``[controller]`` use the FMU's variable names and units (SI).
"""
from __future__ import annotations

import datetime as dt
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from reservoir.production import DEFAULT_PRODUCTION, date_to_seconds, load_production
from reservoir.toml_text import describe

from .durations import parse_duration

BUILTIN_DIR = Path(__file__).parent / "scenarios"
DEFAULT_SCENARIO = "scenario-1"
ORDERINGS = ("gauss-seidel", "jacobi")
#: the uncertain plant parameters of Assumption 3 that ``cosim sweep`` draws, and their
#: default relative half-widths
SWEEP_DEFAULTS = {"diffusivity": 0.3, "compressibility": 0.3, "gamma1_max": 0.3,
                  "gamma2": 0.3, "background_rate": 0.3, "density_width_scale": 0.3}
TARGETS = ("mass-balance", "initial-mean")
KINDS = ("closed-loop", "open-loop", "history")
#: the seismicity state at the scenario's start (``[seismicity] start``): ``background``,
#: R = R* everywhere with the spun-up pressure (the paper's reading: the catalogue and
#: the paper's R* t start in December 1991), or ``history``, the SR field spun up from
#: 1963 with the pressure. A history scenario's clock starts in December 1991.
SEISMICITY_STARTS = ("background", "history")
#: the most communication steps a run (and its spin-up) may have: a run holds about
#: 1.5 kB per step (31 years at a 1-hour step are 271 575 steps). Beyond it numpy's
#: allocation failed with "Unable to allocate 272. GiB", naming neither step nor stop.
MAX_STEPS = 1_000_000
#: how far the last communication point may lie beyond the duration, as a share of it. A
#: run covers whole steps of H: "31y" at H = 1 d ends 0.25 d (2e-5) late, "1y" 0.75 d
#: (2e-3), "1mo" 0.56 d (1.8e-2); a step of 10 years made the 31-year run 40 years long
#: (0.29), 7 years 35 (0.13). Every calendar duration at the built-in steps passes
GRID_OVERSHOOT = 0.05
#: the longest scenario name: it names the folder results/NAME[-sweep...]
MAX_NAME = 100


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file and the field."""


@dataclass(frozen=True)
class DemandRow:
    """One row r of W Q = D: D_r(t) = scale * signal(t), met by the wells of ``wells``."""

    signal: str  # "history" | "constant" | "series"
    scale: float = 1.0
    wells: tuple[int, ...] = ()  # 0-based; empty = all wells
    value: float = 0.0  # m^3/s, for "constant"
    times: tuple[float, ...] = ()  # s since start, for "series"
    values: tuple[float, ...] = ()  # m^3/s, for "series"


@dataclass(frozen=True)
class PressureReference:
    profile: str = "sigmoid"  # "sigmoid" | "constant" | "series"
    duration: float = 15 * 365.25 * 86400.0
    target: str | float = "mass-balance"  # a TARGETS entry or a pressure [Pa]
    steepness: float = 10.0
    value: float = 0.0  # Pa, for "constant"
    times: tuple[float, ...] = ()
    values: tuple[tuple[float, ...], ...] = ()  # (len(times), m_u) Pa, for "series"
    smoothing: float = 365.25 * 86400.0  # s, the window of "demand-mean"


@dataclass(frozen=True)
class SeismicityReference:
    profile: str = "constant"  # "constant" | "series"
    value: str | float = "background"  # "background" (the plant's R*) or events/s
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()


@dataclass(frozen=True)
class Feedforward:
    """``[feedforward]``: a well schedule Q_ff that the controller adds to its command
    (closed loop) or that the plant replays alone (``kind = "open-loop"``); see
    :mod:`cosim.feedforward`."""

    #: "none", "optimal" (``cosim optimise`` on the nominal plant, computed on first use
    #: and cached), or the path of a ``cosim optimise`` folder or of a schedule CSV
    schedule: str = "none"
    block: float = 30 * 86400.0  # s, the optimal schedule's blocks
    u_lower: float = 2e6  # Pa: the design's pressure limits, a margin inside the plant's
    u_upper: float = 35e6
    q_max: float | None = None  # m^3/s, the design's well-rate limit (None: none)
    budget: float = 300.0  # s of optimisation
    #: the plant the schedule is designed on: the file's [plant] table, whatever
    #: ``--set`` or a sweep changes later (the nominal model)
    plant: dict = field(default_factory=dict)

    @property
    def on(self) -> bool:
        return self.schedule != "none"

    def block_steps(self, step: float) -> int:
        """The blocks in communication steps of ``step`` seconds (at least one)."""
        return max(1, int(round(self.block / step)))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    source: str  # file it was read from
    kind: str  # "closed-loop" | "open-loop" | "history"
    start_date: dt.date
    duration: float  # s
    step: float  # s
    ordering: str = "gauss-seidel"
    record_every: int = 1
    transient: float = 365.25 * 86400.0
    spin_up: bool = True
    spin_up_step: float = 86400.0
    #: a SEISMICITY_STARTS entry
    seismicity_start: str = "background"
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    demand: tuple[DemandRow, ...] = ()
    weights: str = "optimised"  # "optimised" | "ones" | "given"
    weight_values: tuple[tuple[float, ...], ...] = ()
    pressure: PressureReference = PressureReference()
    seismicity: SeismicityReference = SeismicityReference()
    #: the geometry file the scenario is written for (None: the installed one)
    geometry: str | None = None
    #: the production file of the history signal and the spin-up (None: the packaged one)
    production: str | None = None
    #: ``cosim sweep``: relative half-width of the uniform range of each uncertain plant
    #: parameter around its value (0.3: from 0.7 to 1.3 times it)
    sweep: dict = field(default_factory=lambda: dict(SWEEP_DEFAULTS))
    #: (``plant.NAME``, where it was set) for each FMU parameter set outside the file,
    #: e.g. ("plant.diffusivity", "--set"): errors then name what the user typed
    overridden: tuple[tuple[str, str], ...] = ()
    feedforward: Feedforward = Feedforward()
    #: ``[fmus]``: another plant or controller FMU than ours (absolute paths; a key
    #: absent: ours), :mod:`cosim.foreign`
    fmus: dict = field(default_factory=dict)
    #: ``[connections]``: our port name -> that FMU's variable, where they differ
    connections: dict = field(default_factory=dict)
    #: the recorded columns: names or glob patterns (:mod:`cosim.outputs`); (): all but
    #: the unused demand rows
    outputs: tuple[str, ...] = ()

    def origin(self, key: str) -> str:
        """Where the parameter ``key`` (``plant.NAME``) comes from, for an error message:
        ``--set plant.NAME=VALUE`` or ``FILE: plant.NAME``."""
        section, _, name = key.partition(".")
        for k, where in self.overridden:
            if k == key:
                value = getattr(self, section).get(name)
                typed = ",".join(map(repr, value)) if isinstance(value, tuple) else repr(value)
                return f"{where} {key}={typed}"
        return f"{self.source}: {key}"

    @property
    def start(self) -> float:
        """Start time on the FMUs' clock [s since 1 January 1963]."""
        d = self.start_date
        return date_to_seconds(d.year, d.month) + (d.day - 1) * 86400.0

    @property
    def n_steps(self) -> int:
        """Steps of exactly H that cover the duration: t_n = t0 + n H >= t0 + duration."""
        return max(1, math.ceil(self.duration / self.step - 1e-9))

    @property
    def overshoot(self) -> float:
        """How far [s] the last communication point t_n lies beyond the duration."""
        return self.n_steps * self.step - self.duration

    def with_options(self, step: float | None = None, duration: float | None = None,
                     ordering: str | None = None, record_every: int | None = None,
                     overrides: dict[str, dict] | None = None,
                     origin: str = "--set", outputs=None) -> "Scenario":
        """The command line's overrides, checked like the file's fields; ``origin`` names
        where the parameter overrides were typed (``--set``, ``set=``) in errors."""
        changes = {k: v for k, v in (("step", step), ("duration", duration),
                                     ("ordering", ordering), ("record_every", record_every))
                   if v is not None}
        if outputs is not None:
            if isinstance(outputs, str) or not all(isinstance(p, str) and p
                                                   for p in outputs):
                raise ScenarioError(f"outputs: expected a list of names or glob patterns, "
                                    f"got {_shown(outputs)}")
            changes["outputs"] = tuple(outputs)
        marked = dict(self.overridden)
        for section, values in _checked_overrides(overrides, origin).items():
            changes[section] = {**getattr(self, section), **values}
            marked.update({f"{section}.{name}": origin for name in values})
        new = replace(self, **changes, overridden=tuple(marked.items()))
        _check_run_fields(new, "command line" if origin.startswith("--") else "simulate()")
        return new


    def to_json(self) -> dict:
        """Every field, as JSON values (:func:`scenario_from_json` inverts it exactly)."""
        d = asdict(self)
        d["start_date"] = self.start_date.isoformat()
        return d


def _checked_overrides(overrides, origin: str) -> dict[str, dict]:
    """``{"plant": {NAME: value}, "controller": {...}}`` with every value a finite
    number or a list of them (:func:`parameter_value`)."""
    if overrides is None:
        return {}
    if not isinstance(overrides, dict):
        raise ScenarioError(f"{origin}: expected a mapping of parameter overrides, got "
                            f"{type(overrides).__name__}")
    out = {}
    for section, values in overrides.items():
        if section not in ("plant", "controller") or not isinstance(values, dict):
            raise ScenarioError(f"{origin}: {section!r}: expected plant or controller "
                                f"parameters (plant.NAME=VALUE)")
        out[section] = {}
        for name, value in values.items():
            number = parameter_value(value, keep_int=True)
            if number is None:
                raise ScenarioError(f"{origin} {section}.{name}={_shown(value)}: expected a "
                                    f"finite number or a list of them")
            out[section][str(name)] = number
    return out


def parameter_value(value, keep_int: bool = False):
    """A parameter's value: a finite number (a float; an int kept where ``keep_int``, so
    that an error repeats what was typed, and one beyond int64 a float: the FMUs take
    doubles), or for an array parameter a non-empty list of them (a tuple; the loop sets
    its elements, :func:`cosim.closed_loop.expand_arrays`). None if it is neither."""
    if isinstance(value, (list, tuple)):
        items = [parameter_value(v, keep_int) for v in value]
        return tuple(items) if items and None not in items else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, int):
        try:
            number = value if keep_int and abs(value) < 2**63 else float(value)
        except OverflowError:
            return None
    else:
        number = value
    return number if math.isfinite(number) else None


def scenario_from_json(d: dict) -> Scenario:
    tup = lambda v: tuple(tup(x) for x in v) if isinstance(v, list) else v
    d = {k: tup(v) for k, v in d.items()}
    d["start_date"] = dt.date.fromisoformat(d["start_date"])
    d["demand"] = tuple(DemandRow(**{k: tup(v) for k, v in row.items()}) for row in d["demand"])
    d["pressure"] = PressureReference(**{k: tup(v) for k, v in d["pressure"].items()})
    d["seismicity"] = SeismicityReference(**{k: tup(v) for k, v in d["seismicity"].items()})
    if "feedforward" in d:
        d["feedforward"] = Feedforward(**d["feedforward"])
    return Scenario(**d)


# ----- reading ----------------------------------------------------------------------------

def builtin_scenarios() -> dict[str, Path]:
    return {p.stem: p for p in sorted(BUILTIN_DIR.glob("*.toml"), key=lambda p: p.stem)}


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    name = str(name_or_path or DEFAULT_SCENARIO)
    builtins = builtin_scenarios()
    path = builtins.get(name, Path(name))
    if not path.is_file():
        raise ScenarioError(f"{name}: no such scenario file or built-in scenario (built-in: "
                            f"{', '.join(builtins)})")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:  # its text would quote the file's bytes
        raise ScenarioError(f"{path}: not valid TOML (not UTF-8 text at byte "
                            f"{exc.start})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({describe(exc)})") from None
    return _Reader(path, data).scenario()


class _Reader:
    def __init__(self, path: Path, data: dict):
        self.path, self.data = path, data

    def error(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {where}: {message}")

    def get(self, table: dict, key: str, where: str, kind, default=..., choices=None):
        if key not in table:
            if default is ...:
                raise self.error(where, "missing")
            return default
        value = table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.error(where, f"expected {names}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.error(where, f"must be finite, got {value!r}")
        if choices and value not in choices:
            raise self.error(where, f"expected one of {', '.join(map(str, choices))}, "
                                    f"got {value!r}")
        return value

    def duration(self, table: dict, key: str, where: str, default=...):
        value = table.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            raise self.error(where, f"expected a duration string such as \"{value}y\", "
                                    f"\"{value}d\" or \"{value}s\", got the bare number "
                                    f"{value!r}")
        text = self.get(table, key, where, str, default)
        if text is None or isinstance(text, float):
            return text
        try:
            return parse_duration(text)
        except ValueError as exc:
            raise self.error(where, str(exc)) from None

    def table(self, key: str, known: tuple[str, ...] | None = None) -> dict:
        value = self.data.get(key, {})
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {value!r}")
        if known is not None:
            self.only(value, key, known)
        return value

    def only(self, table: dict, where: str, known) -> None:
        for key in table:
            if key not in known:
                raise self.error(f"{where}.{key}" if where else key,
                                 f"unknown field (known: {', '.join(sorted(known))})")

    def parameters(self, key: str) -> dict:
        values = self.table(key)
        out = {}
        for name, value in values.items():
            number = parameter_value(value)
            if number is None:
                raise self.error(f"{key}.{name}", f"expected a finite number or a list of "
                                                  f"them, got {value!r}")
            out[name] = number
        return out

    def scenario(self) -> Scenario:
        d = self.data
        known = {"name", "description", "kind", "start", "duration", "step", "ordering",
                 "record_every", "transient", "spin_up", "plant", "controller", "demand",
                 "weights", "references", "geometry", "production", "sweep", "seismicity",
                 "feedforward", "fmus", "connections", "outputs"}
        self.only(d, "", known)
        # the fields every kind has, each read whatever the others' errors: a missing
        # start hid a bad step, and the user fixed one a run
        fields = dict(
            kind=lambda: self.get(d, "kind", "kind", str, "closed-loop", KINDS),
            start_date=lambda: self.get(d, "start", "start", dt.date),
            name=lambda: self.get(d, "name", "name", str, self.path.stem),
            description=lambda: self.get(d, "description", "description", str, ""),
            duration=lambda: self.duration(d, "duration", "duration"),
            step=lambda: self.duration(d, "step", "step", "1d"),
            record_every=lambda: self.get(d, "record_every", "record_every", int, 1),
            outputs=lambda: self.outputs(d),
            plant=lambda: self.parameters("plant"),
            geometry=self.geometry,
            production=self.production,
            seismicity_start=lambda: self.get(self.table("seismicity", ("start",)), "start",
                                              "seismicity.start", str, "background",
                                              SEISMICITY_STARTS))
        common, errors = {"source": str(self.path)}, []
        for key, read in fields.items():
            try:
                common[key] = read()
            except ScenarioError as exc:
                errors.append(str(exc).removeprefix(f"{self.path}: "))
        if errors:
            raise ScenarioError(f"{self.path}: " + "; ".join(errors))
        if isinstance(common["start_date"], dt.datetime):
            common["start_date"] = common["start_date"].date()
        kind = common["kind"]
        if kind == "history":
            s = Scenario(**common, spin_up=False)
        elif kind == "open-loop":
            spin = self.table("spin_up", ("enabled", "step"))
            s = Scenario(
                **common,
                spin_up=self.get(spin, "enabled", "spin_up.enabled", bool, True),
                spin_up_step=self.duration(spin, "step", "spin_up.step", "1d"),
                demand=self.demand_rows(), **self.weights(), sweep=self.sweep(),
                feedforward=self.feedforward(common["plant"], required=True))
        else:
            spin = self.table("spin_up", ("enabled", "step"))
            refs = self.table("references", ("pressure", "seismicity"))
            s = Scenario(
                **common,
                ordering=self.get(d, "ordering", "ordering", str, "gauss-seidel", ORDERINGS),
                transient=self.duration(d, "transient", "transient", "1y"),
                spin_up=self.get(spin, "enabled", "spin_up.enabled", bool, True),
                spin_up_step=self.duration(spin, "step", "spin_up.step", "1d"),
                controller=self.parameters("controller"),
                demand=self.demand_rows(),
                **self.weights(),
                pressure=self.pressure(refs.get("pressure", {})),
                seismicity=self.seismicity(refs.get("seismicity", {})),
                sweep=self.sweep(),
                feedforward=self.feedforward(common["plant"]),
                fmus=self.fmus(), connections=self.connections(),
            )
        if kind != "closed-loop":
            for key in ("fmus", "connections"):
                if key in d:
                    raise self.error(key, f"only a closed-loop scenario runs other FMUs "
                                          f"than ours (this one is {kind})")
        if s.spin_up and s.start < self.production_data.start:
            raise self.error("start", f"{s.start_date} is before the production data's first "
                                      f"year, {self.production_data.years[0]:.0f}, where the "
                                      f"spin-up starts")
        _check_run_fields(s, str(self.path))
        return s

    def feedforward(self, plant: dict, required: bool = False) -> Feedforward:
        where = "feedforward"
        table = self.table(where, ("schedule", "block", "u_lower", "u_upper", "q_max",
                                   "budget"))
        schedule = self.get(table, "schedule", f"{where}.schedule", str, "none")
        if schedule not in ("none", "optimal"):
            path = (self.path.parent / schedule).resolve()
            if not path.exists():
                raise self.error(f"{where}.schedule", f"expected \"optimal\", \"none\" or a "
                                                      f"file or folder, got {schedule!r} (looked "
                                                      f"for {path})")
            schedule = str(path)
        if required and schedule == "none":
            raise self.error(f"{where}.schedule", "missing: an open-loop scenario replays a "
                                                  "schedule (\"optimal\" or a file)")
        ff = Feedforward(
            schedule=schedule, block=self.duration(table, "block", f"{where}.block", "30d"),
            u_lower=self.get(table, "u_lower", f"{where}.u_lower", float, 2e6),
            u_upper=self.get(table, "u_upper", f"{where}.u_upper", float, 35e6),
            q_max=self.get(table, "q_max", f"{where}.q_max", float, None),
            budget=self.duration(table, "budget", f"{where}.budget", "5min"),
            plant=dict(plant))
        if not ff.u_lower < ff.u_upper:
            raise self.error(f"{where}.u_lower", f"must be below u_upper ({ff.u_upper:g} Pa), "
                                                 f"got {ff.u_lower:g}")
        if ff.q_max is not None and not ff.q_max > 0:
            raise self.error(f"{where}.q_max", f"must be positive, got {ff.q_max:g}")
        if not ff.budget > 0 or not ff.block > 0:
            raise self.error(where, "block and budget must be positive")
        return ff

    def sweep(self) -> dict:
        ranges = dict(SWEEP_DEFAULTS)
        table = self.table("sweep", ("ranges",))
        given = table.get("ranges", {})
        if not isinstance(given, dict):
            raise self.error("sweep.ranges", "expected a table of parameter = half-width")
        for name, value in given.items():
            where = f"sweep.ranges.{name}"
            if name not in SWEEP_DEFAULTS:
                raise self.error(where, f"not an uncertain parameter (known: "
                                        f"{', '.join(SWEEP_DEFAULTS)})")
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not 0 <= value < 1:
                raise self.error(where, f"expected a relative half-width in [0, 1), got "
                                        f"{value!r}")
            ranges[name] = float(value)
        return ranges

    def path_field(self, key: str, shipped: dict[str, Path] | None = None) -> str | None:
        """A file named in the scenario, relative to the scenario file's folder, or by
        one of the ``shipped`` names (a file of this package)."""
        value = self.get(self.data, key, key, str, None)
        if value is None:
            return None
        if shipped and value in shipped:
            return str(shipped[value].resolve())
        path = (self.path.parent / value).resolve()
        if not path.is_file():
            names = f"; or one of the shipped: {', '.join(shipped)}" if shipped else ""
            raise self.error(key, f"no such file {value!r} (looked for {path}){names}")
        return str(path)

    def geometry(self) -> str | None:
        """The geometry file, read and meshed (level 0) now: its errors, the mesh's
        included, then name this field and the entry."""
        from reservoir.geometry import shipped_geometries
        path = self.path_field("geometry", shipped_geometries())
        if path is not None:
            from reservoir.geometry import load_geometry
            from reservoir.mesh import build_mesh
            try:
                geometry = load_geometry(path)
            except ValueError as exc:
                raise self.error("geometry", str(exc)) from None
            try:
                build_mesh(geometry)
            except ValueError as exc:  # the mesh's checks know no file
                raise self.error("geometry", f"{path}: {exc}") from None
        return path

    def outputs(self, d: dict) -> tuple[str, ...]:
        """``outputs = ["plant.y_u*", ...]``: the recorded columns (:mod:`cosim.outputs`)."""
        patterns = self.get(d, "outputs", "outputs", list, [])
        bad = [p for p in patterns if not isinstance(p, str) or not p]
        if bad:
            raise self.error("outputs", f"expected names or glob patterns, got {bad[0]!r}")
        return tuple(patterns)

    def fmus(self) -> dict:
        """``[fmus]``: ``plant`` and ``controller``, each the path of an FMU (relative to
        the scenario's folder) to run in place of ours, or ``"builtin"``, ours (built
        for the scenario's geometry), as without the key."""
        table, out = self.table("fmus", ("plant", "controller")), {}
        for key, value in table.items():
            if not isinstance(value, str):
                raise self.error(f"fmus.{key}", f"expected the path of an .fmu file or "
                                                f"\"builtin\", got {value!r}")
            if value == "builtin":
                continue
            path = (self.path.parent / value).resolve()
            if not path.is_file():
                raise self.error(f"fmus.{key}", f"no such file {value!r} (looked for {path})")
            out[key] = str(path)
        return out

    def connections(self) -> dict:
        """``[connections]``: ``"controller.Q[1]" = "u[1]"``, our port name to the
        variable of the FMU that takes its place."""
        table, out = self.table("connections"), {}
        for key, value in table.items():
            section, dot, name = key.partition(".")
            if section not in ("plant", "controller") or not dot or not name:
                raise self.error(f"connections.{key}", "expected plant.PORT or "
                                                       "controller.PORT, our port's name")
            if not isinstance(value, str) or not value:
                raise self.error(f"connections.{key}", f"expected the name of that FMU's "
                                                       f"variable, got {value!r}")
            out[key] = value
        return out

    def production(self) -> str | None:
        """The production file, read now so that its errors name this field."""
        path = self.path_field("production")
        try:
            self.production_data = load_production(path or DEFAULT_PRODUCTION)
        except ValueError as exc:
            raise self.error("production", str(exc)) from None
        return path

    def demand_rows(self) -> tuple[DemandRow, ...]:
        rows = self.data.get("demand", [])
        if not isinstance(rows, list):
            raise self.error("demand", "expected an array of tables ([[demand]])")
        out = []
        for i, row in enumerate(rows, start=1):
            where = f"demand[{i}]"
            if not isinstance(row, dict):
                raise self.error(where, "expected a table")
            self.only(row, where, ("signal", "scale", "wells", "value", "times", "values"))
            signal = self.get(row, "signal", f"{where}.signal", str,
                              choices=("history", "constant", "series"))
            times, values = self.series(row, where, scalar=True) if signal == "series" \
                else ((), ())
            out.append(DemandRow(
                signal=signal, scale=self.get(row, "scale", f"{where}.scale", float, 1.0),
                wells=self.wells(row.get("wells", "all"), f"{where}.wells"),
                value=self.get(row, "value", f"{where}.value", float, 0.0),
                times=times, values=values))
        return tuple(out)

    def wells(self, spec, where: str) -> tuple[int, ...]:
        if spec == "all":
            return ()
        if isinstance(spec, str):
            try:
                first, last = (int(x) for x in spec.split("-"))
            except ValueError:
                raise self.error(where, f"expected \"all\", \"first-last\" or a list of well "
                                        f"numbers, got {spec!r}") from None
            spec = list(range(first, last + 1))
        if not isinstance(spec, list) or not spec or not all(
                isinstance(j, int) and not isinstance(j, bool) for j in spec):
            raise self.error(where, f"expected \"all\", \"first-last\" or a list of well "
                                    f"numbers, got {spec!r}")
        if len(set(spec)) != len(spec):
            raise self.error(where, "a well is listed twice")
        return tuple(j - 1 for j in spec)

    def weights(self) -> dict:
        w = self.table("weights", ("method", "values"))
        method = self.get(w, "method", "weights.method", str, "optimised",
                          ("optimised", "ones", "given"))
        values = ()
        if method == "given":
            raw = self.get(w, "values", "weights.values", list)
            try:
                values = tuple(tuple(float(x) for x in row) for row in raw)
            except (TypeError, ValueError):
                raise self.error("weights.values", "expected one list of numbers per demand "
                                                   "row") from None
            if not all(math.isfinite(x) for x in _flat(values)):
                raise self.error("weights.values", "must be finite")
        return {"weights": method, "weight_values": values}

    def series(self, table: dict, where: str, scalar: bool):
        times = self.get(table, "times", f"{where}.times", list)
        values = self.get(table, "values", f"{where}.values", list)
        try:
            t = tuple(parse_duration(x) if isinstance(x, str) else float(x) for x in times)
            v = tuple(float(x) for x in values) if scalar else \
                tuple(tuple(float(y) for y in x) for x in values)
        except (TypeError, ValueError) as exc:
            raise self.error(where, f"times and values must be numbers or durations ({exc})") \
                from None
        if not all(math.isfinite(x) for x in t + tuple(_flat(v))):
            raise self.error(where, "times and values must be finite")
        if len(t) != len(v) or not t:
            raise self.error(where, f"times and values must have the same non-zero length, "
                                    f"got {len(t)} and {len(v)}")
        if any(b <= a for a, b in zip(t, t[1:])):
            raise self.error(f"{where}.times", "must increase strictly")
        return t, v

    def pressure(self, table: dict) -> PressureReference:
        where = "references.pressure"
        if not isinstance(table, dict):
            raise self.error(where, "expected a table")
        self.only(table, where, ("profile", "duration", "target", "steepness", "value",
                                 "times", "values", "smoothing"))
        profile = self.get(table, "profile", f"{where}.profile", str, "sigmoid",
                           ("sigmoid", "constant", "series", "demand-mean", "feedforward"))
        target = self.get(table, "target", f"{where}.target", (str, float), "mass-balance")
        if isinstance(target, str) and target not in TARGETS:
            raise self.error(f"{where}.target", f"expected one of {', '.join(TARGETS)} or a "
                                                f"pressure in Pa, got {target!r}")
        times, values = self.series(table, where, scalar=False) if profile == "series" \
            else ((), ())
        return PressureReference(
            profile=profile, duration=self.duration(table, "duration", f"{where}.duration",
                                                    "15y"),
            target=target, steepness=self.get(table, "steepness", f"{where}.steepness",
                                              float, 10.0),
            value=self.get(table, "value", f"{where}.value", float, 0.0),
            times=times, values=values,
            smoothing=self.duration(table, "smoothing", f"{where}.smoothing", "1y"))

    def seismicity(self, table: dict) -> SeismicityReference:
        where = "references.seismicity"
        if not isinstance(table, dict):
            raise self.error(where, "expected a table")
        self.only(table, where, ("profile", "value", "times", "values"))
        profile = self.get(table, "profile", f"{where}.profile", str, "constant",
                           ("constant", "series", "feedforward"))
        value = self.get(table, "value", f"{where}.value", (str, float), "background")
        if isinstance(value, str) and value != "background":
            raise self.error(f"{where}.value", f"expected \"background\" or a rate in "
                                               f"events/s, got {value!r}")
        times, values = self.series(table, where, scalar=True) if profile == "series" \
            else ((), ())
        return SeismicityReference(profile=profile, value=value, times=times, values=values)


def _flat(values):
    for v in values:
        yield from (_flat(v) if isinstance(v, tuple) else (v,))


def _check_run_fields(s: Scenario, where: str) -> None:
    def fail(name, message):
        raise ScenarioError(f"{where}: {name}: {message}")
    problem = folder_name_problem(s.name)
    if problem:
        fail("name", f"{problem}, got {_shown(s.name)} (it names the folder results/NAME)")
    if s.ordering not in ORDERINGS:
        fail("ordering", f"expected one of {', '.join(ORDERINGS)}, got {s.ordering!r}")
    if not (isinstance(s.record_every, int) and not isinstance(s.record_every, bool)
            and 1 <= s.record_every <= MAX_STEPS):
        fail("record_every", f"must be a positive integer (at most {MAX_STEPS}, the most "
                             f"steps a run has), got {_shown(s.record_every)}")
    for name in ("duration", "step", "transient", "spin_up_step"):
        value = getattr(s, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or (name != "transient" and not value > 0):
            fail(name, f"expected a positive number of seconds, got {_shown(value)}")
    if s.step > s.duration:
        from .durations import shown_duration
        fail("step", f"the step ({shown_duration(s.step)}) is longer than the duration "
                     f"({shown_duration(s.duration)})")
    if s.overshoot > GRID_OVERSHOOT * s.duration:
        from .durations import shown_duration
        divides = s.duration / max(1, round(s.duration / s.step))
        fail("step", f"{s.n_steps} steps of {shown_duration(s.step)} run to "
                     f"{shown_duration(s.n_steps * s.step)}, beyond the duration of "
                     f"{shown_duration(s.duration)}; take a step that divides it, e.g. "
                     f"{shown_duration(divides)} ({divides:.10g} s)")
    if s.duration / s.step > MAX_STEPS:
        fail("duration/step", f"{s.duration:g} s at a step of {s.step:g} s are "
                              f"{s.duration / s.step:.4g} communication steps; a run has at "
                              f"most {MAX_STEPS} (shorten the duration or lengthen the step)")
    spin = s.start / s.spin_up_step if s.spin_up else 0.0
    if spin > MAX_STEPS:
        fail("spin_up.step", f"the spin-up up to the start ({s.start_date}) at a step of "
                             f"{s.spin_up_step:g} s is {spin:.4g} steps; at most {MAX_STEPS}")
    if s.kind != "history":
        if len(s.demand) > 2:
            fail("demand", f"at most 2 demand rows are supported, got {len(s.demand)}")
        if s.weights == "given" and len(s.weight_values) != len(s.demand):
            fail("weights.values", f"expected {len(s.demand)} rows (one per demand row), "
                                   f"got {len(s.weight_values)}")
        if not s.transient >= 0:
            fail("transient", "must not be negative")
    if s.kind == "closed-loop" and not s.feedforward.on:
        for name, spec in (("pressure", s.pressure), ("seismicity", s.seismicity)):
            if spec.profile == "feedforward":
                fail(f"references.{name}.profile", "\"feedforward\" follows the schedule's "
                     "own trajectory: it needs [feedforward] schedule")


def folder_name_problem(name) -> str | None:
    """Why ``name`` cannot be a folder inside results/, or None. A scenario's name chose
    that folder as it was: "/abs/dir" or "../../.." wrote outside results/."""
    if not isinstance(name, str) or not name.strip():
        return "expected a non-empty string"
    if name in (".", "..") or any(c in name for c in "/\\") or \
            any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "must be a plain folder name: no '/', '\\' or control characters, not '.' " \
               "or '..'"
    if len(name) > MAX_NAME:
        return f"must be at most {MAX_NAME} characters"
    return None


def _shown(value, limit: int = 60) -> str:
    """``value`` for an error message, cut short: a 300-digit number or a long name must
    not bury the message."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
