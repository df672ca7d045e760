"""The quarter car's step, shared by the FMI 2.0 (pythonfmu) and FMI 3.0 (pythonfmu3) models.

Trapezoidal rule (Newmark gamma = 1/2, beta = 1/4) of

    m_hub a_h = k (z_b - z_h) + c (v_b - v_h) + f
    m_body a_b = k (z_h - z_b) + c (v_h - v_b)

on the attributes ``zh, zb, vh, vb, ah, ab`` (SI) of ``model``, with ``f`` the dynamic force
(N) at the end of the step.
"""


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
