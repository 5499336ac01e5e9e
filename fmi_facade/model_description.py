"""Complete FMI 2.0 co-simulation modelDescription.xml from a :class:`VariableTable`.

pythonfmu writes no units, no InitialUnknowns and no output dependencies; this module
writes all of them, so that ``fmpy.validation.validate_fmu()`` finds no problem.
"""
from __future__ import annotations

import uuid
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from .variables import UNITS, VariableTable

LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


def _fmt(x: float) -> str:
    return repr(float(x))


def model_description(table: VariableTable, model_identifier: str, description: str,
                      fingerprint: str, default_step: float, default_stop: float,
                      generation_tool: str) -> bytes:
    """The XML bytes. ``fingerprint`` (sources + geometry) fixes the GUID, so the same
    inputs always give the same FMU identity."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": model_identifier,
        "guid": "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, fingerprint)) + "}",
        "description": description,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier,
        "needsExecutionTool": "true",  # the binary embeds a Python interpreter
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
    })
    used = sorted({v.unit for v in table.rows})
    units = SubElement(root, "UnitDefinitions")
    for name in used:
        unit = UNITS[name]
        u = SubElement(units, "Unit", {"name": name})
        SubElement(u, "BaseUnit", {k: str(e) for k, e in unit.base.items()})
        for dname, factor in unit.display:
            SubElement(u, "DisplayUnit", {"name": dname, "factor": _fmt(factor)})
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": _fmt(default_stop),
                                           "stepSize": _fmt(default_step)})

    variables = SubElement(root, "ModelVariables")
    for vr, v in enumerate(table.rows):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None and v.causality != "input":
            attrs["initial"] = v.initial
        sv = SubElement(variables, "ScalarVariable", attrs)
        type_attrs = {}
        if v.type == "Real":
            type_attrs["unit"] = v.unit
            if v.display_unit:
                type_attrs["displayUnit"] = v.display_unit
        if v.min is not None:
            type_attrs["min"] = _fmt(v.min) if v.type == "Real" else str(int(v.min))
        if v.max is not None:
            type_attrs["max"] = _fmt(v.max) if v.type == "Real" else str(int(v.max))
        if v.start is not None and v.initial != "calculated":
            type_attrs["start"] = _fmt(v.start) if v.type == "Real" else str(int(v.start))
        SubElement(sv, v.type, type_attrs)

    structure = SubElement(root, "ModelStructure")
    outputs = [(vr, v) for vr, v in enumerate(table.rows) if v.causality == "output"]
    if outputs:
        node = SubElement(structure, "Outputs")
        for vr, v in outputs:
            SubElement(node, "Unknown", _unknown(vr, v.depends_on, table))
    initial = [(vr, v) for vr, v in enumerate(table.rows)
               if (v.causality == "output" and v.initial in ("approx", "calculated"))
               or v.causality == "calculatedParameter"]
    if initial:
        node = SubElement(structure, "InitialUnknowns")
        for vr, v in initial:
            SubElement(node, "Unknown", _unknown(vr, v.initial_depends_on, table))
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def _unknown(vr: int, depends_on, table: VariableTable) -> dict[str, str]:
    attrs = {"index": str(vr + 1)}
    if depends_on is not None:
        attrs["dependencies"] = " ".join(str(table.vr(n) + 1) for n in depends_on)
        attrs["dependenciesKind"] = " ".join("dependent" for _ in depends_on)
    return attrs
