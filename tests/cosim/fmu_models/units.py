"""Model-description touches for pythonfmu FMUs (pythonfmu 0.7 writes no units).

Adds ``<UnitDefinitions>`` and ``unit="..."`` on the ``<Real>`` element of each named
variable, so the FMUs declare units unlike ours (kN, mm) the way a Modelica tool would, and
the ``<InitialUnknowns>`` fmpy's validation expects (outputs and calculated parameters).
"""

from xml.etree.ElementTree import Element, SubElement


def add_units(root: Element, units: dict[str, str]) -> Element:
    definitions = Element("UnitDefinitions")
    for name in sorted(set(units.values())):
        SubElement(definitions, "Unit", {"name": name})
    root.insert(list(root).index(root.find("CoSimulation")) + 1, definitions)
    for variable in root.find("ModelVariables"):
        unit = units.get(variable.get("name"))
        if unit is not None:
            variable.find("Real").set("unit", unit)
    structure = root.find("ModelStructure")
    initial = SubElement(structure, "InitialUnknowns")
    for index, variable in enumerate(root.find("ModelVariables"), start=1):
        if variable.get("causality") in ("output", "calculatedParameter"):
            SubElement(initial, "Unknown", {"index": str(index)})
    return root
