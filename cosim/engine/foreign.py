"""Your own FMU in the loop: a plant or a controller FMU that is not ours.

A scenario's ``[fmus]`` names the FMU that takes the place of ours (``plant = "x.fmu"``,
``controller = "y.fmu"``; any FMI 2.0 co-simulation FMU), and ``[connections]`` maps our
port names to its variables where they differ (``"controller.Q[1]" = "u[1]"``). The
loop needs these ports, m_u pressure regions, n wells, n_r demand rows:

    plant       in   Q[1..n] [m3/s]                out  y_u[1..m_u] [Pa], y_R[1] [1/s]
    controller  in   y_u[1..m_u] [Pa], y_R[1] [1/s], r_u[1..m_u] [Pa], r_R[1] [1/s],
                     D[1..n_r] [m3/s] (and Q_ff[1..n] with a feedforward schedule)
                out  Q[1..n] [m3/s]

Each is checked against the FMU's modelDescription before any step: it exists, has the
causality, is a Real, and where the FMU declares a unit it is ours (a port without a
unit is taken in ours). Whatever does not fit is refused in one line that says how to
map it. Our signals (the references and the demand) feed whichever controller runs;
the unused demand rows D[n_r+1..] only where the controller has them.

A plant that is not ours has no spin-up (it starts at t0 from its own initial state),
no uncontrolled baseline and no mass-balance reference (the sigmoid runs to the mean of
its initial pressures instead); a controller that is not ours gets only the scenario's
``[controller]`` values, never our gains or W. The summary says what ran and what was
left out, and reports the quantities an outside FMU does not give (events, say) as
absent (null), not as zero.
"""
from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..files import sha256_of
from ..scenarios.scenario import Scenario, ScenarioError

INSTANCES = ("plant", "controller")
#: at most this many problems are named in the one line; the rest are counted
SHOWN_PROBLEMS = 3


def ours(scenario: Scenario, instance: str) -> bool:
    return instance not in scenario.fmus


def ports(m_u: int, n_wells: int, n_r: int, n_feedforward: int = 0
          ) -> dict[str, list[tuple[str, str, str]]]:
    """Our ports of each instance: (name, causality, unit)."""
    y = [(f"y_u[{i + 1}]", "Pa") for i in range(m_u)] + [("y_R[1]", "1/s")]
    Q = [(f"Q[{j + 1}]", "m3/s") for j in range(n_wells)]
    refs = [(f"r_u[{i + 1}]", "Pa") for i in range(m_u)] + [("r_R[1]", "1/s")]
    D = [(f"D[{r + 1}]", "m3/s") for r in range(n_r)]
    ff = [(f"Q_ff[{j + 1}]", "m3/s") for j in range(n_feedforward)]
    return {"plant": [(n, "input", u) for n, u in Q] + [(n, "output", u) for n, u in y],
            "controller": [(n, "input", u) for n, u in y + refs + D + ff]
            + [(n, "output", u) for n, u in Q]}


@dataclass
class Names:
    """Our ``instance.port`` names against the loaded FMUs' variables."""

    mapping: dict[str, str] = field(default_factory=dict)  # ours -> "instance.theirs"

    @classmethod
    def of(cls, scenario: Scenario) -> Names:
        return cls({k: f"{k.partition('.')[0]}.{v}" for k, v in scenario.connections.items()})

    def theirs(self, endpoint: str) -> str:
        return self.mapping.get(endpoint, endpoint)

    def column(self, name: str) -> str:
        """A recorded column under our name where it is one of our ports."""
        if not hasattr(self, "_inverse"):
            self._inverse = {v: k for k, v in self.mapping.items()}
        return self._inverse.get(name, name)


def check_ports(scenario: Scenario, descriptions: dict, m_u: int, n_wells: int, n_r: int,
                n_feedforward: int = 0) -> None:
    """Refuse, in one line, the ports the FMUs not ours lack or declare otherwise, and
    the ``[connections]`` entries that name no port of ours. ``descriptions``: fmpy's
    model description of each instance."""
    needed = ports(m_u, n_wells, n_r, n_feedforward)
    problems = []
    known = {f"{inst}.{name}" for inst in INSTANCES for name, _, _ in needed[inst]}
    for key in scenario.connections:
        if key not in known and not _unused_demand_row(key):
            close = difflib.get_close_matches(key, sorted(known), n=2)
            problems.append(f"[connections] {key!r} is not a port of the loop"
                            + (f" (did you mean {', '.join(close)}?)" if close else ""))
        elif ours(scenario, key.partition(".")[0]):
            problems.append(f"[connections] {key!r}: the {key.partition('.')[0]} is ours; "
                            f"only an FMU named in [fmus] is mapped")
    for inst in INSTANCES:
        if ours(scenario, inst):
            continue
        file = Path(scenario.fmus[inst]).name
        variables = {v.name: v for v in descriptions[inst].modelVariables}
        missing = []
        for name, causality, unit in needed[inst]:
            theirs = scenario.connections.get(f"{inst}.{name}", name)
            v = variables.get(theirs)
            if v is None:
                missing.append((name, causality, theirs))
            elif v.causality != causality:
                problems.append(f"{inst}.{name}: {file}'s {theirs} is a{_n(v.causality)} "
                                f"{v.causality}, the loop needs an {causality}")
            elif v.type != "Real":
                problems.append(f"{inst}.{name}: {file}'s {theirs} is {v.type}, the loop "
                                f"needs a Real")
            elif v.unit and v.unit != unit:
                problems.append(f"{inst}.{name}: {file}'s {theirs} is in {v.unit}, the loop's "
                                f"port in {unit}; give the FMU a port in {unit}")
        problems += _missing(inst, file, missing, variables)
    if problems:
        more = len(problems) - SHOWN_PROBLEMS
        raise ScenarioError(f"{scenario.source}: " + "; ".join(problems[:SHOWN_PROBLEMS])
                            + (f"; and {more} more" if more > 0 else ""))


def _unused_demand_row(key: str) -> bool:
    return re.fullmatch(r"controller\.D\[\d+\]", key) is not None


def _n(word: str) -> str:
    return "n" if word[:1] in "aeiou" else ""


def _missing(inst: str, file: str, missing, variables) -> list[str]:
    """One problem per array (``Q[1..29]``) the FMU lacks, with how to map it."""
    by_array: dict[str, list] = {}
    for name, causality, theirs in missing:
        by_array.setdefault(name.partition("[")[0], []).append((name, causality, theirs))
    out = []
    for base, items in by_array.items():
        name, causality, theirs = items[0]
        candidates = sorted(v.name for v in variables.values() if v.causality == causality)
        close = difflib.get_close_matches(theirs, candidates, n=2, cutoff=0.3)
        what = name if len(items) == 1 else f"{items[0][0]} .. {items[-1][0]} " \
                                            f"({len(items)} {causality}s)"
        out.append(f"{inst}.{what}: {file} has no {causality} {theirs!r}; map "
                   f"it in [connections], \"{inst}.{name}\" = \"ITS_NAME\""
                   + (f" (its {causality}s include {', '.join(close)})" if close else ""))
    return out


def summary_notes(scenario: Scenario, our_plant: bool, retargeted: bool) -> dict:
    """What ran in place of ours, and what the loop left out because of it
    (``retargeted``: the mass-balance reference replaced by the initial mean)."""
    left_out = ["spin-up", "uncontrolled baseline",
                "mass-balance reference (the initial mean instead)" if retargeted else None,
                "event map"] if not our_plant else []
    return {"fmus_not_ours": dict(scenario.fmus), "connections": dict(scenario.connections),
            "left_out": [x for x in left_out if x]}


def file_identity(path: str | Path) -> str:
    """An FMU not ours, by the sha256 of its bytes."""
    return "file:" + sha256_of(Path(path))
