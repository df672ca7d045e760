"""Closed-form references shared by tests of different packages (written here, independent of
the project's steppers)."""

from __future__ import annotations

import math

import numpy as np


def fryba_deflection(
    x: float, t: np.ndarray, p: float, c: float, span: float, ei: float, mu: float,
    n_terms: int = 400,
) -> np.ndarray:
    """Downward deflection at ``x`` under one constant force ``p`` (N) crossing a simply
    supported Euler-Bernoulli beam (``span`` m, EI ``ei``, mass ``mu`` per m) at speed ``c``,
    undamped, for 0 <= t <= span / c: the series of Fryba, *Vibration of Solids and
    Structures under Moving Loads* (1972), eq. 1.30, to ``n_terms`` terms."""
    omega1 = (math.pi / span) ** 2 * math.sqrt(ei / mu)
    big_omega = math.pi * c / span
    alpha = big_omega / omega1
    j = np.arange(1, n_terms + 1)[:, None]
    terms = (
        np.sin(j * math.pi * x / span)
        * (np.sin(j * big_omega * t) - (alpha / j) * np.sin(j**2 * omega1 * t))
        / (j**2 * (j**2 - alpha**2))
    )
    return 2 * p * span**3 / (math.pi**4 * ei) * terms.sum(axis=0)
