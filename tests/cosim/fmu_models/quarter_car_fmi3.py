"""The force-driven quarter car of ``quarter_car.py`` as an FMI 3.0 Co-Simulation FMU
(pythonfmu3), with the same names, units and dynamics (``quarter_car_dynamics.py``).

Units are declared the FMI 3.0 way (``<UnitDefinitions>`` with base units and factors, and
``unit`` on each ``<Float64>``). ``nan_after``, ``fail_after`` and ``terminate_after`` (s)
make it misbehave on purpose (NaN output, failing step, ``terminateSimulation`` set).
"""

from pythonfmu3 import (
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Status,
    Fmi3StepResult,
    Fmi3Variability,
    Unit,
)
from quarter_car_dynamics import STATE, QuarterCarModel, trapezoidal_step

_UNITS = {
    "kN": {"kg": 1, "m": 1, "s": -2, "factor": 1e3},
    "mm": {"m": 1, "factor": 1e-3},
    "mm/s": {"m": 1, "s": -1, "factor": 1e-3},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "s": {"s": 1},
}


class QuarterCar3(QuarterCarModel, Fmi3Slave):
    author = "cosim tests"
    description = "force-driven quarter car, kN / mm, FMI 3.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.register_units([Unit(name, **base) for name, base in _UNITS.items()])
        self.init_model()
        self.terminate_after = 1e9
        self.time = 0.0
        fixed = {"causality": Fmi3Causality.parameter, "variability": Fmi3Variability.fixed}
        for name, unit in (("m_body", "kg"), ("m_hub", "kg"), ("k_susp", "N/m"),
                           ("c_susp", "N.s/m"), ("g", "m/s2"), ("track_offset", "mm")):
            self.register_variable(Float64(name, unit=unit, **fixed))
        tunable = {"causality": Fmi3Causality.parameter, "variability": Fmi3Variability.tunable}
        self.register_variable(Float64("nan_after", unit="s", **tunable))
        self.register_variable(Float64("fail_after", unit="s", **tunable))
        self.register_variable(Float64("terminate_after", unit="s", **tunable))
        self.register_variable(
            Float64("time", causality=Fmi3Causality.independent,
                    variability=Fmi3Variability.continuous)
        )
        self.register_variable(
            Float64("Fz_static", unit="kN", causality=Fmi3Causality.calculatedParameter,
                    variability=Fmi3Variability.fixed, initial=Fmi3Initial.calculated,
                    getter=self.static_kN)
        )
        self.register_variable(
            Float64("tyre.Fz", unit="kN", causality=Fmi3Causality.input,
                    variability=Fmi3Variability.continuous,
                    getter=lambda: self.Fz, setter=lambda v: setattr(self, "Fz", v))
        )
        out = {"causality": Fmi3Causality.output, "variability": Fmi3Variability.continuous}
        self.register_variable(Float64("hub.z", unit="mm", getter=self.hub_z_mm, **out))
        self.register_variable(Float64("hub.vz", unit="mm/s", getter=lambda: 1e3 * self.vh,
                                       **out))
        self.register_variable(Float64("body.acc", unit="m/s2", getter=lambda: self.ab, **out))

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.fail_after + 1e-12:
            self.log(f"doStep at t = {current_time}: hub solver diverged", Fmi3Status.error)
            return False
        trapezoidal_step(self, 1e3 * (self.Fz - self.static_kN()), step_size)
        self.time = current_time + step_size
        if self.time > self.nan_after + 1e-12:
            self.broken = 1.0
        if self.time > self.terminate_after + 1e-12:
            return Fmi3StepResult(terminateSimulation=True)
        return True

    def _get_fmu_state(self):
        return {name: getattr(self, name) for name in (*STATE, "time")}
