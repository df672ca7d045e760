"""Rayleigh and modal damping against the closed form zeta(omega) = a0/(2 omega) + a1 omega/2
(Chopra, *Dynamics of Structures*, eq. 11.4.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge_solver.damping import modal_damping_ratios, rayleigh_coefficients, rayleigh_ratio
from bridge_solver.errors import IntegratorError


def test_rayleigh_fit_gives_the_ratio_at_both_frequencies() -> None:
    a0, a1 = rayleigh_coefficients(0.03, 2.5, 80.0)
    w = 2 * math.pi * np.array([2.5, 80.0])
    np.testing.assert_allclose(rayleigh_ratio(w, a0, a1), 0.03, rtol=1e-13)
    # Chopra eq. 11.4.8 (equal ratios): a0 = 2 zeta w1 w2/(w1 + w2), a1 = 2 zeta/(w1 + w2).
    assert a0 == pytest.approx(2 * 0.03 * w[0] * w[1] / w.sum(), rel=1e-13)
    assert a1 == pytest.approx(2 * 0.03 / w.sum(), rel=1e-13)


def test_rayleigh_fit_with_two_ratios() -> None:
    a0, a1 = rayleigh_coefficients(0.02, 3.0, 30.0, zeta2=0.05)
    w = 2 * math.pi * np.array([3.0, 30.0])
    np.testing.assert_allclose(rayleigh_ratio(w, a0, a1), [0.02, 0.05], rtol=1e-13)


def test_rayleigh_ratio_is_below_target_between_the_frequencies() -> None:
    # zeta(omega) is convex, minimum sqrt(a0 a1) at omega = sqrt(a0/a1) (Chopra fig. 11.4.2).
    a0, a1 = rayleigh_coefficients(0.03, 2.0, 50.0)
    w = 2 * math.pi * np.linspace(2.1, 49.9, 50)
    assert np.all(rayleigh_ratio(w, a0, a1) < 0.03)
    assert rayleigh_ratio(np.array([math.sqrt(a0 / a1)]), a0, a1)[0] == pytest.approx(
        math.sqrt(a0 * a1), rel=1e-13
    )


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((1.2, 1.0, 2.0), r"damping ratio = 1.2, must be in \[0, 1\)"),
        ((0.03, 5.0, 2.0), r"Rayleigh frequencies \(5.0, 2.0\) Hz"),
        ((0.03, 0.0, 2.0), r"Rayleigh frequencies \(0.0, 2.0\) Hz"),
    ],
)
def test_rayleigh_bad_input(args: tuple[float, float, float], match: str) -> None:
    with pytest.raises(IntegratorError, match=match):
        rayleigh_coefficients(*args)


def test_modal_ratios_broadcast_and_validate() -> None:
    np.testing.assert_array_equal(modal_damping_ratios(0.03, 3), [0.03, 0.03, 0.03])
    with pytest.raises(IntegratorError, match=r"shape \(2,\), expected a scalar or \(3,\)"):
        modal_damping_ratios(np.array([0.01, 0.02]), 3)
    with pytest.raises(IntegratorError, match="must be finite and >= 0"):
        modal_damping_ratios(-0.1, 3)
