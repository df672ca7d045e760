"""The FMU layer: a thin, fast wrapper of fmpy's low-level FMI 2.0 API for vehicle FMUs."""

from cosim.fmu.errors import FmuCallError, FmuError
from cosim.fmu.slave import VehicleSlave

__all__ = ["FmuCallError", "FmuError", "VehicleSlave"]
