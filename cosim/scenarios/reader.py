"""Reading a scenario file: the built-in names, the TOML, its top level and the fields
of each kind (:class:`Reader`); each section is a function of :mod:`.sections`. Every
mistake is a :class:`~.scenario.ScenarioError` naming the file and the field."""
from __future__ import annotations

import datetime as dt
import math
import tomllib
from pathlib import Path

from reservoir.toml_text import describe

from . import sections
from .durations import parse_duration
from .scenario import (
    DEFAULT_SCENARIO,
    KINDS,
    ORDERINGS,
    SEISMICITY_STARTS,
    Scenario,
    ScenarioError,
    check_run_fields,
    parameter_value,
)

BUILTIN_DIR = Path(__file__).parent / "builtin"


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
    return Reader(path, data).scenario()


class Reader:
    """A scenario file's table, read field by field: every error names the file and
    the field. The sections are :mod:`.sections`' functions of a reader."""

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
            outputs=lambda: sections.outputs(self, d),
            plant=lambda: self.parameters("plant"),
            geometry=lambda: sections.geometry(self),
            production=lambda: sections.production(self),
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
                demand=sections.demand_rows(self), **sections.weights(self),
                sweep=sections.sweep(self),
                feedforward=sections.feedforward(self, common["plant"], required=True))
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
                demand=sections.demand_rows(self),
                **sections.weights(self),
                pressure=sections.pressure(self, refs.get("pressure", {})),
                seismicity=sections.seismicity(self, refs.get("seismicity", {})),
                sweep=sections.sweep(self),
                feedforward=sections.feedforward(self, common["plant"]),
                fmus=sections.fmus(self), connections=sections.connections(self),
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
        check_run_fields(s, str(self.path))
        return s
