"""The quarter car's step and state, shared by the FMI 2.0 (pythonfmu) and FMI 3.0
(pythonfmu3) models (:class:`QuarterCarModel`: everything but the FMI declarations).

Trapezoidal rule (Newmark gamma = 1/2, beta = 1/4) of

    m_hub a_h = k (z_b - z_h) + c (v_b - v_h) + f
    m_body a_b = k (z_h - z_b) + c (v_h - v_b)

on the attributes ``zh, zb, vh, vb, ah, ab`` (SI) of ``model``, with ``f`` the dynamic force
(N) at the end of the step.
"""


import math

STATE = ("zh", "zb", "vh", "vb", "ah", "ab", "Fz", "broken")
"""What a saved FMU state holds (besides the FMI 3.0 model's ``time``)."""


class QuarterCarModel:
    """The quarter car's parameters, state and arithmetic, for either version's slave class
    (put first in its bases, so that its initialisation and state methods are the slave's)."""

    def init_model(self):
        """Parameters and the initial state (static equilibrium, the static load applied)."""
        self.m_body = 38000.0
        self.m_hub = 2000.0
        self.k_susp = 1.6e6
        self.c_susp = 1.0e5
        self.g = 9.81
        self.track_offset = 700.0
        self.nan_after = 1e9
        self.fail_after = 1e9
        self.zh = self.zb = self.vh = self.vb = self.ah = self.ab = 0.0
        self.broken = 0.0
        self.Fz = self.static_kN()

    def static_kN(self):
        return (self.m_body + self.m_hub) * self.g / 1e3

    def hub_z_mm(self):
        return math.nan if self.broken else 1e3 * self.zh

    def exit_initialization_mode(self):
        self.ah = (1e3 * self.Fz - 1e3 * self.static_kN()) / self.m_hub
        self.ab = 0.0

    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, value)


def trapezoidal_step(model, f, h):
    k, c, mh, mb = model.k_susp, model.c_susp, model.m_hub, model.m_body
    # predictors u* = u + h v + h^2/4 a, v* = v + h/2 a;
    # then (M + h/2 C + h^2/4 K) a1 = f1 - C v* - K u*
    uh = model.zh + h * model.vh + h * h / 4 * model.ah
    ub = model.zb + h * model.vb + h * h / 4 * model.ab
    wh = model.vh + h / 2 * model.ah
    wb = model.vb + h / 2 * model.ab
    s = c * h / 2 + k * h * h / 4
    a11, a12, a22 = mh + s, -s, mb + s
    rh = f - c * (wh - wb) - k * (uh - ub)
    rb = -c * (wb - wh) - k * (ub - uh)
    det = a11 * a22 - a12 * a12
    ah1 = (a22 * rh - a12 * rb) / det
    ab1 = (a11 * rb - a12 * rh) / det
    model.zh = uh + h * h / 4 * ah1
    model.zb = ub + h * h / 4 * ab1
    model.vh = wh + h / 2 * ah1
    model.vb = wb + h / 2 * ab1
    model.ah, model.ab = ah1, ab1
