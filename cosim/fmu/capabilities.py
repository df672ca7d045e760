"""The optional Co-Simulation capabilities of an FMU, FMI 2.0 or FMI 3.0, under one type.

FMI 3.0 renamed them (``canGetAndSetFMUState``, ``canSerializeFMUState``,
``providesDirectionalDerivatives``), and fmpy 0.3.32 does not read the last one for FMI 3.0,
so for FMI 3.0 the flags are read from ``modelDescription.xml`` itself. Reports and messages
use the names of the FMU's own FMI version.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

__all__ = ["Capabilities", "capabilities"]

_NAMES = {
    "2": ("canGetAndSetFMUstate", "canSerializeFMUstate", "providesDirectionalDerivative"),
    "3": ("canGetAndSetFMUState", "canSerializeFMUState", "providesDirectionalDerivatives"),
}


@dataclass(frozen=True)
class Capabilities:
    """What the FMU's ``<CoSimulation>`` element offers beyond stepping."""

    fmi_major: str
    """"2" or "3": selects the attribute and function names in messages."""
    can_rollback: bool
    can_serialize: bool
    directional_derivatives: bool

    @property
    def names(self) -> tuple[str, str, str]:
        """The three attribute names in the FMU's FMI version."""
        return _NAMES[self.fmi_major]

    def as_dict(self) -> dict[str, bool]:
        """Attribute name (the FMU's FMI version) -> offered."""
        values = (self.can_rollback, self.can_serialize, self.directional_derivatives)
        return dict(zip(self.names, values, strict=True))

    def function(self, fmi2_name: str) -> str:
        """An FMI function's name in this version, e.g. ``fmi3GetFMUState``."""
        if self.fmi_major == "2":
            return fmi2_name
        return "fmi3" + fmi2_name.removeprefix("fmi2").replace("FMUstate", "FMUState")


def capabilities(path: str | Path, model_description: Any) -> Capabilities:
    """The Co-Simulation capabilities of the FMU at ``path`` (fmpy model description given)."""
    cs = model_description.coSimulation
    if not model_description.fmiVersion.startswith("3"):
        return Capabilities(
            "2",
            bool(cs.canGetAndSetFMUstate),
            bool(cs.canSerializeFMUstate),
            bool(cs.providesDirectionalDerivative),
        )
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    element = root.find("CoSimulation")
    attrib = {} if element is None else element.attrib
    flags = [attrib.get(name, "false") in ("true", "1") for name in _NAMES["3"]]
    return Capabilities("3", *flags)
