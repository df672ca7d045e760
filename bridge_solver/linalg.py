"""Sparse factorisations of the symmetric positive definite matrices the bridge solver meets.

Stiffness, shifted stiffness (shift-invert) and HHT effective matrices are all symmetric
positive definite. SuperLU in its symmetric mode (a fill-reducing ordering of A^T + A applied
symmetrically, diagonal pivots) factorises them with far less fill than its default (COLAMD
with partial pivoting: 2.5x the fill on the 0.5 m solid viaduct, 44.6 M against 17.5 M
non-zeros), so factorisation and every solve are faster.
"""

from __future__ import annotations

from scipy import sparse
from scipy.sparse import linalg as spla


def spd_lu(A: sparse.spmatrix) -> spla.SuperLU:
    """SuperLU factors of a symmetric positive definite ``A`` (symmetric mode).

    A zero diagonal pivot (``A`` not positive definite after all) falls back to SuperLU's
    default partial pivoting; a singular ``A`` raises RuntimeError as ``splu`` does.
    """
    csc = sparse.csc_matrix(A)
    try:
        return spla.splu(
            csc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )  # fmt: skip
    except RuntimeError:
        return spla.splu(csc)
