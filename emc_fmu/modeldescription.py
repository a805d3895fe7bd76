"""Completion of the modelDescription.xml that pythonfmu writes (build time only).

pythonfmu writes the variables but no units, no InitialUnknowns and only part of the header.
This adds, from the interface tables: UnitDefinitions and every Real's unit, the complete
ModelStructure (Outputs and InitialUnknowns), a DefaultExperiment, author/version/license/
description/generationTool, and the capability flags (variable step size, get/set and
serialise FMU state). It also checks that the variables appear in table order, so that the
value references are the table positions.
"""

from __future__ import annotations

import time
from xml.etree import ElementTree as ET

from .fmi.interface import OUTPUT, UNITS, Var

# what pythonfmu 0.7.0 declares, kept the same for the native kind
LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}

# FMI 2.0 order of the children of <fmiModelDescription>
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
          "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure")


class ModelDescriptionError(RuntimeError):
    """pythonfmu wrote something the interface table does not describe."""


def _replace_child(root: ET.Element, element: ET.Element) -> None:
    old = root.find(element.tag)
    if old is not None:
        root.remove(old)
    rank = _ORDER.index(element.tag)
    position = len(root)
    for i, child in enumerate(root):
        if child.tag in _ORDER and _ORDER.index(child.tag) > rank:
            position = i
            break
    root.insert(position, element)


def _xml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def complete(xml: bytes, interface: tuple[Var, ...], *, header: dict[str, str],
             default_experiment: dict[str, float]) -> bytes:
    """Return the completed modelDescription.xml for an FMU with ``interface``."""
    root = ET.fromstring(xml)
    for key, value in header.items():
        root.set(key, str(value))
    cs = root.find("CoSimulation")
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate"):
        cs.set(flag, "true")

    used = sorted({v.unit for v in interface if v.unit})
    units = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
    _replace_child(root, units)
    _replace_child(root, ET.Element("DefaultExperiment",
                                    {k: repr(float(v)) for k, v in default_experiment.items()}))

    variables = list(root.find("ModelVariables"))
    if [sv.get("name") for sv in variables] != [v.name for v in interface]:
        raise ModelDescriptionError("variables in modelDescription.xml are not in interface order")
    outputs = []
    for index, (sv, var) in enumerate(zip(variables, interface), start=1):
        if sv.get("valueReference") != str(index - 1):
            raise ModelDescriptionError(f"{var.name}: valueReference {sv.get('valueReference')}"
                                        f" is not its table position {index - 1}")
        if var.unit:
            sv[0].set("unit", var.unit)
        if var.start is not None:       # the table's value, exactly (pythonfmu rounds Reals)
            sv[0].set("start", _xml_value(var.start))
        if var.causality == OUTPUT:
            outputs.append(index)

    structure = ET.Element("ModelStructure")
    if outputs:
        for tag in ("Outputs", "InitialUnknowns"):   # outputs are initial="calculated"
            node = ET.SubElement(structure, tag)
            for index in outputs:
                ET.SubElement(node, "Unknown", index=str(index))
    _replace_child(root, structure)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def skeleton(name: str, interface: tuple[Var, ...], *, guid: str, source_files: list[str]) -> bytes:
    """The modelDescription.xml of a native FMU before :func:`complete`: what pythonfmu writes
    for the pythonfmu kind (header, CoSimulation, LogCategories, ModelVariables in table order,
    value reference = table position), with no Python needed on the host and the C sources
    listed for importers that compile the FMU themselves."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": guid,
        "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "variableNamingConvention": "structured"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": name, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true"})
    files = ET.SubElement(cs, "SourceFiles")
    for f in source_files:
        ET.SubElement(files, "File", name=f)
    categories = ET.SubElement(root, "LogCategories")
    for category, description in LOG_CATEGORIES.items():
        ET.SubElement(categories, "Category", name=category, description=description)
    variables = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(interface):
        sv = ET.SubElement(variables, "ScalarVariable", {
            "name": v.name, "valueReference": str(vr), "description": v.description,
            "causality": v.causality, "variability": v.variability})
        ET.SubElement(sv, v.type, {} if v.start is None else {"start": _xml_value(v.start)})
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
