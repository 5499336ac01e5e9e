"""Start values from a file (``cosim run --start-values FILE``): the FMUs' parameters,
applied over the scenario's and under ``--set``.

Two formats, told apart by the file's suffix:
  * TOML (``.toml``): ``[plant]`` and ``[controller]`` tables as in a scenario file,
    an array parameter as a list (``K1 = [0.015, 0.015, ...]``) or element by element
    (``"K1[1]" = 0.015``);
  * SSV (``.ssv``, SSP 1.0 System Structure Parameter Values): an ``ssv:ParameterSet``
    whose ``ssv:Parameter`` names are ``plant.NAME`` or ``controller.NAME`` with one
    ``ssv:Real`` or ``ssv:Integer`` value each (:func:`write_ssv` writes one).
Names are checked against the FMUs where the scenario's are (unknown ones are refused
with the closest known ones); values must be finite numbers.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from xml.etree import ElementTree

from .scenario import ScenarioError, parameter_value

SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SECTIONS = ("plant", "controller")


def read_start_values(path: str | Path) -> dict[str, dict]:
    """``{"plant": {NAME: value}, "controller": {...}}`` from a TOML or SSV file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"--start-values {path}: {exc.strerror or exc}") from None
    if path.suffix == ".ssv":
        return _ssv(raw, path)
    if path.suffix == ".toml":
        return _toml(raw, path)
    raise ScenarioError(f"--start-values {path}: expected a .toml or an .ssv file")


def _toml(raw: bytes, path: Path) -> dict[str, dict]:
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: not TOML ({exc})") from None
    extra = sorted(set(data) - set(SECTIONS))
    if extra:
        raise ScenarioError(f"{path}: [{extra[0]}]: expected only [plant] and [controller] "
                            f"tables")
    out = {}
    for section, values in data.items():
        if not isinstance(values, dict):
            raise ScenarioError(f"{path}: {section}: expected a table [{section}]")
        for name, value in values.items():
            if parameter_value(value) is None:
                raise ScenarioError(f"{path}: {section}.{name}: expected a finite number or "
                                    f"a list of them, got {value!r}")
        out[section] = dict(values)
    return out


def _ssv(raw: bytes, path: Path) -> dict[str, dict]:
    try:
        root = ElementTree.fromstring(raw)
    except ElementTree.ParseError as exc:
        raise ScenarioError(f"{path}: not XML ({exc})") from None
    if root.tag != f"{{{SSV}}}ParameterSet":
        raise ScenarioError(f"{path}: not an SSV file (its root is {root.tag}, expected "
                            f"ssv:ParameterSet)")
    out: dict[str, dict] = {}
    for p in root.iter(f"{{{SSV}}}Parameter"):
        name = p.get("name", "")
        section, dot, variable = name.partition(".")
        if section not in SECTIONS or not dot or not variable:
            raise ScenarioError(f"{path}: parameter {name!r}: expected plant.NAME or "
                                f"controller.NAME")
        kinds = [c for c in p if c.tag in (f"{{{SSV}}}Real", f"{{{SSV}}}Integer")]
        if len(kinds) != 1:
            raise ScenarioError(f"{path}: parameter {name!r}: expected one ssv:Real or "
                                f"ssv:Integer value")
        text = kinds[0].get("value", "")
        try:
            value = int(text) if kinds[0].tag.endswith("Integer") else float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ScenarioError(f"{path}: parameter {name!r}: value {text!r} is not a finite "
                                f"number")
        out.setdefault(section, {})[variable] = value
    return out


def ssv_parameter(parameters, name: str, kind: str, value) -> None:
    """One ``ssv:Parameter`` of ``kind`` ("Real" or "Integer") under ``parameters``, an
    ``ssv:Parameters`` element (this file's, or the one an SSP's ssd holds)."""
    from xml.etree.ElementTree import SubElement
    p = SubElement(parameters, "ssv:Parameter", {"name": name})
    SubElement(p, f"ssv:{kind}",
               {"value": str(int(value)) if kind == "Integer" else repr(float(value))})


def write_ssv(path: str | Path, values: dict[str, dict], name: str = "start-values") -> Path:
    """``values`` (as :func:`read_start_values` returns them) as an SSV file; an array
    value is written element by element."""
    from xml.etree.ElementTree import Element, SubElement, indent, tostring
    root = Element("ssv:ParameterSet", {"xmlns:ssv": SSV, "version": "1.0", "name": name})
    params = SubElement(root, "ssv:Parameters")
    for section in SECTIONS:
        for variable, value in values.get(section, {}).items():
            items = value if isinstance(value, (list, tuple)) else [value]
            names = [variable] if len(items) == 1 and not isinstance(value, (list, tuple)) \
                else [f"{variable}[{i + 1}]" for i in range(len(items))]
            for element, v in zip(names, items):
                kind = "Integer" if isinstance(v, int) and not isinstance(v, bool) else "Real"
                ssv_parameter(params, f"{section}.{element}", kind, v)
    indent(root)  # a file users edit
    path = Path(path)
    path.write_bytes(b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root) + b"\n")
    return path
