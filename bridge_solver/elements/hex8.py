"""Eight-node hexahedron with incompatible modes (no shear locking in bending), vectorised.

Stiffness: the trilinear brick enriched with the three bubble modes ``1 - xi^2``, ``1 - eta^2``,
``1 - zeta^2`` per displacement component (Wilson, Taylor, Doherty & Ghaboussi 1973,
"Incompatible displacement models", in *Numerical and Computer Methods in Structural
Mechanics*, Academic Press), with the modification of Taylor, Beresford & Wilson (1976), "A
non-conforming element for stress analysis", IJNME 10, 1211-1219: the incompatible-mode
derivatives use the Jacobian at the element centre, ``B_i = J0^-T dP/dxi * det J0 / det J``,
so that their volume integral vanishes on any shape and the element passes the patch test
(constant strain reproduced exactly). The nine internal parameters are condensed statically,
``K = Kcc - Kci Kii^-1 Kic``. For a rectangular brick the element then represents pure bending
exactly, which is what removes the shear locking of the plain trilinear brick (see also Hughes,
*The Finite Element Method*, 2000, section 4.7; Simo & Rifai 1990 show the same element as the
enhanced-assumed-strain brick).

Mass: consistent, from the trilinear shape functions (2x2x2 Gauss is exact on parallelepipeds).

Node order (reference coordinates): (-1,-1,-1), (1,-1,-1), (1,1,-1), (-1,1,-1), then the same
four at zeta = +1. DOFs per element are interleaved ``[u1x, u1y, u1z, u2x, ...]``. Strain in
Voigt order ``[xx, yy, zz, yz, xz, xy]`` with engineering shear strains.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge_solver.errors import ElementError

log = logging.getLogger(__name__)

NODE_XI = np.array(
    [
        [-1, -1, -1],
        [1, -1, -1],
        [1, 1, -1],
        [-1, 1, -1],
        [-1, -1, 1],
        [1, -1, 1],
        [1, 1, 1],
        [-1, 1, 1],
    ],
    dtype=float,
)
"""Reference coordinates of the eight nodes, shape (8, 3)."""

_G = 1.0 / np.sqrt(3.0)
GAUSS_XI = NODE_XI * _G
"""2x2x2 Gauss points (weights 1), shape (8, 3)."""

_CHUNK = 4096
"""Elements processed at once: bounds the temporary B arrays to a few hundred MB."""


def _shape(xi: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Trilinear shape functions (n_pt, 8) and their reference gradients (n_pt, 8, 3) at ``xi``."""
    f = 1.0 + xi[:, None, :] * NODE_XI[None, :, :]  # (n_pt, 8, 3)
    n = f.prod(axis=2) / 8.0
    dn = np.empty(f.shape)
    dn[:, :, 0] = NODE_XI[None, :, 0] * f[:, :, 1] * f[:, :, 2] / 8.0
    dn[:, :, 1] = NODE_XI[None, :, 1] * f[:, :, 0] * f[:, :, 2] / 8.0
    dn[:, :, 2] = NODE_XI[None, :, 2] * f[:, :, 0] * f[:, :, 1] / 8.0
    return n, dn


_N_GP, _DN_GP = _shape(GAUSS_XI)
_DN_CENTRE = _shape(np.zeros((1, 3)))[1][0]  # (8, 3)
# Reference gradients of the bubbles P_k = 1 - xi_k^2: dP_k/dxi_j = -2 xi_k delta_kj, (8, 3, 3).
_DP_GP = -2.0 * GAUSS_XI[:, :, None] * np.eye(3)[None, :, :]


def elasticity_matrix(E: NDArray[np.float64], nu: NDArray[np.float64]) -> NDArray[np.float64]:
    """Isotropic elasticity matrices (n, 6, 6) in Voigt order with engineering shear strain."""
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    d = np.zeros((E.shape[0], 6, 6))
    d[:, :3, :3] = lam[:, None, None]
    d[:, [0, 1, 2], [0, 1, 2]] += 2.0 * mu[:, None]
    d[:, [3, 4, 5], [3, 4, 5]] = mu[:, None]
    return d


def _strain_operator(dndx: NDArray[np.float64]) -> NDArray[np.float64]:
    """B matrices (..., 6, 3 n) from shape-function gradients (..., n, 3)."""
    shp = dndx.shape[:-2]
    n = dndx.shape[-2]
    b = np.zeros((*shp, 6, 3 * n))
    gx, gy, gz = dndx[..., 0], dndx[..., 1], dndx[..., 2]
    b[..., 0, 0::3] = gx
    b[..., 1, 1::3] = gy
    b[..., 2, 2::3] = gz
    b[..., 3, 1::3] = gz
    b[..., 3, 2::3] = gy
    b[..., 4, 0::3] = gz
    b[..., 4, 2::3] = gx
    b[..., 5, 0::3] = gy
    b[..., 5, 1::3] = gx
    return b


def _check_nodes(xyz: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(xyz, dtype=float)
    if x.ndim != 3 or x.shape[1:] != (8, 3):
        msg = f"hex8: node coordinates must have shape (n_elem, 8, 3), got {x.shape}"
        raise ElementError(msg)
    return x


def _per_element(value: ArrayLike, name: str, n: int) -> NDArray[np.float64]:
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        msg = f"hex8: {name} must be a scalar or have shape ({n},), got {v.shape}"
        raise ElementError(msg)
    return v


def _jacobians(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians ``J[e, g, i, j] = dx_j / dxi_i`` at the Gauss points and their determinants."""
    jac = np.einsum("gai,eaj->egij", _DN_GP, x)
    det = np.linalg.det(jac)
    if np.any(det <= 0.0):
        bad = int(np.argwhere(det <= 0.0)[0, 0])
        msg = f"hex8: element {bad} has a non-positive Jacobian (inverted or misnumbered)"
        raise ElementError(msg)
    return jac, det


def hex8_stiffness(
    xyz: ArrayLike, E: ArrayLike, nu: ArrayLike, *, incompatible: bool = True
) -> NDArray[np.float64]:
    """Element stiffness matrices, shape (n_elem, 24, 24).

    Args:
        xyz: node coordinates (n_elem, 8, 3), m, in the node order of this module.
        E: Young's modulus, Pa, scalar or per element.
        nu: Poisson's ratio, scalar or per element, in (-1, 0.5).
        incompatible: add the condensed incompatible modes (default). ``False`` gives the plain
            trilinear brick, which locks in bending; kept for comparison.

    Raises:
        ElementError: wrong shapes, non-physical material, or an inverted element.
    """
    x = _check_nodes(xyz)
    ne = x.shape[0]
    e_ = _per_element(E, "E", ne)
    nu_ = _per_element(nu, "nu", ne)
    if np.any(e_ <= 0.0):
        msg = "hex8: E must be positive"
        raise ElementError(msg)
    if np.any((nu_ <= -1.0) | (nu_ >= 0.5)):
        msg = "hex8: nu must lie in (-1, 0.5)"
        raise ElementError(msg)
    out = np.empty((ne, 24, 24))
    for s in range(0, ne, _CHUNK):
        sl = slice(s, min(s + _CHUNK, ne))
        out[sl] = _stiffness_chunk(x[sl], e_[sl], nu_[sl], incompatible)
    return out


def _stiffness_chunk(
    x: NDArray[np.float64], e_: NDArray[np.float64], nu_: NDArray[np.float64], incompatible: bool
) -> NDArray[np.float64]:
    d = elasticity_matrix(e_, nu_)
    jac, det = _jacobians(x)
    jinv = np.linalg.inv(jac)  # (e, g, 3, 3): dxi_i / dx_j as [j, i]
    dndx = np.einsum("egij,gaj->egai", jinv, _DN_GP)
    b = _strain_operator(dndx)  # (e, g, 6, 24)
    db = np.einsum("eij,egjk->egik", d, b)
    kcc = np.einsum("egji,egjk,eg->eik", b, db, det)
    if not incompatible:
        return kcc
    # Incompatible modes with the centre Jacobian (Taylor, Beresford & Wilson 1976).
    j0 = np.einsum("ai,eaj->eij", _DN_CENTRE, x)
    det0 = np.linalg.det(j0)
    j0inv = np.linalg.inv(j0)
    dpdx = np.einsum("eij,gkj->egki", j0inv, _DP_GP) * (det0[:, None] / det)[:, :, None, None]
    bi = _strain_operator(dpdx)  # (e, g, 6, 9)
    kic = np.einsum("egji,egjk,eg->eik", bi, db, det)  # (e, 9, 24)
    kii = np.einsum("egji,egjk,eg->eik", bi, np.einsum("eij,egjk->egik", d, bi), det)
    return kcc - np.einsum("eji,ejk->eik", kic, np.linalg.solve(kii, kic))


def hex8_mass(xyz: ArrayLike, rho: ArrayLike) -> NDArray[np.float64]:
    """Consistent element mass matrices, shape (n_elem, 24, 24).

    Args:
        xyz: node coordinates (n_elem, 8, 3), m.
        rho: density, kg/m^3, scalar or per element.

    Raises:
        ElementError: wrong shapes, negative density, or an inverted element.
    """
    x = _check_nodes(xyz)
    ne = x.shape[0]
    r = _per_element(rho, "rho", ne)
    if np.any(r < 0.0):
        msg = "hex8: rho must be non-negative"
        raise ElementError(msg)
    _, det = _jacobians(x)
    m8 = np.einsum("ga,gb,eg->eab", _N_GP, _N_GP, det * r[:, None])  # (e, 8, 8)
    out = np.zeros((ne, 24, 24))
    for c in range(3):
        out[:, c::3, c::3] = m8
    return out


def hex8_volume(xyz: ArrayLike) -> NDArray[np.float64]:
    """Element volumes (n_elem,), m^3 (2x2x2 Gauss, exact for trilinear geometry)."""
    _, det = _jacobians(_check_nodes(xyz))
    return det.sum(axis=1)
