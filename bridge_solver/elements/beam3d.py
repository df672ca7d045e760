"""Two-node 3D frame element (Euler-Bernoulli or Timoshenko), vectorised over elements.

DOFs per node ``[ux, uy, uz, rx, ry, rz]`` (global axes), 12 per element, node i first.

Local axes: ``ex`` from node i to node j; ``ez`` is the part of the orientation vector
``ref_vector`` normal to ``ex``; ``ey = ez x ex`` (right-handed). ``Iy`` is the second moment
about local y (bending in the local x-z plane, deflection w), ``Iz`` about local z (deflection
v). With the default orientation (global +z, or global +x for elements parallel to z) a deck
beam along x has local axes equal to the global ones, so ``Iy`` is its vertical-bending inertia;
a column along z has ``ez`` = global x (``Iy`` governs sway along x) and ``ey`` = global -y.

Bending uses the two-node Timoshenko element with interdependent interpolation of Friedman &
Kosmatka (1993), "An improved two-node Timoshenko beam finite element", Computers & Structures
47(3), 473-481: the cubic/quadratic shape functions there are exact for the static Timoshenko
beam, depend on ``phi = 12 E I / (G As L^2)`` and reduce to the cubic Hermite functions for
``phi = 0`` (Euler-Bernoulli). Stiffness and consistent mass are integrated from those shape
functions by 4-point Gauss quadrature, exact for the polynomial degrees involved (at most 6), so
the stiffness equals the closed form ``E I / ((1 + phi) L^3) [12, 6L, ...]`` of Przemieniecki
(1968), *Theory of Matrix Structural Analysis*, and the mass includes the rotary inertia of
bending (``rho I``) when ``timoshenko`` is set. Axial and torsion use linear interpolation; the
torsion mass uses the polar moment ``rho Ip`` (``Ip = Iy + Iz`` unless given).

End releases (pins) are *not* condensed here: a pin is modelled by duplicating the node and
tying the translations (and any rotations that stay continuous) in
:mod:`bridge_solver.assembly`. That keeps the element matrices exact (no Guyan approximation
of a condensed mass) and a pin between viaduct blocks is then just two nodes and a tie.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge_solver.errors import ElementError

log = logging.getLogger(__name__)

__all__ = [
    "FrameSection",
    "frame_element_matrices",
    "frame_rotation",
    "point_mass_matrices",
    "winkler_foundation_matrices",
]

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
_XI = 0.5 * (_GAUSS_X + 1.0)  # points on [0, 1]
_WXI = 0.5 * _GAUSS_W  # weights on [0, 1]

STEEL_E = 2.1e11
"""Young's modulus of rail steel (Pa)."""
STEEL_G = 8.1e10
"""Shear modulus of rail steel (Pa)."""


@dataclass(frozen=True)
class FrameSection:
    """Cross-section and material of frame elements; each field a scalar or one value per element.

    Args:
        E: Young's modulus (Pa). G: shear modulus (Pa). A: area (m^2).
        Iy, Iz: second moments about local y and z (m^4). J: torsion constant (m^4).
        rho: density (kg/m^3).
        Asy, Asz: shear areas for shear along local y and z (m^2); default ``shear_factor * A``.
        shear_factor: shear coefficient kappa used when a shear area is not given (5/6 is the
            rectangle's value).
        Ip: polar moment for the torsional rotary inertia (m^4); default ``Iy + Iz``.
    """

    E: ArrayLike
    G: ArrayLike
    A: ArrayLike
    Iy: ArrayLike
    Iz: ArrayLike
    J: ArrayLike
    rho: ArrayLike
    Asy: ArrayLike | None = None
    Asz: ArrayLike | None = None
    shear_factor: float = 5.0 / 6.0
    Ip: ArrayLike | None = None

    def arrays(self, n_elem: int) -> dict[str, NDArray[np.float64]]:
        """Every property broadcast to shape ``(n_elem,)``, checked positive (rho >= 0)."""
        out: dict[str, NDArray[np.float64]] = {}
        for name in ("E", "G", "A", "Iy", "Iz", "J", "rho"):
            out[name] = _broadcast(getattr(self, name), n_elem, f"section.{name}")
        out["Asy"] = (
            out["A"] * self.shear_factor
            if self.Asy is None
            else _broadcast(self.Asy, n_elem, "section.Asy")
        )
        out["Asz"] = (
            out["A"] * self.shear_factor
            if self.Asz is None
            else _broadcast(self.Asz, n_elem, "section.Asz")
        )
        out["Ip"] = (
            out["Iy"] + out["Iz"] if self.Ip is None else _broadcast(self.Ip, n_elem, "section.Ip")
        )
        for name, value in out.items():
            bad = value < 0 if name == "rho" else value <= 0
            if np.any(bad) or not np.all(np.isfinite(value)):
                i = int(np.flatnonzero(bad | ~np.isfinite(value))[0])
                msg = f"section.{name}[{i}] = {float(value[i])}, must be finite and positive"
                raise ElementError(msg)
        return out


def _broadcast(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    try:
        return np.broadcast_to(arr, (n,)).astype(float)
    except ValueError:
        msg = f"{name} has shape {arr.shape}, expected a scalar or ({n},)"
        raise ElementError(msg) from None


def _endpoints(xyz_i: ArrayLike, xyz_j: ArrayLike) -> tuple[NDArray, NDArray]:
    xi = np.atleast_2d(np.asarray(xyz_i, dtype=float))
    xj = np.atleast_2d(np.asarray(xyz_j, dtype=float))
    if xi.shape != xj.shape or xi.ndim != 2 or xi.shape[1] != 3:
        msg = f"xyz_i {xi.shape} and xyz_j {xj.shape} must both have shape (n_elem, 3)"
        raise ElementError(msg)
    return xi, xj


def frame_rotation(
    xyz_i: ArrayLike, xyz_j: ArrayLike, ref_vector: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rotation matrices (rows ex, ey, ez in global coordinates) and lengths of the elements.

    Args:
        xyz_i, xyz_j: end coordinates, shape (n_elem, 3).
        ref_vector: orientation vector(s) in the local x-z plane, shape (3,) or (n_elem, 3);
            default global +z, or global +x for elements parallel to z.

    Returns:
        ``R`` of shape (n_elem, 3, 3) with ``u_local = R @ u_global``, and ``L`` (n_elem,).

    Raises:
        ElementError: zero-length element or orientation vector parallel to the element.
    """
    xi, xj = _endpoints(xyz_i, xyz_j)
    d = xj - xi
    L = np.linalg.norm(d, axis=1)
    if np.any(L <= 0):
        i = int(np.flatnonzero(L <= 0)[0])
        msg = f"element {i} has zero length (both ends at {xi[i].tolist()})"
        raise ElementError(msg)
    ex = d / L[:, None]
    if ref_vector is None:
        v = np.tile([0.0, 0.0, 1.0], (len(L), 1))
        vertical = np.abs(ex[:, 2]) > 1.0 - 1e-9
        v[vertical] = [1.0, 0.0, 0.0]
    else:
        v = np.broadcast_to(np.asarray(ref_vector, dtype=float), ex.shape)
    ez = v - np.sum(v * ex, axis=1)[:, None] * ex
    nz = np.linalg.norm(ez, axis=1)
    vnorm = np.linalg.norm(v, axis=1)
    if np.any(nz <= 1e-9 * np.maximum(vnorm, 1e-300)):
        i = int(np.flatnonzero(nz <= 1e-9 * np.maximum(vnorm, 1e-300))[0])
        msg = f"ref_vector {v[i].tolist()} of element {i} is parallel to its axis {ex[i].tolist()}"
        raise ElementError(msg)
    ez /= nz[:, None]
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez], axis=1), L


def _bending_shape(phi: NDArray, L: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Friedman-Kosmatka shape functions at the Gauss points, for DOFs (w1, t1, w2, t2).

    ``t = dw/dx - gamma`` is the section rotation in the plane. Returns ``Nw, dNw, Nt, dNt`` of
    shape (n_elem, n_gauss, 4); derivatives are with respect to x.
    """
    x = _XI[None, :]
    p = phi[:, None]
    c = 1.0 / (1.0 + p)
    Lc = L[:, None]
    nw = np.stack(
        [
            c * (2 * x**3 - 3 * x**2 - p * x + 1 + p),
            Lc * c * (x**3 - (2 + p / 2) * x**2 + (1 + p / 2) * x),
            -c * (2 * x**3 - 3 * x**2 - p * x),
            Lc * c * (x**3 - (1 - p / 2) * x**2 - (p / 2) * x),
        ],
        axis=-1,
    )
    dnw = (
        np.stack(
            [
                c * (6 * x**2 - 6 * x - p),
                Lc * c * (3 * x**2 - (4 + p) * x + (1 + p / 2)),
                -c * (6 * x**2 - 6 * x - p),
                Lc * c * (3 * x**2 - (2 - p) * x - p / 2),
            ],
            axis=-1,
        )
        / Lc[..., None]
    )
    nt = np.stack(
        [
            6 * c / Lc * (x**2 - x),
            c * (3 * x**2 - (4 + p) * x + 1 + p),
            -6 * c / Lc * (x**2 - x),
            c * (3 * x**2 - (2 - p) * x),
        ],
        axis=-1,
    )
    dnt = (
        np.stack(
            [
                6 * c / Lc * (2 * x - 1) * np.ones_like(p),
                c * (6 * x - (4 + p)),
                -6 * c / Lc * (2 * x - 1) * np.ones_like(p),
                c * (6 * x - (2 - p)),
            ],
            axis=-1,
        )
        / Lc[..., None]
    )
    return nw, dnw, nt, dnt


def _bending_blocks(
    EI: NDArray, GAs: NDArray | None, rhoA: NDArray, rhoI: NDArray | None, L: NDArray
) -> tuple[NDArray, NDArray]:
    """4x4 stiffness and mass of planar bending in DOFs (w1, t1, w2, t2), by Gauss quadrature."""
    phi = np.zeros_like(L) if GAs is None else 12.0 * EI / (GAs * L**2)
    nw, dnw, nt, dnt = _bending_shape(phi, L)
    wq = _WXI[None, :] * L[:, None]  # (n, g) weights in x
    k = np.einsum("ng,ngi,ngj->nij", wq * EI[:, None], dnt, dnt)
    if GAs is not None:
        gam = dnw - nt
        k += np.einsum("ng,ngi,ngj->nij", wq * GAs[:, None], gam, gam)
    m = np.einsum("ng,ngi,ngj->nij", wq * rhoA[:, None], nw, nw)
    if rhoI is not None:
        m += np.einsum("ng,ngi,ngj->nij", wq * rhoI[:, None], nt, nt)
    return k, m


def _bar(stiff: NDArray, mass: NDArray, L: NDArray) -> tuple[NDArray, NDArray]:
    """2x2 stiffness ``stiff/L [[1,-1],[-1,1]]`` and consistent mass ``mass L/6 [[2,1],[1,2]]``."""
    base_k = np.array([[1.0, -1.0], [-1.0, 1.0]])
    base_m = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    return (stiff / L)[:, None, None] * base_k, (mass * L)[:, None, None] * base_m


def _scatter(target: NDArray, block: NDArray, dofs: list[int], sign: NDArray | None = None) -> None:
    """Add a (n, k, k) block into (n, 12, 12) local matrices at ``dofs`` (with optional signs)."""
    if sign is not None:
        block = block * sign[None, :, None] * sign[None, None, :]
    idx = np.asarray(dofs)
    target[:, idx[:, None], idx[None, :]] += block


# Local DOF positions of each sub-problem.
_AXIAL = [0, 6]
_TORSION = [3, 9]
_BEND_V = [1, 5, 7, 11]  # v, rz: theta_z = dv/dx
_BEND_W = [2, 4, 8, 10]  # w, ry: theta_y = -dw/dx
_SIGN_W = np.array([1.0, -1.0, 1.0, -1.0])


def _to_global(local: NDArray, R: NDArray) -> NDArray:
    """``T^T A T`` with ``T = blockdiag(R, R, R, R)``, for a stack of 12x12 matrices."""
    n = local.shape[0]
    a = local.reshape(n, 4, 3, 4, 3)
    g = np.einsum("nia,nIiJj,njb->nIaJb", R, a, R, optimize=True)
    return g.reshape(n, 12, 12)


def frame_element_matrices(
    xyz_i: ArrayLike,
    xyz_j: ArrayLike,
    section: FrameSection,
    ref_vector: ArrayLike | None = None,
    timoshenko: bool = False,
    rotary_inertia: bool | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Stiffness and consistent mass of 2-node frame elements in global coordinates.

    Args:
        xyz_i, xyz_j: end coordinates, shape (n_elem, 3).
        section: material and section, scalars or per-element arrays.
        ref_vector: orientation vector(s) lying in the local x-z plane (see module docstring).
        timoshenko: include shear deformation (``phi = 12 E I / (G As L^2)``) and the rotary
            inertia of bending; otherwise Euler-Bernoulli with translational bending mass only.
            The torsional rotary inertia ``rho Ip`` is always included.
        rotary_inertia: include the rotary inertia of bending ``rho I``; default: as
            ``timoshenko``.

    Returns:
        ``(K, M)``, each of shape (n_elem, 12, 12), symmetric.
    """
    R, L = frame_rotation(xyz_i, xyz_j, ref_vector)
    n = len(L)
    s = section.arrays(n)
    rot = timoshenko if rotary_inertia is None else rotary_inertia
    K = np.zeros((n, 12, 12))
    M = np.zeros((n, 12, 12))
    ka, ma = _bar(s["E"] * s["A"], s["rho"] * s["A"], L)
    _scatter(K, ka, _AXIAL)
    _scatter(M, ma, _AXIAL)
    kt, mt = _bar(s["G"] * s["J"], s["rho"] * s["Ip"], L)
    _scatter(K, kt, _TORSION)
    _scatter(M, mt, _TORSION)
    rhoA = s["rho"] * s["A"]
    # Bending in local x-y (about z): deflection v, rotation rz = dv/dx, shear area Asy.
    kb, mb = _bending_blocks(
        s["E"] * s["Iz"],
        s["G"] * s["Asy"] if timoshenko else None,
        rhoA,
        s["rho"] * s["Iz"] if rot else None,
        L,
    )
    _scatter(K, kb, _BEND_V)
    _scatter(M, mb, _BEND_V)
    # Bending in local x-z (about y): deflection w, rotation ry = -dw/dx, shear area Asz.
    kb, mb = _bending_blocks(
        s["E"] * s["Iy"],
        s["G"] * s["Asz"] if timoshenko else None,
        rhoA,
        s["rho"] * s["Iy"] if rot else None,
        L,
    )
    _scatter(K, kb, _BEND_W, _SIGN_W)
    _scatter(M, mb, _BEND_W, _SIGN_W)
    return _to_global(K, R), _to_global(M, R)


def winkler_foundation_matrices(
    xyz_i: ArrayLike,
    xyz_j: ArrayLike,
    k_vertical: ArrayLike,
    k_lateral: ArrayLike = 0.0,
    ref_vector: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Consistent stiffness of a Winkler foundation under frame elements, shape (n_elem, 12, 12).

    The foundation resists the local-z deflection w with ``k_vertical`` and the local-y deflection
    v with ``k_lateral`` (N/m per m of beam): ``K = k * integral(N_w^T N_w dx)`` with the cubic
    Hermite functions, i.e. the consistent foundation stiffness ``k L / 420 [156, 22L, ...]``
    (Przemieniecki-type "mass-like" matrix), in global coordinates.
    """
    R, L = frame_rotation(xyz_i, xyz_j, ref_vector)
    n = len(L)
    kv = _broadcast(k_vertical, n, "k_vertical")
    kl = _broadcast(k_lateral, n, "k_lateral")
    if np.any(kv < 0) or np.any(kl < 0):
        msg = "foundation moduli k_vertical and k_lateral must be >= 0"
        raise ElementError(msg)
    K = np.zeros((n, 12, 12))
    zero = np.zeros(n)
    _, kw = _bending_blocks(zero + 1.0, None, kv, None, L)
    _scatter(K, kw, _BEND_W, _SIGN_W)
    _, kvv = _bending_blocks(zero + 1.0, None, kl, None, L)
    _scatter(K, kvv, _BEND_V)
    return _to_global(K, R)


def point_mass_matrices(
    mass: ArrayLike, Ixx: ArrayLike = 0.0, Iyy: ArrayLike = 0.0, Izz: ArrayLike = 0.0
) -> NDArray[np.float64]:
    """Lumped point masses with rotary inertia about global axes, shape (n, 6, 6), diagonal.

    For superimposed dead load (ballast, slab track, parapets) at frame nodes; assemble with a
    node's 6-DOF map. Pass ``Ixx = Iyy = Izz = 0`` for a pure translational mass.
    """
    m = np.atleast_1d(np.asarray(mass, dtype=float))
    n = len(m)
    diag = np.stack(
        [
            m,
            m,
            m,
            _broadcast(Ixx, n, "Ixx"),
            _broadcast(Iyy, n, "Iyy"),
            _broadcast(Izz, n, "Izz"),
        ],
        axis=1,
    )
    if np.any(diag < 0) or not np.all(np.isfinite(diag)):
        msg = "point masses and rotary inertias must be finite and >= 0"
        raise ElementError(msg)
    out = np.zeros((n, 6, 6))
    out[:, np.arange(6), np.arange(6)] = diag
    return out
