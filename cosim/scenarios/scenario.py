"""Scenarios: user-editable TOML files that say what to run, read into a checked
:class:`Scenario`.

Built-in scenarios live in ``cosim/scenarios/builtin`` (``cosim list``). A scenario is named by
its built-in name or by the path of a TOML file, and read by :mod:`.reader` (the file's
top level and the kinds) and :mod:`.sections` (one function a section). Every mistake is a
:class:`ScenarioError` naming the file and the field, e.g.
``my.toml: demand[2].wells: well 31 does not exist (the geometry has 29)``.

Times: ``start`` is a TOML date on the production data's calendar (decimal years of
365.25 days, 1 January 1963 = 0 s; a month is 1/12 year). Durations are strings such
as ``"1d"``, ``"6h"`` or ``"31y"`` (:mod:`cosim.scenarios.durations`). FMU parameter overrides in
``[plant]`` and ``[controller]`` use the FMU's variable names and units (SI).
"""

# Over 300 lines, for a reason: this module is the scenario and every check a scenario
# passes however it was made (a file, --set, simulate()), so that no way of making one skips
# one; the reading of the file is in reader.py and sections.py.

from __future__ import annotations

import datetime as dt
import math
from dataclasses import asdict, dataclass, field, replace

from reservoir.production import date_to_seconds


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
    :mod:`cosim.engine.feedforward`."""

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
    #: absent: ours), :mod:`cosim.engine.foreign`
    fmus: dict = field(default_factory=dict)
    #: ``[connections]``: our port name -> that FMU's variable, where they differ
    connections: dict = field(default_factory=dict)
    #: the recorded columns: names or glob patterns (:mod:`cosim.results.outputs`); (): all but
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
        check_run_fields(new, "command line" if origin.startswith("--") else "simulate()")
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
    its elements, :func:`cosim.engine.closed_loop.expand_arrays`). None if it is neither."""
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


def check_run_fields(s: Scenario, where: str) -> None:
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
