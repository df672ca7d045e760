"""A content-addressed disk cache of modal bases, so repeated runs of one bridge skip eigsh.

The key is a hash of the model's K and M (values and sparsity), the mode selection, the
format (which names the algorithm) and the solver's version
(:data:`bridge_solver.slicing.SOLVER_VERSION`, bumped whenever its output changes), so a
cached basis is exactly what ``compute_modes`` would return for the same inputs: results do
not depend on whether the cache was warm, nor on which solver version wrote it. The basis is
itself reproducible (spectrum slicing with a fixed start vector, single-threaded BLAS and fixed
mode signs): the same bits whatever the number of worker processes or BLAS threads.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

import numpy as np

from bridge_solver import slicing
from bridge_solver.modal import ModalBasis, compute_modes
from bridge_solver.model import BridgeModel
from bridge_solver.paths import cache_root

log = logging.getLogger(__name__)

FORMAT = "modes-v3"  # v3: spectrum slicing, fixed start vector and mode signs (round-off differs)


def default_cache_dir() -> Path:
    """``<cache root>/modes`` (:func:`bridge_solver.paths.cache_root`)."""
    return cache_root() / "modes"


def basis_key(model: BridgeModel, max_modes: int | None, cutoff_hz: float | None) -> str:
    """Hash of everything ``compute_modes`` depends on, its own version included (read at
    call time, so a bumped :data:`~bridge_solver.slicing.SOLVER_VERSION` misses the cache)."""
    h = hashlib.sha256(FORMAT.encode())
    h.update(f"\0solver-v{slicing.SOLVER_VERSION}\0".encode())
    for matrix in (model.K, model.M):
        csr = matrix.tocsr()
        csr.sort_indices()
        for array in (csr.indptr, csr.indices, csr.data):
            h.update(np.ascontiguousarray(array).tobytes())
    h.update(repr((max_modes, cutoff_hz)).encode())
    return h.hexdigest()[:32]


def cached_modes(
    model: BridgeModel,
    *,
    max_modes: int | None = None,
    cutoff_hz: float | None = None,
    cache_dir: Path | None = None,
) -> ModalBasis:
    """``compute_modes(model, ...)``, from the cache when the same model was solved before."""
    directory = cache_dir or default_cache_dir()
    path = directory / f"{basis_key(model, max_modes, cutoff_hz)}.npz"
    if path.is_file():
        try:
            with np.load(path) as data:
                basis = ModalBasis(data["omega"], data["phi"])
            if basis.phi.shape[0] == model.n_dof:
                log.info("modal basis of %r from cache %s", model.name, path)
                return basis
        except (OSError, KeyError, ValueError) as exc:
            log.warning("ignoring unreadable mode cache %s: %s", path, exc)
    basis = compute_modes(model, max_modes=max_modes, cutoff_hz=cutoff_hz)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, suffix=".npz", delete=False) as tmp:
            np.savez(tmp, omega=basis.omega, phi=basis.phi)
        os.replace(tmp.name, path)  # atomic: concurrent runs never see half a file
    except OSError as exc:
        log.warning("could not cache the modal basis in %s: %s", directory, exc)
    return basis
