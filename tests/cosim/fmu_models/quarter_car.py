"""A force-driven quarter car (hub mass on the contact, body on a spring-damper) for pythonfmu.

Port kind a of docs/vehicle-fmu-contract.md with names and units unlike ours: input
``tyre.Fz`` (kN, compression), outputs ``hub.z`` (mm) and ``hub.vz`` (mm/s) from the static
equilibrium, ``body.acc`` (m/s2). The force set before a step acts at its end; the step is
the trapezoidal rule (Newmark gamma = 1/2, beta = 1/4, ``quarter_car_dynamics.py``, shared
with the FMI 3.0 model ``quarter_car_fmi3.py``) of

    m_hub a_h = k (z_b - z_h) + c (v_b - v_h) + (F - F_static)
    m_body a_b = k (z_h - z_b) + c (v_h - v_b)

``nan_after`` / ``fail_after`` (s) make it misbehave on purpose (bad-FMU tests).
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status
from quarter_car_dynamics import STATE, QuarterCarModel, trapezoidal_step
from units import add_units


class QuarterCar(QuarterCarModel, Fmi2Slave):
    author = "cosim tests"
    description = "force-driven quarter car, kN / mm"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.init_model()
        fixed = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
        for name in ("m_body", "m_hub", "k_susp", "c_susp", "g", "track_offset"):
            self.register_variable(Real(name, **fixed))
        tunable = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.tunable}
        self.register_variable(Real("nan_after", **tunable))
        self.register_variable(Real("fail_after", **tunable))
        self.register_variable(
            Real(
                "Fz_static",
                causality=Fmi2Causality.calculatedParameter,
                variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.calculated,
                getter=self.static_kN,
            )
        )
        self.register_variable(
            Real(
                "tyre.Fz",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                getter=lambda: self.Fz,
                setter=lambda v: setattr(self, "Fz", v),
            )
        )
        out = {"causality": Fmi2Causality.output, "variability": Fmi2Variability.continuous}
        self.register_variable(Real("hub.z", getter=self.hub_z_mm, **out))
        self.register_variable(Real("hub.vz", getter=lambda: 1e3 * self.vh, **out))
        self.register_variable(Real("body.acc", getter=lambda: self.ab, **out))

    def to_xml(self, model_options=dict()):  # noqa: B006 - pythonfmu's signature
        units = {"tyre.Fz": "kN", "Fz_static": "kN", "hub.z": "mm", "hub.vz": "mm/s",
                 "body.acc": "m/s2", "track_offset": "mm", "m_body": "kg", "m_hub": "kg",
                 "k_susp": "N/m", "c_susp": "N.s/m", "g": "m/s2"}
        return add_units(super().to_xml(model_options), units)

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.fail_after + 1e-12:
            self.log(f"doStep at t = {current_time}: hub solver diverged", Fmi2Status.error)
            return False
        trapezoidal_step(self, 1e3 * (self.Fz - self.static_kN()), step_size)
        if current_time + step_size > self.nan_after + 1e-12:
            self.broken = 1.0
        return True

    def _get_fmu_state(self):
        return {name: getattr(self, name) for name in STATE}
