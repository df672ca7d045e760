"""A displacement-driven sprung mass (mass on a spring-damper standing on the rail), pythonfmu.

Port kind b of docs/vehicle-fmu-contract.md with names and units unlike ours: inputs
``rail.dz`` (mm) and ``rail.vz`` (mm/s), the rail-top motion at the END of the step; output
``contact.F`` (kN, compression), the force at the end of the step; ``mass.z`` (mm). The step
is the trapezoidal rule (Newmark gamma = 1/2, beta = 1/4) of

    m a = k (z_rail - z) + c (v_rail - v),     F = F0 + k (z_rail - z) + c (v_rail - v)
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from units import add_units

_STATE = ("z", "v", "a", "zr", "vr")


class SprungMass(Fmi2Slave):
    author = "cosim tests"
    description = "displacement-driven sprung mass, mm / kN"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass = 30000.0
        self.stiffness = 1.9e7
        self.damping = 7.5e4
        self.g = 9.81
        self.z = self.v = self.a = 0.0
        self.zr = self.vr = 0.0
        fixed = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
        for name in ("mass", "stiffness", "damping", "g"):
            self.register_variable(Real(name, **fixed))
        self.register_variable(
            Real(
                "F0",
                causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.calculated,
                getter=lambda: self.mass * self.g / 1e3,
            )
        )
        inp = {"causality": Fmi2Causality.input, "variability": Fmi2Variability.continuous}
        self.register_variable(
            Real("rail.dz", getter=lambda: 1e3 * self.zr,
                 setter=lambda v: setattr(self, "zr", v / 1e3), **inp)
        )
        self.register_variable(
            Real("rail.vz", getter=lambda: 1e3 * self.vr,
                 setter=lambda v: setattr(self, "vr", v / 1e3), **inp)
        )
        out = {"causality": Fmi2Causality.output, "variability": Fmi2Variability.continuous}
        self.register_variable(Real("contact.F", getter=self.force_kN, **out))
        self.register_variable(Real("mass.z", getter=lambda: 1e3 * self.z, **out))
        self.register_variable(Real("mass.vz", getter=lambda: 1e3 * self.v, **out))

    def to_xml(self, model_options=dict()):  # noqa: B006 - pythonfmu's signature
        units = {"rail.dz": "mm", "rail.vz": "mm/s", "contact.F": "kN", "F0": "kN",
                 "mass.z": "mm", "mass.vz": "mm/s", "mass": "kg", "stiffness": "N/m",
                 "damping": "N.s/m", "g": "m/s2"}
        return add_units(super().to_xml(model_options), units)

    def force_kN(self):
        rel = self.stiffness * (self.zr - self.z) + self.damping * (self.vr - self.v)
        return (self.mass * self.g + rel) / 1e3

    def do_step(self, current_time, step_size):
        h, k, c, m = step_size, self.stiffness, self.damping, self.mass
        u = self.z + h * self.v + h * h / 4 * self.a
        w = self.v + h / 2 * self.a
        a1 = (k * (self.zr - u) + c * (self.vr - w)) / (m + c * h / 2 + k * h * h / 4)
        self.z = u + h * h / 4 * a1
        self.v = w + h / 2 * a1
        self.a = a1
        return True

    def _get_fmu_state(self):
        return {name: getattr(self, name) for name in _STATE}

    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, value)
