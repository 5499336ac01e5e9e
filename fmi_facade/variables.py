"""One declarative table of FMI variables, shared by both FMUs.

Each FMU lists its variables once, as :class:`Var` rows. The model description, the
value references, the start values, the setters' causality checks and the docs are all
derived from that table. Value references are the row indices.

Units are SI (time in seconds) and declared once in :data:`UNITS`, each with its base-unit
exponents and the display units users read (MPa, km, year, events/yr).
"""
from __future__ import annotations

import numpy as np

from dataclasses import dataclass, field

from reservoir.units import SECONDS_PER_DAY, SECONDS_PER_HOUR, SECONDS_PER_YEAR

#: the declared min of a Real that must be > 0: FMI 2.0's min is inclusive, so min = 0
#: would promise that 0 is accepted. The smallest positive double (subnormal) is exactly
#: the smallest value that "> 0" accepts.
POSITIVE = 5e-324


@dataclass(frozen=True)
class Unit:
    name: str
    base: dict[str, int]  # exponents of kg, m, s, ...
    display: tuple[tuple[str, float], ...] = ()  # (name, factor): display = factor * value


UNITS: dict[str, Unit] = {u.name: u for u in [
    Unit("1", {}),
    Unit("s", {"s": 1}, (("h", 1 / SECONDS_PER_HOUR), ("d", 1 / SECONDS_PER_DAY),
                         ("yr", 1 / SECONDS_PER_YEAR))),
    Unit("m", {"m": 1}, (("km", 1e-3),)),
    Unit("Pa", {"kg": 1, "m": -1, "s": -2}, (("MPa", 1e-6),)),
    Unit("Pa/s", {"kg": 1, "m": -1, "s": -3}, (("MPa/yr", 1e-6 * SECONDS_PER_YEAR),)),
    Unit("1/Pa", {"kg": -1, "m": 1, "s": 2}, (("1/MPa", 1e6),)),
    Unit("m2", {"m": 2}, (("km2", 1e-6),)),
    Unit("m2/s", {"m": 2, "s": -1}, (("km2/h", 1e-6 * SECONDS_PER_HOUR),)),
    Unit("m3/s", {"m": 3, "s": -1}, (("m3/d", SECONDS_PER_DAY),
                                     ("Mm3/yr", 1e-6 * SECONDS_PER_YEAR))),
    Unit("1/s", {"s": -1}, (("events/yr", SECONDS_PER_YEAR),)),
]}


@dataclass(frozen=True)
class Var:
    """One FMI scalar variable.

    ``depends_on`` lists the names of the inputs an output depends on within a step
    (ModelStructure/Outputs); ``initial_depends_on`` the parameters an initial unknown
    depends on (ModelStructure/InitialUnknowns). ``None`` means "not declared".
    """

    name: str
    causality: str
    variability: str
    unit: str
    description: str
    start: float | None = None
    type: str = "Real"
    display_unit: str | None = None
    min: float | None = None
    max: float | None = None
    depends_on: tuple[str, ...] | None = None
    initial_depends_on: tuple[str, ...] | None = None
    initial: str | None = field(default=None)

    def __post_init__(self):
        if self.unit not in UNITS:
            raise ValueError(f"variable {self.name}: unknown unit {self.unit!r}")
        if self.display_unit and self.display_unit not in dict(UNITS[self.unit].display):
            raise ValueError(f"variable {self.name}: unit {self.unit} has no display unit "
                             f"{self.display_unit!r}")
        if self.initial is None:
            object.__setattr__(self, "initial", _default_initial(self.causality))

    @property
    def settable(self) -> bool:
        return self.causality in ("parameter", "input")


def _default_initial(causality: str) -> str | None:
    return {"parameter": "exact", "input": None, "output": "calculated",
            "local": "calculated", "calculatedParameter": "calculated"}.get(causality)


def vector(name: str, n: int, **kwargs) -> list[Var]:
    """``name[1]`` .. ``name[n]`` with the same attributes; ``description`` may hold
    ``{i}`` for the 1-based index and ``start`` may be a sequence."""
    start = kwargs.pop("start", None)
    description = kwargs.pop("description")
    depends_on = kwargs.pop("depends_on", None)
    rows = []
    for i in range(n):
        s = start[i] if isinstance(start, (list, tuple)) else start
        d = depends_on(i) if callable(depends_on) else depends_on
        rows.append(Var(f"{name}[{i + 1}]", description=description.format(i=i + 1), start=s,
                        depends_on=d, **kwargs))
    return rows


class VariableTable:
    """Rows with name lookup; the value reference of a row is its index."""

    def __init__(self, rows: list[Var]):
        names = [v.name for v in rows]
        if len(set(names)) != len(names):
            raise ValueError("duplicate variable names in table")
        self.rows = tuple(rows)
        self.index = {v.name: i for i, v in enumerate(rows)}
        params = [(vr, v) for vr, v in enumerate(rows) if v.causality == "parameter"]
        #: the parameters' references and declared bounds (-inf, inf where undeclared)
        self._ranges = (np.array([vr for vr, _ in params], dtype=np.intp),
                        np.array([-np.inf if v.min is None else v.min for _, v in params]),
                        np.array([np.inf if v.max is None else v.max for _, v in params]))

    def __len__(self) -> int:
        return len(self.rows)

    def vr(self, name: str) -> int:
        return self.index[name]

    def vrs(self, prefix: str) -> list[int]:
        """Value references of ``prefix[1]``, ``prefix[2]``, ... in order."""
        out, i = [], 1
        while f"{prefix}[{i}]" in self.index:
            out.append(self.index[f"{prefix}[{i}]"])
            i += 1
        return out

    def index_of(self, vrs) -> slice | np.ndarray:
        """An index into the values for these references (:func:`index_of`)."""
        return index_of(vrs)

    def start_values(self) -> list[float]:
        return [0.0 if v.start is None else float(v.start) for v in self.rows]

    def outside_range(self, values: np.ndarray) -> str | None:
        """The first parameter whose entry of ``values`` (one per value reference) lies
        outside its declared [min, max], NaN included, as "NAME = VALUE UNIT is outside
        its range [MIN, MAX] UNIT"; None when every one lies inside. One vectorised test:
        initialization mode runs it at every fmi2Get."""
        index, lo, hi = self._ranges
        x = values[index]
        inside = (x >= lo) & (x <= hi)
        if inside.all():
            return None
        k = int(np.flatnonzero(~inside)[0])
        v = self.rows[index[k]]
        unit = f" {v.unit}" if v.type == "Real" and v.unit != "1" else ""
        value, low, high = (_number(b, v.type) for b in (x[k], lo[k], hi[k]))
        return f"{v.name} = {value}{unit} is outside its range [{low}, {high}]{unit}"


def _number(x: float, type_: str) -> str:
    return str(int(x)) if type_ != "Real" and np.isfinite(x) else repr(float(x))


def index_of(positions) -> slice | np.ndarray:
    """An index for these positions: a slice when they are consecutive (a view, and no
    index array to convert on every step), else an index array."""
    positions = [int(v) for v in positions]
    if positions and positions == list(range(positions[0], positions[0] + len(positions))):
        return slice(positions[0], positions[0] + len(positions))
    return np.array(positions, dtype=np.intp)
