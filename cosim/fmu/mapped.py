"""Open any vehicle FMU through a resolved mapping: the back end for its FMI version.

:func:`open_slave` reads ``fmiVersion`` and returns a :class:`cosim.fmu.fmi2.Fmi2Slave` or a
:class:`cosim.fmu.fmi3.Fmi3Slave`; both are the version-neutral
:class:`cosim.fmu.base.FmuSlave` (``MappedSlave`` here, the name the rest of the master uses).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from cosim.fmu.base import FmuOutputError, FmuSlave
from cosim.fmu.errors import FmuError, read_description
from cosim.fmu.mapping import ResolvedMapping

__all__ = ["FmuOutputError", "MappedSlave", "open_slave"]

MappedSlave = FmuSlave
"""A mapped vehicle FMU of either FMI version (the version-neutral slave)."""


def open_slave(
    fmu_path: Path | str,
    mapping: ResolvedMapping,
    inputs: Sequence[str],
    outputs: Sequence[str],
    parameters: Mapping[str, float] | None = None,
    *,
    instance_name: str | None = None,
    check_outputs: bool = True,
) -> FmuSlave:
    """The initialised slave of the FMU's FMI version (2.0 or 3.0)."""
    version = read_description(fmu_path).fmiVersion
    back_end: type[FmuSlave]
    if version.startswith("3."):
        from cosim.fmu.fmi3 import Fmi3Slave as back_end
    elif version.startswith("2."):
        from cosim.fmu.fmi2 import Fmi2Slave as back_end
    else:
        msg = f"{fmu_path}: FMI {version} is not supported (FMI 2.0 and 3.0 are)"
        raise FmuError(msg)
    return back_end(
        fmu_path,
        mapping,
        inputs,
        outputs,
        parameters,
        instance_name=instance_name,
        check_outputs=check_outputs,
    )
