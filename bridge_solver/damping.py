"""Viscous damping: Rayleigh (C = a0 M + a1 K) for the full-order model, ratios per mode for the
modal model.

A Rayleigh-damped mode of circular frequency omega has ratio zeta(omega) = a0/(2 omega) +
a1 omega/2 (Chopra, *Dynamics of Structures*, section 11.4); fitting zeta_1, zeta_2 at omega_1,
omega_2 gives a0 = 2 omega_1 omega_2 (zeta_1 omega_2 - zeta_2 omega_1)/(omega_2^2 - omega_1^2) and
a1 = 2 (zeta_2 omega_2 - zeta_1 omega_1)/(omega_2^2 - omega_1^2). Because C is a combination of M
and K, the undamped modes diagonalise it: the modal model with ratios ``rayleigh_ratio(omega)``
is the full-order model restricted to the modes kept.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from bridge_solver.errors import IntegratorError

__all__ = ["modal_damping_ratios", "rayleigh_coefficients", "rayleigh_matrix", "rayleigh_ratio"]


def _check_ratio(name: str, zeta: float) -> float:
    if not (math.isfinite(zeta) and 0.0 <= zeta < 1.0):
        msg = f"{name} = {zeta!r}, must be in [0, 1)"
        raise IntegratorError(msg)
    return float(zeta)


def rayleigh_coefficients(
    zeta: float, f1_hz: float, f2_hz: float, zeta2: float | None = None
) -> tuple[float, float]:
    """(a0, a1) such that C = a0 M + a1 K has ratio ``zeta`` at f1 and ``zeta2`` (default the
    same) at f2 (frequencies in Hz, f1 < f2)."""
    z1 = _check_ratio("damping ratio", zeta)
    z2 = z1 if zeta2 is None else _check_ratio("damping ratio zeta2", zeta2)
    if not (math.isfinite(f1_hz) and math.isfinite(f2_hz) and 0.0 < f1_hz < f2_hz):
        msg = f"Rayleigh frequencies ({f1_hz!r}, {f2_hz!r}) Hz must be finite with 0 < f1 < f2"
        raise IntegratorError(msg)
    w1, w2 = 2.0 * math.pi * f1_hz, 2.0 * math.pi * f2_hz
    den = w2 * w2 - w1 * w1
    a0 = 2.0 * w1 * w2 * (z1 * w2 - z2 * w1) / den
    a1 = 2.0 * (z2 * w2 - z1 * w1) / den
    return a0, a1


def rayleigh_ratio(omega: NDArray[np.float64], a0: float, a1: float) -> NDArray[np.float64]:
    """Damping ratio of modes with circular frequencies ``omega`` (rad/s) under Rayleigh damping."""
    omega = np.asarray(omega, dtype=float)
    if np.any(omega <= 0):
        msg = "Rayleigh ratio needs circular frequencies omega > 0 (a rigid mode has no ratio)"
        raise IntegratorError(msg)
    return a0 / (2.0 * omega) + a1 * omega / 2.0


def rayleigh_matrix(
    M: sparse.spmatrix, K: sparse.spmatrix, a0: float, a1: float
) -> sparse.csr_matrix:
    """C = a0 M + a1 K as CSR."""
    return sparse.csr_matrix(a0 * M + a1 * K)


def modal_damping_ratios(zeta: float | NDArray[np.float64], n_modes: int) -> NDArray[np.float64]:
    """One ratio per mode from a scalar (all modes) or an array of length ``n_modes``.

    Ratios >= 1 are accepted: Rayleigh damping overdamps the highest modes of a fine mesh, and
    the modal model must be able to reproduce that.
    """
    z = np.asarray(zeta, dtype=float)
    if z.ndim == 0:
        z = np.full(n_modes, float(z))
    elif z.shape != (n_modes,):
        msg = f"modal damping ratios have shape {z.shape}, expected a scalar or ({n_modes},)"
        raise IntegratorError(msg)
    if not np.all(np.isfinite(z)) or np.any(z < 0):
        msg = f"modal damping ratios must be finite and >= 0, got range [{z.min()}, {z.max()}]"
        raise IntegratorError(msg)
    return z
