"""Tests of cosim.contact: penalty laws against closed forms, contact-loss bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.contact import (
    CONTACT_LAWS,
    ContactError,
    ContactLossEvent,
    ContactLossRecorder,
    Hertz,
    LinearisedHertz,
    LinearPenalty,
    hertz_constant,
    make_contact_law,
)

# Static wheel load of the reference case (shinkansen-case.md, Table 2): half a wheelset plus
# a quarter bogie plus an eighth of the car body: 17.689/2 + 25.862/4 + 321.616/8 = 55.512 kN.
P0 = 55.512e3
R = 0.43  # wheel radius, Table 1

# Zhai's G = 4.57e-8 R^-0.149 (Zhai, Vehicle-Track Coupled Dynamics; Zhai, Wang & Cai 2009):
# ln(1/0.43) = 0.843970, 0.149 * 0.843970 = 0.125752, exp(0.125752) = 1.134000,
# G = 4.57e-8 * 1.134000 = 5.18238e-8 m/N^(2/3).
G_REF = 5.18238e-8
# P0^(1/3) = 55512^(1/3) = 38.1472; P0^(2/3) = 38.1472^2 = 1455.21.
# Hertz static compression delta0 = G P0^(2/3) = 5.18238e-8 * 1455.21 = 7.5414e-5 m.
DELTA0_REF = 7.5414e-5
# Tangent stiffness k = dF/ddelta at P0 = 1.5 P0^(1/3) / G = 1.5 * 38.1472 / 5.18238e-8
# = 1.10414e9 N/m, consistent with the reference's "about 1.1e9 N/m".
K_REF = 1.10414e9


def test_hertz_constant_zhai_formula() -> None:
    assert hertz_constant(R) == pytest.approx(G_REF, rel=1e-5)


def test_worn_profile_formula() -> None:
    # Zhai's worn-tread formula G = 3.86e-8 R^-0.115; R = 1 m leaves the coefficient alone.
    assert hertz_constant(1.0, "worn") == pytest.approx(3.86e-8, rel=1e-12)


def test_hertz_static_compression_and_round_trip() -> None:
    law = Hertz(radius=R)
    delta0 = law.static_compression(P0)
    assert delta0 == pytest.approx(DELTA0_REF, rel=1e-4)
    f, _ = law.force(delta0)
    assert f == pytest.approx(P0, rel=1e-12)


def test_hertz_power_law() -> None:
    # F ~ delta^1.5: four times the compression gives eight times the force.
    law = Hertz(G=G_REF)
    f1, _ = law.force(2e-5)
    f4, _ = law.force(8e-5)
    assert f4 == pytest.approx(8.0 * f1, rel=1e-12)


def test_linearised_hertz_stiffness() -> None:
    law = LinearisedHertz(static_load=P0, radius=R)
    assert law.stiffness == pytest.approx(K_REF, rel=1e-4)
    assert 1.1e9 <= law.stiffness <= 1.3e9
    # Equals the Hertz tangent at the Hertz static point.
    _, dfdd = Hertz(radius=R).force(DELTA0_REF)
    assert law.stiffness == pytest.approx(dfdd, rel=1e-4)
    # Spring through the origin: delta0 = P0/k = P0 G / (1.5 P0^(1/3)) = (2/3) G P0^(2/3).
    assert law.static_compression(P0) == pytest.approx(2.0 / 3.0 * DELTA0_REF, rel=1e-4)


def test_linear_penalty_closed_form() -> None:
    law = LinearPenalty(2.0e9)
    f, df = law.force(np.array([-1e-4, 0.0, 3e-5]))
    np.testing.assert_array_equal(f, [0.0, 0.0, 6.0e4])
    np.testing.assert_array_equal(df, [0.0, 0.0, 2.0e9])
    assert law.static_compression(P0) == pytest.approx(P0 / 2.0e9)


ALL_LAWS = [
    LinearPenalty(1.2e9),
    LinearisedHertz(static_load=P0, radius=R),
    Hertz(radius=R),
]


@pytest.mark.parametrize("law", ALL_LAWS, ids=lambda law: law.name)
def test_no_tension(law) -> None:
    delta = np.linspace(-1e-3, 1e-4, 1101)
    f, df = law.force(delta)
    assert np.all(f >= 0.0)
    gap = delta <= 0.0
    np.testing.assert_array_equal(f[gap], 0.0)
    np.testing.assert_array_equal(df[gap], 0.0)
    assert np.all(f[~gap] > 0.0)


@pytest.mark.parametrize("law", ALL_LAWS, ids=lambda law: law.name)
def test_derivative_matches_finite_difference(law) -> None:
    delta = np.array([5e-6, 3e-5, 7.5e-5, 2e-4])
    h = 1e-9  # central difference error ~ h^2 F''' / 6, relative ~1e-6 or below here
    f_plus, _ = law.force(delta + h)
    f_minus, _ = law.force(delta - h)
    _, df = law.force(delta)
    np.testing.assert_allclose(df, (f_plus - f_minus) / (2 * h), rtol=1e-5)


def test_per_wheel_parameters_vectorised() -> None:
    loads = np.array([50e3, 55.512e3, 60e3])
    law = LinearisedHertz(static_load=loads, radius=R)
    delta0 = law.static_compression(loads)
    f, _ = law.force(delta0)
    np.testing.assert_allclose(f, loads, rtol=1e-12)
    with pytest.raises(ContactError, match=r"shape \(2,\).*shape \(3,\)"):
        law.force(np.zeros(2))


def test_registry_names_and_factory() -> None:
    assert set(CONTACT_LAWS) == {"linear", "linearised-hertz", "hertz"}
    law = make_contact_law("hertz", radius=R)
    assert isinstance(law, Hertz)
    assert law.G == pytest.approx(G_REF, rel=1e-5)
    law = make_contact_law("linearised-hertz", static_load=P0, radius=R)
    assert law.stiffness == pytest.approx(K_REF, rel=1e-4)


def test_bad_parameters_named() -> None:
    with pytest.raises(ContactError, match=r"contact law = 'hertzian': must be one of"):
        make_contact_law("hertzian")
    with pytest.raises(ContactError, match=r"contact law 'linear': .*radius"):
        make_contact_law("linear", radius=0.43)
    with pytest.raises(ContactError, match=r"stiffness = -1.0: must be finite and > 0"):
        LinearPenalty(-1.0)
    with pytest.raises(ContactError, match=r"radius = 0.0"):
        Hertz(radius=0.0)
    with pytest.raises(ContactError, match=r"give the wheel radius"):
        Hertz()
    with pytest.raises(ContactError, match=r"hertz profile = 'new'"):
        hertz_constant(0.43, "new")
    with pytest.raises(ContactError, match=r"not finite at wheel index\(es\) \[1\]"):
        Hertz(radius=R).force([1e-5, np.nan])


def _synthetic_history() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three wheels over t = 0, 0.1, ..., 1.0 s with known separations.

    wheel 0: always in contact, lowest load 0.5 P0 at t = 0.2 (reduction 0.5);
    wheel 1: zero force at t = 0.3 and 0.4 (gaps 1e-5, 4e-5 m), back at 0.5: one event
             starting 0.3 s lasting 0.2 s, largest gap 4e-5 m;
    wheel 2: zero force from t = 0.8 to the end (gaps 2e-5 m): open at the end, closed at
             t = 1.0, duration 0.2 s.
    """
    t = np.arange(11) * 0.1
    f = np.full((11, 3), P0)
    d = np.full((11, 3), 7.5e-5)
    f[2, 0] = 0.5 * P0
    f[3:5, 1] = 0.0
    d[3, 1], d[4, 1] = -1e-5, -4e-5
    f[8:, 2] = 0.0
    d[8:, 2] = -2e-5
    return t, f, d


def test_contact_loss_events() -> None:
    t, f, d = _synthetic_history()
    rec = ContactLossRecorder(np.full(3, P0))
    for ti, fi, di in zip(t, f, d, strict=True):
        rec.record(ti, fi, di)
    events = rec.finish()
    assert len(events) == 2
    e1, e2 = events
    assert isinstance(e1, ContactLossEvent)
    assert (e1.wheel, e2.wheel) == (1, 2)
    assert e1.t_loss == pytest.approx(0.3)
    assert e1.duration == pytest.approx(0.2)
    assert e1.max_gap == pytest.approx(4e-5)
    assert e2.t_loss == pytest.approx(0.8)
    assert e2.duration == pytest.approx(0.2)
    assert e2.max_gap == pytest.approx(2e-5)
    np.testing.assert_allclose(rec.max_load_reduction, [0.5, 1.0, 1.0])
    np.testing.assert_allclose(rec.time_of_max_load_reduction, [0.2, 0.3, 0.8])


def test_contact_loss_recorder_errors() -> None:
    rec = ContactLossRecorder([P0, P0])
    with pytest.raises(ContactError, match=r"forces has shape \(3,\), expected \(2,\)"):
        rec.record(0.0, [P0, P0, P0], [0.0, 0.0])
    with pytest.raises(ContactError, match=r"negative contact force at wheels \[0\]"):
        rec.record(0.0, [-1.0, P0], [0.0, 0.0])
    rec.record(0.0, [P0, P0], [0.0, 0.0])
    with pytest.raises(ContactError, match=r"time 0.0 does not increase"):
        rec.record(0.0, [P0, P0], [0.0, 0.0])
    rec.finish()
    with pytest.raises(ContactError, match=r"after finish"):
        rec.record(1.0, [P0, P0], [0.0, 0.0])
    with pytest.raises(ContactError, match=r"static_loads"):
        ContactLossRecorder([P0, 0.0])
