"""Connections between FMU variables, by name (``"plant.y_u[1]" -> "controller.y_u[1]"``),
checked against the model descriptions when the FMUs are loaded.

A connection is refused, with every problem named in one message, when an instance or
a variable does not exist, the source is not an output, the target is not an input,
the types differ or both declare units that differ (an FMU that declares none is taken
in the other's), or a target is fed twice (by two connections, or by a
connection and the scenario).
"""
from __future__ import annotations

from dataclasses import dataclass


class WiringError(ValueError):
    """Connections that cannot be made; the message lists every problem."""


@dataclass(frozen=True)
class Connection:
    source: str  # "instance.variable", an output
    target: str  # "instance.variable", an input

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


def split(endpoint: str) -> tuple[str, str]:
    instance, dot, variable = endpoint.partition(".")
    if not dot or not instance or not variable:
        raise WiringError(f"{endpoint!r}: expected 'instance.variable'")
    return instance, variable


def check(connections: list[Connection], external: list[str], variables: dict[str, dict]):
    """``variables[instance][name]`` is fmpy's ScalarVariable. ``external`` are the inputs
    the scenario feeds. Raises :class:`WiringError` listing every problem."""
    problems, fed = [], {}

    def lookup(endpoint: str, causality: str, role: str):
        try:
            instance, name = split(endpoint)
        except WiringError as exc:
            problems.append(str(exc))
            return None
        if instance not in variables:
            problems.append(f"{endpoint}: no instance {instance!r} (have: "
                            f"{', '.join(variables)})")
            return None
        v = variables[instance].get(name)
        if v is None:
            problems.append(f"{endpoint}: {instance} has no variable {name!r}")
            return None
        if v.causality != causality:
            problems.append(f"{endpoint}: a {role} must be an {causality}, but {name} is "
                            f"a{'n' if v.causality[0] in 'aeiou' else ''} {v.causality}")
        return v

    def feed(target: str, by: str):
        if target in fed:
            problems.append(f"{target}: fed twice ({fed[target]} and {by})")
        fed[target] = by

    for c in connections:
        src = lookup(c.source, "output", "source")
        dst = lookup(c.target, "input", "target")
        feed(c.target, str(c))
        if src is not None and dst is not None:
            if src.type != dst.type:
                problems.append(f"{c}: type {src.type} does not match {dst.type}")
            if src.unit and dst.unit and src.unit != dst.unit:  # undeclared: taken as is
                problems.append(f"{c}: unit {src.unit} does not match {dst.unit}")
    for target in external:
        lookup(target, "input", "scenario input")
        feed(target, "the scenario")
    if problems:
        raise WiringError("; ".join(problems))
